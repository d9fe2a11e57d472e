//! A walking gait for the G1 legs: a phase clock, Raibert-style foot placement from the commanded
//! planar velocity and yaw rate, swing trajectories with a clearance bump, and a Newton leg IK
//! from a sole pose in the pelvis frame to the six leg joints.
//!
//! This is the lower body of a whole-body controller in the way SONIC / GR00T's is: the operator
//! (or policy) commands a base twist, and the robot's own controller turns it into stepping legs.
//! It is pure and deterministic (f64 arithmetic only, no physics engine, no clock): the same base
//! poses and commands give the same joints, bit for bit.
//!
//! # Phase clock
//! One stride of [`GaitConfig::stride_secs`] is one step of each foot. With a stance fraction β
//! (≥ 0.5), each half stride starts with a double-support interval of `β − 0.5` strides, then one
//! foot swings for `1 − β` strides: `[0, d)` both feet down, `[d, ½)` the leading foot swings,
//! `[½, ½ + d)` both down, `[½ + d, 1)` the other foot swings. A walk starts from standing
//! (both feet down) with a shortened first step (see [`WALK_START_PHASE`]) and ends in double
//! support: the gait stops once both feet have been put down with an idle command (placed under
//! the hips), so starting and stopping never drag a foot.
//!
//! # Feet
//! A stance foot is held where it was put down, in the world frame: every tick the leg IK runs
//! from the base's actual pose, so the foot does not slide however the base moves (within reach).
//! A swinging foot goes from its lift-off pose to the touchdown target along a smoothstep in the
//! plane with a `sin²` clearance bump of [`GaitConfig::step_height_m`], flat (sole level) and
//! turning with the base. The touchdown target is Raibert's: the base pose predicted at touchdown
//! from the commanded twist, advanced half a stance, composed with the foot's standing offset.
//! So at mid-stance the foot is under its hip. Targets are clamped to a reach box around the
//! standing offset.
//!
//! # Height
//! The gait walks at the commanded pelvis height. At the G1's standing height the knee is bent
//! 0.3 rad and a level sole reaches about ±0.1 m from under its hip, so the stride is short and
//! quick (0.8 s, 55 % stance): a 0.4 m/s stance covers ±0.09 m. Faster walks run out of reach
//! and their stance feet slide (0.5 m/s: 6.5 mm; 0.6 m/s: 1 cm, with a base moving exactly as
//! commanded). A walking crouch for more reach was tried and left out: the base's descent moved
//! the arms' kinematic mounts without a velocity their multibodies see, and the arms diverged
//! against the scenes' fixtures (decision 0037).
//!
//! # Standing
//! With an idle command the feet stay planted and the legs are the IK of the planted feet from
//! the base pose; a base that has not moved since the feet were put down at the standing posture
//! gives the standing posture exactly (the IK returns its start when it already meets the
//! target). A standing foot pushed further than [`GaitConfig::restep_offset_m`] from under its
//! hip is re-placed with one stop cycle of steps.
//!
//! Frames: the world is z up; the base frame is the pelvis (x forward, y left, z up); sole poses
//! are `world_from_sole` / `base_from_sole` of the model's `left_sole` / `right_sole` frames.

