//! The numeric rules the spec names: numpy's default percentile, round-half-even, numpy's
//! `unwrap`, and the root-mean-square differences every group measure is built from.

use std::f64::consts::{PI, TAU};

/// The `q`-th percentile (0..=100) of `values` with numpy's default rule (`method="linear"`),
/// bit for bit: virtual index `(n-1)·(q/100)`, the two neighbouring order statistics, and
/// numpy's two-sided lerp (`b - (b-a)·(1-g)` when `g >= 0.5`, else `a + (b-a)·g`).
/// Reorders `values` (a selection, O(n)). `None` when `values` is empty. The values must not
/// be NaN (the inputs are validated finite).
pub fn percentile(values: &mut [f64], q: f64) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let last = (n - 1) as f64;
    let virtual_index = last * (q / 100.0);
    if virtual_index >= last {
        // numpy: both neighbours are the maximum.
        let (_, max, _) = values.select_nth_unstable_by(n - 1, f64::total_cmp);
        return Some(*max);
    }
    if virtual_index < 0.0 {
        let (_, min, _) = values.select_nth_unstable_by(0, f64::total_cmp);
        return Some(*min);
    }
    let previous = virtual_index.floor();
    let lo = previous as usize;
    let (_, a, above) = values.select_nth_unstable_by(lo, f64::total_cmp);
    let a = *a;
    let b = above.iter().copied().fold(f64::INFINITY, f64::min);
    let gamma = virtual_index - previous;
    let diff = b - a;
    Some(if gamma >= 0.5 {
        b - diff * (1.0 - gamma)
    } else {
        a + diff * gamma
    })
}

/// Rounds to the nearest integer, ties to the even one (spec §10.2; Python's `round`).
pub fn round_half_even(x: f64) -> f64 {
    x.round_ties_even()
}

/// Unwraps a sequence of angles in place with numpy's `unwrap` rule (period 2 pi, discontinuity
/// pi): each step `d` is replaced by `mod(d + pi, 2 pi) - pi` (with `-pi` turned into `pi` when
/// `d > 0`) whenever `|d| >= pi`, and the corrections accumulate (spec §1, unwrapped yaw).
pub fn unwrap_angles(angles: &mut [f64]) {
    let mut correction = 0.0;
    let mut previous = match angles.first() {
        Some(&first) => first,
        None => return,
    };
    for angle in angles.iter_mut().skip(1) {
        let raw = *angle;
        let step = raw - previous;
        previous = raw;
        let mut wrapped = (step + PI).rem_euclid(TAU) - PI;
        if wrapped == -PI && step > 0.0 {
            wrapped = PI;
        }
        if step.abs() >= PI {
            correction += wrapped - step;
        }
        *angle = raw + correction;
    }
}

/// `sqrt(mean_j (a_j - b_j)^2)`; 0 for a group without variables (spec notation `rms_j`).
#[inline]
pub(crate) fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        sum += d * d;
    }
    (sum / a.len() as f64).sqrt()
}

/// `sqrt(mean_j ((a_j - b_j) / c_j)^2)`, the normalized distance `D_g` of spec §4.
#[inline]
pub(crate) fn rms_scaled_diff(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0;
    for ((x, y), s) in a.iter().zip(b).zip(c) {
        let d = (x - y) / s;
        sum += d * d;
    }
    (sum / a.len() as f64).sqrt()
}

