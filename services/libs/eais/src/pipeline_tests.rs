//! Whole-manifest tests: hand-built episodes, input validation, determinism, the JSON layout,
//! and the plan's properties over synthetic episodes.

#![allow(clippy::unwrap_used)]

use super::*;
use crate::manifest::{Event, EventKind};
use crate::signals::RobotSignals;
use crate::synthetic;

/// A still robot (every joint at rest) with the given contact flags.
fn still_robot(contact: &[bool]) -> RobotSignals {
    let frames = contact.len();
    RobotSignals {
        base: vec![[1.0, 2.0, 0.78, 0.5]; frames],
        body: vec![[0.1; 29]; frames],
        hands: vec![[0.0; 14]; frames],
        contact: contact.to_vec(),
    }
}

fn truncated(mut e: EpisodeSignals, frames: usize) -> EpisodeSignals {
    for r in &mut e.robots {
        r.base.truncate(frames);
        r.body.truncate(frames);
        r.hands.truncate(frames);
        r.contact.truncate(frames);
    }
    e.scene.truncate(frames);
    e
}

#[test]
fn a_still_robot_with_a_flickering_contact_has_only_the_debounced_contact_events() {
    let mut contact = vec![false; 200];
    // A one-frame blip at 20, then a grasp from 50 with flicker at its start, held to 150.
    contact[20] = true;
    for c in &mut contact[50..150] {
        *c = true;
    }
    contact[51] = false;
    contact[120] = false;
    // A release blip (two frames of contact after the release).
    contact[153] = true;
    contact[154] = true;
    let episode = EpisodeSignals {
        episode_id: "still".into(),
        robots: vec![still_robot(&contact)],
        scene: vec![vec![0.5, 0.5, 0.75]; 200],
    };
    let m = compute_manifest(&[episode], &Params::default()).unwrap();
    // Nothing moves: every scale is 1 (no positive value), no onset, no group change.
    assert_eq!(m.scales.velocity.body, 1.0);
    let e = &m.episodes[0];
    assert_eq!(
        e.events,
        vec![
            Event {
                frame: 52,
                kind: EventKind::Acquisition
            },
            Event {
                frame: 150,
                kind: EventKind::Release
            },
        ]
    );
    // An idle robot: every window has zero weight, nothing is drawn.
    assert_eq!(e.eligible, 161);
    assert_eq!((e.positive, e.draws), (0, 0));
    assert!(e.windows.is_empty());
    assert_eq!((e.alpha, e.ess_fraction), (0.0, 0.0));
}

#[test]
fn fewer_frames_than_the_horizon_give_no_candidates() {
    let params = Params::default();
    let short = truncated(synthetic::episode(4, 0, 500), 39);
    let exact = truncated(synthetic::episode(4, 1, 500), 40);
    let single = truncated(synthetic::episode(4, 2, 500), 1);
    let m = compute_manifest(&[short, exact, single], &params).unwrap();
    for e in &m.episodes[4..] {
        assert_eq!((e.frames, e.eligible, e.positive), (1, 0, 0));
        assert!(e.events.is_empty());
    }
    for e in &m.episodes[..2] {
        assert_eq!((e.frames, e.eligible, e.positive, e.draws), (39, 0, 0, 0));
        assert!(e.windows.is_empty());
    }
    for e in &m.episodes[2..4] {
        assert_eq!((e.frames, e.eligible), (40, 1));
        assert!(e.draws <= 1);
    }
}

#[test]
fn invalid_inputs_are_refused_with_clear_errors() {
    let params = Params::default();
    let mut nan = synthetic::episode(1, 0, 200);
    nan.robots[1].body[17][3] = f64::NAN;
    let err = compute_manifest(&[nan], &params).unwrap_err();
    assert!(
        matches!(&err, EaisError::NonFinite { signal, frame: 17, variable: 3, .. } if signal == "robot 1 body"),
        "{err}"
    );
    let mut inf = synthetic::episode(1, 0, 200);
    inf.scene[5][2] = f64::INFINITY;
    assert!(matches!(
        compute_manifest(&[inf], &params),
        Err(EaisError::NonFinite { .. })
    ));
    let mut unequal = synthetic::episode(1, 0, 200);
    unequal.robots[0].hands.pop();
    let err = compute_manifest(&[unequal], &params).unwrap_err();
    assert!(matches!(err, EaisError::FrameCountMismatch { .. }), "{err}");
    assert!(err.to_string().contains("robot 0 hands"), "{err}");
    let mut ragged = synthetic::episode(1, 0, 200);
    ragged.scene[9].push(0.0);
    assert!(matches!(
        compute_manifest(&[ragged], &params),
        Err(EaisError::SceneWidthMismatch { frame: 9, .. })
    ));
    let empty = EpisodeSignals {
        episode_id: "empty".into(),
        robots: vec![still_robot(&[])],
        scene: Vec::new(),
    };
    assert!(matches!(
        compute_manifest(&[empty], &params),
        Err(EaisError::EmptyEpisode { .. })
    ));
}

#[test]
fn a_loader_that_changes_between_passes_is_detected() {
    let calls = AtomicUsize::new(0);
    let err = compute_manifest_streaming_threads(
        1,
        |_| {
            let frames = if calls.fetch_add(1, Ordering::Relaxed) == 0 {
                300
            } else {
                301
            };
            Ok(truncated(synthetic::episode(2, 0, 1000), frames))
        },
        &Params::default(),
        1,
    )
    .unwrap_err();
    assert!(
        matches!(err, EaisError::LoaderNotDeterministic { index: 0, .. }),
        "{err}"
    );
}