use crate::layout::{LEFT_LEG, RIGHT_LEG};
use crate::model::{FrameId, RobotModel};
use nalgebra::{Isometry3, Matrix6, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use std::f64::consts::PI;

/// Joints per leg (hip pitch, roll, yaw, knee, ankle pitch, roll).
pub const LEG_JOINTS: usize = 6;

/// Newton iterations of the leg IK at most.
const IK_MAX_ITERATIONS: usize = 30;
/// The IK stops when the sole is this close to its target (m, and rad for the orientation).
const IK_TOLERANCE: f64 = 1e-9;
/// Levenberg damping of the IK (squared), so that a straight knee (a singular leg) stays finite.
const IK_DAMPING_SQ: f64 = 1e-8;
/// The stride phase a walk starts at: the leading foot lifts at once and the trailing foot, which
/// stays down while the base goes from a standstill to full speed, is down for 0.38 strides, not
/// 0.6 (its foot would run out of reach: measured 10 cm of slide at 0.4 m/s). The first step
/// is half a step, and its swing that much shorter.
const WALK_START_PHASE: f64 = 0.22;
/// Largest joint change of one Newton iteration (rad): a far target is approached in steps.
const IK_MAX_STEP_RAD: f64 = 0.3;
/// The knee index in a leg chain, and the least bend the IK gives it (rad). A straight knee is
/// singular: Newton steps that reach it cannot bend it again (the leg's length does not change
/// to first order there), and a base rising from a crouch then left the legs stuck straight
/// and tilted, the feet off their targets.
const KNEE: usize = 3;
const KNEE_MIN_BEND_RAD: f64 = 0.05;

/// Why a gait cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum GaitError {
    /// The robot has no sole frame for a leg.
    #[error("the robot has no `{0}` frame (the gait places the soles)")]
    MissingSole(&'static str),
    /// A leg's joints are not one chain from the base to its sole.
    #[error("leg joint `{0}` is not on the chain from the base to its sole")]
    NotAChain(String),
    /// A configuration value is out of range.
    #[error("gait configuration: {0}")]
    Config(&'static str),
}

/// A leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Left leg, body joints 0..6, `left_sole`.
    Left,
    /// Right leg, body joints 6..12, `right_sole`.
    Right,
}

impl Side {
    /// 0 for left, 1 for right.
    pub fn index(self) -> usize {
        match self {
            Self::Left => 0,
            Self::Right => 1,
        }
    }
}

/// The six joints of one leg as a serial chain from the pelvis to the sole, copied out of the
/// robot model (FK and Jacobian of this chain alone are a few dozen flops).
#[derive(Debug, Clone)]
pub struct LegChain {
    parent_from_joint: [Isometry3<f64>; LEG_JOINTS],
    axis: [Unit<Vector3<f64>>; LEG_JOINTS],
    lower_rad: [f64; LEG_JOINTS],
    upper_rad: [f64; LEG_JOINTS],
    default_rad: [f64; LEG_JOINTS],
    /// The sole frame in the last (ankle roll) link.
    foot_from_sole: Isometry3<f64>,
}

/// A leg IK result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSolution {
    /// Joint positions (rad), hip pitch first, within the joint limits.
    pub q_rad: [f64; LEG_JOINTS],
    /// Distance of the reached sole from the target (m).
    pub position_error_m: f64,
    /// Angle between the reached and the target sole orientation (rad).
    pub rotation_error_rad: f64,
}

impl LegChain {
    /// The chain of leg `side` of `model`: body joints 0..6 or 6..12 in SDK order, each the child
    /// of the one before, the first on the base, ending at the link of `left_sole` / `right_sole`.
    pub fn new(model: &RobotModel, side: Side) -> Result<Self, GaitError> {
        let (joints, sole) = match side {
            Side::Left => (LEFT_LEG, "left_sole"),
            Side::Right => (RIGHT_LEG, "right_sole"),
        };
        let mut parent = model.base_link();
        let mut chain = Self {
            parent_from_joint: [Isometry3::identity(); LEG_JOINTS],
            axis: [Vector3::z_axis(); LEG_JOINTS],
            lower_rad: [0.0; LEG_JOINTS],
            upper_rad: [0.0; LEG_JOINTS],
            default_rad: [0.0; LEG_JOINTS],
            foot_from_sole: Isometry3::identity(),
        };
        for (k, i) in joints.enumerate() {
            let j = model
                .body_joint(i)
                .ok_or(GaitError::NotAChain(format!("body joint {i}")))?;
            if j.parent_link != parent {
                return Err(GaitError::NotAChain(j.name.clone()));
            }
            parent = j.child_link;
            chain.parent_from_joint[k] = j.parent_from_joint;
            chain.axis[k] = j.axis;
            chain.lower_rad[k] = j.lower_rad;
            chain.upper_rad[k] = j.upper_rad;
            chain.default_rad[k] = j.default_rad;
        }
        chain.lower_rad[KNEE] = chain.lower_rad[KNEE]
            .max(KNEE_MIN_BEND_RAD.min(chain.default_rad[KNEE]))
            .min(chain.upper_rad[KNEE]);
        chain.foot_from_sole = match model.frame_id(sole) {
            Some(FrameId::Frame(f)) if model.frames()[f].link == parent => {
                model.frames()[f].link_from_frame
            }
            Some(FrameId::Link(l)) if l == parent => Isometry3::identity(),
            Some(_) => return Err(GaitError::NotAChain(sole.to_owned())),
            None => return Err(GaitError::MissingSole(sole)),
        };
        Ok(chain)
    }

