//! Differential inverse kinematics as one Clarabel QP per call, in the style of mink.
//!
//! Each call linearises the tasks at the current posture and solves for a joint step `dq` over
//! the selected joints:
//!
//! ```text
//! minimise   Σ_tasks ‖J_t dq − g·e_t‖²_{W_t}  +  w_post ‖dq − g_post·(q_post − q)‖²
//!            + (λ + λ_LM·Σ_t ‖g·e_t‖²_{W_t}) ‖dq‖²
//! subject to max(−s·v_max·dt, g_lim·(q_min − q)) ≤ dq ≤ min(s·v_max·dt, g_lim·(q_max − q))
//! ```
//!
//! `e_t` is the frame task error in the base frame (position `p* − p`, orientation the rotation
//! vector of `R*·Rᵀ`), `J_t` the geometric Jacobian ([`crate::BodyJacobian`]), `W_t` the
//! diagonal task weights, `g` the task gain, `λ` the damping and `λ_LM` mink's Levenberg–Marquardt
//! damping, which shortens steps only while the errors are large. The position limit (mink's
//! `ConfigurationLimit`, gain `g_lim`) and the velocity limit (mink's `VelocityLimit`) are both
//! bounds on the same `dq_i`, so they are merged into one box per joint: 2 rows per variable.
//! The box is clamped so it is never empty, even when `q` starts outside its limits (the step
//! then moves back inside at the velocity limit).

use std::ops::Range;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverError, SolverStatus,
};
use nalgebra::{Isometry3, SMatrix, SVector, Vector6};

use crate::fk::LinkPoses;
use crate::layout::{BODY_JOINTS, LEGS, WAIST_AND_ARMS};
use crate::model::{FrameId, RobotModel};

/// Which body joints the IK moves; the others are held at the values passed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IkVariables {
    /// Waist and both arms, body indices 12..29 (17 variables). Legs are held.
    #[default]
    WaistAndArms,
    /// All 29 body joints. In the base (pelvis) frame the task frames do not depend on the legs,
    /// so the legs only follow the posture task within their limits.
    FullBody,
}

impl IkVariables {
    /// Body indices solved for.
    pub fn range(self) -> Range<usize> {
        match self {
            Self::WaistAndArms => WAIST_AND_ARMS,
            Self::FullBody => LEGS.start..WAIST_AND_ARMS.end,
        }
    }
}

/// Weights of one frame task (squared-error weights: m⁻² for position, rad⁻² for orientation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTaskWeights {
    /// Weight of the position error.
    pub position: f64,
    /// Weight of the orientation error.
    pub orientation: f64,
}

/// Tuning of the IK QP. [`IkConfig::default`] suits 50 Hz teleoperation of the G1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkConfig {
    /// Joints solved for.
    pub variables: IkVariables,
    /// `head` task weights. The head sits on the torso, so only the waist moves it: orientation
    /// matters most, position is a weak hint.
    pub head: FrameTaskWeights,
    /// `left_wrist` task weights.
    pub left_wrist: FrameTaskWeights,
    /// `right_wrist` task weights.
    pub right_wrist: FrameTaskWeights,
    /// Weight of the posture task (rad⁻²); small, so it acts mostly in the tasks' null space.
    pub posture_weight: f64,
    /// Fraction of each frame task error corrected per call, in (0, 1] (mink `gain`).
    pub task_gain: f64,
    /// Fraction of the posture error corrected per call, in (0, 1].
    pub posture_gain: f64,
    /// Fraction of the distance to a position limit one step may use, in (0, 1] (mink
    /// `ConfigurationLimit.gain`).
    pub limit_gain: f64,
    /// Damping `λ` on the step (rad⁻²), keeps the QP well posed near singularities.
    pub damping: f64,
    /// Levenberg–Marquardt scale (mink `lm_damping`): adds `lm_damping · Σ eᵀWe` to the
    /// damping, so large (often unreachable) errors take short, stable steps while small ones
    /// converge at full speed.
    pub lm_damping: f64,
    /// Scale on the description's joint speed limits, in (0, 1].
    pub velocity_scale: f64,
    /// Interior-point iteration cap of the QP.
    pub max_qp_iterations: u32,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            variables: IkVariables::WaistAndArms,
            head: FrameTaskWeights {
                position: 0.1,
                orientation: 1.0,
            },
            left_wrist: FrameTaskWeights {
                position: 1.0,
                orientation: 0.1,
            },
            right_wrist: FrameTaskWeights {
                position: 1.0,
                orientation: 0.1,
            },
            posture_weight: 1e-4,
            task_gain: 1.0,
            posture_gain: 0.5,
            limit_gain: 0.95,
            damping: 1e-4,
            lm_damping: 1.0,
            velocity_scale: 1.0,
            max_qp_iterations: 50,
        }
    }
}

