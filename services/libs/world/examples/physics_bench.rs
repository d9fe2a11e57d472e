//! Physics tick benchmark, every figure a same-run ratio: in one process, `--rounds` interleaved
//! rounds (default 3) of, for every task scene, `open-floor` and `bench-8`:
//!
//! - the old world: the capsule/servo support model the open floors ran before (`ServoWorld`);
//! - the articulated G1 world every scene runs now (`ArticulatedWorld`);
//! - MuJoCo on the same robot file (`bench/mujoco_tick.py`, written to URDF by `mate-urdf`),
//!   whole body on a soft pelvis support, and its reduced content (legs and waist welded, arms
//!   free: what rapier's world simulated before the gait), 10 × 2 ms substeps per tick. Only when
//!   `python3 -c 'import mujoco'` works (`MATE_PYTHON` picks the interpreter); otherwise the
//!   MuJoCo columns say SKIPPED.
//!
//! Printed: medians over the rounds of each run's median tick (ms), × real time, and the ratios
//! rapier ÷ MuJoCo and articulated ÷ old.
//!
//! `cargo run --release -p mate-world --example physics_bench [ticks] [--rounds N] [--only SCENE]`

use mate_world::bench::{ARTICULATED_SUBSTEPS, BenchWorld, bench_world, median};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What MuJoCo is given of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Content {
    Whole,
    Reduced,
}

impl Content {
    fn arg(self) -> &'static str {
        match self {
            Self::Whole => "whole",
            Self::Reduced => "reduced",
        }
    }
}

/// One measured tick median (ms) of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Column {
    Rapier(BenchWorld),
    Mujoco(Content),
}

/// The MuJoCo side: the interpreter, the script and the files it reads.
struct Mujoco {
    python: String,
    script: PathBuf,
    urdf: PathBuf,
    robot_file: PathBuf,
    dir: PathBuf,
}