    /// The standing posture of this leg (the file's `default_rad`).
    pub fn default_rad(&self) -> [f64; LEG_JOINTS] {
        self.default_rad
    }

    /// `q` clamped to the joint limits (the knee kept [`KNEE_MIN_BEND_RAD`] from straight).
    pub fn clamp(&self, q: &[f64; LEG_JOINTS]) -> [f64; LEG_JOINTS] {
        std::array::from_fn(|k| q[k].clamp(self.lower_rad[k], self.upper_rad[k]))
    }

    /// The sole pose in the base frame at `q`.
    pub fn forward(&self, q: &[f64; LEG_JOINTS]) -> Isometry3<f64> {
        self.forward_with_axes(q).0
    }

    /// The sole pose, and each joint's axis and origin in the base frame.
    fn forward_with_axes(
        &self,
        q: &[f64; LEG_JOINTS],
    ) -> (
        Isometry3<f64>,
        [Vector3<f64>; LEG_JOINTS],
        [Vector3<f64>; LEG_JOINTS],
    ) {
        let mut base_from_link = Isometry3::identity();
        let mut axes = [Vector3::zeros(); LEG_JOINTS];
        let mut origins = [Vector3::zeros(); LEG_JOINTS];
        for k in 0..LEG_JOINTS {
            let base_from_joint = base_from_link * self.parent_from_joint[k];
            axes[k] = base_from_joint.rotation * self.axis[k].into_inner();
            origins[k] = base_from_joint.translation.vector;
            base_from_link = base_from_joint
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&self.axis[k], q[k]),
                );
        }
        (base_from_link * self.foot_from_sole, axes, origins)
    }

    /// Joint positions putting the sole at `base_from_sole` (position and orientation), by
    /// damped Newton iterations from `q_start` with every iterate clamped to the joint limits.
    /// An unreachable target gives the closest configuration found, still within the limits;
    /// a start that already meets the target is returned unchanged.
    pub fn solve(
        &self,
        base_from_sole: &Isometry3<f64>,
        q_start: &[f64; LEG_JOINTS],
    ) -> LegSolution {
        let first = self.newton(base_from_sole, q_start);
        if first.position_error_m < 1e-6 && first.rotation_error_rad < 1e-6 {
            return first;
        }
        // Not reached from the start given: once more from the standing posture, the better of
        // the two.
        let second = self.newton(base_from_sole, &self.default_rad);
        let cost = |s: &LegSolution| s.position_error_m + 0.1 * s.rotation_error_rad;
        if cost(&second) < cost(&first) {
            second
        } else {
            first
        }
    }

    fn newton(&self, base_from_sole: &Isometry3<f64>, q_start: &[f64; LEG_JOINTS]) -> LegSolution {
        let mut q = self.clamp(q_start);
        let mut best = (f64::INFINITY, q, 0.0, 0.0);
        for _ in 0..=IK_MAX_ITERATIONS {
            let (pose, axes, origins) = self.forward_with_axes(&q);
            let e_pos = base_from_sole.translation.vector - pose.translation.vector;
            let e_rot = (base_from_sole.rotation * pose.rotation.inverse()).scaled_axis();
            let (pos_err, rot_err) = (e_pos.norm(), e_rot.norm());
            // Orientation errors weigh as 0.1 m per rad: a foot's size.
            let cost = pos_err + 0.1 * rot_err;
            if cost < best.0 {
                best = (cost, q, pos_err, rot_err);
            }
            if (pos_err < IK_TOLERANCE && rot_err < IK_TOLERANCE) || !cost.is_finite() {
                break;
            }
            let mut jac = Matrix6::<f64>::zeros();
            for k in 0..LEG_JOINTS {
                let linear = axes[k].cross(&(pose.translation.vector - origins[k]));
                jac.fixed_view_mut::<3, 1>(0, k).copy_from(&linear);
                jac.fixed_view_mut::<3, 1>(3, k).copy_from(&axes[k]);
            }
            let e = Vector6::new(e_pos.x, e_pos.y, e_pos.z, e_rot.x, e_rot.y, e_rot.z);
            let a = jac * jac.transpose() + Matrix6::identity() * IK_DAMPING_SQ;
            let Some(y) = a.cholesky().map(|c| c.solve(&e)) else {
                break;
            };
            let mut dq = jac.transpose() * y;
            let largest = dq.amax();
            if largest > IK_MAX_STEP_RAD {
                dq *= IK_MAX_STEP_RAD / largest;
            }
            q = self.clamp(&std::array::from_fn(|k| q[k] + dq[k]));
        }
        LegSolution {
            q_rad: best.1,
            position_error_m: best.2,
            rotation_error_rad: best.3,
        }
    }
}

