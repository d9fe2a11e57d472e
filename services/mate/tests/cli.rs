//! The `mate` command line as scripts use it: every command that reports prints one JSON
//! document on stdout with `--json` (checked field by field against what the command did, on a
//! real episode recorded by `mate demo`), no progress bar reaches a stderr that is not a
//! terminal, and the commands that wait on the network give up within their bound with a message
//! that says what they waited for, how long, and what to check.

mod common;

use common::{MATE, temp_dir};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// What a finished `mate` run left.
struct Run {
    ok: bool,
    stdout: String,
    stderr: String,
    wall: Duration,
}

impl Run {
    /// Stdout as the one JSON document it must be.
    fn json(&self) -> Value {
        serde_json::from_str(&self.stdout).unwrap_or_else(|e| {
            panic!(
                "stdout is not one JSON document ({e}):\n{}\nstderr:\n{}",
                self.stdout, self.stderr
            )
        })
    }
}

/// Runs `mate <args>` with stdout and stderr piped (not terminals), killed after `limit`.
fn mate(args: &[&str], limit: Duration) -> Run {
    let began = Instant::now();
    let mut child = Command::new(MATE)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("spawn mate");
    // Both pipes drain on threads so that a long output cannot block the child.
    let drain = |name: &str, mut pipe: Box<dyn Read + Send>| {
        std::thread::Builder::new()
            .name(format!("mate-{name}"))
            .spawn(move || {
                let mut text = String::new();
                let _ = pipe.read_to_string(&mut text);
                text
            })
            .expect("pipe thread")
    };
    let stdout = drain("stdout", Box::new(child.stdout.take().expect("stdout")));
    let stderr = drain("stderr", Box::new(child.stderr.take().expect("stderr")));
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if began.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "mate {args:?} did not finish in {limit:?}; stderr:\n{}",
                stderr.join().unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Run {
        ok: status.success(),
        stdout: stdout.join().expect("stdout thread"),
        stderr: stderr.join().expect("stderr thread"),
        wall: began.elapsed(),
    }
}

/// Runs `mate <args>`, which must succeed.
fn mate_ok(args: &[&str], limit: Duration) -> Run {
    let run = mate(args, limit);
    assert!(
        run.ok,
        "mate {args:?} failed:\n{}\nstderr:\n{}",
        run.stdout, run.stderr
    );
    // Progress bars are for terminals: a piped stderr never gets a redrawn line.
    assert!(
        !run.stderr.contains('\r'),
        "a progress bar reached a pipe: {:?}",
        run.stderr
    );
    run
}

/// Ticks of the recorded episode: short, so that every command on it is quick.
const TICKS: u64 = 40;

/// One episode recorded by `mate demo --json` (shared by the tests of this file), and the
/// demo's own JSON row.
fn episode() -> &'static (PathBuf, Value) {
    static EPISODE: OnceLock<(PathBuf, Value)> = OnceLock::new();
    EPISODE.get_or_init(|| {
        let dir = temp_dir("cli");
        let ticks = TICKS.to_string();
        let out = dir.to_str().expect("utf-8 path");
        let run = mate_ok(
            &["demo", "--out", out, "--ticks", &ticks, "--json"],
            Duration::from_secs(240),
        );
        let rows = run.json();
        let row = rows
            .as_array()
            .and_then(|r| r.first())
            .expect("one episode row")
            .clone();
        assert_eq!(row["complete"], true, "{row}");
        let path = PathBuf::from(row["path"].as_str().expect("path"));
        assert!(path.is_file(), "{}", path.display());
        (path, row)
    })
}

