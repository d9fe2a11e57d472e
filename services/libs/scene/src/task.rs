//! The task part of a scene file: articulated fixtures, stages, success and failure conditions.
//!
//! `[[articulation]]` (every field in SI units, positions in the world frame):
//! - `name`, `kind = "revolute" | "planar"`, `center_m` (body centre at rest), `half_extents_m`,
//!   `mass_kg`, `friction` (0.8), `randomize_xy_m` (0, planar only).
//! - revolute (a hinged door leaf, vertical axis): `hinge_m` (a point of the hinge axis),
//!   `limits_rad = [lower, upper]` (positive = counter-clockwise seen from above),
//!   `damping_n_m_s_per_rad`, `closer_stiffness_n_m_per_rad` and `closer_max_torque_n_m` (a door
//!   closer pulling back to 0; 0 = none), `latched` (held at 0 by a latch of
//!   `latch_torque_n_m` (200) until a robot hand link touches the leaf, as pressing a handle).
//! - planar (a cart or bed on casters): four low-friction caster spheres at the corners under
//!   the box (`caster_friction`, 0.02), roll and pitch locked (a rigid frame on four wheels),
//!   `linear_damping_per_sec` (1.0, rolling resistance). Its state is published as three
//!   articulation coordinates `{name}/x`, `{name}/y` (m) and `{name}/yaw` (rad).
//!
//! A condition (`[[robot.stage]]`, `[success]`) has a `kind`:
//! - `near`: robot `role`'s base within `radius_m` (horizontal) of body `target`;
//! - `touching`: a hand link of robot `role` touches body `target`;
//! - `grasped`: robot `role` holds body `target` (grasp assist attached);
//! - `released`: nobody holds `target` and it is not moving faster than 0.2 m/s;
//! - `in_region`: the centre of `target` lies in the box `region_center_m` ±
//!   `region_half_extents_m`, in the world or, with `frame = "<planar articulation>"`, in that
//!   body's frame; `released = true` also asks that nobody holds it;
//! - `articulation_at_least`: articulation coordinate `target` (`door`, `cart/x`) ≥ `value`.
//!
//! Stages belong to roles: each `[[robot]]` declares its own list (`[[robot.stage]]`), and a
//! stage's `near`, `touching` and `grasped` conditions test that robot. Each stage has a unique
//! `name` and a `phase`, the paper's Table 2 column it marks (`approach`, `grasp`, `receive`,
//! `transport`, `place`, `push`, and the partners' `open` and `hold`). A stage is reached at the
//! first tick its condition holds, whatever other stages (its own role's included) have done:
//! stages are not sequential. Only where a condition is also true before the step it marks
//! (a bottle near the target table before it was picked) does the stage name the stages it
//! needs first, `after = ["grasp"]`; it is then reached at the first tick its condition holds
//! once those are reached. `[success]` is checked once every stage is reached and must hold for
//! `hold_secs`. `[[failure]] kind = "contact_lost"` fails the episode when, after stage
//! `after_stage`, robot `role` has touched or held `target` with no hand for `grace_secs`.
//!
//! A stage may declare where an evaluation of its skill starts (`mate eval --stage`, the
//! paper's stage-conditioned trials), as a tick of a recorded episode of the task:
//! `entry = { before_secs = 1.0 }` starts that long before the stage was reached in the
//! recording (a grasp trial begins near the object or handle), `entry = { after = "receive" }`
//! starts at the tick another stage of the same role was reached (post-grasp, post-reception).
//! Stages without `entry` (approach, reception) are evaluated only over the full horizon.

use crate::scene::Scene;
use serde::Deserialize;
use std::collections::BTreeSet;

/// What an articulated fixture is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArticulationKind {
    /// A leaf on a vertical revolute hinge (doors).
    Revolute,
    /// A box on four casters moving on the floor (carts, beds).
    Planar,
}

impl ArticulationKind {
    /// The kind as written in scene files (`revolute`, `planar`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Revolute => "revolute",
            Self::Planar => "planar",
        }
    }
}

