//! The integer plan of spec §10: hand examples and properties over many seeded random inputs.

#![allow(clippy::unwrap_used)]

use super::*;
use mate_rng::SplitMix64;

fn cand(t: usize, w: f64) -> PlanCandidate {
    PlanCandidate {
        t,
        w,
        resume: false,
        covers: None,
    }
}

#[test]
fn largest_remainder_gives_leftover_units_to_the_smaller_t_on_ties() {
    assert_eq!(
        capped_largest_remainder(10, &[1.0, 1.0, 1.0], 8),
        vec![4, 3, 3]
    );
    assert_eq!(
        capped_largest_remainder(10, &[5.0, 3.0, 2.0], 8),
        vec![5, 3, 2]
    );
    // Quotas 2.5, 2.5, 5: one unit is left (10 - 9) for the two tied fractions; the smaller
    // t takes it.
    assert_eq!(
        capped_largest_remainder(10, &[1.0, 1.0, 2.0], 8),
        vec![3, 2, 5]
    );
    assert_eq!(capped_largest_remainder(0, &[1.0, 2.0], 8), vec![0, 0]);
    assert!(capped_largest_remainder(5, &[], 8).is_empty());
}

#[test]
fn quotas_above_the_cap_are_respread_over_the_uncapped() {
    // Quotas 16.67, 1.67, 1.67: the first is capped at 8 and its 8.67 excess is shared
    // equally by the two others, 6 each.
    assert_eq!(
        capped_largest_remainder(20, &[10.0, 1.0, 1.0], 8),
        vec![8, 6, 6]
    );
    // Two rounds: 12.2 is capped, its excess lifts 7.3 to 10.5, which is capped in turn.
    assert_eq!(
        capped_largest_remainder(22, &[10.0, 6.0, 1.0, 1.0], 8),
        vec![8, 8, 3, 3]
    );
    // More units than 8 per weight can hold: everything at 8, the rest is not placed.
    assert_eq!(capped_largest_remainder(30, &[1.0, 2.0], 8), vec![8, 8]);
}

#[test]
fn allocation_properties_over_random_weights() {
    let mut rng = SplitMix64::new(0xA110C);
    for case in 0..2000 {
        let n = rng.int(1, 120);
        let weights: Vec<f64> = (0..n)
            .map(|_| {
                if rng.chance(0.2) {
                    8.0
                } else {
                    rng.range(0.01, 10.0)
                }
            })
            .collect();
        let budget = rng.int(0, 10 * n);
        let m = capped_largest_remainder(budget, &weights, 8);
        let total: usize = m.iter().map(|&x| x as usize).sum();
        assert_eq!(total, budget.min(8 * n), "case {case}");
        assert!(m.iter().all(|&x| x <= 8), "case {case}");
        // A larger weight never gets fewer units than a smaller one.
        for i in 0..n {
            for j in 0..n {
                if weights[i] > weights[j] {
                    assert!(m[i] >= m[j], "case {case}: {i} vs {j}: {m:?} {weights:?}");
                }
            }
        }
    }
}

#[test]
fn contact_coverage_moves_one_unit_to_the_best_aligned_candidate() {
    let mut cands: Vec<PlanCandidate> = (0..20).map(|t| cand(t, 1.0)).collect();
    cands.push(PlanCandidate {
        covers: Some(0),
        ..cand(20, 0.01)
    });
    cands.push(PlanCandidate {
        covers: Some(0),
        ..cand(21, 0.02)
    });
    let p = plan(22, &cands, &Params::default());
    // Budget 22: 20 quotas of 1.098 and two tiny ones; the two leftover units go to t = 0, 1.
    // Coverage gives 1 to t = 21 (largest w) and takes it from t = 1 (largest m, larger t).
    let mut expected = vec![1; 22];
    expected[0] = 2;
    expected[20] = 0;
    assert_eq!(p.m, expected);
    assert_eq!(p.budget, 22);
    assert_eq!(p.alpha, 1.0);
}

#[test]
fn the_ess_bar_that_cannot_be_met_keeps_alpha_zero_and_is_reported() {
    // N = 1000 starts, 10 positive: M = 80, every candidate at 8 whatever α:
    // ESS = 80^2 / (1000 · 640) = 0.01.
    let cands: Vec<PlanCandidate> = (0..10)
        .map(|t| cand(t * 7, 0.2 + 0.08 * t as f64))
        .collect();
    let p = plan(1000, &cands, &Params::default());
    assert_eq!(p.m, vec![8; 10]);
    assert_eq!(p.alpha, 0.0);
    assert_eq!(p.ess_fraction, 0.01);
    assert!(!p.bar_met);
}

#[test]
fn tempering_stops_at_the_first_alpha_that_meets_the_bar() {
    // 10 % of the starts at weight 8, 90 % at 0.2: α = 1 concentrates the draws (ESS 0.15).
    let n = 400;
    let cands: Vec<PlanCandidate> = (0..n)
        .map(|t| cand(t, if t % 10 == 0 { 8.0 } else { 0.2 }))
        .collect();
    let params = Params::default();
    let p = plan(n, &cands, &params);
    assert!(p.alpha < 1.0 && p.alpha > 0.0, "{}", p.alpha);
    assert!(p.bar_met);
    let ess_at = |alpha: f64| {
        let u: Vec<f64> = cands.iter().map(|c| c.w.powf(alpha)).collect();
        ess_fraction(n, &capped_largest_remainder(n, &u, 8))
    };
    assert!(ess_at(p.alpha) >= 0.20);
    let previous = ((p.alpha * 20.0).round() + 1.0) / 20.0;
    assert!(ess_at(previous) < 0.20, "α = {previous} should fail");
    assert!(ess_at(1.0) < 0.20);
}

