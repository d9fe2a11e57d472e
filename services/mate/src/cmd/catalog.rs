//! What the platform knows about before any episode: `mate tasks` (the scenes, their roles and
//! instructions) and `mate robot urdf` (a robot file as URDF, `mate-urdf`).

use anyhow::Context as _;
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// `mate tasks`.
#[derive(Args)]
pub struct Tasks {
    /// Print JSON (one object per task: name, description, duration, robots with role and
    /// instruction) instead of text.
    #[arg(long)]
    json: bool,
}

impl Tasks {
    pub fn run(self) -> anyhow::Result<()> {
        let names = mate_scene::scene_names();
        anyhow::ensure!(
            !names.is_empty(),
            "no scene files in {} (set MATE_SCENES to a folder of scene files)",
            mate_scene::scene_dir().display()
        );
        let mut listed = Vec::new();
        for name in &names {
            let scene = mate_scene::load_scene(name).with_context(|| format!("task {name}"))?;
            if self.json {
                let robots: Vec<_> = scene
                    .robots
                    .iter()
                    .enumerate()
                    .map(|(i, r)| {
                        serde_json::json!({
                            "robot": i,
                            "role": r.role,
                            "instruction": r.instruction,
                        })
                    })
                    .collect();
                listed.push(serde_json::json!({
                    "name": scene.scene.name,
                    "description": scene.scene.description,
                    "duration_secs": scene.scene.duration_secs,
                    "robots": robots,
                }));
            } else {
                println!("{}", scene.describe());
                for (i, r) in scene.robots.iter().enumerate() {
                    println!("  instruction {i} ({}): {}", r.role, r.instruction);
                }
            }
        }
        if self.json {
            println!("{}", serde_json::to_string_pretty(&listed)?);
        }
        Ok(())
    }
}

/// `mate robot`.
#[derive(Args)]
pub struct Robot {
    #[command(subcommand)]
    what: RobotCommand,
}

#[derive(Subcommand)]
enum RobotCommand {
    /// Write a robot file as URDF (capsules as a cylinder and two spheres; fixed frames as
    /// massless links), for rerun, Foxglove, MuJoCo and ROS tools.
    Urdf {
        /// The robot file (e.g. sim-scenes/robots/g1.toml).
        file: PathBuf,
        /// Write here instead of standard output.
        #[arg(short, long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// Print JSON (the file written, its robot, links, joints and size) instead of
        /// nothing; needs --out, since the URDF itself is what standard output carries without.
        #[arg(long, requires = "out")]
        json: bool,
    },
}

/// What `mate robot urdf --out FILE --json` prints, counted in the URDF written.
#[derive(serde::Serialize)]
struct UrdfJson<'a> {
    out: &'a std::path::Path,
    robot: &'a str,
    links: usize,
    joints: usize,
    bytes: usize,
}

impl Robot {
    pub fn run(self) -> anyhow::Result<()> {
        match self.what {
            RobotCommand::Urdf { file, out, json } => {
                let model = mate_kinematics::RobotModel::load(&file)
                    .with_context(|| format!("robot file {}", file.display()))?;
                let urdf = mate_urdf::to_urdf(&model);
                let Some(path) = out else {
                    print!("{urdf}");
                    return Ok(());
                };
                std::fs::write(&path, &urdf)
                    .with_context(|| format!("writing {}", path.display()))?;
                if json {
                    let shown = UrdfJson {
                        out: &path,
                        robot: model.name(),
                        links: urdf.matches("<link ").count(),
                        joints: urdf.matches("<joint ").count(),
                        bytes: urdf.len(),
                    };
                    println!("{}", serde_json::to_string_pretty(&shown)?);
                }
                Ok(())
            }
        }
    }
}
