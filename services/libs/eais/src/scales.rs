//! Scales: the dataset-level activity scales of spec §2 (pass 1 over the whole dataset) and
//! the per-episode coordinate scales of spec §4.

use crate::activity::velocity_and_displacement;
use crate::numeric::percentile;
use crate::params::Params;
use crate::signals::{Group, GroupData, Prepared};

/// `Sv_g` and `Sd_g` for the groups base, body, hands, scene (spec §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DatasetScales {
    pub(crate) velocity: [f64; 4],
    pub(crate) displacement: [f64; 4],
}

impl DatasetScales {
    /// Every scale 1.0 (the spec's value when no value is positive).
    #[cfg(test)]
    pub(crate) fn unit() -> Self {
        DatasetScales {
            velocity: [1.0; 4],
            displacement: [1.0; 4],
        }
    }
}

/// The strictly positive `v_g` and `d_g` values seen so far, per group (pass 1 of spec §2).
/// Robot groups pool every robot; the scene group is counted once per episode.
#[derive(Debug, Default)]
pub(crate) struct ScaleCollector {
    velocity: [Vec<f64>; 4],
    displacement: [Vec<f64>; 4],
    v: Vec<f64>,
    d: Vec<f64>,
}

impl ScaleCollector {
    /// Adds every frame of one episode.
    pub(crate) fn add_episode(&mut self, episode: &Prepared<'_>, params: &Params) {
        for robot in 0..episode.robots() {
            for g in Group::ROBOT {
                self.add_group(episode.group(robot, g), g, episode.frames, params);
            }
        }
        self.add_group(episode.scene(), Group::Scene, episode.frames, params);
    }

    fn add_group(&mut self, data: GroupData<'_>, g: Group, frames: usize, params: &Params) {
        if data.width == 0 {
            return;
        }
        velocity_and_displacement(
            data,
            frames,
            params.displacement_lag,
            &mut self.v,
            &mut self.d,
        );
        let k = g as usize;
        self.velocity[k].extend(self.v.iter().copied().filter(|&x| x > 0.0));
        self.displacement[k].extend(self.d.iter().copied().filter(|&x| x > 0.0));
    }

    /// Appends another collector's values (the order does not matter: percentiles are order
    /// statistics). Frees `other` group by group to keep the peak memory low.
    pub(crate) fn merge(&mut self, mut other: ScaleCollector) {
        for k in 0..4 {
            append_freeing(&mut self.velocity[k], &mut other.velocity[k]);
            append_freeing(&mut self.displacement[k], &mut other.displacement[k]);
        }
    }

    /// `Sv_g`, `Sd_g` = the `scale_percentile` of the positive values, 1.0 where there is none.
    pub(crate) fn finish(mut self, params: &Params) -> DatasetScales {
        let mut scales = DatasetScales {
            velocity: [1.0; 4],
            displacement: [1.0; 4],
        };
        for k in 0..4 {
            let v = std::mem::take(&mut self.velocity[k]);
            scales.velocity[k] = positive_percentile(v, params.scale_percentile);
            let d = std::mem::take(&mut self.displacement[k]);
            scales.displacement[k] = positive_percentile(d, params.scale_percentile);
        }
        scales
    }
}

fn append_freeing(into: &mut Vec<f64>, from: &mut Vec<f64>) {
    if into.len() < from.len() {
        std::mem::swap(into, from);
    }
    into.extend_from_slice(from);
    *from = Vec::new();
}

fn positive_percentile(mut values: Vec<f64>, q: f64) -> f64 {
    percentile(&mut values, q).unwrap_or(1.0)
}

/// Per-episode coordinate scales `c_j = max(P95_j - P5_j, eps_g)` of every variable of group
/// `g` over the episode's frames (spec §4), into `c`. `column` is scratch.
pub(crate) fn coordinate_scales(
    data: GroupData<'_>,
    frames: usize,
    eps: f64,
    params: &Params,
    column: &mut Vec<f64>,
    c: &mut Vec<f64>,
) {
    c.clear();
    for j in 0..data.width {
        column.clear();
        column.extend((0..frames).map(|t| data.x[t * data.width + j]));
        let hi = percentile(column, params.coord_percentile_high).unwrap_or(0.0);
        let lo = percentile(column, params.coord_percentile_low).unwrap_or(0.0);
        c.push((hi - lo).max(eps));
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn coordinate_scales_use_the_5_95_range_with_the_group_floor() {
        // Column 0: 0..=20 -> P95 = 19, P5 = 1, c = 18. Column 1: constant -> the floor.
        let x: Vec<f64> = (0..21).flat_map(|t| [f64::from(t), 0.5]).collect();
        let data = GroupData { x: &x, width: 2 };
        let (mut column, mut c) = (Vec::new(), Vec::new());
        coordinate_scales(data, 21, 0.04, &Params::default(), &mut column, &mut c);
        assert_eq!(c, vec![18.0, 0.04]);
    }

    #[test]
    fn scales_default_to_one_without_positive_values() {
        let collector = ScaleCollector::default();
        let s = collector.finish(&Params::default());
        assert_eq!(s.velocity, [1.0; 4]);
        assert_eq!(s.displacement, [1.0; 4]);
    }

    #[test]
    fn merge_keeps_every_value() {
        let mut a = ScaleCollector::default();
        let mut b = ScaleCollector::default();
        a.velocity[0] = vec![1.0, 2.0];
        b.velocity[0] = vec![3.0, 4.0, 5.0];
        a.merge(b);
        let mut v = a.velocity[0].clone();
        v.sort_by(f64::total_cmp);
        assert_eq!(v, vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    }
}