/// An articulated fixture.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneArticulation {
    /// Unique name.
    pub name: String,
    /// Revolute hinge or planar casters.
    pub kind: ArticulationKind,
    /// Centre of the moving body at rest (m).
    pub center_m: [f64; 3],
    /// Half extents of the moving body (m).
    pub half_extents_m: [f64; 3],
    /// Mass of the moving body (kg).
    pub mass_kg: f64,
    /// Friction of the body's surfaces.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Placement randomization in x and y (m), planar only.
    #[serde(default)]
    pub randomize_xy_m: f64,
    /// A point of the hinge axis (revolute, m).
    #[serde(default)]
    pub hinge_m: Option<[f64; 3]>,
    /// Hinge limits (revolute, rad).
    #[serde(default)]
    pub limits_rad: Option<[f64; 2]>,
    /// Hinge damping (N·m·s/rad).
    #[serde(default)]
    pub damping_n_m_s_per_rad: f64,
    /// Door-closer stiffness towards angle 0 (N·m/rad).
    #[serde(default)]
    pub closer_stiffness_n_m_per_rad: f64,
    /// Door-closer torque limit (N·m).
    #[serde(default)]
    pub closer_max_torque_n_m: f64,
    /// Held closed until a robot hand touches the leaf.
    #[serde(default)]
    pub latched: bool,
    /// Torque of the latch (N·m).
    #[serde(default = "default_latch_torque")]
    pub latch_torque_n_m: f64,
    /// Caster friction coefficient (planar).
    #[serde(default = "default_caster_friction")]
    pub caster_friction: f64,
    /// Linear damping (1/s), planar: rolling resistance.
    #[serde(default = "default_linear_damping")]
    pub linear_damping_per_sec: f64,
}

fn default_friction() -> f64 {
    0.8
}
fn default_latch_torque() -> f64 {
    200.0
}
fn default_caster_friction() -> f64 {
    0.02
}
fn default_linear_damping() -> f64 {
    1.0
}

impl SceneArticulation {
    pub(crate) fn validate(&self) -> Result<(), String> {
        let finite3 = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        if !finite3(&self.center_m) || !finite3(&self.half_extents_m) {
            return Err("center_m and half_extents_m must be finite".into());
        }
        if self.half_extents_m.iter().any(|v| *v <= 0.0) {
            return Err("half_extents_m must be positive".into());
        }
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return Err("mass_kg must be positive".into());
        }
        let scalars = [
            self.friction,
            self.randomize_xy_m,
            self.damping_n_m_s_per_rad,
            self.closer_stiffness_n_m_per_rad,
            self.closer_max_torque_n_m,
            self.latch_torque_n_m,
            self.caster_friction,
            self.linear_damping_per_sec,
        ];
        if scalars.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err("friction, damping, stiffness and torque values must be >= 0".into());
        }
        match self.kind {
            ArticulationKind::Revolute => {
                let Some(hinge) = self.hinge_m else {
                    return Err("a revolute articulation needs hinge_m".into());
                };
                if !finite3(&hinge) {
                    return Err("hinge_m must be finite".into());
                }
                let Some([lo, hi]) = self.limits_rad else {
                    return Err("a revolute articulation needs limits_rad".into());
                };
                if !(lo.is_finite() && hi.is_finite() && lo <= 0.0 && 0.0 <= hi && lo < hi) {
                    return Err("limits_rad must be finite with lower <= 0 <= upper".into());
                }
            }
            ArticulationKind::Planar => {
                if self.hinge_m.is_some() || self.limits_rad.is_some() || self.latched {
                    return Err("hinge_m, limits_rad and latched are for revolute only".into());
                }
            }
        }
        Ok(())
    }
}

/// What a condition tests; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConditionKind {
    /// Base of `role` within `radius_m` of `target`.
    Near,
    /// A hand link of `role` touches `target`.
    Touching,
    /// `role` holds `target`.
    Grasped,
    /// Nobody holds `target` and it is at rest.
    Released,
    /// `target`'s centre is in a region.
    InRegion,
    /// Articulation coordinate `target` ≥ `value`.
    ArticulationAtLeast,
}

impl ConditionKind {
    /// The kind as written in scene files (`near`, `in_region`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Near => "near",
            Self::Touching => "touching",
            Self::Grasped => "grasped",
            Self::Released => "released",
            Self::InRegion => "in_region",
            Self::ArticulationAtLeast => "articulation_at_least",
        }
    }
}

/// The paper's Table 2 column a stage marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Walking up to the work site.
    Approach,
    /// Taking hold of an object or fixture.
    Grasp,
    /// Taking an object from the partner.
    Receive,
    /// Carrying an object to its target.
    Transport,
    /// Putting an object down where it belongs.
    Place,
    /// Pushing a body on casters to its place.
    Push,
    /// Opening a door (partner).
    Open,
    /// Keeping a door open (partner).
    Hold,
}