/// Gait parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitConfig {
    /// One step of each foot (s).
    pub stride_secs: f64,
    /// Fraction of a stride each foot is down, in `[0.5, 1)`; the rest it swings.
    pub stance_fraction: f64,
    /// Clearance of the swing bump at mid-swing (m).
    pub step_height_m: f64,
    /// Planar speeds below this, with a yaw rate below [`Self::idle_yaw_rate_radps`], are idle.
    pub idle_speed_mps: f64,
    /// Yaw rates below this (with an idle speed) are idle (rad/s).
    pub idle_yaw_rate_radps: f64,
    /// How far a touchdown may land from the standing offset, forward/back and sideways (m).
    pub max_step_m: [f64; 2],
    /// How far a touchdown may turn from the standing offset (rad).
    pub max_step_yaw_rad: f64,
    /// A standing foot this far from under its hip (m), or turned by ten times this in rad, is
    /// re-placed by stepping.
    pub restep_offset_m: f64,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            stride_secs: 0.8,
            stance_fraction: 0.55,
            step_height_m: 0.06,
            idle_speed_mps: 0.02,
            idle_yaw_rate_radps: 0.05,
            max_step_m: [0.22, 0.1],
            max_step_yaw_rad: 0.4,
            restep_offset_m: 0.04,
        }
    }
}

/// The commanded base twist, in the base (pelvis) frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GaitCommand {
    /// Forward speed (m/s).
    pub vx_mps: f64,
    /// Leftward speed (m/s).
    pub vy_mps: f64,
    /// Yaw rate about z (rad/s).
    pub yaw_rate_radps: f64,
}

/// One tick of the gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitOutput {
    /// The 12 leg joint targets (rad), SDK order (left leg, then right leg).
    pub q_legs_rad: [f64; 12],
    /// Whether each foot (left, right) is down.
    pub stance: [bool; 2],
    /// Where each sole is meant to be (the stance anchor or the swing pose).
    pub world_from_sole: [Isometry3<f64>; 2],
    /// Whether the gait is stepping (false: standing).
    pub walking: bool,
}

#[derive(Debug, Clone)]
struct Foot {
    /// Where the sole is meant to be: its anchor while down, the swing pose while up.
    world_from_sole: Isometry3<f64>,
    /// The sole's pose at lift-off.
    liftoff: Isometry3<f64>,
    /// The stride phase the swing started from.
    swing_from: f64,
    swinging: bool,
    q: [f64; LEG_JOINTS],
}

