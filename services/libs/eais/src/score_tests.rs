//! Hand-built candidates whose scores are known in advance (spec §5-§9).

#![allow(clippy::unwrap_used)]

use super::*;

/// One robot's groups, coordinate scales (all 1), activity and events, built by hand.
struct Fixture {
    frames: usize,
    base: Vec<f64>,
    body: Vec<f64>,
    hands: Vec<f64>,
    scene: Vec<f64>,
    coord: [Vec<f64>; 4],
    a: Vec<f64>,
    events: Vec<Event>,
}

impl Fixture {
    fn new(frames: usize, activity: f64) -> Self {
        Fixture {
            frames,
            base: vec![0.0; frames * 4],
            body: vec![0.0; frames * 29],
            hands: vec![0.0; frames * 14],
            scene: vec![0.0; frames * 6],
            coord: [vec![1.0; 4], vec![1.0; 29], vec![1.0; 14], vec![1.0; 6]],
            a: vec![activity; frames],
            events: Vec::new(),
        }
    }

    /// Body joint 0 moves by `step` rad per frame from frame `start` on.
    fn move_body_from(&mut self, start: usize, step: f64) {
        for t in 0..self.frames {
            self.body[t * 29] = step * t.saturating_sub(start) as f64;
        }
    }

    fn ctx(&self) -> RobotContext<'_> {
        RobotContext {
            frames: self.frames,
            groups: [
                GroupData {
                    x: &self.base,
                    width: 4,
                },
                GroupData {
                    x: &self.body,
                    width: 29,
                },
                GroupData {
                    x: &self.hands,
                    width: 14,
                },
                GroupData {
                    x: &self.scene,
                    width: 6,
                },
            ],
            coord: [
                &self.coord[0],
                &self.coord[1],
                &self.coord[2],
                &self.coord[3],
            ],
            a: &self.a,
            events: &self.events,
        }
    }
}

fn s_of(q: f64, n: f64, idle: usize) -> f64 {
    0.45 * ((q - 0.5) / 0.5).clamp(0.0, 1.0)
        + 0.40 * (n / 0.35).clamp(0.0, 1.0)
        + 0.15 * (1.0 - idle as f64 / 8.0).clamp(0.0, 1.0)
}

#[test]
fn steady_body_motion_is_continuous_progress_with_the_expected_weight() {
    let mut f = Fixture::new(200, 1.0);
    f.move_body_from(0, 0.012);
    let scores = score_robot(&f.ctx(), &Params::default());
    assert_eq!(scores.len(), 161);
    let c = &scores[0];
    // τ = t + 80; γ_body = 0.96/√29 < 0.25: the active set falls back to the largest γ (body).
    assert_eq!(c.target, 80);
    assert_eq!(c.active, [false, true, false, false]);
    assert!((c.gamma[1] - 0.96 / 29f64.sqrt()).abs() < 1e-12);
    assert_eq!(c.q, 1.0);
    // ℓ_4 is 60 steps from the target against 80: n = 0.25.
    let (l0, l4) = c.ell_first_last;
    assert_eq!(l0, c.gamma[1]);
    assert!((l4 - 0.72 / 29f64.sqrt()).abs() < 1e-12);
    assert!((c.n - 0.25).abs() < 1e-12);
    assert_eq!(c.idle_run, 0);
    assert!(c.reaction);
    let expected = 0.20 + 0.80 * s_of(1.0, 0.25, 0);
    assert!((c.b_cont - expected).abs() < 1e-12);
    assert_eq!(c.category, Some(Category::Progress));
    assert_eq!(c.w, c.b_cont);
    // Near the end the target is capped at T-1 and progress continues.
    let last = &scores[160];
    assert_eq!(last.target, 199);
    assert_eq!(last.category, Some(Category::Progress));
}

#[test]
fn slow_motion_below_every_floor_has_no_absolute_progress() {
    // Δ_body = 20 · 0.011 / √29 = 0.0409 >= 0.04 moves; 0.010 per frame gives 0.0371 < 0.04.
    let mut f = Fixture::new(120, 1.0);
    f.move_body_from(0, 0.010);
    let scores = score_robot(&f.ctx(), &Params::default());
    assert!(scores.iter().all(|c| c.w == 0.0 && c.category.is_none()));
    let mut g = Fixture::new(120, 1.0);
    g.move_body_from(0, 0.011);
    let scores = score_robot(&g.ctx(), &Params::default());
    assert!(
        scores
            .iter()
            .all(|c| c.category == Some(Category::Progress))
    );
}

#[test]
fn an_idle_stretch_gets_zero_weight() {
    let f = Fixture::new(150, 0.05);
    let scores = score_robot(&f.ctx(), &Params::default());
    for c in &scores {
        assert_eq!(c.idle_run, 20);
        assert!(!c.reaction);
        assert!(!c.resume);
        assert_eq!(c.w, 0.0);
        assert_eq!(c.category, None);
    }
}

#[test]
fn resume_context_windows_precede_the_return_of_motion() {
    let mut f = Fixture::new(300, 0.05);
    for a in &mut f.a[110..] {
        *a = 1.0;
    }
    f.move_body_from(110, 0.012);
    let scores = score_robot(&f.ctx(), &Params::default());
    let resume: Vec<usize> = scores.iter().filter(|c| c.resume).map(|c| c.t).collect();
    // t = 95: the run 110..=114 is the first of 5 frames inside t+1..t+19. Up to t = 107 the
    // prefix moves at most 17 steps (Δ_body = 0.0379 < 0.04), so it is no progress; from 108
    // on it is continuous progress, which excludes resume context.
    assert_eq!(resume, (95..=107).collect::<Vec<_>>());
    for c in &scores[95..=107] {
        assert_eq!(c.category, Some(Category::Resume));
        assert_eq!(c.w, 0.06);
    }
    assert_eq!(scores[108].category, Some(Category::Progress));
    assert_eq!(scores[94].category, None);
}

