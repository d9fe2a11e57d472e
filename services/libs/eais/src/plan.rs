//! The integer sampling plan of spec §10, per (episode, robot).
//!
//! Two situations the spec does not spell out, and the interpretation taken:
//! - **Infeasible main budget.** `Mm = M - Mr` units go to the main candidates with at most 8
//!   each; when `Mm > 8·(number of main candidates)` (it happens whenever `M = 8·K` and some
//!   resume candidate exists, since the resume draws are capped at 1 %), every main candidate
//!   gets 8 and the units that fit nowhere are not placed: the plan then sums to
//!   `8·main + Mr < M`. The manifest's `draws` stays the budget `M` of spec §10.1.
//! - **Empty plan.** With `K = 0` the ESS fraction `0/0` is reported as 0, no `α` meets the bar
//!   and `α = 0` is kept, as §10.3 says for "none does".
//!
//! Float order of the capped allocation (§10.4) follows the text literally: the quotas are
//! `B·u/Σu`; each round caps every quota above 8 at 8 and adds `excess·u/Σu_uncapped` to each
//! uncapped quota, until a round caps nothing.

use crate::numeric::round_half_even;
use crate::params::Params;

/// One positive-weight candidate as the plan sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanCandidate {
    /// The start frame `t` (candidates are given in increasing `t`).
    pub t: usize,
    /// The weight `w_t > 0` (spec §9).
    pub w: f64,
    /// `U = 1`: a resume-context candidate (spec §8).
    pub resume: bool,
    /// The contact event (any id, ordered like the events' frames) that this candidate is a
    /// qualified transition for, as chosen by spec §7; `None` otherwise.
    pub covers: Option<usize>,
}

/// The plan of one (episode, robot).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// `m_t` per candidate, in the candidates' order.
    pub m: Vec<u32>,
    /// The budget `M = min(N, 8·K)` (spec §10.1).
    pub budget: usize,
    /// The resume draws `Mr` (spec §10.2).
    pub resume_draws: usize,
    /// The `α` kept (spec §10.3).
    pub alpha: f64,
    /// `(Σm)^2 / (N·Σm^2)` of the final plan (after coverage), 0 for an empty plan.
    pub ess_fraction: f64,
    /// Whether `ess_fraction >= 0.20`.
    pub bar_met: bool,
}

/// Capped largest-remainder allocation of `budget` units over `weights` (spec §10.4), with at
/// most `cap` per weight. The weights must be positive. Returns the multiplicities; they sum
/// to `min(budget, cap·len)`.
pub fn capped_largest_remainder(budget: usize, weights: &[f64], cap: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let mut scratch = AllocScratch::default();
    allocate_into(budget, weights, cap, &mut scratch, &mut out);
    out
}

#[derive(Default)]
struct AllocScratch {
    r: Vec<f64>,
    uncapped: Vec<usize>,
    order: Vec<(f64, usize)>,
}

fn allocate_into(
    budget: usize,
    u: &[f64],
    cap: u32,
    scratch: &mut AllocScratch,
    out: &mut Vec<u32>,
) {
    out.clear();
    out.resize(u.len(), 0);
    if budget == 0 || u.is_empty() {
        return;
    }
    let cap_f = f64::from(cap);
    let b = budget as f64;
    let total: f64 = u.iter().sum();
    let r = &mut scratch.r;
    r.clear();
    r.extend(u.iter().map(|&ui| b * ui / total));
    let uncapped = &mut scratch.uncapped;
    uncapped.clear();
    uncapped.extend(0..u.len());
    loop {
        let mut excess = 0.0;
        let before = uncapped.len();
        uncapped.retain(|&i| {
            if r[i] > cap_f {
                excess += r[i] - cap_f;
                r[i] = cap_f;
                false
            } else {
                true
            }
        });
        if uncapped.len() == before || uncapped.is_empty() {
            break;
        }
        let rest: f64 = uncapped.iter().map(|&i| u[i]).sum();
        for &i in uncapped.iter() {
            r[i] += excess * u[i] / rest;
        }
    }
    let mut placed = 0usize;
    for (m, &ri) in out.iter_mut().zip(r.iter()) {
        *m = (ri.floor() as u32).min(cap);
        placed += *m as usize;
    }
    let order = &mut scratch.order;
    if placed < budget {
        // Largest fractional parts among m < cap, ties to the smaller index (= smaller t).
        let remaining = budget - placed;
        order.clear();
        order.extend(
            out.iter()
                .zip(r.iter())
                .enumerate()
                .filter(|(_, (m, _))| **m < cap)
                .map(|(i, (_, &ri))| (ri - ri.floor(), i)),
        );
        let by_fraction =
            |a: &(f64, usize), b: &(f64, usize)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
        take_first(order, remaining, by_fraction);
        for &(_, i) in order.iter() {
            out[i] += 1;
        }
    } else if placed > budget {
        // Guard against float round-off making Σ floor(r) exceed B (never seen): take one unit
        // back from each of the smallest fractional parts among m > 0, ties to the larger index.
        let surplus = placed - budget;
        order.clear();
        order.extend(
            out.iter()
                .zip(r.iter())
                .enumerate()
                .filter(|(_, (m, _))| **m > 0)
                .map(|(i, (_, &ri))| (ri - ri.floor(), i)),
        );
        let by_fraction =
            |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1));
        take_first(order, surplus, by_fraction);
        for &(_, i) in order.iter() {
            out[i] -= 1;
        }
    }
}

