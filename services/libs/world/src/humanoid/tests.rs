//! Tests of the articulated world: stability, determinism, contacts, grasp assist, fuzzing.

use super::*;
use mate_scene::load_scene;
use prost::Message;

fn world(task: &str, seed: u64) -> ArticulatedWorld {
    ArticulatedWorld::open(load_scene(task).unwrap(), seed).unwrap()
}

fn body<'a>(s: &'a v1::WorldState, name: &str) -> &'a v1::BodyState {
    s.bodies.iter().find(|b| b.name == name).unwrap()
}

fn pos(b: &v1::BodyState) -> [f64; 3] {
    let p = b.world_from_body.unwrap().position_m.unwrap();
    [p.x, p.y, p.z]
}

#[test]
fn robots_stand_and_arms_reach_their_default_posture() {
    let mut w = world("bottle-handoff", 1);
    let model = Arc::clone(&w.model);
    let cmd = BodyCommand {
        base_height_m: model.standing_base_height_m(),
        body_target_rad: model.default_body(),
        hand_target_rad: model.default_hands(),
        ..BodyCommand::default()
    };
    for _ in 0..100 {
        w.apply(0, &cmd).unwrap();
        w.apply(1, &cmd).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
    }
    let s = w.world_state();
    let base = pos(body(&s, "robot0/pelvis"));
    assert!(
        (base[2] - model.standing_base_height_m()).abs() < 0.03,
        "{base:?}"
    );
    let rs = w.robot_state(0).unwrap();
    for (i, q) in rs.body_joint_position_rad.iter().enumerate().skip(15) {
        assert!(
            (q - model.default_body()[i]).abs() < 0.15,
            "joint {i} at {q}, default {}",
            model.default_body()[i]
        );
    }
    eprintln!("{:?}", pos(body(&s, "robot0/left_wrist_yaw_link")));
}

#[test]
fn same_seed_same_bytes() {
    let run = |seed| {
        let mut w = world("bottle-handoff", seed);
        let mut out = Vec::new();
        for t in 0..60 {
            let mut c = BodyCommand {
                base_vx_mps: 0.2,
                base_height_m: 0.75,
                ..BodyCommand::default()
            };
            c.body_target_rad[15] = -0.5 * (t as f64 * 0.1).sin();
            w.apply(0, &c).unwrap();
            w.step(DEFAULT_PERIOD_SECS);
            out.push(w.world_state().encode_to_vec());
        }
        out
    };
    let a = run(3);
    assert_eq!(a, run(3));
    assert_ne!(a[0], run(4)[0]);
}

#[test]
fn extreme_commands_never_make_the_world_non_finite() {
    let mut w = world("bottle-handoff", 2);
    let mut rng = SplitMix64::new(9);
    let extreme = [
        f64::MAX,
        -f64::MAX,
        1e300,
        -1e300,
        f64::NAN,
        f64::INFINITY,
        0.0,
        1e6,
    ];
    let mut clamped = 0;
    for _ in 0..2000 {
        for r in 0..w.robot_count() {
            let mut pick = || extreme[(rng.next_u64() % extreme.len() as u64) as usize];
            let mut c = BodyCommand {
                base_vx_mps: pick(),
                base_vy_mps: pick(),
                base_yaw_rate_radps: pick(),
                base_height_m: pick(),
                torso_roll_rad: pick(),
                torso_pitch_rad: pick(),
                ..BodyCommand::default()
            };
            for q in c
                .body_target_rad
                .iter_mut()
                .chain(c.body_velocity_radps.iter_mut())
                .chain(c.hand_target_rad.iter_mut())
            {
                *q = pick();
            }
            clamped += w.apply(r, &c).unwrap();
        }
        w.step(DEFAULT_PERIOD_SECS);
        let s = w.world_state();
        for b in &s.bodies {
            let p = pos(b);
            assert!(p.iter().all(|v| v.is_finite()), "{} at {p:?}", b.name);
        }
        for r in 0..w.robot_count() {
            let st = w.robot_state(r).unwrap();
            assert!(
                st.body_joint_position_rad
                    .iter()
                    .chain(&st.hand_joint_position_rad)
                    .all(|v| v.is_finite())
            );
        }
    }
    assert!(clamped > 10_000, "only {clamped} values clamped");
    // Flailing can still end the episode (a fall, or the arm solver diverging and freezing the
    // world); whatever happened, nothing non-finite was published.
    eprintln!("fuzzed episode outcome: {:?}", w.outcome());
}

