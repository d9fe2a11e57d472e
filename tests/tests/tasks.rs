//! The five collaboration tasks, end to end through the mesh: both roles scripted
//! (`mate-pilot` in the gateways), lockstep, recorded. Each episode must end in success, its
//! recording must show the hand contacts and grasps of the right robots and the partner's action
//! changing the focal robot's world, and replaying its commands must reproduce it byte for byte.
//! (The 10-seed success rates are `mate-pilot`'s own test, `tests/success_rates.rs`.)

use mate_codec::decode_untagged;
use mate_proto::v1;
use mate_tests::{messages, task_episode, temp_dir, within};

/// Grasp changes in a recording: (robot, body, attached), in log-time order.
fn grasps(path: &std::path::Path) -> Vec<(u32, String, bool)> {
    let mut events: Vec<(u64, v1::Event)> = messages(path, "mate.v1.Event")
        .into_iter()
        .map(|(t, p)| (t, decode_untagged::<v1::Event>(&p).expect("event")))
        .collect();
    events.sort_by_key(|(t, _)| *t);
    events
        .into_iter()
        .filter_map(|(_, e)| match e.kind {
            Some(v1::event::Kind::Grasp(g)) => Some((g.robot_index, g.body, g.attached)),
            _ => None,
        })
        .collect()
}

/// Articulation coordinate `name` at the first and last world state.
fn articulation_span(path: &std::path::Path, name: &str) -> (f64, f64) {
    let states: Vec<v1::WorldState> = messages(path, "mate.v1.WorldState")
        .into_iter()
        .map(|(_, p)| decode_untagged::<v1::WorldState>(&p).expect("world state"))
        .collect();
    let at = |s: &v1::WorldState| {
        s.articulations
            .iter()
            .find(|a| a.name == name)
            .map_or(f64::NAN, |a| a.position)
    };
    let first = states.iter().min_by_key(|s| s.tick).expect("states");
    let last = states.iter().max_by_key(|s| s.tick).expect("states");
    (at(first), at(last))
}

/// `StageReached` events in a recording: (tick, stage, name, role), in log-time order.
fn stages(path: &std::path::Path) -> Vec<(u64, u32, String, String)> {
    let period = mate_proto::DEFAULT_PERIOD_NANOS;
    let mut out: Vec<(u64, u32, String, String)> = messages(path, "mate.v1.Event")
        .into_iter()
        .filter_map(
            |(t, p)| match decode_untagged::<v1::Event>(&p).expect("event").kind {
                Some(v1::event::Kind::Stage(s)) => Some((t / period, s.stage, s.name, s.role)),
                _ => None,
            },
        )
        .collect();
    out.sort_by_key(|s| s.0);
    out
}

/// The tick of the first grasp event attaching `body` to `robot`.
fn first_grasp_tick(path: &std::path::Path, robot: u32, body: &str) -> Option<u64> {
    let period = mate_proto::DEFAULT_PERIOD_NANOS;
    messages(path, "mate.v1.Event")
        .into_iter()
        .filter_map(
            |(t, p)| match decode_untagged::<v1::Event>(&p).expect("event").kind {
                Some(v1::event::Kind::Grasp(g))
                    if g.robot_index == robot && g.body == body && g.attached =>
                {
                    Some(t / period)
                }
                _ => None,
            },
        )
        .min()
}

fn attached(g: &[(u32, String, bool)], robot: u32, body: &str) -> bool {
    g.iter().any(|(r, b, a)| *r == robot && b == body && *a)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_task_succeeds_with_its_scripted_operators_and_replays_exactly() {
    // Robot 0 is the partner, robot 1 the focal robot, in every task scene.
    for task in mate_pilot::tasks::TASKS {
        let scene = mate_scene::load_scene(task).expect("scene");
        assert_eq!(scene.robots[0].role, "partner", "{task}");
        assert_eq!(scene.robots[1].role, "focal", "{task}");
        let ticks = (scene.scene.duration_secs * mate_proto::DEFAULT_TICK_HZ) as u64;
        let out = temp_dir(&format!("task-{task}"));
        let result = within(
            300,
            task_episode(task, &out, 1, ticks, v1::TickMode::Lockstep),
        )
        .await
        .unwrap_or_else(|e| panic!("{task}: {e:#}"));
        assert_eq!(
            result.ended.outcome,
            v1::EpisodeOutcome::Success as i32,
            "{task}: {result}"
        );
        assert!(result.closed.complete, "{task}: {result}");
        let path = std::path::Path::new(&result.closed.path);
        let g = grasps(path);
        match *task {
            "bottle-handoff" | "bottle-relay" => {
                // The bottle passes from the partner's hand to the focal robot's, and the focal
                // robot lets go of it at the end.
                let first_partner = g
                    .iter()
                    .position(|(r, b, a)| *r == 0 && b == "bottle" && *a);
                let first_focal = g
                    .iter()
                    .position(|(r, b, a)| *r == 1 && b == "bottle" && *a);
                assert!(
                    matches!((first_partner, first_focal), (Some(p), Some(f)) if p < f),
                    "{task}: {g:?}"
                );
                assert_eq!(
                    g.last(),
                    Some(&(1, "bottle".to_owned(), false)),
                    "{task}: {g:?}"
                );
            }
            "bottle-into-cart" => {
                assert!(
                    attached(&g, 0, "cart") && attached(&g, 1, "bottle"),
                    "{g:?}"
                );
                let (x0, x1) = articulation_span(path, "cart/x");
                assert!(x1 - x0 > 0.5, "the partner moved the cart {x0} → {x1}");
            }
            "coke-in-refrigerator" | "push-hospital-bed" => {
                assert!(attached(&g, 0, "door"), "{task}: {g:?}");
                let (d0, d1) = articulation_span(path, "door");
                assert!(d0.abs() < 0.05 && d1 > 1.2, "{task}: door {d0} → {d1}");
                let focal_body = if *task == "push-hospital-bed" {
                    "bed"
                } else {
                    "coke"
                };
                assert!(attached(&g, 1, focal_body), "{task}: {g:?}");
            }
            other => panic!("no expectations for task {other}"),
        }
        // Stages per role (docs/decisions/0033): every stage of every role is reached, once,
        // with its role, and a `grasped` stage at the very tick its robot's hand attached, not
        // when another role's earlier stage was reached.
        let reached = stages(path);
        assert_eq!(reached.len(), scene.stages.len(), "{task}: {reached:?}");
        for (i, stage) in scene.stages.iter().enumerate() {
            let hit = reached
                .iter()
                .find(|s| s.2 == stage.name)
                .unwrap_or_else(|| panic!("{task}: stage {} never reached", stage.name));
            assert_eq!(hit.1 as usize, i + 1, "{task}: {hit:?}");
            assert_eq!(Some(&hit.3), stage.role.as_ref(), "{task}: {hit:?}");
            if stage.kind == mate_scene::ConditionKind::Grasped {
                let robot = scene
                    .robots
                    .iter()
                    .position(|r| Some(&r.role) == stage.role.as_ref())
                    .expect("role") as u32;
                assert_eq!(
                    Some(hit.0),
                    first_grasp_tick(path, robot, &stage.target),
                    "{task}: stage {} vs the grasp",
                    stage.name
                );
            }
        }
        println!("{task}: stages {reached:?}");
        let report = mate_authority::replay::replay_check(path).expect("replay");
        assert!(report.identical(), "{task}: {report:?}");
        let _ = std::fs::remove_dir_all(out);
    }
}