/// The gait of one robot; see the module documentation.
#[derive(Debug, Clone)]
pub struct Gait {
    config: GaitConfig,
    legs: [LegChain; 2],
    /// Each sole's standing pose in the base frame.
    base_from_standing_sole: [Isometry3<f64>; 2],
    feet: [Foot; 2],
    walking: bool,
    /// Stride phase in `[0, 1)`.
    phase: f64,
    /// The foot that swings first in each stride of this walk.
    first: usize,
    /// Touchdowns made with an idle command since the last non-idle one.
    idle_touchdowns: u32,
}

impl Gait {
    /// A standing gait for `model`, feet planted under a base at `world_from_base`.
    pub fn new(
        model: &RobotModel,
        config: GaitConfig,
        world_from_base: &Isometry3<f64>,
    ) -> Result<Self, GaitError> {
        let valid = config.stride_secs > 0.0
            && config.stride_secs.is_finite()
            && (0.5..1.0).contains(&config.stance_fraction)
            && config.step_height_m >= 0.0
            && config.max_step_m.iter().all(|v| *v >= 0.0)
            && config.max_step_yaw_rad >= 0.0
            && config.restep_offset_m > 0.0;
        if !valid {
            return Err(GaitError::Config(
                "stride > 0, stance fraction in [0.5, 1), heights, steps and offsets >= 0",
            ));
        }
        let legs = [
            LegChain::new(model, Side::Left)?,
            LegChain::new(model, Side::Right)?,
        ];
        let base_from_standing_sole = [0, 1].map(|s| legs[s].forward(&legs[s].default_rad));
        let feet = [0, 1].map(|s| Foot {
            world_from_sole: world_from_base * base_from_standing_sole[s],
            liftoff: world_from_base * base_from_standing_sole[s],
            swing_from: 0.0,
            swinging: false,
            q: legs[s].default_rad,
        });
        Ok(Self {
            config,
            legs,
            base_from_standing_sole,
            feet,
            walking: false,
            phase: 0.0,
            first: 0,
            idle_touchdowns: 0,
        })
    }

    /// Plants both feet, standing, where the legs at `q_legs_rad` (left leg then right, body
    /// joint order) put them under a base at `world_from_base`: an imposed state's legs become
    /// the stance the gait holds from there.
    pub fn replant(&mut self, world_from_base: &Isometry3<f64>, q_legs_rad: &[f64; 12]) {
        for (s, foot) in self.feet.iter_mut().enumerate() {
            let mut q = [0.0; LEG_JOINTS];
            q.copy_from_slice(&q_legs_rad[s * LEG_JOINTS..(s + 1) * LEG_JOINTS]);
            let sole = world_from_base * self.legs[s].forward(&q);
            *foot = Foot {
                world_from_sole: sole,
                liftoff: sole,
                swing_from: 0.0,
                swinging: false,
                q,
            };
        }
        self.walking = false;
        self.phase = 0.0;
        self.idle_touchdowns = 0;
    }

    /// The configuration.
    pub fn config(&self) -> &GaitConfig {
        &self.config
    }

    /// The leg chain of `side`.
    pub fn leg(&self, side: Side) -> &LegChain {
        &self.legs[side.index()]
    }

    /// The standing posture of both legs (SDK order).
    pub fn standing_legs_rad(&self) -> [f64; 12] {
        let (l, r) = (self.legs[0].default_rad, self.legs[1].default_rad);
        std::array::from_fn(|i| {
            if i < LEG_JOINTS {
                l[i]
            } else {
                r[i - LEG_JOINTS]
            }
        })
    }

    fn is_idle(&self, cmd: &GaitCommand) -> bool {
        cmd.vx_mps.hypot(cmd.vy_mps) < self.config.idle_speed_mps
            && cmd.yaw_rate_radps.abs() < self.config.idle_yaw_rate_radps
    }

    /// The swing window of foot `s` in the stride, `[start, end)`.
    fn swing_window(&self, s: usize) -> (f64, f64) {
        let d = self.config.stance_fraction - 0.5;
        if s == self.first {
            (d, 0.5)
        } else {
            (0.5 + d, 1.0)
        }
    }