/// Regression: arm targets that jump between the joint limits every tick (what a clamped ±1e300
/// becomes) used to reach the arm motors as steps; the arms spun up past their limits and the
/// multibody's velocities diverged to NaN within a few ticks (a panic inside rapier's motor
/// constraint). The physics itself is checked here, not the published (sanitised) state.
#[test]
fn arm_targets_flipping_between_joint_limits_keep_the_multibody_finite() {
    let mut w = world("bottle-handoff", 2);
    let model = Arc::clone(&w.model);
    let mut max_speed = 0.0f32;
    for t in 0..300 {
        for r in 0..w.robot_count() {
            let mut c = BodyCommand {
                base_height_m: model.standing_base_height_m(),
                body_target_rad: model.default_body(),
                hand_target_rad: model.default_hands(),
                ..BodyCommand::default()
            };
            // Every arm joint and finger alternates between its two limits, out of phase.
            for (k, q) in c.body_target_rad[15..]
                .iter_mut()
                .chain(c.hand_target_rad.iter_mut())
                .enumerate()
            {
                *q = if (t + k + r) % 2 == 0 { 1e300 } else { -1e300 };
            }
            w.apply(r, &c).unwrap();
        }
        w.step(DEFAULT_PERIOD_SECS);
        for (_, b) in w.physics.bodies.iter() {
            assert!(
                b.translation().is_finite() && b.linvel().is_finite() && b.angvel().is_finite(),
                "tick {t}: non-finite body"
            );
            max_speed = max_speed.max(b.angvel().length());
        }
        for robot in &w.robots {
            for arm in &robot.arms {
                for j in &arm.joints {
                    let (mb, link) = w.physics.multibody_joints.get(j.handle).unwrap();
                    let q = mb.link(link).unwrap().joint.coords()[3];
                    assert!(q.is_finite(), "tick {t}: joint coordinate {q}");
                    // Within its limits, give or take the solver's softness.
                    assert!(
                        q >= j.lower_rad - 0.1 && q <= j.upper_rad + 0.1,
                        "tick {t}: joint at {q} outside [{}, {}]",
                        j.lower_rad,
                        j.upper_rad
                    );
                }
            }
        }
    }
    // The slewed setpoints keep the arms at servo speeds, far from a divergence.
    assert!(max_speed < 100.0, "a body spun at {max_speed} rad/s");
}

/// Regression: the arm multibodies are rooted on a kinematic mount that follows the base; a
/// mount moved with `set_next_kinematic_position` stayed where it was (rapier resets a
/// multibody root's next pose), so a walking robot left its arms behind and was dragged over.
#[test]
fn arms_follow_a_walking_base() {
    let run = |vx: f64, wz: f64| {
        let mut w = world("bottle-handoff", 1);
        let model = Arc::clone(&w.model);
        let c = BodyCommand {
            base_vx_mps: vx,
            base_yaw_rate_radps: wz,
            base_height_m: model.standing_base_height_m(),
            body_target_rad: model.default_body(),
            hand_target_rad: model.default_hands(),
            ..BodyCommand::default()
        };
        for _ in 0..100 {
            w.apply(1, &c).unwrap();
            w.step(DEFAULT_PERIOD_SECS);
        }
        let s = w.world_state();
        let pelvis = body(&s, "robot1/pelvis").world_from_body.unwrap();
        let p = pos(body(&s, "robot1/right_wrist_yaw_link"));
        let b = pelvis.position_m.unwrap();
        let q = pelvis.orientation.unwrap();
        let iso = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(b.x, b.y, b.z),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q.w, q.x, q.y, q.z,
            )),
        );
        (
            (iso.inverse() * nalgebra::Point3::new(p[0], p[1], p[2])).coords,
            [b.x, b.y],
        )
    };
    let (standing, start) = run(0.0, 0.0);
    let (walking, end) = run(0.3, 0.3);
    let walked = (end[0] - start[0]).hypot(end[1] - start[1]);
    assert!(walked > 0.25, "the base walked only {walked} m");
    let lag = (walking - standing).norm();
    assert!(
        lag < 0.02,
        "walking moved the wrist {lag} m in the base frame"
    );
}

