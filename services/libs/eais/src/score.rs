//! Candidate scoring of one robot: absolute progress (spec §5), the progress score (§6), event
//! transitions (§7), resume context (§8) and the weights (§9).

use crate::manifest::{Category, Event, EventKind};
use crate::numeric::{clip, rms_diff, rms_scaled_diff};
use crate::params::Params;
use crate::signals::GroupData;

/// What the scoring of one robot reads.
pub(crate) struct RobotContext<'a> {
    /// `T`.
    pub(crate) frames: usize,
    /// The groups base, body, hands (of this robot) and scene.
    pub(crate) groups: [GroupData<'a>; 4],
    /// The coordinate scales `c_j` of each group (spec §4).
    pub(crate) coord: [&'a [f64]; 4],
    /// Robot activity `a_i(t)` (spec §2).
    pub(crate) a: &'a [f64],
    /// The robot's event list (spec §3), sorted by frame.
    pub(crate) events: &'a [Event],
}

/// Every intermediate quantity of one candidate, for inspection and tests.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CandidateScore {
    pub(crate) t: usize,
    pub(crate) target: usize,
    pub(crate) gamma: [f64; 4],
    pub(crate) active: [bool; 4],
    /// `ℓ_0` and `ℓ_4` (the checkpoint distances at the prefix start and end).
    pub(crate) ell_first_last: (f64, f64),
    pub(crate) q: f64,
    pub(crate) n: f64,
    pub(crate) idle_run: usize,
    pub(crate) reaction: bool,
    pub(crate) s: f64,
    pub(crate) b_cont: f64,
    /// Index into the event list of the aligned event that section 7 chose.
    pub(crate) aligned: Option<usize>,
    pub(crate) b_trans: f64,
    pub(crate) resume: bool,
    pub(crate) w_int: f64,
    pub(crate) w: f64,
    pub(crate) category: Option<Category>,
}

/// A positive-weight candidate, as the plan needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Scored {
    pub(crate) t: usize,
    pub(crate) w: f64,
    pub(crate) category: Category,
    /// `U = 1` (spec §8).
    pub(crate) resume: bool,
    /// The contact event (index into the event list) this candidate is a qualified transition
    /// for, as chosen by spec §7; the coverage step (§10.5) reads it.
    pub(crate) covers: Option<usize>,
}

/// Run lengths for the idle and active tests: `low[k]` = number of consecutive frames from `k`
/// on with `a < idle_threshold`, `high[k]` the same for `a >= resume_threshold`.
struct Runs {
    low: Vec<usize>,
    high: Vec<usize>,
}

impl Runs {
    fn new(a: &[f64], params: &Params) -> Self {
        let frames = a.len();
        let mut low = vec![0; frames + 1];
        let mut high = vec![0; frames + 1];
        for k in (0..frames).rev() {
            if a[k] < params.idle_threshold {
                low[k] = low[k + 1] + 1;
            }
            if a[k] >= params.resume_threshold {
                high[k] = high[k + 1] + 1;
            }
        }
        Runs { low, high }
    }

    /// The longest run of `runs` that lies inside `start..end` (exclusive end).
    fn longest(runs: &[usize], start: usize, end: usize) -> usize {
        let mut best = 0;
        let mut k = start;
        while k < end {
            let run = runs[k];
            if run == 0 {
                k += 1;
            } else {
                best = best.max(run.min(end - k));
                k += run;
            }
        }
        best
    }
}

/// `Δ_g(t) >= threshold` for `Δ_g(t) = max over h=1..He of rms_j(x[t+h,j] - x[t,j])` (spec §5),
/// evaluated with an early exit (the same truth value as computing the maximum).
fn reaches(g: GroupData<'_>, t: usize, prefix: usize, threshold: f64) -> bool {
    if g.width == 0 {
        return 0.0 >= threshold;
    }
    let origin = g.row(t);
    (1..=prefix).any(|h| rms_diff(g.row(t + h), origin) >= threshold)
}

