//! Per-feature statistics in one pass (min, max, mean, population std, count per dimension, as
//! LeRobot's `compute_episode_stats` gives them), per episode and merged over the dataset.

use serde_json::{Value, json};

/// Running statistics of a `width`-D feature.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Rows seen.
    pub count: u64,
    min: Vec<f64>,
    max: Vec<f64>,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl Stats {
    /// No rows yet.
    pub fn new(width: usize) -> Self {
        Stats {
            count: 0,
            min: vec![f64::INFINITY; width],
            max: vec![f64::NEG_INFINITY; width],
            sum: vec![0.0; width],
            sum_sq: vec![0.0; width],
        }
    }

    /// Width of the feature.
    pub fn width(&self) -> usize {
        self.sum.len()
    }

    /// Adds rows of `width` values each, row-major.
    pub fn add_rows(&mut self, values: &[f32], width: usize) {
        if width == 0 || width != self.width() {
            return;
        }
        for row in values.chunks_exact(width) {
            self.count += 1;
            for (d, v) in row.iter().enumerate() {
                let v = f64::from(*v);
                self.min[d] = self.min[d].min(v);
                self.max[d] = self.max[d].max(v);
                self.sum[d] += v;
                self.sum_sq[d] += v * v;
            }
        }
    }

    /// Adds one value to dimension `d` (image channels: one call per pixel).
    pub fn add_value(&mut self, d: usize, v: f64) {
        self.min[d] = self.min[d].min(v);
        self.max[d] = self.max[d].max(v);
        self.sum[d] += v;
        self.sum_sq[d] += v * v;
    }

    /// Adds a block of `n` values per dimension summarised as (min, max, sum, sum of squares).
    pub fn add_summary(&mut self, d: usize, min: f64, max: f64, sum: f64, sum_sq: f64) {
        self.min[d] = self.min[d].min(min);
        self.max[d] = self.max[d].max(max);
        self.sum[d] += sum;
        self.sum_sq[d] += sum_sq;
    }

    /// Counts `n` more rows (with [`Stats::add_value`] or [`Stats::add_summary`]).
    pub fn count_rows(&mut self, n: u64) {
        self.count += n;
    }

    /// Adds everything `other` saw.
    pub fn merge(&mut self, other: &Stats) {
        if other.width() != self.width() {
            return;
        }
        self.count += other.count;
        for d in 0..self.width() {
            self.min[d] = self.min[d].min(other.min[d]);
            self.max[d] = self.max[d].max(other.max[d]);
            self.sum[d] += other.sum[d];
            self.sum_sq[d] += other.sum_sq[d];
        }
    }

    /// Mean per dimension.
    pub fn mean(&self) -> Vec<f64> {
        let n = self.count.max(1) as f64;
        self.sum.iter().map(|s| s / n).collect()
    }

    /// Population standard deviation per dimension.
    pub fn std(&self) -> Vec<f64> {
        let n = self.count.max(1) as f64;
        self.sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| {
                let mean = s / n;
                (q / n - mean * mean).max(0.0).sqrt()
            })
            .collect()
    }

    /// Divides by `by` the values seen through [`Stats::add_value`] (pixels to 0..1).
    fn scaled(&self, by: f64) -> Stats {
        Stats {
            count: self.count,
            min: self.min.iter().map(|v| v / by).collect(),
            max: self.max.iter().map(|v| v / by).collect(),
            sum: self.sum.iter().map(|v| v / by).collect(),
            sum_sq: self.sum_sq.iter().map(|v| v / (by * by)).collect(),
        }
    }

    /// Statistics back from LeRobot's JSON form ([`Stats::to_json`]), to merge an existing
    /// dataset's with new rows (`--append`): the sums are recovered from the moments,
    /// `sum = n·mean`, `sum_sq = n·(std² + mean²)`, so merging gives the combined mean and
    /// population std of all rows (to rounding, ~1e-15 relative). `None` when a field is
    /// missing or the widths disagree.
    pub fn from_json(v: &Value) -> Option<Stats> {
        Self::from_json_scaled(v, 1.0, |x| x.as_f64())
    }

    /// Statistics back from [`Stats::to_image_json`] (per channel, `[3, 1, 1]`, in 0..1).
    pub fn from_image_json(v: &Value) -> Option<Stats> {
        Self::from_json_scaled(v, 255.0, |x| {
            x.as_array()?.first()?.as_array()?.first()?.as_f64()
        })
    }

    fn from_json_scaled(v: &Value, by: f64, item: impl Fn(&Value) -> Option<f64>) -> Option<Stats> {
        let list = |name: &str| -> Option<Vec<f64>> {
            v.get(name)?
                .as_array()?
                .iter()
                .map(&item)
                .map(|x| x.map(|x| x * by))
                .collect()
        };
        let (min, max, mean, std) = (list("min")?, list("max")?, list("mean")?, list("std")?);
        let count = v.get("count")?.as_array()?.first()?.as_u64()?;
        let width = mean.len();
        if [min.len(), max.len(), std.len()]
            .iter()
            .any(|w| *w != width)
        {
            return None;
        }
        let n = count as f64;
        Some(Stats {
            count,
            min,
            max,
            sum: mean.iter().map(|m| m * n).collect(),
            sum_sq: mean
                .iter()
                .zip(&std)
                .map(|(m, s)| n * (s * s + m * m))
                .collect(),
        })
    }

    /// LeRobot's JSON form: `{min, max, mean, std, count}`, vectors of the feature's width.
    pub fn to_json(&self) -> Value {
        let finite = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .map(|x| if x.is_finite() { *x } else { 0.0 })
                .collect()
        };
        json!({
            "min": finite(&self.min),
            "max": finite(&self.max),
            "mean": self.mean(),
            "std": self.std(),
            "count": [self.count],
        })
    }

    /// LeRobot's JSON form of image statistics: per channel, shape `[3, 1, 1]`, in 0..1.
    pub fn to_image_json(&self) -> Value {
        let s = self.scaled(255.0);
        let nest =
            |v: Vec<f64>| -> Vec<Vec<Vec<f64>>> { v.into_iter().map(|x| vec![vec![x]]).collect() };
        json!({
            "min": nest(s.min.clone()),
            "max": nest(s.max.clone()),
            "mean": nest(s.mean()),
            "std": nest(s.std()),
            "count": [self.count],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pass_matches_the_definitions_and_merges() {
        let mut a = Stats::new(2);
        a.add_rows(&[1.0, 10.0, 3.0, 30.0], 2);
        let mut b = Stats::new(2);
        b.add_rows(&[5.0, 50.0], 2);
        a.merge(&b);
        assert_eq!(a.count, 3);
        assert_eq!(a.mean(), vec![3.0, 30.0]);
        let std = a.std();
        assert!((std[0] - (8.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let j = a.to_json();
        assert_eq!(j["min"], json!([1.0, 10.0]));
        assert_eq!(j["max"], json!([5.0, 50.0]));
        assert_eq!(j["count"], json!([3]));
    }

    #[test]
    fn stats_read_back_from_json_merge_as_if_seen_together() {
        let rows_a = [1.0, 10.0, 3.0, 30.0, -2.0, 7.5];
        let rows_b = [5.0, 50.0, 0.25, -4.0];
        let mut whole = Stats::new(2);
        whole.add_rows(&rows_a, 2);
        whole.add_rows(&rows_b, 2);
        let mut a = Stats::new(2);
        a.add_rows(&rows_a, 2);
        let mut b = Stats::new(2);
        b.add_rows(&rows_b, 2);
        let mut merged = Stats::from_json(&a.to_json()).expect("round trip");
        merged.merge(&b);
        assert_eq!(merged.count, whole.count);
        for (x, y) in merged.mean().iter().zip(whole.mean()) {
            assert!((x - y).abs() < 1e-12, "{x} {y}");
        }
        for (x, y) in merged.std().iter().zip(whole.std()) {
            assert!((x - y).abs() < 1e-12, "{x} {y}");
        }
        assert_eq!(merged.to_json()["min"], whole.to_json()["min"]);
        assert_eq!(merged.to_json()["max"], whole.to_json()["max"]);
        let mut image = Stats::new(3);
        image.add_summary(0, 10.0, 200.0, 90.0, 9000.0);
        image.add_summary(1, 0.0, 255.0, 128.0, 20000.0);
        image.add_summary(2, 5.0, 6.0, 5.5, 30.5);
        image.count_rows(1);
        let back = Stats::from_image_json(&image.to_image_json()).expect("round trip");
        for (x, y) in back.mean().iter().zip(image.mean()) {
            assert!((x - y).abs() < 1e-9, "{x} {y}");
        }
        assert!(Stats::from_json(&json!({"min": [1.0]})).is_none());
    }
}