/// Regression: the base's yaw servo applied a torque impulse scaled by the principal moment
/// about z; the base's principal frame is not aligned with z, and a commanded -0.3 rad/s turned
/// the robot at +2.1 rad/s while roll and pitch crept in.
#[test]
fn yaw_rate_follows_the_command() {
    for wz in [-0.3, 0.5] {
        let mut w = world("bottle-handoff", 1);
        let model = Arc::clone(&w.model);
        let c = BodyCommand {
            base_vx_mps: 0.2,
            base_yaw_rate_radps: wz,
            base_height_m: model.standing_base_height_m(),
            body_target_rad: model.default_body(),
            hand_target_rad: model.default_hands(),
            ..BodyCommand::default()
        };
        for _ in 0..50 {
            w.apply(1, &c).unwrap();
            w.step(DEFAULT_PERIOD_SECS);
        }
        let rs = w.robot_state(1).unwrap();
        let measured = rs.base_angular_velocity_radps.unwrap();
        assert!(
            (measured.z - wz).abs() < 0.02,
            "commanded {wz}, turning at {}",
            measured.z
        );
        assert!(
            measured.x.abs() < 1e-3 && measured.y.abs() < 1e-3,
            "{measured:?}"
        );
        let g = rs.projected_gravity.unwrap();
        assert!(g.z < -0.999, "base tilted: gravity in base {g:?}");
    }
}

#[test]
fn a_resting_bottle_presses_on_its_table_with_its_weight_at_the_table_top() {
    let mut w = world("bottle-handoff", 1);
    let model = Arc::clone(&w.model);
    let stand = BodyCommand {
        base_height_m: model.standing_base_height_m(),
        body_target_rad: model.default_body(),
        hand_target_rad: model.default_hands(),
        ..BodyCommand::default()
    };
    for _ in 0..50 {
        w.apply(0, &stand).unwrap();
        w.apply(1, &stand).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
    }
    let s = w.world_state();
    let c = s
        .contacts
        .iter()
        .find(|c| (c.body_a.as_str(), c.body_b.as_str()) == ("bottle", "table"))
        .expect("the bottle rests on the table");
    // Sum of normal impulses over the tick / period: the weight (0.4 kg × 9.81 m/s²).
    let weight_n = 0.4 * 9.81;
    assert!(
        (c.normal_force_n - weight_n).abs() < 0.1 * weight_n,
        "{} N against {weight_n} N",
        c.normal_force_n
    );
    // The point lies at the table top (0.75 m), under the bottle.
    let p = c.point_m.expect("point");
    let bottle = pos(body(&s, "bottle"));
    assert!((p.z - 0.75).abs() < 0.01, "{p:?}");
    assert!(
        (p.x - bottle[0]).hypot(p.y - bottle[1]) < 0.04,
        "{p:?} vs {bottle:?}"
    );
    for c in &s.contacts {
        assert!(
            c.normal_force_n.is_finite() && c.normal_force_n >= 0.0,
            "{c:?}"
        );
    }
}