impl Phase {
    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Approach => "approach",
            Phase::Grasp => "grasp",
            Phase::Receive => "receive",
            Phase::Transport => "transport",
            Phase::Place => "place",
            Phase::Push => "push",
            Phase::Open => "open",
            Phase::Hold => "hold",
        }
    }
}

/// A stage or success condition (`[[robot.stage]]`, `[success]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Stage name (required for stages, unused for success).
    #[serde(default)]
    pub name: String,
    /// The Table 2 column a stage marks (required for stages, unused for success).
    #[serde(default)]
    pub phase: Option<Phase>,
    /// Stages that must be reached before this one counts (stages only; usually none).
    #[serde(default)]
    pub after: Vec<String>,
    /// What is tested.
    pub kind: ConditionKind,
    /// The robot role tested (near, touching, grasped).
    #[serde(default)]
    pub role: Option<String>,
    /// Body (or articulation coordinate) tested.
    pub target: String,
    /// Radius (m), `near`.
    #[serde(default)]
    pub radius_m: Option<f64>,
    /// Threshold, `articulation_at_least` (rad or m).
    #[serde(default)]
    pub value: Option<f64>,
    /// Region centre (m), `in_region`.
    #[serde(default)]
    pub region_center_m: Option<[f64; 3]>,
    /// Region half extents (m), `in_region`.
    #[serde(default)]
    pub region_half_extents_m: Option<[f64; 3]>,
    /// Planar articulation whose frame the region is in (`in_region`; default the world).
    #[serde(default)]
    pub frame: Option<String>,
    /// `in_region`: also require that nobody holds the target.
    #[serde(default)]
    pub released: bool,
    /// How long the condition must hold (s).
    #[serde(default)]
    pub hold_secs: f64,
    /// Where a stage-conditioned evaluation of this stage starts (stages only).
    #[serde(default)]
    pub entry: Option<StageEntry>,
}

/// Where a stage-conditioned trial starts, relative to a recorded episode of the task.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum StageEntry {
    /// This long before the stage itself was reached (s).
    Before {
        /// Seconds before the stage's tick.
        before_secs: f64,
    },
    /// At the tick another stage of the same role was reached.
    After {
        /// That stage's name.
        after: String,
    },
}

impl StageEntry {
    /// The recording's tick at which a trial of `stage` starts, given the ticks at which the
    /// role's stages were reached in it (`None` when the recording never reached the stage the
    /// entry needs, or reached it too early to go back `before_secs`).
    pub fn tick(
        &self,
        stage: &str,
        reached_tick: impl Fn(&str) -> Option<u64>,
        period_secs: f64,
    ) -> Option<u64> {
        match self {
            StageEntry::Before { before_secs } => {
                let back = (before_secs / period_secs).round() as u64;
                reached_tick(stage)?.checked_sub(back).filter(|&t| t > 0)
            }
            StageEntry::After { after } => reached_tick(after),
        }
    }
}

/// A stage: a named condition.
pub type Stage = Condition;
/// The success condition.
pub type Success = Condition;

/// Kinds of task-specific failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// Sustained contact lost.
    ContactLost,
}

/// A task-specific failure condition (`[[failure]]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    /// What fails.
    pub kind: FailureKind,
    /// The robot role that must keep contact.
    pub role: String,
    /// The body it must keep touching or holding.
    pub target: String,
    /// Checked only once this stage is reached.
    pub after_stage: String,
    /// Contact may be absent this long (s).
    #[serde(default = "default_grace")]
    pub grace_secs: f64,
}

fn default_grace() -> f64 {
    1.0
}

/// Every name a condition may target: bodies and articulation coordinates.
fn targets(scene: &Scene, names: &BTreeSet<&str>) -> BTreeSet<String> {
    let mut out: BTreeSet<String> = names.iter().map(|s| (*s).to_owned()).collect();
    for a in &scene.articulations {
        if a.kind == ArticulationKind::Planar {
            for axis in ["x", "y", "yaw"] {
                out.insert(format!("{}/{axis}", a.name));
            }
        }
    }
    out
}