fn text(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

#[test]
fn verify_replay_and_recover_print_json() {
    let (file, row) = episode();
    let id = row["episode_id"].as_str().expect("episode id");
    let limit = Duration::from_secs(120);

    let verify = mate_ok(&["verify", text(file), "--json"], limit).json();
    assert_eq!(verify["ok"], true, "{verify}");
    assert_eq!(verify["episode_id"], id);
    assert_eq!(verify["ticks_covered"], verify["ticks_expected"]);
    assert_eq!(verify["ticks_expected"], row["ticks_expected"]);

    let replay = mate_ok(&["replay", "--check", text(file), "--json"], limit).json();
    assert_eq!(replay["identical"], true, "{replay}");
    assert_eq!(replay["episode_id"], id);
    assert_eq!(replay["seed"], 0);
    assert_eq!(replay["first_mismatch"], Value::Null);
    assert!(
        replay["ticks_compared"].as_u64().expect("ticks") >= TICKS / 2,
        "{replay}"
    );

    // A copy cut short the way a crash leaves a file (no summary, no footer): recovered, it is a
    // finalized file again.
    let dir = temp_dir("cli-recover");
    let cut = dir.join("cut.mcap");
    let bytes = std::fs::read(file).expect("episode");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).expect("cut copy");
    let out = dir.join("recovered.mcap");
    let recovered = mate_ok(
        &["recover", text(&cut), "--out", text(&out), "--json"],
        limit,
    )
    .json();
    assert_eq!(recovered["out"], text(&out));
    assert!(out.is_file());
    // What recover reports is what verify finds in the file it wrote.
    let v = &recovered["verification"];
    assert_eq!(v["episode_id"], id, "{recovered}");
    assert_eq!(v["files"][0]["path"], text(&out));
    assert_eq!(v["files"][0]["finalized"], true, "{v}");
    let check = mate_ok(&["verify", text(&out), "--json"], limit).json();
    for field in ["ok", "ticks_covered", "ticks_expected", "missing_ticks"] {
        assert_eq!(v[field], check[field], "{field}: {recovered} vs {check}");
    }
    assert!(v["ticks_covered"].as_u64().expect("covered") > 0, "{v}");
}

#[test]
fn eais_render_and_export_print_json() {
    let (file, row) = episode();
    let id = row["episode_id"].as_str().expect("episode id");
    let dir = temp_dir("cli-files");
    let limit = Duration::from_secs(300);

    let manifest = dir.join("manifest.json");
    let eais = mate_ok(
        &["eais", text(file), "-o", text(&manifest), "--json"],
        limit,
    )
    .json();
    assert_eq!(eais["files"], 1, "{eais}");
    assert_eq!(eais["output"], text(&manifest));
    // One entry per robot of the two-robot demo, as the manifest written says.
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).expect("manifest")).expect("json");
    let entries = written["episodes"].as_array().expect("entries").len();
    assert_eq!(eais["robot_entries"], entries);
    assert_eq!(entries, 2);

    let cameras = dir.join("cameras.toml");
    std::fs::write(
        &cameras,
        "fps = 10.0\n[[camera]]\nname = \"tiny\"\nmount = \"head_camera\"\n\
         stereo = { width_px = 64, height_px = 48 }\n",
    )
    .expect("cameras");
    let out = dir.join("render.mcap");
    let render = mate_ok(
        &[
            "render",
            text(file),
            "--cameras",
            text(&cameras),
            "--out",
            text(&out),
            "--json",
        ],
        limit,
    )
    .json();
    assert_eq!(render["out"], text(&out));
    assert_eq!(render["episode_id"], id, "{render}");
    // 10 fps of 50 Hz ticks is one tick in five, for each of the two robots' head camera.
    let frames = render["frames"].as_u64().expect("frames");
    let ticks = row["ticks_recorded"].as_u64().expect("ticks");
    assert_eq!(frames, 2 * ticks.div_ceil(5), "{render}");
    assert!(out.is_file());

    let dataset = dir.join("dataset");
    let export = mate_ok(
        &[
            "export",
            text(file),
            "-o",
            text(&dataset),
            "--eyes",
            "none",
            "--json",
        ],
        limit,
    )
    .json();
    assert_eq!(
        export["episodes"].as_array().map(Vec::len),
        Some(1),
        "{export}"
    );
    assert_eq!(export["skipped"].as_array().map(Vec::len), Some(0));
    assert_eq!(export["video_keys"].as_array().map(Vec::len), Some(0));
    // The focal robot's frames at the tick rate: a trajectory of ticks 0..=last has `last`
    // frames (the last state has no action after it, mate_export::trajectory).
    let last_tick = row["last_tick"].as_u64().expect("last tick");
    assert_eq!(export["frames"], last_tick, "{export}");
    assert_eq!(export["episodes"][0]["frames"], last_tick);
    assert!(dataset.join("meta").is_dir());
}

