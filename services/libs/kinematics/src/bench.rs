//! A self-contained IK benchmark: a teleoperation-like trajectory at 50 Hz on the built-in G1,
//! timed per solve, for the 17-variable (waist + arms) and the 29-variable (full body) problems.

use std::fmt;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::ik::{IkConfig, IkError, IkSolver, IkTargets, IkVariables};
use crate::model::{ModelError, RobotModel};

/// Timing of one problem size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// QP variables.
    pub variables: usize,
    /// Solves timed.
    pub solves: usize,
    /// Median wall time per solve (µs), FK + Jacobians + QP build + Clarabel.
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Slowest solve (µs).
    pub max_us: f64,
    /// Mean (µs).
    pub mean_us: f64,
    /// Mean Clarabel interior-point iterations.
    pub mean_qp_iterations: f64,
    /// Worst wrist position error over the run (m), a sanity check that the IK tracks.
    pub max_wrist_error_m: f64,
}

/// Result of [`bench_ik`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkBench {
    /// Waist + arms, 17 variables, 34 constraint rows.
    pub waist_and_arms: SolveStats,
    /// Full body, 29 variables, 58 constraint rows.
    pub full_body: SolveStats,
    /// Median forward kinematics of all 44 links and the frames (µs).
    pub fk_p50_us: f64,
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The built-in model did not load.
    #[error("cannot load the built-in G1 model")]
    Model(#[from] ModelError),
    /// A solve failed.
    #[error("IK solve failed during the benchmark")]
    Ik(#[from] IkError),
}

/// Runs `iterations` timed solves per problem size (after a short warm-up) on a trajectory that
/// moves both wrists on 8 cm circles and nods and turns the head, each solve starting from the
/// previous solution, as a gateway does at 50 Hz.
pub fn bench_ik(iterations: usize) -> Result<IkBench, BenchError> {
    let model = RobotModel::builtin_g1()?;
    let iterations = iterations.max(1);
    let waist_and_arms = run(&model, IkVariables::WaistAndArms, iterations)?;
    let full_body = run(&model, IkVariables::FullBody, iterations)?;

    let q = model.default_body();
    let hands = model.default_hands();
    let mut fk_us = Vec::with_capacity(iterations);
    let mut sink = 0.0;
    for _ in 0..iterations {
        let start = Instant::now();
        let poses = model.forward(&q, &hands);
        fk_us.push(start.elapsed().as_secs_f64() * 1e6);
        sink += poses.base_from_head().translation.z;
    }
    std::hint::black_box(sink);
    Ok(IkBench {
        waist_and_arms,
        full_body,
        fk_p50_us: percentile(&mut fk_us, 0.5),
    })
}

fn run(
    model: &RobotModel,
    variables: IkVariables,
    iterations: usize,
) -> Result<SolveStats, BenchError> {
    let config = IkConfig {
        variables,
        ..IkConfig::default()
    };
    let solver = IkSolver::new(model, config)?;
    let dt_secs = mate_proto::DEFAULT_PERIOD_SECS;
    let start_poses = model.forward(&model.default_body(), &model.default_hands());
    let head0 = *start_poses.base_from_head();
    let left0 = *start_poses.base_from_left_wrist();
    let right0 = *start_poses.base_from_right_wrist();

    let warmup = 20;
    let mut q = model.default_body();
    let mut times_us = Vec::with_capacity(iterations);
    let mut qp_iterations = 0u64;
    let mut max_wrist_error_m: f64 = 0.0;
    for k in 0..warmup + iterations {
        let t = k as f64 * dt_secs;
        let phase = std::f64::consts::TAU * 0.5 * t;
        let circle = |side: f64| {
            Vector3::new(
                0.04 * phase.sin(),
                side * 0.04 * phase.cos(),
                0.04 * phase.sin(),
            )
        };
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.1 * phase.sin(), 0.2 * phase.cos());
        let targets = IkTargets {
            base_from_head: Some(Isometry3::from_parts(
                head0.translation,
                turn * head0.rotation,
            )),
            base_from_left_wrist: Some(shifted(&left0, circle(1.0))),
            base_from_right_wrist: Some(shifted(&right0, circle(-1.0))),
        };
        let start = Instant::now();
        let solution = solver.solve(&q, &targets, dt_secs)?;
        let elapsed_us = start.elapsed().as_secs_f64() * 1e6;
        q = solution.q_body;
        if k >= warmup {
            times_us.push(elapsed_us);
            qp_iterations += u64::from(solution.iterations);
            for e in [solution.left_wrist_error, solution.right_wrist_error]
                .into_iter()
                .flatten()
            {
                max_wrist_error_m = max_wrist_error_m.max(e.position_m);
            }
        }
    }
    let mean_us = times_us.iter().sum::<f64>() / times_us.len() as f64;
    Ok(SolveStats {
        variables: variables.range().len(),
        solves: times_us.len(),
        p50_us: percentile(&mut times_us, 0.5),
        p99_us: percentile(&mut times_us, 0.99),
        max_us: percentile(&mut times_us, 1.0),
        mean_us,
        mean_qp_iterations: qp_iterations as f64 / iterations as f64,
        max_wrist_error_m,
    })
}

fn shifted(pose: &Isometry3<f64>, delta_m: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + delta_m),
        pose.rotation,
    )
}

/// Nearest-rank percentile; sorts `values` in place.
fn percentile(values: &mut [f64], p: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((p * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

impl fmt::Display for SolveStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:>2} variables: p50 {:7.1} µs  p99 {:7.1} µs  max {:7.1} µs  mean {:7.1} µs  \
             ({} solves, {:.1} QP iterations, max wrist error {:.1} mm)",
            self.variables,
            self.p50_us,
            self.p99_us,
            self.max_us,
            self.mean_us,
            self.solves,
            self.mean_qp_iterations,
            self.max_wrist_error_m * 1e3
        )
    }
}

impl fmt::Display for IkBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "IK solve (FK + Jacobians + Clarabel QP), per call:")?;
        writeln!(f, "  waist + arms {}", self.waist_and_arms)?;
        writeln!(f, "  full body    {}", self.full_body)?;
        write!(f, "forward kinematics p50 {:.2} µs", self.fk_p50_us)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests fail loudly by design.
mod tests {
    use super::*;

    #[test]
    fn bench_runs_and_tracks() {
        let b = bench_ik(50).unwrap();
        assert_eq!(b.waist_and_arms.variables, 17);
        assert_eq!(b.full_body.variables, 29);
        assert_eq!(b.full_body.solves, 50);
        assert!(
            b.waist_and_arms.p50_us > 0.0 && b.waist_and_arms.p50_us <= b.waist_and_arms.p99_us
        );
        // The targets move 8 cm circles at 0.5 Hz: the IK keeps up to within a centimetre.
        assert!(b.waist_and_arms.max_wrist_error_m < 0.01, "{b}");
        assert!(b.full_body.max_wrist_error_m < 0.01, "{b}");
        assert!(b.to_string().contains("full body"));
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let mut v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&mut v, 0.5), 3.0);
        assert_eq!(percentile(&mut v, 1.0), 5.0);
        assert_eq!(percentile(&mut [], 0.5), 0.0);
    }
}
