//! Scene files: one TOML file per task under `sim-scenes/`.
//!
//! ```toml
//! [scene]
//! name = "open-floor"          # must equal the file stem
//! description = "..."
//! duration_secs = 20.0         # episode timeout
//! base_support = "balancing"   # how the robots stand: "balancing" (default) or "level"
//!
//! [[static]]                   # fixed geometry (axis-aligned boxes)
//! name = "table"
//! center_m = [1.0, 0.0, 0.375]
//! half_extents_m = [0.4, 0.6, 0.375]
//!
//! [[object]]                   # free rigid objects
//! name = "crate"
//! half_extents_m = [0.15, 0.15, 0.15]
//! mass_kg = 2.0
//! position_m = [1.5, 0.5, 0.15]
//! randomize_xy_m = 0.10        # uniform offset in x and y, seeded per episode
//!
//! drop_below_m = 0.5           # optional: centre below this height (not grasped) = dropped
//!
//! [[robot]]                    # one per humanoid, in robot-index order
//! role = "partner"             # "partner" / "focal" in the task scenes (paper's role table)
//! spawn_m = [0.0, 0.5]
//! spawn_yaw_rad = 0.0
//!
//! [[robot.stage]]              # this role's own stages (task scenes); see task::Condition
//! name = "approach"
//! phase = "approach"           # the paper's Table 2 column it marks
//! kind = "near"                # tested on this robot
//! target = "bottle"
//! radius_m = 0.8
//! ```
//! Task scenes add articulated fixtures, stages, the success condition and failure conditions;
//! their tables are documented in [`crate::task`]:
//! ```toml
//! [[articulation]]             # kind = "revolute" (hinged door) or "planar" (body on casters)
//! name = "door"
//! kind = "revolute"
//! hinge_m = [2.0, 0.75, 0.0]   # a point of the vertical hinge axis
//! center_m = [2.0, 0.0, 1.0]   # leaf centre when closed (angle 0)
//! half_extents_m = [0.03, 0.75, 1.0]
//! mass_kg = 15.0
//! limits_rad = [0.0, 1.9]      # positive = the opening direction, counter-clockwise from above
//! damping_n_m_s_per_rad = 2.0
//! closer_stiffness_n_m_per_rad = 4.0   # a door closer pulling back to 0
//! closer_max_torque_n_m = 6.0
//! latched = true               # held closed until a robot hand touches the leaf
//!
//! [success]                    # after every stage: this condition held for hold_secs
//! kind = "in_region"
//! target = "bottle"
//! region_center_m = [3.0, 0.0, 0.9]
//! region_half_extents_m = [0.3, 0.3, 0.2]
//! released = true
//! hold_secs = 0.5
//!
//! [[failure]]                  # besides timeout, falls and drops, which every scene has
//! kind = "contact_lost"
//! role = "focal"
//! target = "bed"
//! after_stage = "grip"
//! grace_secs = 1.0
//! ```
//! Validation refuses unknown keys, non-finite or non-positive sizes and masses, duplicate names,
//! scenes without robots, conditions naming unknown roles, bodies or stages, each with the
//! offending entry named.

use crate::source::scene_dir;
use crate::task::{Failure, SceneArticulation, Stage, Success};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Why a scene does not load.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file cannot be read.
    #[error("cannot read scene {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML does not match the format.
    #[error("cannot parse scene {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (line and column included).
        #[source]
        source: Box<toml::de::Error>,
    },
    /// The content is inconsistent.
    #[error("invalid scene {path}: {problem}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the entry.
        problem: String,
    },
}

/// The `[scene]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneHeader {
    /// Task name; equals the file stem.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Episode timeout (s).
    pub duration_secs: f64,
    /// How the robots' bases are supported (mate-world's `SupportModel`).
    #[serde(default)]
    pub base_support: BaseSupport,
}

/// How a scene's robots stand: on a balancing support that feels its loads, leans and can fall,
/// or on a level one held by a virtual wrench.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BaseSupport {
    /// The base feels its loads, leans within what its feet hold and can fall.
    #[default]
    Balancing,
    /// The base is held level by a virtual wrench and cannot fall.
    Level,
}

/// A fixed axis-aligned box.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneStatic {
    /// Unique name.
    pub name: String,
    /// Box centre in the world (m).
    pub center_m: [f64; 3],
    /// Half extents (m).
    pub half_extents_m: [f64; 3],
}