#[test]
fn fuzz_acl_urdf_and_bench_print_json() {
    let limit = Duration::from_secs(300);
    let fuzz = mate_ok(
        &[
            "fuzz", "--target", "claims", "--target", "episode", "--cases", "40", "--json",
        ],
        limit,
    )
    .json();
    let targets = fuzz.as_array().expect("one object per target");
    let names: Vec<&str> = targets
        .iter()
        .filter_map(|t| t["target"].as_str())
        .collect();
    assert_eq!(names, ["claims", "episode"]);
    for t in targets {
        assert_eq!(t["inputs"], 40, "{t}");
        assert_eq!(t["clean"], true, "{t}");
        assert_eq!(t["panics"], 0);
    }
    let listed = mate_ok(&["fuzz", "--list", "--json"], limit).json();
    assert!(
        listed
            .as_array()
            .expect("targets")
            .iter()
            .any(|t| t["name"] == "command-g1"),
        "{listed}"
    );

    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let assignment = repo.join("deploy/config/assignment.toml");
    let limits = mate_ok(
        &[
            "acl",
            "--assignment",
            text(&assignment),
            "--print-limits",
            "--json",
        ],
        limit,
    )
    .json();
    assert!(
        limits["core_max_message_size_bytes"]
            .as_u64()
            .expect("core")
            > limits["site_max_message_size_bytes"]
                .as_u64()
                .expect("site"),
        "{limits}"
    );
    let sizes = limits["size_limits"].as_array().expect("size limits");
    assert!(
        sizes
            .iter()
            .all(|l| l["bytes"].as_u64().is_some_and(|b| b > 0))
    );
    assert!(!limits["query_rates"].as_array().expect("rates").is_empty());

    let dir = temp_dir("cli-urdf");
    let urdf = dir.join("g1.urdf");
    let robot = repo.join("sim-scenes/robots/g1.toml");
    let shown = mate_ok(
        &[
            "robot",
            "urdf",
            text(&robot),
            "--out",
            text(&urdf),
            "--json",
        ],
        limit,
    )
    .json();
    let written = std::fs::read_to_string(&urdf).expect("urdf");
    assert_eq!(shown["bytes"], written.len());
    assert_eq!(shown["links"], written.matches("<link ").count());
    assert!(shown["joints"].as_u64().expect("joints") > 20, "{shown}");

    let bench = mate_ok(
        &["bench", "--ticks", "20", "--repeats", "1", "--json"],
        limit,
    )
    .json();
    assert_eq!(bench["repeats"], 1);
    assert_eq!(bench["ticks"], 20);
    assert!(bench["raw_p50_us"].as_f64().expect("raw") > 0.0, "{bench}");
    let batch = bench["batch"].as_array().expect("batch");
    assert_eq!(batch.len(), 2);
    assert!(
        batch
            .iter()
            .all(|b| b["mesh_ticks_per_sec"].as_f64().is_some_and(|t| t > 0.0))
    );
    assert!(
        bench["ingest"]["recorder_msgs_per_sec"]
            .as_f64()
            .expect("ingest")
            > 0.0
    );
}

/// A session nobody else uses, so that no other test's mesh can answer.
fn lonely_session(tag: &str) -> String {
    format!("lonely-{tag}-{}", std::process::id())
}

#[test]
fn episode_without_a_mesh_fails_within_its_wait_naming_the_authority() {
    let session = lonely_session("episode");
    let run = mate(
        &[
            "episode",
            "--session",
            &session,
            "--wait-secs",
            "1",
            "--json",
        ],
        Duration::from_secs(30),
    );
    assert!(!run.ok, "{}", run.stdout);
    assert!(run.wall < Duration::from_secs(15), "took {:?}", run.wall);
    let expected = format!("no physics authority answered on session '{session}' within 1.0 s");
    assert!(run.stderr.contains(&expected), "{}", run.stderr);
    assert!(run.stderr.contains("mate authority"), "{}", run.stderr);
    assert!(
        run.stdout.is_empty(),
        "no JSON for a failed episode: {}",
        run.stdout
    );
}

#[test]
fn probe_without_a_mesh_fails_within_its_time_and_says_it_shows_nothing() {
    let session = lonely_session("probe");
    let run = mate(
        &["probe", "--session", &session, "--secs", "1", "--json"],
        Duration::from_secs(30),
    );
    assert!(!run.ok, "{}", run.stdout);
    // One second of trying, the claim's 3 s query in parallel, and the process around it.
    assert!(run.wall < Duration::from_secs(15), "took {:?}", run.wall);
    let report = run.json();
    assert_eq!(report["own_state_samples"], 0);
    assert!(
        report["claim_other"]
            .as_str()
            .is_some_and(|c| c.starts_with("no reply")),
        "{report}"
    );
    let expected = "no state of robot 0 arrived within 1 s";
    assert!(run.stderr.contains(expected), "{}", run.stderr);
    assert!(
        run.stderr.contains(&format!("session '{session}'")),
        "{}",
        run.stderr
    );
}
