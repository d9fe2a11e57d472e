//! Differential IK tests: convergence, limits, unreachable targets, bad inputs.

#![allow(clippy::unwrap_used)] // Tests fail loudly by design.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::ik::{IkConfig, IkError, IkSolver, IkTargets, IkVariables, hold_targets};
use crate::layout::{BODY_JOINTS, LEGS, WAIST_AND_ARMS};
use crate::model::RobotModel;

const DT_SECS: f64 = mate_proto::DEFAULT_PERIOD_SECS;

fn model() -> RobotModel {
    RobotModel::builtin_g1().unwrap()
}

fn within_limits(m: &RobotModel, q: &[f64; BODY_JOINTS]) -> bool {
    let (lo, hi) = (m.body_lower_rad(), m.body_upper_rad());
    (0..BODY_JOINTS).all(|i| q[i].is_finite() && lo[i] <= q[i] && q[i] <= hi[i])
}

/// Runs up to `steps` solves; returns the posture and the step count at which the left wrist
/// first came within `tol_m` of its target (or `None`).
fn track(
    solver: &IkSolver,
    targets: &IkTargets,
    steps: usize,
    tol_m: f64,
) -> ([f64; BODY_JOINTS], Option<usize>) {
    let m = solver.model();
    let mut q = m.default_body();
    let mut reached = None;
    for step in 1..=steps {
        let s = solver.solve(&q, targets, DT_SECS).unwrap();
        assert!(
            within_limits(m, &s.q_body),
            "limits violated at step {step}"
        );
        q = s.q_body;
        let err = s.left_wrist_error.unwrap().position_m;
        if reached.is_none() && err < tol_m {
            reached = Some(step);
        }
    }
    (q, reached)
}

fn offset(
    pose: &Isometry3<f64>,
    delta_m: Vector3<f64>,
    turn: UnitQuaternion<f64>,
) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + delta_m),
        turn * pose.rotation,
    )
}

#[test]
fn reaches_a_reachable_wrist_target_within_1cm() {
    let m = model();
    let start = m.forward(&m.default_body(), &m.default_hands());
    // 10 cm forward, 5 cm in, 8 cm up, turned 0.3 rad: well inside the arm's workspace.
    let target = offset(
        start.base_from_left_wrist(),
        Vector3::new(0.10, -0.05, 0.08),
        UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0),
    );
    let targets = IkTargets {
        base_from_left_wrist: Some(target),
        ..IkTargets::default()
    };
    for variables in [IkVariables::WaistAndArms, IkVariables::FullBody] {
        let config = IkConfig {
            variables,
            ..IkConfig::default()
        };
        let solver = IkSolver::new(&m, config).unwrap();
        let (q, reached) = track(&solver, &targets, 20, 0.01);
        let step = reached.unwrap_or_else(|| panic!("{variables:?}: 1 cm not reached in 20 steps"));
        assert!(step <= 10, "{variables:?}: took {step} steps");
        let end = m.forward(&q, &m.default_hands());
        let err =
            (end.base_from_left_wrist().translation.vector - target.translation.vector).norm();
        assert!(err < 0.005, "{variables:?}: final error {err} m");
        let angle = end
            .base_from_left_wrist()
            .rotation
            .angle_to(&target.rotation);
        assert!(
            angle < 0.05,
            "{variables:?}: final orientation error {angle} rad"
        );
    }
}

#[test]
fn holds_still_at_the_current_pose() {
    let m = model();
    let solver = IkSolver::new(&m, IkConfig::default()).unwrap();
    let q = m.default_body();
    let targets = hold_targets(&m.forward(&q, &m.default_hands()));
    let s = solver.solve(&q, &targets, DT_SECS).unwrap();
    let moved = (0..BODY_JOINTS)
        .map(|i| (s.q_body[i] - q[i]).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1e-4, "moved {moved} rad");
    assert!(s.iterations > 0);
    assert!(s.head_error.unwrap().position_m < 1e-6);
}

#[test]
fn legs_are_held_unless_full_body() {
    let m = model();
    let mut q = m.default_body();
    q[LEGS.start] += 0.3; // left hip pitch away from posture
    let targets = hold_targets(&m.forward(&q, &m.default_hands()));
    let arms_only = IkSolver::new(&m, IkConfig::default()).unwrap();
    let s = arms_only.solve(&q, &targets, DT_SECS).unwrap();
    assert_eq!(&s.q_body[LEGS], &q[LEGS]);
    assert!(s.qd_body_rad_per_sec[LEGS].iter().all(|v| *v == 0.0));
    let full = IkSolver::new(
        &m,
        IkConfig {
            variables: IkVariables::FullBody,
            ..IkConfig::default()
        },
    )
    .unwrap();
    let s = full.solve(&q, &targets, DT_SECS).unwrap();
    // The posture task pulls the hip back toward its default.
    assert!(s.q_body[LEGS.start] < q[LEGS.start]);
}