#[test]
fn the_manifest_does_not_depend_on_threads_or_streaming_and_round_trips() {
    let params = Params::default();
    let episodes = synthetic::dataset(77, 9, 700);
    let memory = compute_manifest(&episodes, &params).unwrap();
    for threads in [1, 2, 3] {
        let streamed = compute_manifest_streaming_threads(
            episodes.len(),
            |k| Ok(synthetic::episode(77, k, 700)),
            &params,
            threads,
        )
        .unwrap();
        assert_eq!(streamed, memory, "{threads} threads");
    }
    let json = serde_json::to_string(&memory).unwrap();
    let back: Manifest = serde_json::from_str(&json).unwrap();
    assert_eq!(back, memory);
    // The spec §11 layout: these keys, windows and events as arrays.
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["episodes", "params", "scales", "version"]);
    assert_eq!(v["version"], 1);
    assert_eq!(v["params"]["H"], 40);
    assert_eq!(v["params"]["He"], 20);
    assert!(v["scales"]["velocity"]["scene"].as_f64().unwrap() > 0.0);
    let entry = &v["episodes"][0];
    let mut entry_keys: Vec<&String> = entry.as_object().unwrap().keys().collect();
    entry_keys.sort();
    assert_eq!(
        entry_keys,
        [
            "alpha",
            "draws",
            "eligible",
            "episode",
            "ess_fraction",
            "events",
            "frames",
            "positive",
            "robot",
            "windows"
        ]
    );
    let w = &entry["windows"][0];
    assert_eq!(w.as_array().unwrap().len(), 4);
    assert!(w[3].is_string());
    assert!(entry["events"][0][1].is_string());
}

#[test]
fn the_uniform_ablation_draws_every_eligible_start_once() {
    let params = Params::default();
    let episodes = synthetic::dataset(8, 3, 500);
    let eais = compute_manifest(&episodes, &params).unwrap();
    let uniform = uniform_manifest(&episodes, &params).unwrap();
    assert_eq!(uniform.scales, eais.scales);
    for (u, e) in uniform.episodes.iter().zip(&eais.episodes) {
        assert_eq!(u.events, e.events);
        assert_eq!(u.windows.len(), u.eligible);
        assert_eq!(u.draws, u.eligible);
        assert!(
            u.windows
                .iter()
                .enumerate()
                .all(|(t, w)| w.t == t && w.m == 1)
        );
        assert_eq!(u.ess_fraction, 1.0);
    }
}

/// The event §7 chooses for a window starting at `t`: highest priority in `t+4..=t+16`,
/// ties to the earliest.
fn chosen_event(events: &[Event], t: usize) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (k, e) in events.iter().enumerate() {
        if e.frame >= t + 4
            && e.frame <= t + 16
            && best.is_none_or(|b| e.kind.priority() > events[b].kind.priority())
        {
            best = Some(k);
        }
    }
    best
}

#[test]
fn plan_properties_hold_on_synthetic_episodes() {
    let params = Params::default();
    let episodes = synthetic::dataset(31337, 16, 900);
    let m = compute_manifest(&episodes, &params).unwrap();
    let mut covered_events = 0;
    let mut categories = std::collections::HashSet::new();
    for e in &m.episodes {
        let total: usize = e.planned();
        let main = e
            .windows
            .iter()
            .filter(|w| w.category != Category::Resume)
            .count();
        let resume_m: usize = e
            .windows
            .iter()
            .filter(|w| w.category == Category::Resume)
            .map(|w| w.m as usize)
            .sum();
        assert_eq!(e.positive, e.windows.len());
        assert_eq!(e.draws, e.eligible.min(8 * e.positive));
        assert!(e.windows.windows(2).all(|p| p[0].t < p[1].t));
        for w in &e.windows {
            categories.insert(w.category);
            assert!(w.m <= 8 && w.w > 0.0 && w.t < e.eligible);
        }
        // Total = M where the main part can hold M - Mr; the resume share at most 1 %.
        if main > 0 {
            assert!(resume_m <= e.draws / 100, "{} robot {}", e.episode, e.robot);
            if e.draws - resume_m <= 8 * main {
                assert_eq!(total, e.draws, "{} robot {}", e.episode, e.robot);
            }
        } else {
            assert_eq!(total, e.draws);
        }
        // The ESS is that of the plan; below the bar only at α = 0.
        let sum = total as f64;
        let sum_sq: f64 = e.windows.iter().map(|w| f64::from(w.m * w.m)).sum();
        if total > 0 {
            let ess = sum * sum / (e.eligible as f64 * sum_sq);
            assert!((ess - e.ess_fraction).abs() < 1e-12);
        }
        if !e.ess_bar_met(&params) {
            assert_eq!(e.alpha, 0.0);
        }
        // Every contact event with a qualified aligned window has a drawn one.
        for (k, ev) in e.events.iter().enumerate() {
            if !ev.kind.is_contact() {
                continue;
            }
            let qualified: Vec<_> = e
                .windows
                .iter()
                .filter(|w| {
                    matches!(w.category, Category::Acquisition | Category::Release)
                        && chosen_event(&e.events, w.t) == Some(k)
                })
                .collect();
            if !qualified.is_empty() {
                covered_events += 1;
                assert!(
                    qualified.iter().any(|w| w.m > 0),
                    "{} robot {}: {ev:?} uncovered",
                    e.episode,
                    e.robot
                );
            }
        }
    }
    assert!(covered_events > 20, "{covered_events}");
    assert!(categories.len() >= 6, "{categories:?}");
}