#[test]
fn pre_contact_lead_and_acquisition_transitions() {
    let mut f = Fixture::new(300, 1.0);
    f.move_body_from(0, 0.012);
    let te = 150;
    f.events.push(Event {
        frame: te,
        kind: EventKind::Acquisition,
    });
    let scores = score_robot(&f.ctx(), &Params::default());
    for c in &scores {
        let t = c.t;
        // While the target is the event (t + 5 <= te) and the prefix runs past it, the
        // distance to the target grows again: with k = te - t <= 10, two of the four
        // checkpoint steps grow by 5 frames of motion (0.011 > η = 0.01), q = 0.5, and with
        // the hands and the scene still the acquisition does not qualify either.
        if t + 5 <= te && te <= t + 100 {
            assert_eq!(c.target, te);
        } else if te > t + 100 {
            assert_eq!(c.target, t + 100);
        }
        if (te - 10..=te - 5).contains(&t) {
            assert!(c.q < 0.75, "t={t}");
            assert_eq!(c.category, None, "t={t}");
            continue;
        }
        assert!(c.b_cont > 0.0, "t={t} is progress");
        if (te - 16..=te - 4).contains(&t) {
            assert_eq!(c.aligned, Some(0), "t={t}");
            assert_eq!(c.category, Some(Category::Acquisition), "t={t}");
            assert_eq!(c.w_int, 8.0);
            assert!((c.w - 8.0 * (0.95 + 0.05 * c.s)).abs() < 1e-12);
        } else if (te - 39..=te - 17).contains(&t) {
            assert_eq!(c.category, Some(Category::Lead), "t={t}");
            assert!((c.w - 3.0 * c.b_cont).abs() < 1e-12);
        } else {
            assert_eq!(c.category, Some(Category::Progress), "t={t}");
        }
    }
    let lead = scores
        .iter()
        .filter(|c| c.category == Some(Category::Lead))
        .count();
    let acquisition = scores
        .iter()
        .filter(|c| c.category == Some(Category::Acquisition))
        .count();
    assert_eq!((lead, acquisition), (23, 7));
}

#[test]
fn a_contact_transition_qualifies_by_hand_motion_alone() {
    // The robot is idle (no progress) but its hands close across the acquisition.
    let mut f = Fixture::new(200, 0.05);
    for t in 0..200 {
        for j in 0..14 {
            f.hands[t * 14 + j] = (0.02 * (t as f64 - 90.0)).clamp(0.0, 1.0);
        }
    }
    f.events.push(Event {
        frame: 100,
        kind: EventKind::Release,
    });
    let scores = score_robot(&f.ctx(), &Params::default());
    for c in &scores {
        let aligned = (84..=96).contains(&c.t);
        assert_eq!(c.aligned.is_some(), aligned, "t={}", c.t);
        if aligned {
            // Δ_hands >= 0.010 within the prefix from t = 84 on (hands start moving at 90).
            assert_eq!(c.category, Some(Category::Release), "t={}", c.t);
            assert!((c.w - 6.0 * (0.95 + 0.05 * c.s)).abs() < 1e-12);
        } else {
            assert_eq!(c.b_trans, 0.0);
        }
    }
}

#[test]
fn a_generic_transition_needs_the_consistency_checks() {
    let mut f = Fixture::new(200, 1.0);
    f.move_body_from(0, 0.012);
    f.events.push(Event {
        frame: 100,
        kind: EventKind::RobotOnset,
    });
    // A higher-priority scene onset 2 frames later wins the alignment for the windows that
    // see both, ties going to the earliest only between equal priorities.
    f.events.push(Event {
        frame: 102,
        kind: EventKind::SceneOnset,
    });
    let scores = score_robot(&f.ctx(), &Params::default());
    // t = 86 sees both events: the scene onset (priority 3) is chosen. Its target (100) is 14
    // frames ahead: one checkpoint step grows, q = 0.75, and it qualifies.
    let c = &scores[86];
    assert_eq!(c.aligned, Some(1));
    assert_eq!(c.q, 0.75);
    assert_eq!(c.category, Some(Category::Transition));
    assert!((c.w - 1.25 * (0.85 + 0.15 * c.s)).abs() < 1e-12);
    // t = 85 sees only the onset at 100 (102 > 85 + 16).
    assert_eq!(scores[85].aligned, Some(0));
    assert_eq!(scores[85].category, Some(Category::Transition));
    // t = 90 reaches its target at the third checkpoint: q = 0.5, nothing qualifies.
    assert_eq!(scores[90].aligned, Some(1));
    assert_eq!(scores[90].q, 0.5);
    assert_eq!(scores[90].category, None);
    // Without motion the same alignment does not qualify.
    let mut g = Fixture::new(200, 1.0);
    g.events = f.events.clone();
    let scores = score_robot(&g.ctx(), &Params::default());
    assert_eq!(scores[90].b_trans, 0.0);
    assert_eq!(scores[90].category, None);
}