/// Targets of one call, in the base (pelvis) frame; `None` disables that task.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IkTargets {
    /// Desired pose of the `head` frame.
    pub base_from_head: Option<Isometry3<f64>>,
    /// Desired pose of the `left_wrist` frame.
    pub base_from_left_wrist: Option<Isometry3<f64>>,
    /// Desired pose of the `right_wrist` frame.
    pub base_from_right_wrist: Option<Isometry3<f64>>,
}

/// Remaining error of a frame task after the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskError {
    /// Distance between the frame origin and its target (m).
    pub position_m: f64,
    /// Angle between the frame orientation and its target (rad).
    pub orientation_rad: f64,
}

/// Result of one IK call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// New body posture (SDK order), within the position limits.
    pub q_body: [f64; BODY_JOINTS],
    /// The step divided by `dt_secs` (rad/s); zero for held joints.
    pub qd_body_rad_per_sec: [f64; BODY_JOINTS],
    /// Interior-point iterations the QP took.
    pub iterations: u32,
    /// `head` error at `q_body`, when that task was given.
    pub head_error: Option<TaskError>,
    /// `left_wrist` error at `q_body`, when that task was given.
    pub left_wrist_error: Option<TaskError>,
    /// `right_wrist` error at `q_body`, when that task was given.
    pub right_wrist_error: Option<TaskError>,
}