#[test]
fn unreachable_target_stays_finite_and_within_limits() {
    let m = model();
    let start = m.forward(&m.default_body(), &m.default_hands());
    let far = offset(
        start.base_from_left_wrist(),
        Vector3::new(2.0, 1.5, 1.0),
        UnitQuaternion::from_euler_angles(3.0, -1.0, 2.0),
    );
    let targets = IkTargets {
        base_from_left_wrist: Some(far),
        base_from_right_wrist: Some(offset(
            start.base_from_right_wrist(),
            Vector3::new(-3.0, -3.0, -3.0),
            UnitQuaternion::identity(),
        )),
        base_from_head: Some(offset(
            start.base_from_head(),
            Vector3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 3.1),
        )),
    };
    let solver = IkSolver::new(&m, IkConfig::default()).unwrap();
    let run = |targets: &IkTargets| {
        let mut q = m.default_body();
        for _ in 0..100 {
            let s = solver.solve(&q, targets, DT_SECS).unwrap();
            assert!(within_limits(&m, &s.q_body));
            assert!(s.qd_body_rad_per_sec.iter().all(|v| v.is_finite()));
            let v_max = m.body_velocity_rad_per_sec();
            for i in WAIST_AND_ARMS {
                assert!(s.qd_body_rad_per_sec[i].abs() <= v_max[i] * (1.0 + 1e-9));
            }
            q = s.q_body;
        }
        q
    };
    run(&targets);
    // Alone, an out-of-reach wrist target leaves the arm stretched toward it, not folded back.
    let q = run(&IkTargets {
        base_from_left_wrist: Some(far),
        ..IkTargets::default()
    });
    let end = m.forward(&q, &m.default_hands());
    let before = (start.base_from_left_wrist().translation.vector - far.translation.vector).norm();
    let after = (end.base_from_left_wrist().translation.vector - far.translation.vector).norm();
    assert!(after < before - 0.1, "before {before} m, after {after} m");
}

#[test]
fn velocity_limits_bound_the_step() {
    let m = model();
    let start = m.forward(&m.default_body(), &m.default_hands());
    let targets = IkTargets {
        base_from_left_wrist: Some(offset(
            start.base_from_left_wrist(),
            Vector3::new(0.0, 0.0, 0.3),
            UnitQuaternion::identity(),
        )),
        ..IkTargets::default()
    };
    let config = IkConfig {
        velocity_scale: 0.05,
        ..IkConfig::default()
    };
    let solver = IkSolver::new(&m, config).unwrap();
    let q = m.default_body();
    let s = solver.solve(&q, &targets, DT_SECS).unwrap();
    let v_max = m.body_velocity_rad_per_sec();
    let mut saturated = false;
    for i in WAIST_AND_ARMS {
        let limit = 0.05 * v_max[i];
        assert!(
            s.qd_body_rad_per_sec[i].abs() <= limit * (1.0 + 1e-9),
            "joint {i}"
        );
        saturated |= s.qd_body_rad_per_sec[i].abs() > 0.9 * limit;
    }
    assert!(saturated, "a 30 cm jump should saturate some joint");
}

#[test]
fn starts_outside_limits_and_moves_back() {
    let m = model();
    let solver = IkSolver::new(&m, IkConfig::default()).unwrap();
    let mut q = m.default_body();
    let elbow = 18;
    q[elbow] = m.body_upper_rad()[elbow] + 0.2;
    let s = solver.solve(&q, &IkTargets::default(), DT_SECS).unwrap();
    assert!(within_limits(&m, &s.q_body));
}

#[test]
fn non_finite_inputs_are_errors() {
    let m = model();
    let solver = IkSolver::new(&m, IkConfig::default()).unwrap();
    let q = m.default_body();
    let mut bad = Isometry3::identity();
    bad.translation.vector.x = f64::NAN;
    let targets = IkTargets {
        base_from_right_wrist: Some(bad),
        ..IkTargets::default()
    };
    assert!(matches!(
        solver.solve(&q, &targets, DT_SECS),
        Err(IkError::NonFiniteTarget("right_wrist"))
    ));
    let mut q_bad = q;
    q_bad[20] = f64::INFINITY;
    assert!(matches!(
        solver.solve(&q_bad, &IkTargets::default(), DT_SECS),
        Err(IkError::NonFiniteState(20))
    ));
    for dt in [0.0, -DT_SECS, f64::NAN] {
        assert!(matches!(
            solver.solve(&q, &IkTargets::default(), dt),
            Err(IkError::BadTimeStep(_))
        ));
    }
    let mut solver = solver;
    assert!(solver.set_posture(&q_bad).is_err());
}

#[test]
fn bad_config_is_rejected() {
    let m = model();
    for config in [
        IkConfig {
            damping: 0.0,
            ..IkConfig::default()
        },
        IkConfig {
            task_gain: 1.5,
            ..IkConfig::default()
        },
        IkConfig {
            posture_weight: f64::NAN,
            ..IkConfig::default()
        },
    ] {
        assert!(matches!(
            IkSolver::new(&m, config),
            Err(IkError::BadConfig(_))
        ));
    }
}

#[test]
fn head_orientation_is_tracked_by_the_waist() {
    let m = model();
    let start = m.forward(&m.default_body(), &m.default_hands());
    let turn = UnitQuaternion::from_euler_angles(0.0, 0.2, 0.4);
    let target = offset(start.base_from_head(), Vector3::zeros(), turn);
    let targets = IkTargets {
        base_from_head: Some(target),
        ..IkTargets::default()
    };
    let solver = IkSolver::new(&m, IkConfig::default()).unwrap();
    let mut q = m.default_body();
    let mut last = None;
    for _ in 0..20 {
        let s = solver.solve(&q, &targets, DT_SECS).unwrap();
        q = s.q_body;
        last = s.head_error;
    }
    let err = last.unwrap();
    assert!(
        err.orientation_rad < 0.02,
        "head orientation error {} rad",
        err.orientation_rad
    );
    assert!(q[12] > 0.2, "waist yaw should turn, got {}", q[12]);
}