/// Scores every eligible start of one robot. `t = 0..=T-H`; none when `T < H` (spec §5).
#[cfg(test)]
pub(crate) fn score_robot(ctx: &RobotContext<'_>, params: &Params) -> Vec<CandidateScore> {
    let runs = Runs::new(ctx.a, params);
    let eligible = (ctx.frames + 1).saturating_sub(params.horizon);
    let mut ell = Vec::new();
    (0..eligible)
        .map(|t| score_candidate(ctx, &runs, t, params, &mut ell))
        .collect()
}

/// Only the positive-weight candidates, for the plan.
pub(crate) fn positive_candidates(ctx: &RobotContext<'_>, params: &Params) -> Vec<Scored> {
    let runs = Runs::new(ctx.a, params);
    let eligible = (ctx.frames + 1).saturating_sub(params.horizon);
    let mut out = Vec::new();
    let mut ell = Vec::with_capacity(params.checkpoints + 1);
    for t in 0..eligible {
        let c = score_candidate(ctx, &runs, t, params, &mut ell);
        if let Some(category) = c.category {
            let covers = c
                .aligned
                .filter(|&e| ctx.events[e].kind.is_contact() && c.b_trans > 0.0);
            out.push(Scored {
                t,
                w: c.w,
                category,
                resume: c.resume,
                covers,
            });
        }
    }
    out
}