fn check_condition(
    c: &Condition,
    what: &str,
    roles: &BTreeSet<&str>,
    all: &BTreeSet<String>,
    scene: &Scene,
) -> Result<(), String> {
    if !all.contains(&c.target) {
        return Err(format!("{what}: unknown target `{}`", c.target));
    }
    let needs_role = matches!(
        c.kind,
        ConditionKind::Near | ConditionKind::Touching | ConditionKind::Grasped
    );
    match (&c.role, needs_role) {
        (Some(role), true) if !roles.contains(role.as_str()) => {
            return Err(format!("{what}: no robot has role `{role}`"));
        }
        (None, true) => return Err(format!("{what}: kind {:?} needs a role", c.kind)),
        _ => {}
    }
    match c.kind {
        ConditionKind::Near if !c.radius_m.is_some_and(|r| r.is_finite() && r > 0.0) => {
            return Err(format!("{what}: near needs a positive radius_m"));
        }
        ConditionKind::ArticulationAtLeast if !c.value.is_some_and(f64::is_finite) => {
            return Err(format!(
                "{what}: articulation_at_least needs a finite value"
            ));
        }
        ConditionKind::InRegion => {
            let ok = |v: Option<[f64; 3]>| v.is_some_and(|v| v.iter().all(|x| x.is_finite()));
            if !ok(c.region_center_m) || !ok(c.region_half_extents_m) {
                return Err(format!(
                    "{what}: in_region needs region_center_m and region_half_extents_m"
                ));
            }
            if let Some(frame) = &c.frame
                && !scene
                    .articulations
                    .iter()
                    .any(|a| &a.name == frame && a.kind == ArticulationKind::Planar)
            {
                return Err(format!(
                    "{what}: frame `{frame}` is not a planar articulation"
                ));
            }
        }
        _ => {}
    }
    if !(c.hold_secs.is_finite() && c.hold_secs >= 0.0) {
        return Err(format!("{what}: hold_secs must be >= 0"));
    }
    Ok(())
}

/// A stage's `entry`: a positive `before_secs` of at most a minute, or `after` another stage of
/// the same role.
fn check_entry(s: &Stage, stages: &[Stage]) -> Result<(), String> {
    match &s.entry {
        None => Ok(()),
        Some(StageEntry::Before { before_secs }) => {
            if before_secs.is_finite() && *before_secs > 0.0 && *before_secs <= 60.0 {
                Ok(())
            } else {
                Err(format!(
                    "stage `{}`: entry before_secs must be in (0, 60]",
                    s.name
                ))
            }
        }
        Some(StageEntry::After { after }) => {
            let same_role = stages
                .iter()
                .any(|o| &o.name == after && o.name != s.name && o.role == s.role);
            if same_role {
                Ok(())
            } else {
                Err(format!(
                    "stage `{}`: entry after `{after}` must name another stage of the same role",
                    s.name
                ))
            }
        }
    }
}

/// Checks stages, success and failures against the scene's roles and bodies.
pub(crate) fn validate_task(scene: &Scene, names: &BTreeSet<&str>) -> Result<(), String> {
    let roles: BTreeSet<&str> = scene.robots.iter().map(|r| r.role.as_str()).collect();
    let all = targets(scene, names);
    let mut stage_names = BTreeSet::new();
    for s in &scene.stages {
        if s.name.is_empty() {
            return Err("every [[stage]] needs a name".into());
        }
        if !stage_names.insert(s.name.as_str()) {
            return Err(format!("duplicate stage `{}`", s.name));
        }
        if s.phase.is_none() {
            return Err(format!("stage `{}` needs a phase", s.name));
        }
        check_condition(s, &format!("stage `{}`", s.name), &roles, &all, scene)?;
    }
    for s in &scene.stages {
        check_entry(s, &scene.stages)?;
        for a in &s.after {
            if a == &s.name || !stage_names.contains(a.as_str()) {
                return Err(format!(
                    "stage `{}`: after names unknown stage `{a}`",
                    s.name
                ));
            }
        }
    }
    if let Some(s) = &scene.success {
        if s.phase.is_some() || !s.after.is_empty() || s.entry.is_some() {
            return Err("success: phase, after and entry are for stages".into());
        }
        check_condition(s, "success", &roles, &all, scene)?;
    }
    for f in &scene.failures {
        if !roles.contains(f.role.as_str()) {
            return Err(format!("failure: no robot has role `{}`", f.role));
        }
        if !all.contains(&f.target) {
            return Err(format!("failure: unknown target `{}`", f.target));
        }
        if !stage_names.contains(f.after_stage.as_str()) {
            return Err(format!("failure: unknown stage `{}`", f.after_stage));
        }
        if !(f.grace_secs.is_finite() && f.grace_secs >= 0.0) {
            return Err("failure: grace_secs must be >= 0".into());
        }
    }
    Ok(())
}