/// A free box-shaped object.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Unique name.
    pub name: String,
    /// Half extents (m).
    pub half_extents_m: [f64; 3],
    /// Mass (kg).
    pub mass_kg: f64,
    /// Initial centre in the world (m).
    pub position_m: [f64; 3],
    /// Uniform placement randomization in x and y (m), seeded per episode.
    #[serde(default)]
    pub randomize_xy_m: f64,
    /// Coulomb friction coefficient.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Dropped when its centre falls below this height (m) while nobody holds it.
    #[serde(default)]
    pub drop_below_m: Option<f64>,
}

fn default_friction() -> f64 {
    0.8
}

/// A robot spawn and its task role.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRobot {
    /// Task role ("partner", "focal", ...).
    pub role: String,
    /// Spawn position on the floor (m).
    pub spawn_m: [f64; 2],
    /// Spawn heading (rad).
    #[serde(default)]
    pub spawn_yaw_rad: f64,
    /// The natural-language instruction of this robot's role, as a policy is given it (the
    /// task column of a training export); empty when the scene gives none.
    #[serde(default)]
    pub instruction: String,
    /// This role's own stage list (`[[robot.stage]]`), in file order; see [`crate::task`].
    #[serde(default, rename = "stage")]
    pub stages: Vec<Stage>,
}

/// A validated scene.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Header.
    pub scene: SceneHeader,
    /// Fixed geometry.
    #[serde(default, rename = "static")]
    pub statics: Vec<SceneStatic>,
    /// Free objects.
    #[serde(default, rename = "object")]
    pub objects: Vec<SceneObject>,
    /// Robots, in robot-index order.
    #[serde(rename = "robot")]
    pub robots: Vec<SceneRobot>,
    /// Articulated fixtures (hinged doors, bodies on casters).
    #[serde(default, rename = "articulation")]
    pub articulations: Vec<SceneArticulation>,
    /// Every role's stages, robot by robot in robot-index order, each role's in its file order,
    /// each with `role` set to the role it belongs to: a stage's index (1-based, as in
    /// `StageReached.stage`) is its position here plus one. Built from the robots'
    /// `[[robot.stage]]` lists; a top-level `[[stage]]` is refused.
    #[serde(skip)]
    pub stages: Vec<Stage>,
    /// The success condition (checked once every stage is reached).
    #[serde(default)]
    pub success: Option<Success>,
    /// Task-specific failure conditions.
    #[serde(default, rename = "failure")]
    pub failures: Vec<Failure>,
    /// The file's text, for manifests and attachments.
    #[serde(skip)]
    pub source_toml: String,
}