    /// A standing foot far enough from under its hip to be re-placed.
    fn needs_restep(&self, world_from_base: &Isometry3<f64>) -> bool {
        let heading = heading_of(world_from_base);
        (0..2).any(|s| {
            let standing = heading * planar(&self.base_from_standing_sole[s]);
            let off = standing.inverse() * self.feet[s].world_from_sole;
            let dxy = off.translation.x.hypot(off.translation.y);
            dxy > self.config.restep_offset_m
                || yaw_of(&off).abs() > 10.0 * self.config.restep_offset_m
        })
    }

    /// Where foot `s` lands if it touches down `remaining_secs` from now, in the world.
    fn touchdown_target(
        &self,
        s: usize,
        world_from_base: &Isometry3<f64>,
        cmd: &GaitCommand,
        remaining_secs: f64,
    ) -> Isometry3<f64> {
        let c = &self.config;
        let at_touchdown = heading_of(world_from_base) * planar_motion(cmd, remaining_secs);
        let standing = planar(&self.base_from_standing_sole[s]);
        // Raibert: half a stance ahead of the standing offset, so mid-stance is under the hip.
        let ahead = planar_motion(cmd, 0.5 * c.stance_fraction * c.stride_secs) * standing;
        let dx =
            (ahead.translation.x - standing.translation.x).clamp(-c.max_step_m[0], c.max_step_m[0]);
        let dy =
            (ahead.translation.y - standing.translation.y).clamp(-c.max_step_m[1], c.max_step_m[1]);
        let yaw = yaw_of(&ahead).clamp(-c.max_step_yaw_rad, c.max_step_yaw_rad);
        let offset = Isometry3::new(
            Vector3::new(
                standing.translation.x + dx,
                standing.translation.y + dy,
                0.0,
            ),
            Vector3::z() * yaw,
        );
        let mut target = at_touchdown * offset;
        // The foot comes down on the ground it left.
        target.translation.z = self.feet[s].liftoff.translation.z;
        target
    }

    /// Advances the gait by `dt_secs` for a base now at `world_from_base` commanded `cmd`.
    pub fn step(
        &mut self,
        dt_secs: f64,
        world_from_base: &Isometry3<f64>,
        cmd: &GaitCommand,
    ) -> GaitOutput {
        let idle = self.is_idle(cmd);
        if !self.walking && (!idle || self.needs_restep(world_from_base)) {
            self.walking = true;
            self.phase = WALK_START_PHASE;
            self.idle_touchdowns = 0;
            // Step first with the foot on the side the robot moves or turns towards.
            self.first = usize::from(
                cmd.vy_mps < -self.config.idle_speed_mps
                    || (cmd.vy_mps.abs() <= self.config.idle_speed_mps
                        && cmd.yaw_rate_radps < -self.config.idle_yaw_rate_radps),
            );
        }
        if self.walking && dt_secs > 0.0 && dt_secs.is_finite() {
            let mut phase = self.phase + dt_secs / self.config.stride_secs;
            if phase >= 1.0 {
                phase -= phase.floor();
            }
            self.phase = phase;
            // Touchdowns first, so that a stop is decided with both feet down.
            for s in 0..2 {
                let (a, b) = self.swing_window(s);
                let inside = (a..b).contains(&phase);
                if self.feet[s].swinging && !inside {
                    self.feet[s].world_from_sole =
                        self.touchdown_target(s, world_from_base, cmd, 0.0);
                    self.feet[s].swinging = false;
                    self.idle_touchdowns = if idle { self.idle_touchdowns + 1 } else { 0 };
                }
            }
            let down = !self.feet[0].swinging && !self.feet[1].swinging;
            if idle && down && self.idle_touchdowns >= 2 {
                self.walking = false;
                self.phase = 0.0;
            } else {
                for s in 0..2 {
                    let (a, b) = self.swing_window(s);
                    if !self.feet[s].swinging && (a..b).contains(&phase) {
                        self.feet[s].liftoff = self.feet[s].world_from_sole;
                        self.feet[s].swing_from =
                            (phase - dt_secs / self.config.stride_secs).max(a);
                        self.feet[s].swinging = true;
                    }
                }
            }
        }
        for s in 0..2 {
            if !self.feet[s].swinging {
                continue;
            }
            let (_, b) = self.swing_window(s);
            let from = self.feet[s].swing_from;
            let swing_secs = (b - from) * self.config.stride_secs;
            let progress = ((self.phase - from) / (b - from).max(1e-9)).clamp(0.0, 1.0);
            let target =
                self.touchdown_target(s, world_from_base, cmd, (1.0 - progress) * swing_secs);
            self.feet[s].world_from_sole = swing_pose(
                &self.feet[s].liftoff,
                &target,
                progress,
                self.config.step_height_m,
            );
        }
        let base_from_world = world_from_base.inverse();
        for s in 0..2 {
            let foot = &mut self.feet[s];
            let solution = self.legs[s].solve(&(base_from_world * foot.world_from_sole), &foot.q);
            foot.q = solution.q_rad;
        }
        let (l, r) = (self.feet[0].q, self.feet[1].q);
        GaitOutput {
            q_legs_rad: std::array::from_fn(|i| {
                if i < LEG_JOINTS {
                    l[i]
                } else {
                    r[i - LEG_JOINTS]
                }
            }),
            stance: [!self.feet[0].swinging, !self.feet[1].swinging],
            world_from_sole: [self.feet[0].world_from_sole, self.feet[1].world_from_sole],
            walking: self.walking,
        }
    }
}