#[test]
fn resume_draws_follow_the_target_and_the_cap() {
    // M = 200: Mr = min(round_half_even(1.5) = 2, floor(2.0) = 2, 8·3) = 2.
    let mut cands: Vec<PlanCandidate> = (0..197).map(|t| cand(t, 1.0)).collect();
    for t in 197..200 {
        cands.push(PlanCandidate {
            resume: true,
            ..cand(t, 0.06)
        });
    }
    let p = plan(200, &cands, &Params::default());
    assert_eq!(p.resume_draws, 2);
    assert_eq!(&p.m[197..], &[1, 1, 0]);
    assert_eq!(p.m.iter().sum::<u32>(), 200);
    // M = 60: round_half_even(0.45) = 0 resume draws, the three resume windows get nothing.
    let mut small: Vec<PlanCandidate> = cands[..57].to_vec();
    small.extend_from_slice(&cands[197..]);
    let p = plan(60, &small, &Params::default());
    assert_eq!(p.resume_draws, 0);
    assert_eq!(&p.m[57..], &[0, 0, 0]);
    assert_eq!(p.m.iter().sum::<u32>(), 60);
    // Only resume candidates: they take the whole budget, 8 each at most.
    let only: Vec<PlanCandidate> = cands[197..].to_vec();
    let p = plan(500, &only, &Params::default());
    assert_eq!(p.budget, 24);
    assert_eq!(p.resume_draws, 24);
    assert_eq!(p.m, vec![8, 8, 8]);
}

/// Candidates like the scorer's: mostly progress, some transitions, leads, contact windows
/// covering a few events, resume context; positive weights only.
fn random_candidates(rng: &mut SplitMix64, eligible: usize) -> Vec<PlanCandidate> {
    let density = rng.range(0.02, 1.0);
    let events = rng.int(0, 6);
    let mut out = Vec::new();
    for t in 0..eligible {
        if !rng.chance(density) {
            continue;
        }
        let s = rng.next_f64();
        let kind = rng.next_f64();
        let (w, resume, covers) = if kind < 0.06 {
            (0.06, true, None)
        } else if kind < 0.14 && events > 0 {
            (8.0 * (0.95 + 0.05 * s), false, Some(rng.int(0, events - 1)))
        } else if kind < 0.2 && events > 0 {
            (6.0 * (0.95 + 0.05 * s), false, Some(rng.int(0, events - 1)))
        } else if kind < 0.3 {
            (3.0 * (0.2 + 0.8 * s), false, None)
        } else if kind < 0.45 {
            (1.25 * (0.85 + 0.15 * s), false, None)
        } else if kind < 0.5 {
            // Arbitrary weights, to stress the ties and the cap.
            (rng.range(0.001, 8.0), false, None)
        } else {
            (0.2 + 0.8 * s, false, None)
        };
        out.push(PlanCandidate {
            t,
            w,
            resume,
            covers,
        });
    }
    out
}

#[test]
fn plan_properties_over_many_random_weight_vectors() {
    let params = Params::default();
    let mut rng = SplitMix64::new(0x5EED_0010);
    let (mut short, mut unmet, mut covered) = (0, 0, 0);
    for case in 0..3000 {
        let eligible = rng.int(0, 600);
        let cands = random_candidates(&mut rng, eligible);
        let p = plan(eligible, &cands, &params);
        let k = cands.len();
        let main = cands.iter().filter(|c| !c.resume).count();
        let resume = k - main;
        let budget = eligible.min(8 * k);
        assert_eq!(p.budget, budget, "case {case}");
        assert_eq!(p.m.len(), k);
        assert!(p.m.iter().all(|&m| m <= 8), "case {case}");
        // Resume share: Mr <= floor(0.01 M) whenever there are main candidates.
        let resume_m: u32 = cands
            .iter()
            .zip(&p.m)
            .filter(|(c, _)| c.resume)
            .map(|(_, m)| m)
            .sum();
        assert!(resume_m as usize <= p.resume_draws, "case {case}");
        if main > 0 {
            assert!(p.resume_draws <= budget / 100, "case {case}");
            assert!(p.resume_draws <= 8 * resume);
        }
        // Total = M, except where the main part cannot hold M - Mr at 8 each.
        let total: usize = p.m.iter().map(|&m| m as usize).sum();
        let capacity = if main > 0 {
            8 * main + p.resume_draws
        } else {
            budget
        };
        assert_eq!(total, budget.min(capacity), "case {case}");
        if total < budget {
            short += 1;
        }
        // Every coverable contact event is covered.
        let mut events: Vec<usize> = cands.iter().filter_map(|c| c.covers).collect();
        events.sort_unstable();
        events.dedup();
        for e in events {
            let hit = cands
                .iter()
                .zip(&p.m)
                .any(|(c, &m)| c.covers == Some(e) && m > 0);
            assert!(hit, "case {case}: event {e} uncovered");
            covered += 1;
        }
        // ESS reported and the bar met, or α = 0.
        assert_eq!(p.ess_fraction, ess_fraction(eligible, &p.m), "case {case}");
        assert_eq!(p.bar_met, p.ess_fraction >= 0.20);
        if !p.bar_met {
            assert_eq!(p.alpha, 0.0, "case {case}");
            unmet += 1;
        }
        assert!(params.alphas().any(|a| a == p.alpha));
    }
    // The cases exercised every branch.
    assert!(
        short > 10 && unmet > 10 && covered > 100,
        "{short} {unmet} {covered}"
    );
}
