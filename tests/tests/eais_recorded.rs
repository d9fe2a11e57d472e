//! EAIS on recorded episodes agrees with the independent Python reference
//! (`tests/eais_reference/eais_ref.py`): the recorder's MCAP files go through the EAIS worker's
//! signal extraction, then both implementations score the same signals. Every two-robot scene of
//! `sim-scenes/` is recorded (the five tasks as whole episodes), so each task joins the
//! comparison as it lands.

use mate_eais::{Manifest, Params, compare_manifests, compute_manifest, signals_to_reference_json};
use mate_proto::v1;
use mate_tests::{repo_root, task_episode, temp_dir, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eais_on_recorded_episodes_matches_the_python_reference() {
    let scenes = mate_tests::scenes_with_robots(2);
    assert!(!scenes.is_empty());
    let out = temp_dir("eais-recorded");
    let mut files = Vec::new();
    for task in &scenes {
        // Task scenes run whole episodes (to success or failure); the others 400 ticks.
        let scene = mate_scene::load_scene(task).expect("scene");
        let ticks = if scene.success.is_some() {
            (scene.scene.duration_secs * mate_proto::DEFAULT_TICK_HZ) as u64
        } else {
            400
        };
        for seed in [1, 2] {
            let result = within(
                300,
                task_episode(task, &out, seed, ticks, v1::TickMode::Lockstep),
            )
            .await
            .unwrap_or_else(|e| panic!("{task}: {e:#}"));
            assert!(result.closed.complete, "{task}: {result}");
            files.push(std::path::PathBuf::from(result.closed.path));
        }
    }
    let episodes: Vec<_> = files
        .iter()
        .map(|f| {
            mate_eais_worker::signals::read_episode(f)
                .expect("signals")
                .signals
        })
        .collect();
    let ours = compute_manifest(&episodes, &Params::default()).expect("manifest");
    let input = out.join("episodes.json");
    std::fs::write(
        &input,
        serde_json::to_vec(&signals_to_reference_json(&episodes)).expect("json"),
    )
    .expect("write");
    let output = std::process::Command::new("python3")
        .arg(repo_root().join("tests/eais_reference/eais_ref.py"))
        .arg(&input)
        .output()
        .expect("python3 with numpy (.ci/run installs tests/python/requirements.txt)");
    assert!(
        output.status.success(),
        "eais_ref.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let theirs: Manifest = serde_json::from_slice(&output.stdout).expect("reference manifest");
    let c = compare_manifests(&ours, &theirs);
    println!(
        "{} scenes, {} episodes: {}/{} multiplicities identical, {} events, identical: {}",
        scenes.len(),
        files.len(),
        c.identical_multiplicities,
        c.candidates,
        c.events,
        c.events_identical
    );
    assert_eq!(c.entries, ours.episodes.len());
    assert_eq!(c.entries_missing, 0);
    assert!(c.candidates > 1_000, "{}", c.candidates);
    assert!(c.events_identical, "{:#?}", c.differences);
    assert!(
        c.multiplicity_agreement() >= 0.99,
        "{} of {} candidates agree: {:#?}",
        c.identical_multiplicities,
        c.candidates,
        c.differences
    );
    let _ = std::fs::remove_dir_all(out);
}
