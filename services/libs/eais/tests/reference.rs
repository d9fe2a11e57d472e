//! Agreement with the independent Python reference `tests/eais_reference/eais_ref.py`.
//!
//! Contract: on the same synthetic episodes, the reference and this crate give identical
//! events for every robot and identical multiplicities for at least 99 % of the eligible
//! starts. The test needs `python3` with numpy; without them it fails (CI installs numpy).

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

use mate_eais::{
    EpisodeSignals, Manifest, Params, RobotSignals, compare_manifests, compute_manifest,
    signals_to_reference_json, synthetic,
};

fn reference_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../tests/eais_reference/eais_ref.py")
}

/// A short episode (fewer frames than H) and one without scene variables, besides the
/// synthetic ones.
fn edge_episodes() -> Vec<EpisodeSignals> {
    let mut short = synthetic::episode(99, 0, 600);
    short.episode_id = "short".into();
    for r in &mut short.robots {
        r.base.truncate(30);
        r.body.truncate(30);
        r.hands.truncate(30);
        r.contact.truncate(30);
    }
    short.scene.truncate(30);
    let mut exact = synthetic::episode(99, 1, 600);
    exact.episode_id = "exactly-H".into();
    for r in &mut exact.robots {
        r.base.truncate(40);
        r.body.truncate(40);
        r.hands.truncate(40);
        r.contact.truncate(40);
    }
    exact.scene.truncate(40);
    let mut no_scene = synthetic::episode(99, 2, 600);
    no_scene.episode_id = "no-scene".into();
    no_scene.scene.clear();
    let single: RobotSignals = no_scene.robots[0].clone();
    no_scene.robots = vec![single];
    // Still except for frames 300..420: few positive windows (M = 8·K), resume context right
    // before the motion, and a budget the main windows cannot hold (spec §10.2 with the cap).
    let mut sparse = synthetic::episode(99, 3, 1500);
    sparse.episode_id = "sparse".into();
    let frames = sparse.frames();
    let hold = |t: usize| t.clamp(300, 419);
    for r in &mut sparse.robots {
        let original = r.clone();
        for t in 0..frames {
            r.base[t] = original.base[hold(t)];
            r.body[t] = original.body[hold(t)];
            r.hands[t] = original.hands[hold(t)];
        }
    }
    let scene = sparse.scene.clone();
    for (t, row) in sparse.scene.iter_mut().enumerate() {
        row.clone_from(&scene[hold(t)]);
    }
    vec![short, exact, no_scene, sparse]
}

#[test]
fn python_reference_agrees_with_the_crate() {
    let numpy = Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .unwrap_or_else(|e| panic!("python3 is required for the EAIS reference test: {e}"));
    assert!(
        numpy.status.success(),
        "the EAIS reference test needs numpy for python3 (pip install numpy): {}",
        String::from_utf8_lossy(&numpy.stderr)
    );

    let mut episodes = synthetic::dataset(20260517, 40, 800);
    episodes.extend(edge_episodes());
    let params = Params::default();
    let ours = compute_manifest(&episodes, &params).unwrap();
    // The sparse episode exercises the short plan and the unmet ESS bar.
    let sparse: Vec<_> = ours
        .episodes
        .iter()
        .filter(|e| e.episode == "sparse")
        .collect();
    assert!(sparse.iter().any(|e| e.planned() < e.draws), "{sparse:?}");
    assert!(sparse.iter().any(|e| e.alpha == 0.0), "{sparse:?}");

    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    let dir = std::env::temp_dir().join(format!("eais-ref-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("episodes.json");
    std::fs::write(
        &input,
        serde_json::to_vec(&signals_to_reference_json(&episodes)).unwrap(),
    )
    .unwrap();
    let output = Command::new("python3")
        .arg(reference_script())
        .arg(&input)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "eais_ref.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    std::fs::write(dir.join("reference.json"), &output.stdout).unwrap();
    std::fs::write(dir.join("crate.json"), serde_json::to_vec(&ours).unwrap()).unwrap();
    let theirs: Manifest = serde_json::from_slice(&output.stdout).unwrap();

    let c = compare_manifests(&ours, &theirs);
    println!("{c:#?}");
    println!("outputs kept in {}", dir.display());
    assert_eq!(c.entries, ours.episodes.len());
    assert_eq!(c.entries_missing, 0);
    assert!(c.candidates > 10_000, "{}", c.candidates);
    assert!(c.events > 100, "{}", c.events);
    assert!(c.events_identical, "{:#?}", c.differences);
    assert!(
        c.multiplicity_agreement() >= 0.99,
        "multiplicities agree on {} of {} candidates: {:#?}",
        c.identical_multiplicities,
        c.candidates,
        c.differences
    );
    assert!(c.scales_max_rel_diff < 1e-12, "{}", c.scales_max_rel_diff);
    std::fs::remove_dir_all(&dir).unwrap();
}