/// `clip(x, lo, hi)`.
#[inline]
pub(crate) fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pct(values: &[f64], q: f64) -> f64 {
        percentile(&mut values.to_vec(), q).unwrap()
    }

    #[test]
    fn percentile_matches_hand_computed_numpy_values() {
        // np.percentile([1, 2, 3, 4], 90) == 3.7 (virtual index 2.7, lerp 3 -> 4).
        assert_eq!(pct(&[4.0, 1.0, 3.0, 2.0], 90.0), 3.7);
        // np.percentile([1, 2, 3, 4, 5], 5) == 1.2 (virtual index 0.2).
        assert_eq!(pct(&[5.0, 4.0, 3.0, 2.0, 1.0], 5.0), 1.2);
        // np.percentile([1, 2, 3, 4, 5], 95) == 4.8 (virtual index 3.8).
        assert_eq!(pct(&[1.0, 2.0, 3.0, 4.0, 5.0], 95.0), 4.8);
        // np.percentile([10, 0, 7], 90) == 9.4 (virtual index 1.8, lerp 7 -> 10).
        assert_eq!(pct(&[10.0, 0.0, 7.0], 90.0), 9.4);
        // np.percentile(range(11), 90) == 9.0: an exact order statistic.
        let range: Vec<f64> = (0..11).map(f64::from).collect();
        assert_eq!(pct(&range, 90.0), 9.0);
        // A single value is every percentile of itself.
        assert_eq!(pct(&[0.25], 90.0), 0.25);
        assert_eq!(pct(&[0.25], 5.0), 0.25);
        // np.percentile([0.1, 0.2, 0.3], 95) == 0.29.
        assert_eq!(pct(&[0.3, 0.1, 0.2], 95.0), 0.29);
        // np.percentile([1, ..., 9, 10.5], 95) == 9.825; np.percentile([0.1, 0.25, 0.7, 0.3], 5)
        // == 0.12250000000000001 (the a + (b-a)·g branch, bit for bit).
        let mut ten: Vec<f64> = (1..10).map(f64::from).collect();
        ten.push(10.5);
        assert_eq!(pct(&ten, 95.0), 9.825);
        assert_eq!(pct(&[0.1, 0.25, 0.7, 0.3], 5.0), 0.12250000000000001);
        assert!(percentile(&mut [], 50.0).is_none());
        // Duplicates: np.percentile([2, 9, 2, 2], 90) == 6.900000000000001.
        assert_eq!(pct(&[2.0, 9.0, 2.0, 2.0], 90.0), 6.900000000000001);
    }

    #[test]
    fn round_half_even_rounds_ties_to_even() {
        assert_eq!(round_half_even(0.5), 0.0);
        assert_eq!(round_half_even(1.5), 2.0);
        assert_eq!(round_half_even(2.5), 2.0);
        assert_eq!(round_half_even(3.5), 4.0);
        assert_eq!(round_half_even(2.4999), 2.0);
        assert_eq!(round_half_even(2.5001), 3.0);
        // The resume target of spec §10.2 at M = 200 is 0.0075 * 200 = 1.5 -> 2.
        assert_eq!(round_half_even(0.0075 * 200.0), 2.0);
        // At M = 333 it is 2.4975 -> 2.
        assert_eq!(round_half_even(0.0075 * 333.0), 2.0);
    }

    #[test]
    fn unwrap_matches_numpy() {
        // np.unwrap([3.0, -3.0, 3.1, -3.1]) == [3.0, 3.2831853, 3.1, 3.1831853].
        let mut a = [3.0, -3.0, 3.1, -3.1];
        unwrap_angles(&mut a);
        assert_eq!(a[0], 3.0);
        assert!((a[1] - (TAU - 3.0)).abs() < 1e-12);
        assert!((a[2] - 3.1).abs() < 1e-12);
        assert!((a[3] - (TAU - 3.1)).abs() < 1e-12);
        // Small steps are left alone.
        let mut b = [0.1, 0.2, -0.1];
        unwrap_angles(&mut b);
        assert_eq!(b, [0.1, 0.2, -0.1]);
        // A full turn of small steps crossing pi keeps growing.
        let mut c: Vec<f64> = (0..100)
            .map(|k| {
                let y = 0.1 * f64::from(k);
                let w = y.rem_euclid(TAU);
                if w > PI { w - TAU } else { w }
            })
            .collect();
        unwrap_angles(&mut c);
        for (k, v) in c.iter().enumerate() {
            assert!((v - 0.1 * k as f64).abs() < 1e-9, "{k}: {v}");
        }
    }

    #[test]
    fn rms_of_empty_group_is_zero() {
        assert_eq!(rms_diff(&[], &[]), 0.0);
        assert_eq!(rms_diff(&[3.0, 0.0], &[0.0, 4.0]), (12.5f64).sqrt());
        assert_eq!(rms_scaled_diff(&[2.0], &[0.0], &[0.5]), 4.0);
    }
}