impl Scene {
    /// Parses and validates a scene's text; `path` is used in messages and to check the name.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|source| SceneError::Parse {
            path: path.to_owned(),
            source: Box::new(source),
        })?;
        scene.source_toml = text.to_owned();
        scene.collect_stages(path)?;
        scene.validate(path)?;
        Ok(scene)
    }

    /// Fills [`Scene::stages`] from the robots' lists: each stage belongs to its robot's role
    /// (a `role` written in `[[robot.stage]]` must be that role), and a role with stages is held
    /// by one robot only.
    fn collect_stages(&mut self, path: &Path) -> Result<(), SceneError> {
        let invalid = |problem: String| SceneError::Invalid {
            path: path.to_owned(),
            problem,
        };
        self.stages.clear();
        for (i, robot) in self.robots.iter().enumerate() {
            if robot.stages.is_empty() {
                continue;
            }
            if self.robots.iter().filter(|r| r.role == robot.role).count() > 1 {
                return Err(invalid(format!(
                    "robot {i}: role `{}` has stages but is held by more than one robot",
                    robot.role
                )));
            }
            for stage in &robot.stages {
                if stage.role.as_ref().is_some_and(|r| r != &robot.role) {
                    return Err(invalid(format!(
                        "stage `{}` of role `{}` names another role",
                        stage.name, robot.role
                    )));
                }
                let mut stage = stage.clone();
                stage.role = Some(robot.role.clone());
                self.stages.push(stage);
            }
        }
        Ok(())
    }

    fn validate(&self, path: &Path) -> Result<(), SceneError> {
        let invalid = |problem: String| SceneError::Invalid {
            path: path.to_owned(),
            problem,
        };
        if let Some(stem) = path.file_stem().and_then(|s| s.to_str())
            && stem != self.scene.name
        {
            return Err(invalid(format!(
                "scene name `{}` differs from the file name `{stem}`",
                self.scene.name
            )));
        }
        if mate_keyspace_safe(&self.scene.name).is_err() {
            return Err(invalid(format!(
                "scene name `{}` must be 1-64 characters of [A-Za-z0-9_.-]",
                self.scene.name
            )));
        }
        if !(self.scene.duration_secs.is_finite() && self.scene.duration_secs > 0.0) {
            return Err(invalid("duration_secs must be positive".into()));
        }
        if self.robots.is_empty() {
            return Err(invalid("a scene needs at least one [[robot]]".into()));
        }
        let mut names = std::collections::BTreeSet::new();
        for s in &self.statics {
            check_vec(&s.center_m, false)
                .map_err(|p| invalid(format!("static `{}`: center_m {p}", s.name)))?;
            check_vec(&s.half_extents_m, true)
                .map_err(|p| invalid(format!("static `{}`: half_extents_m {p}", s.name)))?;
            if !names.insert(s.name.as_str()) {
                return Err(invalid(format!("duplicate name `{}`", s.name)));
            }
        }
        for o in &self.objects {
            check_vec(&o.position_m, false)
                .map_err(|p| invalid(format!("object `{}`: position_m {p}", o.name)))?;
            check_vec(&o.half_extents_m, true)
                .map_err(|p| invalid(format!("object `{}`: half_extents_m {p}", o.name)))?;
            if !(o.mass_kg.is_finite() && o.mass_kg > 0.0) {
                return Err(invalid(format!(
                    "object `{}`: mass_kg must be positive",
                    o.name
                )));
            }
            if !(o.randomize_xy_m.is_finite()
                && o.randomize_xy_m >= 0.0
                && o.friction.is_finite()
                && o.friction >= 0.0)
            {
                return Err(invalid(format!(
                    "object `{}`: randomize_xy_m and friction must be >= 0",
                    o.name
                )));
            }
            if o.drop_below_m.is_some_and(|v| !v.is_finite()) {
                return Err(invalid(format!(
                    "object `{}`: drop_below_m must be finite",
                    o.name
                )));
            }
            if !names.insert(o.name.as_str()) {
                return Err(invalid(format!("duplicate name `{}`", o.name)));
            }
        }
        for a in &self.articulations {
            a.validate()
                .map_err(|p| invalid(format!("articulation `{}`: {p}", a.name)))?;
            if !names.insert(a.name.as_str()) {
                return Err(invalid(format!("duplicate name `{}`", a.name)));
            }
        }
        crate::task::validate_task(self, &names).map_err(invalid)?;
        for (i, r) in self.robots.iter().enumerate() {
            if r.spawn_m
                .iter()
                .chain([&r.spawn_yaw_rad])
                .any(|v| !v.is_finite())
            {
                return Err(invalid(format!("robot {i}: spawn values must be finite")));
            }
        }
        Ok(())
    }

    /// The robots' roles, in robot order.
    pub fn roles(&self) -> Vec<String> {
        self.robots.iter().map(|r| r.role.clone()).collect()
    }
}

fn mate_keyspace_safe(name: &str) -> Result<(), ()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if ok { Ok(()) } else { Err(()) }
}

fn check_vec(v: &[f64; 3], positive: bool) -> Result<(), &'static str> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err("must be finite");
    }
    if positive && v.iter().any(|x| *x <= 0.0) {
        return Err("must be positive");
    }
    Ok(())
}

/// The task names of every scene file (file stems, sorted): those of [`scene_dir`] if it exists,
/// else the embedded ones ([`crate::source`]).
pub fn scene_names() -> Vec<String> {
    crate::source::list_scene_files("")
        .iter()
        .filter_map(|n| n.strip_suffix(".toml").map(str::to_owned))
        .collect()
}

/// Loads the scene of task `task` (a scene file stem: from [`scene_dir`], else embedded) or a
/// path to a `.toml` file.
pub fn load_scene(task: &str) -> Result<Scene, SceneError> {
    let read = if task.ends_with(".toml") {
        let path = PathBuf::from(task);
        std::fs::read_to_string(&path).map(|text| (path, text))
    } else {
        crate::source::read_scene_file(&format!("{task}.toml"))
    };
    let (path, text) = read.map_err(|source| SceneError::Read {
        path: if task.ends_with(".toml") {
            PathBuf::from(task)
        } else {
            scene_dir().join(format!("{task}.toml"))
        },
        source,
    })?;
    Scene::from_toml_str(&text, &path)
}

