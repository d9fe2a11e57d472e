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
}
