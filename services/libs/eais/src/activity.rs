//! Activity of spec §2: per-group step velocity and short displacement, the normalized
//! evidence, robot and scene activity and the dominant group.

use crate::numeric::rms_diff;
use crate::scales::DatasetScales;
use crate::signals::{Group, GroupData};

/// Step velocity `v_g` and short displacement `d_g` of one group over an episode (spec §2),
/// written into `v` and `d` (cleared first):
/// `v_g(t) = rms_j(x[t+1,j] - x[t,j])` for `t < T-1`, `v_g(T-1) = v_g(T-2)`;
/// `d_g(t) = rms_j(x[min(t+lag,T-1),j] - x[t,j])`.
/// With `T = 1` there is no step: `v_g(0) = 0` (interpretation; the spec needs `T >= 2`).
pub(crate) fn velocity_and_displacement(
    g: GroupData<'_>,
    frames: usize,
    lag: usize,
    v: &mut Vec<f64>,
    d: &mut Vec<f64>,
) {
    v.clear();
    d.clear();
    v.reserve(frames);
    d.reserve(frames);
    for t in 0..frames.saturating_sub(1) {
        v.push(rms_diff(g.row(t + 1), g.row(t)));
    }
    let last = v.last().copied().unwrap_or(0.0);
    v.push(last);
    for t in 0..frames {
        let ahead = (t + lag).min(frames - 1);
        d.push(rms_diff(g.row(ahead), g.row(t)));
    }
}

/// The per-frame activity signals of one robot of an episode (spec §2).
#[derive(Debug, Clone, Default)]
pub(crate) struct RobotActivity {
    /// `a_i(t) = max(e_base, e_body, e_hands)`.
    pub(crate) a: Vec<f64>,
    /// `dom_i(t)`: 0 base, 1 body, 2 hands (the robot group of largest `e_g`, ties in that order).
    pub(crate) dom: Vec<u8>,
}

/// Reusable buffers for the activity of one group.
#[derive(Default)]
pub(crate) struct ActivityScratch {
    v: Vec<f64>,
    d: Vec<f64>,
}

/// Normalized evidence `e_g(t) = max(v_g(t)/Sv_g, d_g(t)/Sd_g)` (spec §2), into `e`.
pub(crate) fn evidence(
    g: GroupData<'_>,
    group: Group,
    frames: usize,
    lag: usize,
    scales: &DatasetScales,
    scratch: &mut ActivityScratch,
    e: &mut Vec<f64>,
) {
    velocity_and_displacement(g, frames, lag, &mut scratch.v, &mut scratch.d);
    let sv = scales.velocity[group as usize];
    let sd = scales.displacement[group as usize];
    e.clear();
    e.extend(
        scratch
            .v
            .iter()
            .zip(&scratch.d)
            .map(|(&v, &d)| (v / sv).max(d / sd)),
    );
}

/// Robot activity and dominant group of one robot (spec §2).
pub(crate) fn robot_activity(
    groups: [GroupData<'_>; 3],
    frames: usize,
    lag: usize,
    scales: &DatasetScales,
    scratch: &mut ActivityScratch,
) -> RobotActivity {
    let mut e = [Vec::new(), Vec::new(), Vec::new()];
    for (k, group) in Group::ROBOT.into_iter().enumerate() {
        evidence(groups[k], group, frames, lag, scales, scratch, &mut e[k]);
    }
    let mut out = RobotActivity {
        a: Vec::with_capacity(frames),
        dom: Vec::with_capacity(frames),
    };
    for ((&base, &body), &hands) in e[0].iter().zip(&e[1]).zip(&e[2]) {
        out.a.push(base.max(body).max(hands));
        // Ties go to the earlier group: a later group must be strictly larger.
        let mut dom = 0u8;
        let mut best = base;
        if body > best {
            dom = 1;
            best = body;
        }
        if hands > best {
            dom = 2;
        }
        out.dom.push(dom);
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn velocity_repeats_its_last_value_and_displacement_clamps_at_the_end() {
        // One variable: x = 0, 1, 3, 6.
        let x = [0.0, 1.0, 3.0, 6.0];
        let g = GroupData { x: &x, width: 1 };
        let (mut v, mut d) = (Vec::new(), Vec::new());
        velocity_and_displacement(g, 4, 2, &mut v, &mut d);
        assert_eq!(v, vec![1.0, 2.0, 3.0, 3.0]);
        assert_eq!(d, vec![3.0, 5.0, 3.0, 0.0]);
        // A group without variables has no activity.
        let empty = GroupData { x: &[], width: 0 };
        velocity_and_displacement(empty, 3, 5, &mut v, &mut d);
        assert_eq!(v, vec![0.0; 3]);
        assert_eq!(d, vec![0.0; 3]);
        // A single frame.
        velocity_and_displacement(
            GroupData {
                x: &[1.0],
                width: 1,
            },
            1,
            5,
            &mut v,
            &mut d,
        );
        assert_eq!((v, d), (vec![0.0], vec![0.0]));
    }

    #[test]
    fn dominant_group_ties_go_to_base_then_body() {
        // Base and body move by the same normalized amount, hands are still.
        let base: Vec<f64> = (0..3).flat_map(|t| [f64::from(t); 4]).collect();
        let body: Vec<f64> = (0..3).flat_map(|t| [f64::from(t); 29]).collect();
        let hands = vec![0.0; 3 * 14];
        let groups = [
            GroupData { x: &base, width: 4 },
            GroupData {
                x: &body,
                width: 29,
            },
            GroupData {
                x: &hands,
                width: 14,
            },
        ];
        let scales = DatasetScales::unit();
        let act = robot_activity(groups, 3, 5, &scales, &mut ActivityScratch::default());
        assert_eq!(act.dom, vec![0, 0, 0]);
        assert_eq!(act.a[0], 2.0);
    }
}