impl Mujoco {
    /// Writes the G1's URDF and robot file where the script reads them; `None` when MuJoCo is
    /// not importable.
    fn prepare(dir: &Path) -> Result<Option<Self>, Box<dyn std::error::Error>> {
        let python = std::env::var("MATE_PYTHON").unwrap_or_else(|_| "python3".to_owned());
        let importable = Command::new(&python)
            .args(["-c", "import mujoco"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !importable {
            return Ok(None);
        }
        std::fs::create_dir_all(dir)?;
        let (_, text) = mate_scene::read_scene_file("robots/g1.toml")?;
        let model = mate_kinematics::RobotModel::from_toml_str(&text)?;
        let urdf = dir.join("g1.urdf");
        std::fs::write(&urdf, mate_urdf::to_urdf(&model))?;
        let robot_file = dir.join("g1.toml");
        std::fs::write(&robot_file, text)?;
        Ok(Some(Self {
            python,
            script: Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/mujoco_tick.py"),
            urdf,
            robot_file,
            dir: dir.to_owned(),
        }))
    }

    /// The median tick (ms) of `ticks` ticks of `scene` with `content`.
    fn tick_ms(
        &self,
        scene: &str,
        content: Content,
        ticks: usize,
    ) -> Result<f64, Box<dyn std::error::Error>> {
        let (_, text) = mate_scene::read_scene_file(&format!("{scene}.toml"))?;
        let scene_path = self.dir.join(format!("{scene}.toml"));
        std::fs::write(&scene_path, text)?;
        let out = Command::new(&self.python)
            .arg(&self.script)
            .arg("--urdf")
            .arg(&self.urdf)
            .arg("--robot-file")
            .arg(&self.robot_file)
            .arg("--scene")
            .arg(&scene_path)
            .args(["--content", content.arg(), "--ticks", &ticks.to_string()])
            .output()?;
        if !out.status.success() {
            return Err(format!(
                "mujoco_tick.py {scene} {}: {}",
                content.arg(),
                String::from_utf8_lossy(&out.stderr)
            )
            .into());
        }
        let report: serde_json::Value = serde_json::from_slice(&out.stdout)?;
        report["tick_ms"]
            .as_f64()
            .ok_or_else(|| format!("mujoco_tick.py printed no tick_ms: {report}").into())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut ticks, mut rounds, mut only) = (300usize, 3usize, None::<String>);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rounds" => rounds = args.next().and_then(|v| v.parse().ok()).unwrap_or(rounds),
            "--only" => only = args.next(),
            n => ticks = n.parse().map_err(|_| format!("not a tick count: {n}"))?,
        }
    }
    // Every task scene (a success condition), then the two open floors.
    let mut names: Vec<String> = mate_scene::scene_names()
        .into_iter()
        .filter(|t| mate_scene::load_scene(t).is_ok_and(|s| s.success.is_some()))
        .collect();
    names.extend(["open-floor".to_owned(), "bench-8".to_owned()]);
    names.retain(|n| only.as_ref().is_none_or(|o| o == n));
    let scenes = names
        .iter()
        .map(|n| mate_scene::load_scene(n))
        .collect::<Result<Vec<_>, _>>()?;
    let dir = std::env::temp_dir().join(format!("mate-physics-bench-{}", std::process::id()));
    let mujoco = Mujoco::prepare(&dir)?;
    let mut columns = vec![
        Column::Rapier(BenchWorld::Servo),
        Column::Rapier(BenchWorld::Articulated),
    ];
    if mujoco.is_some() {
        columns.extend([
            Column::Mujoco(Content::Whole),
            Column::Mujoco(Content::Reduced),
        ]);
    }
    let mut runs: BTreeMap<(usize, Column), Vec<f64>> = BTreeMap::new();
    let mut splits: BTreeMap<usize, Vec<[f64; 3]>> = BTreeMap::new();
    let mut ended: BTreeMap<(usize, &'static str), (usize, String)> = BTreeMap::new();
    for round in 0..rounds {
        eprintln!("round {}/{rounds}", round + 1);
        for (i, scene) in scenes.iter().enumerate() {
            for &column in &columns {
                let ms = match (column, &mujoco) {
                    (Column::Rapier(world), _) => {
                        let row = bench_world(world, scene, ticks)?;
                        if let Some(e) = row.ended.clone() {
                            ended.entry((i, world.name())).or_insert(e);
                        }
                        if let (Some(step), Some(book)) = (row.step_ms, row.bookkeeping_ms) {
                            splits
                                .entry(i)
                                .or_default()
                                .push([step, book, row.state_ms]);
                        }
                        row.tick_ms
                    }
                    (Column::Mujoco(content), Some(m)) => {
                        m.tick_ms(&scene.scene.name, content, ticks)?
                    }
                    (Column::Mujoco(_), None) => continue,
                };
                runs.entry((i, column)).or_default().push(ms);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let med = |i: usize, c: Column| runs.get(&(i, c)).map(|v| median(v.clone()));
    println!(
        "physics tick, 50 Hz: median over {rounds} interleaved rounds of each run's median of {ticks} ticks (ms)"
    );
    println!(
        "rapier: servo = old capsule world (4 x 5 ms); articulated = G1 ({ARTICULATED_SUBSTEPS} substeps); \
         MuJoCo {}: whole body / reduced (legs welded), 10 x 2 ms",
        if mujoco.is_some() {
            "(bench/mujoco_tick.py)"
        } else {
            "SKIPPED (python3 -c 'import mujoco' fails)"
        }
    );
    println!(
        "{:<22} {:>3} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6} {:>6} {:>7} {:>7} {:>7} {:>5}",
        "scene",
        "n",
        "servo",
        "artic",
        "mj-whl",
        "mj-red",
        "step",
        "book",
        "state",
        "x rt",
        "a/mjw",
        "a/mjr",
        "a/old"
    );
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
        _ => "-".to_owned(),
    };
    let ms = |v: Option<f64>| v.map_or_else(|| "SKIPPED".to_owned(), |v| format!("{v:.3}"));
    for (i, scene) in scenes.iter().enumerate() {
        let servo = med(i, Column::Rapier(BenchWorld::Servo));
        let artic = med(i, Column::Rapier(BenchWorld::Articulated));
        let whole = med(i, Column::Mujoco(Content::Whole));
        let reduced = med(i, Column::Mujoco(Content::Reduced));
        let split = |k: usize| {
            splits
                .get(&i)
                .map(|s| median(s.iter().map(|x| x[k]).collect()))
                .map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"))
        };
        println!(
            "{:<22} {:>3} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6} {:>6} {:>7} {:>7} {:>7} {:>5}",
            scene.scene.name,
            scene.robots.len(),
            ms(servo),
            ms(artic),
            ms(whole),
            ms(reduced),
            split(0),
            split(1),
            split(2),
            artic.map_or_else(
                || "-".to_owned(),
                |a| format!("{:.1}", 1e3 * mate_proto::DEFAULT_PERIOD_SECS / a.max(1e-9))
            ),
            ratio(artic, whole),
            ratio(artic, reduced),
            ratio(artic, servo),
        );
    }
    for ((i, world), (tick, reason)) in &ended {
        println!(
            "note: {} in {world} ended at tick {tick}: {reason}",
            scenes[*i].scene.name
        );
    }
    println!(
        "x rt = the articulated world's real-time factor; a/mjw, a/mjr = articulated / MuJoCo whole, reduced; \
         a/old = articulated / servo"
    );
    Ok(())
}