/// Keeps in `items` the first `k` elements in the order `cmp` (in no particular order), O(n).
fn take_first<T>(items: &mut Vec<T>, k: usize, cmp: impl FnMut(&T, &T) -> std::cmp::Ordering) {
    if k == 0 {
        items.clear();
    } else if k < items.len() {
        items.select_nth_unstable_by(k - 1, cmp);
        items.truncate(k);
    }
}

/// `(Σm)^2 / (N·Σm^2)` in exact integers, then one rounding (Python's int true division).
fn ess_fraction(eligible: usize, m: &[u32]) -> f64 {
    let sum: u128 = m.iter().map(|&x| u128::from(x)).sum();
    let sum_sq: u128 = m.iter().map(|&x| u128::from(x) * u128::from(x)).sum();
    if sum == 0 || eligible == 0 {
        return 0.0;
    }
    (sum * sum) as f64 / (eligible as u128 * sum_sq) as f64
}

/// The plan of spec §10 for one (episode, robot) with `eligible = N` starts.
pub fn plan(eligible: usize, candidates: &[PlanCandidate], params: &Params) -> Plan {
    let cap = params.max_multiplicity;
    let k = candidates.len();
    // §10.1 budget.
    let budget = eligible.min(cap as usize * k);
    let resume_idx: Vec<usize> = (0..k).filter(|&i| candidates[i].resume).collect();
    let main_idx: Vec<usize> = (0..k).filter(|&i| !candidates[i].resume).collect();
    let resume_capacity = cap as usize * resume_idx.len();
    // §10.2 resume draws.
    let resume_draws = if main_idx.is_empty() {
        budget.min(resume_capacity)
    } else {
        let target = round_half_even(params.resume_target * budget as f64) as usize;
        let ceiling = (params.resume_cap * budget as f64).floor() as usize;
        target.min(ceiling).min(resume_capacity)
    };
    let main_draws = if main_idx.is_empty() {
        0
    } else {
        budget - resume_draws
    };
    let mut scratch = AllocScratch::default();
    let mut resume_m = Vec::new();
    allocate_into(
        resume_draws,
        &vec![1.0; resume_idx.len()],
        cap,
        &mut scratch,
        &mut resume_m,
    );

    // §10.3 tempering.
    let mut m = vec![0u32; k];
    for (&i, &x) in resume_idx.iter().zip(&resume_m) {
        m[i] = x;
    }
    let mut u = Vec::with_capacity(main_idx.len());
    let mut main_m = Vec::new();
    let mut alpha = 0.0;
    for a in params.alphas() {
        alpha = a;
        u.clear();
        u.extend(main_idx.iter().map(|&i| candidates[i].w.powf(a)));
        allocate_into(main_draws, &u, cap, &mut scratch, &mut main_m);
        for (&i, &x) in main_idx.iter().zip(&main_m) {
            m[i] = x;
        }
        if ess_fraction(eligible, &m) >= params.ess_bar {
            break;
        }
    }

    // §10.5 contact coverage, events in frame order.
    let mut members: Vec<(usize, usize)> = (0..k)
        .filter_map(|i| candidates[i].covers.map(|e| (e, i)))
        .collect();
    members.sort_unstable();
    let mut protected = vec![false; k];
    for group in members.chunk_by(|a, b| a.0 == b.0) {
        if group.iter().any(|&(_, i)| m[i] > 0) {
            continue;
        }
        let mut best = group[0].1;
        for &(_, i) in &group[1..] {
            if candidates[i].w > candidates[best].w {
                best = i;
            }
        }
        // The donor: the largest m that is not protected, ties to the larger t. The chosen
        // candidate has m = 0, so it is never its own donor. Without any donor (every unit
        // sits on protected candidates) the event stays uncovered rather than exceed M.
        let mut donor: Option<usize> = None;
        for i in 0..k {
            if !protected[i] && m[i] > 0 && donor.is_none_or(|d| m[i] >= m[d]) {
                donor = Some(i);
            }
        }
        if let Some(d) = donor {
            m[d] -= 1;
            m[best] = 1;
            protected[best] = true;
        }
    }

    let ess = ess_fraction(eligible, &m);
    Plan {
        m,
        budget,
        resume_draws,
        alpha,
        ess_fraction: ess,
        bar_met: ess >= params.ess_bar,
    }
}

#[cfg(test)]
#[path = "plan_tests.rs"]
mod tests;