/// The sole pose a fraction `progress` through a swing from `liftoff` to `target`: a smoothstep
/// in the plane and in yaw, the `sin²` bump of `height_m` on top (zero vertical speed at both
/// ends), the sole level.
fn swing_pose(
    liftoff: &Isometry3<f64>,
    target: &Isometry3<f64>,
    progress: f64,
    height_m: f64,
) -> Isometry3<f64> {
    let s = progress * progress * (3.0 - 2.0 * progress);
    let (p0, p1) = (liftoff.translation.vector, target.translation.vector);
    let bump = height_m * (PI * progress).sin().powi(2);
    let p = Vector3::new(
        p0.x + (p1.x - p0.x) * s,
        p0.y + (p1.y - p0.y) * s,
        p0.z + (p1.z - p0.z) * s + bump,
    );
    let (y0, y1) = (yaw_of(liftoff), yaw_of(target));
    let turn = wrap_angle(y1 - y0);
    Isometry3::new(p, Vector3::z() * (y0 + turn * s))
}

/// The heading of a pose: its position on the ground plane (z = 0) and the yaw of its x axis.
fn heading_of(world_from_base: &Isometry3<f64>) -> Isometry3<f64> {
    let t = world_from_base.translation.vector;
    Isometry3::new(
        Vector3::new(t.x, t.y, 0.0),
        Vector3::z() * yaw_of(world_from_base),
    )
}

/// A pose with its z and tilt dropped (the same as [`heading_of`]).
fn planar(pose: &Isometry3<f64>) -> Isometry3<f64> {
    heading_of(pose)
}

/// The yaw of a pose's x axis about z (rad).
fn yaw_of(pose: &Isometry3<f64>) -> f64 {
    let x = pose.rotation * Vector3::x();
    x.y.atan2(x.x)
}

fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Where a base moving at the constant body-frame twist `cmd` is after `t_secs`, in its start
/// frame (planar).
fn planar_motion(cmd: &GaitCommand, t_secs: f64) -> Isometry3<f64> {
    let w = cmd.yaw_rate_radps;
    let th = w * t_secs;
    // ∫₀ᵗ R(wτ) dτ = [[a, -b], [b, a]] with a = sin(wt)/w, b = (1 − cos(wt))/w.
    let (a, b) = if th.abs() < 1e-6 {
        (t_secs, 0.5 * th * t_secs)
    } else {
        (th.sin() / w, (1.0 - th.cos()) / w)
    };
    let (vx, vy) = (cmd.vx_mps, cmd.vy_mps);
    Isometry3::new(
        Vector3::new(a * vx - b * vy, b * vx + a * vy, 0.0),
        Vector3::z() * th,
    )
}

#[cfg(test)]
#[path = "gait_tests.rs"]
mod tests;