/// Why an IK call (or solver construction) failed. No call ever returns NaN.
#[derive(Debug, thiserror::Error)]
pub enum IkError {
    /// A target has a NaN or infinite component.
    #[error("IK target {0} is not finite")]
    NonFiniteTarget(&'static str),
    /// The current posture has a NaN or infinite joint position.
    #[error("body joint {0} position is not finite")]
    NonFiniteState(usize),
    /// The time step is not a positive finite number.
    #[error("time step {0} s is not positive and finite")]
    BadTimeStep(f64),
    /// A configuration value is out of range.
    #[error("bad IK configuration: {0}")]
    BadConfig(&'static str),
    /// Clarabel rejected the problem data.
    #[error("cannot set up the IK QP")]
    Setup(#[source] SolverError),
    /// Clarabel finished without a solution.
    #[error("IK QP not solved (status {0:?})")]
    NotSolved(SolverStatus),
}

/// A differential IK solver for one robot: build once, call [`IkSolver::solve`] every tick.
#[derive(Debug, Clone)]
pub struct IkSolver {
    model: RobotModel,
    config: IkConfig,
    posture: [f64; BODY_JOINTS],
    lower_rad: [f64; BODY_JOINTS],
    upper_rad: [f64; BODY_JOINTS],
    velocity_rad_per_sec: [f64; BODY_JOINTS],
}

type Hessian = SMatrix<f64, BODY_JOINTS, BODY_JOINTS>;
type Gradient = SVector<f64, BODY_JOINTS>;

impl IkSolver {
    /// Builds a solver for `model` (copied) with the default posture as the posture target.
    pub fn new(model: &RobotModel, config: IkConfig) -> Result<Self, IkError> {
        validate_config(&config)?;
        Ok(Self {
            model: model.clone(),
            config,
            posture: model.default_body(),
            lower_rad: model.body_lower_rad(),
            upper_rad: model.body_upper_rad(),
            velocity_rad_per_sec: model.body_velocity_rad_per_sec(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &IkConfig {
        &self.config
    }

    /// The model the solver was built for.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Replaces the posture target (clamped to the position limits); non-finite values are an
    /// error and leave the target unchanged.
    pub fn set_posture(&mut self, q_body: &[f64; BODY_JOINTS]) -> Result<(), IkError> {
        check_state(q_body)?;
        self.posture =
            std::array::from_fn(|i| q_body[i].clamp(self.lower_rad[i], self.upper_rad[i]));
        Ok(())
    }

    /// One differential IK step from `q_body` toward `targets` over `dt_secs`.
    pub fn solve(
        &self,
        q_body: &[f64; BODY_JOINTS],
        targets: &IkTargets,
        dt_secs: f64,
    ) -> Result<IkSolution, IkError> {
        check_state(q_body)?;
        if !(dt_secs.is_finite() && dt_secs > 0.0) {
            return Err(IkError::BadTimeStep(dt_secs));
        }
        let tasks = self.tasks(targets)?;
        let hands = self.model.default_hands();
        let poses = self.model.forward(q_body, &hands);

        let cfg = &self.config;
        let mut h = Hessian::zeros();
        let mut c = Gradient::zeros();
        let mut weighted_error_sq = 0.0;
        for (id, target, w) in &tasks {
            let error = frame_error(poses.base_from(*id), target);
            let jac = poses.jacobian(*id);
            let weights = Vector6::new(
                w.position,
                w.position,
                w.position,
                w.orientation,
                w.orientation,
                w.orientation,
            );
            let weighted_jac =
                SMatrix::<f64, 6, BODY_JOINTS>::from_fn(|r, k| weights[r] * jac[(r, k)]);
            let gained = error * cfg.task_gain;
            h += jac.transpose() * weighted_jac;
            c -= weighted_jac.transpose() * gained;
            weighted_error_sq += gained.component_mul(&weights).dot(&gained);
        }

        let vars = cfg.variables.range();
        let n = vars.len();
        let mut lo = vec![0.0; n];
        let mut hi = vec![0.0; n];
        for (k, b) in vars.clone().enumerate() {
            h[(b, b)] += cfg.posture_weight + cfg.damping + cfg.lm_damping * weighted_error_sq;
            c[b] -= cfg.posture_weight * cfg.posture_gain * (self.posture[b] - q_body[b]);
            let v_max = cfg.velocity_scale * self.velocity_rad_per_sec[b] * dt_secs;
            let to_lower = cfg.limit_gain * (self.lower_rad[b] - q_body[b]);
            let to_upper = cfg.limit_gain * (self.upper_rad[b] - q_body[b]);
            lo[k] = to_lower.clamp(-v_max, v_max);
            hi[k] = to_upper.clamp(-v_max, v_max);
        }

        let (x, iterations) = solve_box_qp(&h, &c, vars.clone(), &lo, &hi, cfg.max_qp_iterations)?;
        let mut q_new = *q_body;
        let mut qd = [0.0; BODY_JOINTS];
        for (k, b) in vars.enumerate() {
            // The QP satisfies the box to its tolerance; the clamp makes the limits exact.
            let step = x[k].clamp(lo[k], hi[k]);
            q_new[b] = (q_body[b] + step).clamp(self.lower_rad[b], self.upper_rad[b]);
            qd[b] = (q_new[b] - q_body[b]) / dt_secs;
        }

        let after = self.model.forward(&q_new, &hands);
        let error_of = |target: &Option<Isometry3<f64>>, id: FrameId| {
            target.map(|t| task_error(after.base_from(id), &t))
        };
        let frames = self.model.task_frames();
        Ok(IkSolution {
            q_body: q_new,
            qd_body_rad_per_sec: qd,
            iterations,
            head_error: error_of(&targets.base_from_head, frames.head),
            left_wrist_error: error_of(&targets.base_from_left_wrist, frames.left_wrist),
            right_wrist_error: error_of(&targets.base_from_right_wrist, frames.right_wrist),
        })
    }

    /// Active tasks: frame, target and weights, after checking every target is finite.
    fn tasks(
        &self,
        targets: &IkTargets,
    ) -> Result<Vec<(FrameId, Isometry3<f64>, FrameTaskWeights)>, IkError> {
        let frames = self.model.task_frames();
        let cfg = &self.config;
        let all = [
            ("head", targets.base_from_head, frames.head, cfg.head),
            (
                "left_wrist",
                targets.base_from_left_wrist,
                frames.left_wrist,
                cfg.left_wrist,
            ),
            (
                "right_wrist",
                targets.base_from_right_wrist,
                frames.right_wrist,
                cfg.right_wrist,
            ),
        ];
        let mut tasks = Vec::with_capacity(all.len());
        for (name, target, id, weights) in all {
            if let Some(t) = target {
                let finite = t.translation.vector.iter().all(|v| v.is_finite())
                    && t.rotation.coords.iter().all(|v| v.is_finite());
                if !finite {
                    return Err(IkError::NonFiniteTarget(name));
                }
                tasks.push((id, t, weights));
            }
        }
        Ok(tasks)
    }
}

/// Solves `min ½ xᵀ H x + cᵀ x` s.t. `lo ≤ x ≤ hi` over the `vars` block of `H` and `c`.
fn solve_box_qp(
    h: &Hessian,
    c: &Gradient,
    vars: Range<usize>,
    lo: &[f64],
    hi: &[f64],
    max_iter: u32,
) -> Result<(Vec<f64>, u32), IkError> {
    let n = vars.len();
    // Upper triangle of the selected block, column by column, skipping structural zeros (the
    // two arms and the legs do not couple, so most of H is zero).
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for (j, bj) in vars.clone().enumerate() {
        for (i, bi) in vars.clone().enumerate().take(j + 1) {
            let v = h[(bi, bj)];
            if v != 0.0 || i == j {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let q: Vec<f64> = vars.map(|b| c[b]).collect();

    // A = [I; −I], b = [hi; −lo], s = b − A x ≥ 0.
    let a_colptr: Vec<usize> = (0..=n).map(|j| 2 * j).collect();
    let a_rowval: Vec<usize> = (0..n).flat_map(|j| [j, n + j]).collect();
    let a_nzval: Vec<f64> = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    let a = CscMatrix::new(2 * n, n, a_colptr, a_rowval, a_nzval);
    let b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|v| -v)).collect();
    let cones = [NonnegativeConeT(2 * n)];

    let settings = DefaultSettings {
        verbose: false,
        max_iter,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(IkError::Setup)?;
    solver.solve();
    let status = solver.solution.status;
    let x = std::mem::take(&mut solver.solution.x);
    let usable = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved);
    if !usable || x.iter().any(|v| !v.is_finite()) {
        return Err(IkError::NotSolved(status));
    }
    Ok((x, solver.solution.iterations))
}

/// Task error `[p* − p; log(R* Rᵀ)]` in the base frame (zero rotation gives a zero vector, no
/// normalisation involved).
fn frame_error(base_from_frame: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - base_from_frame.translation.vector;
    let dr = (target.rotation * base_from_frame.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn task_error(base_from_frame: &Isometry3<f64>, target: &Isometry3<f64>) -> TaskError {
    TaskError {
        position_m: (target.translation.vector - base_from_frame.translation.vector).norm(),
        orientation_rad: base_from_frame.rotation.angle_to(&target.rotation),
    }
}

fn check_state(q_body: &[f64; BODY_JOINTS]) -> Result<(), IkError> {
    match q_body.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(IkError::NonFiniteState(i)),
        None => Ok(()),
    }
}

fn validate_config(cfg: &IkConfig) -> Result<(), IkError> {
    let weights = [cfg.head, cfg.left_wrist, cfg.right_wrist];
    let non_negative = |v: f64| v.is_finite() && v >= 0.0;
    let unit = |v: f64| v.is_finite() && v > 0.0 && v <= 1.0;
    if !weights
        .iter()
        .all(|w| non_negative(w.position) && non_negative(w.orientation))
        || !non_negative(cfg.posture_weight)
        || !non_negative(cfg.lm_damping)
    {
        return Err(IkError::BadConfig(
            "weights must be finite and non-negative",
        ));
    }
    // Damping keeps H positive definite even when no task is active and the posture weight is 0.
    if !(cfg.damping.is_finite() && cfg.damping > 0.0) {
        return Err(IkError::BadConfig("damping must be positive"));
    }
    if !(unit(cfg.task_gain) && unit(cfg.posture_gain) && unit(cfg.limit_gain)) {
        return Err(IkError::BadConfig("gains must be in (0, 1]"));
    }
    if !unit(cfg.velocity_scale) {
        return Err(IkError::BadConfig("velocity_scale must be in (0, 1]"));
    }
    if cfg.max_qp_iterations == 0 {
        return Err(IkError::BadConfig("max_qp_iterations must be at least 1"));
    }
    Ok(())
}

/// Convenience for callers holding poses: the current IK targets that keep every task where it is.
pub fn hold_targets(poses: &LinkPoses<'_>) -> IkTargets {
    IkTargets {
        base_from_head: Some(*poses.base_from_head()),
        base_from_left_wrist: Some(*poses.base_from_left_wrist()),
        base_from_right_wrist: Some(*poses.base_from_right_wrist()),
    }
}
