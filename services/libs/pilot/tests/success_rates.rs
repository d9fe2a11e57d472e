//! The bar of the task suite: every task succeeds with its scripted operators for at least 8 of
//! 10 seeds (seeds move the objects and vary the partner's timing and speed). Runs the pilots
//! against the articulated world in-process, the authority's lockstep loop without the mesh
//! (`tests/tests/tasks.rs` runs the same episodes through the mesh).

use mate_kinematics::RobotModel;
use mate_proto::{DEFAULT_TICK_HZ, v1};
use std::sync::Arc;

const SEEDS: u64 = 10;
const REQUIRED: usize = 8;

#[test]
fn every_task_succeeds_for_at_least_8_of_10_seeds() {
    let model = Arc::new(
        RobotModel::load(mate_scene::scene_dir().join("robots").join("g1.toml")).expect("robot"),
    );
    let jobs: Vec<(&str, u64)> = mate_pilot::tasks::TASKS
        .iter()
        .flat_map(|t| (1..=SEEDS).map(move |s| (*t, s)))
        .collect();
    let results = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for worker in 0..2 {
            let (jobs, results, next, model) = (&jobs, &results, &next, &model);
            std::thread::Builder::new()
                .name(format!("seeds-{worker}"))
                .spawn_scoped(scope, move || {
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(task, seed)) = jobs.get(i) else {
                            break;
                        };
                        let scene = mate_scene::load_scene(task).expect("scene");
                        let ticks = (scene.scene.duration_secs * DEFAULT_TICK_HZ) as u64;
                        let report = mate_pilot::simulate(&scene, Arc::clone(model), seed, ticks)
                            .expect("pilots");
                        let ok = matches!(report.outcome, Some((v1::EpisodeOutcome::Success, _)));
                        results
                            .lock()
                            .expect("results")
                            .push((task, seed, ok, report));
                    }
                })
                .expect("thread");
        }
    });
    let results = results.into_inner().expect("results");
    let mut failures = Vec::new();
    for task in mate_pilot::tasks::TASKS {
        let runs: Vec<_> = results.iter().filter(|r| r.0 == *task).collect();
        let ok = runs.iter().filter(|r| r.2).count();
        println!("{task}: {ok}/{SEEDS} seeds succeed");
        for r in runs.iter().filter(|r| !r.2) {
            println!(
                "  seed {}: {:?} at tick {} (steps {:?})",
                r.1, r.3.outcome, r.3.ticks, r.3.steps
            );
        }
        if ok < REQUIRED {
            failures.push(format!("{task}: {ok}/{SEEDS}"));
        }
    }
    assert!(
        failures.is_empty(),
        "below {REQUIRED}/{SEEDS}: {failures:?}"
    );
}
