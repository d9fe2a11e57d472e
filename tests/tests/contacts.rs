//! Contacts are the truth (docs/decisions/0032-honest-contacts.md): in a recorded episode of
//! every task, a robot holding a body touches it on every held tick, and the EAIS contact signal
//! (spec section 1, read from the recording by the EAIS worker) puts an acquisition at each grasp
//! and a release at each real placement, not at the grasp instant.
//!
//! Each task's scripted episode is recorded through the whole mesh in lockstep (seed 5, the seed
//! of issue 19's figures); the grasps per tick come from the recorded `WorldState.grasps`, the
//! contact signal and the events from `mate_eais_worker::signals` and `mate_eais`.

use mate_eais::{EventKind, Params, compute_manifest};
use mate_proto::v1;
use mate_tests::{messages, task_episode, temp_dir, within};

/// Ticks an EAIS contact event may lie from the grasp or release it stands for: the signal is
/// debounced over 3 frames and the release comes a tick after the hand opens.
const EVENT_SLACK_TICKS: usize = 6;

/// One hold of a robot: the first and last recorded tick at which it holds `body`.
#[derive(Debug, Clone)]
struct Held {
    body: String,
    first: usize,
    last: usize,
}

/// Every hold of robot `r` in the recorded world states (one per tick, index = tick), merging
/// both hands: a hold lasts while either hand holds the body.
fn holds_of(worlds: &[v1::WorldState], r: u32) -> Vec<Held> {
    let mut out: Vec<Held> = Vec::new();
    let mut open: Option<Held> = None;
    for (t, w) in worlds.iter().enumerate() {
        let body = w
            .grasps
            .iter()
            .find(|g| g.robot_index == r)
            .map(|g| g.body.clone());
        match (&mut open, body) {
            (Some(h), Some(b)) if h.body == b => h.last = t,
            (slot, body) => {
                if let Some(h) = slot.take() {
                    out.push(h);
                }
                *slot = body.map(|body| Held {
                    body,
                    first: t,
                    last: t,
                });
            }
        }
    }
    out.extend(open);
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_held_body_touches_its_hand_and_eais_sees_grasp_and_placement() {
    let out = temp_dir("contacts");
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for task in mate_tests::scenes_with_robots(2) {
        let scene = mate_scene::load_scene(&task).expect("scene");
        if scene.success.is_none() {
            continue;
        }
        let ticks = (scene.scene.duration_secs * mate_proto::DEFAULT_TICK_HZ) as u64;
        let result = within(
            300,
            task_episode(&task, &out, 5, ticks, v1::TickMode::Lockstep),
        )
        .await
        .unwrap_or_else(|e| panic!("{task}: {e:#}"));
        assert!(result.closed.complete, "{task}: {result}");
        let path = std::path::PathBuf::from(&result.closed.path);
        let period = mate_proto::DEFAULT_PERIOD_NANOS;
        let mut worlds: Vec<v1::WorldState> = Vec::new();
        for (log_time, payload) in messages(&path, "mate.v1.WorldState") {
            let tick = (log_time / period) as usize;
            let w: v1::WorldState = mate_codec::decode_untagged(&payload).expect("world state");
            if worlds.len() <= tick {
                worlds.resize(tick + 1, v1::WorldState::default());
            }
            worlds[tick] = w;
        }
        // Every contact carries a point and a force; none is NaN.
        for w in &worlds {
            for c in &w.contacts {
                let p = c.point_m.as_ref().expect("contact point");
                assert!(
                    [p.x, p.y, p.z, c.normal_force_n]
                        .iter()
                        .all(|v| v.is_finite()),
                    "{task}: {c:?}"
                );
                assert!(c.normal_force_n >= 0.0, "{task}: {c:?}");
            }
        }
        let signals = mate_eais_worker::signals::read_episode(&path)
            .expect("signals")
            .signals;
        let manifest =
            compute_manifest(std::slice::from_ref(&signals), &Params::default()).expect("eais");
        for (r, robot) in signals.robots.iter().enumerate() {
            let events: Vec<_> = manifest
                .episodes
                .iter()
                .find(|e| e.robot == r)
                .map(|e| e.events.clone())
                .unwrap_or_default();
            for h in holds_of(&worlds, r as u32) {
                let held = h.last - h.first + 1;
                let touching = (h.first..=h.last)
                    .filter(|&t| robot.contact.get(t).copied().unwrap_or(false))
                    .count();
                // The hold ends at the tick the hand opens (`last + 1` has no grasp); the
                // episode may end while it still holds (the pilot's last carry).
                let released_at = h.last + 1;
                let ended_holding = released_at >= robot.contact.len();
                let near = |kind: EventKind, at: usize| {
                    events
                        .iter()
                        .any(|e| e.kind == kind && e.frame.abs_diff(at) <= EVENT_SLACK_TICKS)
                };
                // The acquisition is the touch that led to the grasp: the hand touches the body,
                // then closes on it (up to seconds later, e.g. while the partner still holds
                // it); the debounced contact stays on from that acquisition through the grasp.
                let acquired = events
                    .iter()
                    .filter(|e| e.frame <= h.first + EVENT_SLACK_TICKS)
                    .rfind(|e| e.kind.is_contact())
                    .is_some_and(|e| e.kind == EventKind::Acquisition);
                let released = ended_holding || near(EventKind::Release, released_at);
                // No release while the body is held (the old world put one at the grasp).
                let spurious = events.iter().any(|e| {
                    e.kind == EventKind::Release
                        && e.frame > h.first + EVENT_SLACK_TICKS
                        && e.frame + EVENT_SLACK_TICKS < released_at
                });
                let contact_events: Vec<_> =
                    events.iter().filter(|e| e.kind.is_contact()).collect();
                let first_on = robot.contact.iter().position(|c| *c);
                report.push(format!(
                    "{task}: robot {r} held {} ticks {}..={}: hand contact on {touching}/{held}; \
                     acquisition near the grasp: {acquired}; release near tick {released_at}: \
                     {released}; release while held: {spurious}; contact events \
                     {contact_events:?}; contact first on at {first_on:?}",
                    h.body, h.first, h.last
                ));
                if touching + 2 < held || !acquired || !released || spurious {
                    failures.push(report.last().cloned().unwrap_or_default());
                }
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(!report.is_empty(), "no task had a hold");
    assert!(failures.is_empty(), "{failures:#?}");
    let _ = std::fs::remove_dir_all(out);
}