/// SHA-256 (hex) of the scene file's bytes, as recorded in manifests.
pub fn scene_sha256(scene: &Scene) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(scene.source_toml.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::StageEntry;

    #[test]
    fn every_scene_file_loads() {
        let mut count = 0;
        for entry in std::fs::read_dir(scene_dir()).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let text = std::fs::read_to_string(&path).unwrap();
                Scene::from_toml_str(&text, &path)
                    .unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
                count += 1;
            }
        }
        assert!(count >= 1);
    }

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::from_toml_str(text, Path::new("t.toml"))
    }

    const MINIMAL: &str = "[scene]\nname = \"t\"\ndescription = \"d\"\nduration_secs = 1.0\n[[robot]]\nrole = \"a\"\nspawn_m = [0.0, 0.0]\n";

    #[test]
    fn minimal_scene_parses() {
        assert_eq!(parse(MINIMAL).unwrap().robots.len(), 1);
    }

    #[test]
    fn errors_name_the_problem() {
        let err = parse(&MINIMAL.replace("role", "rolle")).unwrap_err();
        assert!(matches!(err, SceneError::Parse { .. }), "{err}");
        let bad_mass = format!(
            "{MINIMAL}[[object]]\nname = \"o\"\nhalf_extents_m = [0.1, 0.1, 0.1]\nmass_kg = -1.0\nposition_m = [0.0, 0.0, 0.1]\n"
        );
        let err = parse(&bad_mass).unwrap_err().to_string();
        assert!(err.contains("object `o`: mass_kg"), "{err}");
        let err = parse(&MINIMAL.replace("name = \"t\"", "name = \"other\""))
            .unwrap_err()
            .to_string();
        assert!(err.contains("differs from the file name"), "{err}");
        let dup = format!(
            "{MINIMAL}[[static]]\nname = \"x\"\ncenter_m = [0.0,0.0,0.0]\nhalf_extents_m = [1.0,1.0,1.0]\n[[static]]\nname = \"x\"\ncenter_m = [0.0,0.0,0.0]\nhalf_extents_m = [1.0,1.0,1.0]\n"
        );
        assert!(
            parse(&dup)
                .unwrap_err()
                .to_string()
                .contains("duplicate name `x`")
        );
        let nan = MINIMAL.replace("[0.0, 0.0]", "[nan, 0.0]");
        assert!(parse(&nan).unwrap_err().to_string().contains("finite"));
    }

    #[test]
    fn stage_entries_parse_resolve_and_are_checked() {
        let with = |entry: &str| {
            format!(
                "{MINIMAL}[[object]]\nname = \"o\"\nhalf_extents_m = [0.1, 0.1, 0.1]\nmass_kg = 1.0\nposition_m = [0.0, 0.0, 0.1]\n\
                 [[robot.stage]]\nname = \"grip\"\nphase = \"grasp\"\nkind = \"grasped\"\ntarget = \"o\"\nentry = {{ before_secs = 1.0 }}\n\
                 [[robot.stage]]\nname = \"carry\"\nphase = \"transport\"\nkind = \"near\"\ntarget = \"o\"\nradius_m = 1.0\nentry = {entry}\n"
            )
        };
        let scene = parse(&with("{ after = \"grip\" }")).expect("valid entries");
        let ticks = |name: &str| match name {
            "grip" => Some(120),
            _ => None,
        };
        let grip = scene.stages[0].entry.as_ref().expect("grip entry");
        assert_eq!(grip, &StageEntry::Before { before_secs: 1.0 });
        assert_eq!(grip.tick("grip", ticks, 0.02), Some(70));
        // A stage reached before the entry could go back that far has no entry tick.
        assert_eq!(grip.tick("grip", |_| Some(30), 0.02), None);
        let carry = scene.stages[1].entry.as_ref().expect("carry entry");
        assert_eq!(carry.tick("carry", ticks, 0.02), Some(120));
        assert_eq!(carry.tick("carry", |_| None, 0.02), None);
        for (bad, problem) in [
            ("{ after = \"carry\" }", "same role"),
            ("{ after = \"nowhere\" }", "same role"),
            ("{ before_secs = -1.0 }", "before_secs"),
            ("{ before_secs = 1e9 }", "before_secs"),
        ] {
            let err = parse(&with(bad)).unwrap_err().to_string();
            assert!(err.contains(problem), "{bad}: {err}");
        }
        let err = parse(&with("{ later = 1 }")).unwrap_err();
        assert!(matches!(err, SceneError::Parse { .. }), "{err}");
    }
}