/// Scores the candidate starting at `t`; `ell` is scratch (no allocation per candidate).
fn score_candidate(
    ctx: &RobotContext<'_>,
    runs: &Runs,
    t: usize,
    p: &Params,
    ell: &mut Vec<f64>,
) -> CandidateScore {
    let events = ctx.events;
    let last = ctx.frames - 1;

    // Spec §6 target: the first event at or after t+5, else t+80; capped at t+100 and T-1.
    let first_after = events.partition_point(|e| e.frame < t + p.target_min_offset);
    let target = events
        .get(first_after)
        .map_or(t + p.target_default_offset, |e| e.frame)
        .min(t + p.target_max_offset)
        .min(last);

    // γ_g = D_g(τ, t); the active set; ties of the fallback in the order base, body, hands, scene.
    let mut gamma = [0.0; 4];
    for (k, g) in ctx.groups.iter().enumerate() {
        gamma[k] = rms_scaled_diff(g.row(target), g.row(t), ctx.coord[k]);
    }
    let max_gamma = gamma.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let threshold = p.active_min.max(p.active_relative * max_gamma);
    let mut active = gamma.map(|x| x >= threshold);
    if !active.iter().any(|&x| x) {
        let mut best = 0;
        for k in 1..4 {
            if gamma[k] > gamma[best] {
                best = k;
            }
        }
        active[best] = true;
    }
    let count = active.iter().filter(|&&x| x).count() as f64;

    // ℓ_b = mean over G of D_g(t+5b, τ), b = 0..=4. D_g(t, τ) is γ_g bit for bit.
    ell.clear();
    for b in 0..=p.checkpoints {
        let frame = t + p.checkpoint_step * b;
        let mut sum = 0.0;
        for k in 0..4 {
            if active[k] {
                sum += if b == 0 {
                    gamma[k]
                } else {
                    let g = ctx.groups[k];
                    rms_scaled_diff(g.row(frame), g.row(target), ctx.coord[k])
                };
            }
        }
        ell.push(sum / count);
    }
    let l0 = ell[0];
    let eta = p.eta_min.max(p.eta_relative * l0);
    let consistent = (1..=p.checkpoints)
        .filter(|&b| ell[b - 1] - ell[b] > -eta)
        .count();
    let q = consistent as f64 / p.checkpoints as f64;
    let n = clip(
        (l0 - ell[p.checkpoints]) / l0.max(p.net_denominator_floor),
        -p.net_clip,
        p.net_clip,
    );

    // L: the longest run with a < 0.22 in t..t+He-1; R: a >= 0.25 on some frame of t..t+3.
    let idle_run = Runs::longest(&runs.low, t, t + p.prefix);
    let reaction = ctx.a[t..t + p.reaction_frames]
        .iter()
        .any(|&x| x >= p.resume_threshold);
    let s = p.s_weight_q * clip((q - 0.5) / 0.5, 0.0, 1.0)
        + p.s_weight_n * clip(n / p.s_net_scale, 0.0, 1.0)
        + p.s_weight_idle * clip(1.0 - idle_run as f64 / p.s_idle_scale, 0.0, 1.0);

    // Spec §5 A(t), evaluated only where the other checks of §6/§7 pass (same result).
    let checks = q >= p.min_consistency && idle_run <= p.max_idle_run && reaction;
    let needs_a = checks && n >= p.trans_min_net.min(p.cont_min_net);
    let absolute = needs_a
        && ctx
            .groups
            .iter()
            .zip(p.eps())
            .any(|(g, eps)| reaches(*g, t, p.prefix, eps));

    // Spec §6 continuous progress.
    let b_cont = if checks && absolute && n >= p.cont_min_net {
        p.cont_base + p.cont_gain * s
    } else {
        0.0
    };

    // Spec §7: the aligned event of highest priority (ties: earliest), t+4 <= te <= t+16.
    let start = events.partition_point(|e| e.frame < t + p.align_min);
    let mut aligned: Option<usize> = None;
    for (k, e) in events.iter().enumerate().skip(start) {
        if e.frame > t + p.align_max {
            break;
        }
        if aligned.is_none_or(|best| e.kind.priority() > events[best].kind.priority()) {
            aligned = Some(k);
        }
    }
    let generic_ok = checks && absolute && n >= p.trans_min_net;
    let b_trans = match aligned.map(|k| events[k].kind) {
        None => 0.0,
        Some(kind) if kind.is_contact() => {
            let g = &ctx.groups;
            if generic_ok
                || reaches(g[2], t, p.prefix, p.contact_hands_delta)
                || reaches(g[3], t, p.prefix, p.contact_scene_delta)
            {
                p.contact_base + p.contact_gain * s
            } else {
                0.0
            }
        }
        Some(_) if generic_ok => p.trans_base + p.trans_gain * s,
        Some(_) => 0.0,
    };

    // Spec §8 resume context: a(t) < 0.22 and a run of >= 5 frames with a >= 0.25 inside
    // t+1..t+He-1, and neither continuous progress nor a qualified transition.
    let resume = ctx.a[t] < p.idle_threshold
        && Runs::longest(&runs.high, t + 1, t + p.prefix) >= p.resume_run
        && b_cont <= 0.0
        && b_trans <= 0.0;

    // Spec §9 weights, w_int by the first case that applies.
    let w_prog = b_cont
        .max(b_trans)
        .max(if resume { p.resume_weight } else { 0.0 });
    let qualified_kind = aligned.map(|k| events[k].kind).filter(|_| b_trans > 0.0);
    let lead = b_cont > 0.0 && {
        let from = events.partition_point(|e| e.frame <= t + p.align_max);
        events[from..]
            .iter()
            .take_while(|e| e.frame < t + p.horizon)
            .any(|e| e.kind == EventKind::Acquisition)
    };
    let (w_int, int_category) = match qualified_kind {
        Some(EventKind::Acquisition) => (p.int_acquisition, Category::Acquisition),
        Some(EventKind::Release) => (p.int_release, Category::Release),
        _ if lead => (p.int_lead, Category::Lead),
        Some(_) => (p.int_transition, Category::Transition),
        None if b_cont > 0.0 => (p.int_other, Category::Progress),
        None => (p.int_other, Category::Resume),
    };
    let w = w_prog * w_int;
    let category = (w > 0.0).then_some(int_category);

    CandidateScore {
        t,
        target,
        gamma,
        active,
        ell_first_last: (l0, ell[p.checkpoints]),
        q,
        n,
        idle_run,
        reaction,
        s,
        b_cont,
        aligned,
        b_trans,
        resume,
        w_int,
        w,
        category,
    }
}

#[cfg(test)]
#[path = "score_tests.rs"]
mod tests;
