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

/// A command to stand at the robot file's standing height on the default posture.
pub(super) fn stand(model: &RobotModel) -> BodyCommand {
    BodyCommand {
        base_height_m: model.standing_base_height_m(),
        body_target_rad: model.default_body(),
        hand_target_rad: model.default_hands(),
        ..BodyCommand::default()
    }
}

/// Steps `w` for `ticks` ticks with every robot commanded to stand.
pub(super) fn stand_all(w: &mut ArticulatedWorld, ticks: usize) {
    let cmd = stand(&w.model);
    for _ in 0..ticks {
        for r in 0..w.robot_count() {
            w.apply(r, &cmd).unwrap();
        }
        w.step(DEFAULT_PERIOD_SECS);
    }
}

/// Where robot `r`'s base is.
fn base_position(w: &ArticulatedWorld, r: usize) -> v1::Vec3 {
    w.robot_state(r)
        .unwrap()
        .world_from_base
        .unwrap()
        .position_m
        .unwrap()
}

fn pos(b: &v1::BodyState) -> [f64; 3] {
    let p = b.world_from_body.unwrap().position_m.unwrap();
    [p.x, p.y, p.z]
}

#[test]
fn robots_stand_and_arms_reach_their_default_posture() {
    let mut w = world("bottle-handoff", 1);
    let model = Arc::clone(&w.model);
    stand_all(&mut w, 100);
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
            let mut c = stand(&model);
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
            ..stand(&model)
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
            ..stand(&model)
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
        // Roll and pitch are free: the walking base sways a little, and it leans under its arms.
        assert!(
            measured.x.abs() < 0.05 && measured.y.abs() < 0.05,
            "{measured:?}"
        );
        let g = rs.projected_gravity.unwrap();
        assert!(g.z < -0.998, "base tilted: gravity in base {g:?}");
    }
}

#[test]
fn a_resting_bottle_presses_on_its_table_with_its_weight_at_the_table_top() {
    let mut w = world("bottle-handoff", 1);
    let model = Arc::clone(&w.model);
    let stand = stand(&model);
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

/// Both soles of robot `r` in the world, from the model's FK of its reported joints and base.
fn soles_from_state(w: &ArticulatedWorld, r: usize) -> [nalgebra::Vector3<f64>; 2] {
    let rs = w.robot_state(r).unwrap();
    let q_body: [f64; mate_proto::BODY_JOINTS] =
        rs.body_joint_position_rad.as_slice().try_into().unwrap();
    let q_hands: [f64; mate_proto::HAND_JOINTS] =
        rs.hand_joint_position_rad.as_slice().try_into().unwrap();
    let base = rs.world_from_base.unwrap();
    let (p, q) = (base.position_m.unwrap(), base.orientation.unwrap());
    let world_from_base = Isometry3::from_parts(
        Translation3::new(p.x, p.y, p.z),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
    );
    let poses = w.model.forward(&q_body, &q_hands);
    ["left_sole", "right_sole"].map(|n| {
        (world_from_base * poses.base_from_name(n).unwrap())
            .translation
            .vector
    })
}

/// Whether robot `r`'s sole link `side` touches the floor in the physics (floor contacts are not
/// published in `WorldState.contacts`).
fn foot_on_floor(w: &ArticulatedWorld, r: usize, side: usize) -> bool {
    let sole = ["left_sole", "right_sole"][side];
    let link = w.model.link_of(w.model.frame_id(sole).unwrap());
    w.physics.narrow_phase.contact_pairs().any(|pair| {
        let of = |h| w.physics.colliders.get(h).and_then(|c| untag(c.user_data));
        let pair_of = (of(pair.collider1), of(pair.collider2));
        pair.has_any_active_contact()
            && (pair_of == (Some(Entity::Robot(r, link)), Some(Entity::Floor))
                || pair_of == (Some(Entity::Floor), Some(Entity::Robot(r, link))))
    })
}

/// The leg joints of robot `r`'s reported state and of its applied command.
fn legs(w: &ArticulatedWorld, r: usize) -> (Vec<f64>, Vec<f64>) {
    let rs = w.robot_state(r).unwrap();
    let applied = rs.applied_command.unwrap();
    (
        rs.body_joint_position_rad[..12].to_vec(),
        applied.body_joint_target_rad[..12].to_vec(),
    )
}

/// The gait (issue 19): a robot commanded 0.4 m/s forward for 3 s steps, each stance foot stays
/// where it was put down (< 2 cm, measured from the FK of the published state and base pose),
/// the feet are on the floor, the applied command's leg targets are the gait's, and standing
/// still (before and after) keeps the legs constant at the standing posture.
#[test]
fn a_robot_commanded_forward_steps_with_planted_stance_feet_on_the_floor() {
    let mut scene = load_scene("bottle-handoff").unwrap();
    // Robot 0 turned away from its table: 1.2 m of open floor ahead.
    scene.robots[0].spawn_yaw_rad = std::f64::consts::PI;
    let mut w = ArticulatedWorld::open(scene, 1).unwrap();
    let model = Arc::clone(&w.model);
    let stand = stand(&model);
    let walk = BodyCommand {
        base_vx_mps: 0.4,
        ..stand.clone()
    };
    let start = base_position(&w, 0);
    // Standing: the legs stay near the standing posture. They keep the soles planted under a
    // base that settles into a ~0.02 rad lean under its arms' weight in its first 0.3 s (the
    // balancing support), and the pelvis moves ~2 mm while it does: the nearly straight knee
    // turns 0.05 rad for it.
    for _ in 0..25 {
        w.apply(0, &stand).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
        let (q, applied) = legs(&w, 0);
        for (i, v) in q.iter().chain(&applied).enumerate() {
            let off = (v - model.default_body()[i % 12]).abs();
            assert!(off < 0.1, "leg joint {i} at {v}");
        }
    }
    let mut trace = Vec::new();
    for _ in 0..150 {
        w.apply(0, &walk).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
        let (q, applied) = legs(&w, 0);
        let on_floor = [foot_on_floor(&w, 0, 0), foot_on_floor(&w, 0, 1)];
        trace.push((soles_from_state(&w, 0), q, applied, on_floor));
    }
    let end = base_position(&w, 0);
    let walked = (end.x - start.x).hypot(end.y - start.y);
    assert!(walked > 1.1, "the base walked {walked} m in 3 s at 0.4 m/s");
    for side in 0..2 {
        // Down: the sole within a millimetre of the floor (z = 0); each stance interval's
        // largest distance from where the foot came down is its slide.
        let (mut stances, mut swings, mut apex) = (0, 0, 0.0f64);
        let mut worst_slide = 0.0f64;
        let mut anchor: Option<nalgebra::Vector3<f64>> = None;
        for (soles, _, _, on_floor) in &trace {
            let p = soles[side];
            if p.z < 1e-3 {
                assert!(p.z > -0.01, "sole {side} {} m into the floor", -p.z);
                assert!(
                    on_floor[side],
                    "sole {side} down but not touching the floor"
                );
                let a = *anchor.get_or_insert_with(|| {
                    stances += 1;
                    p
                });
                worst_slide = worst_slide.max((p - a).norm());
            } else {
                if anchor.take().is_some() || swings == 0 {
                    swings += 1;
                }
                apex = apex.max(p.z);
            }
        }
        eprintln!(
            "sole {side}: {stances} stances, {swings} swings, apex {apex:.3} m, worst slide \
             {worst_slide:.2e} m"
        );
        assert!(
            stances >= 3 && swings >= 2,
            "sole {side}: {stances} stances, {swings} swings"
        );
        assert!(
            worst_slide < 0.02,
            "sole {side} slid {worst_slide} m in a stance"
        );
        assert!(apex > 0.04, "sole {side} cleared only {apex} m");
    }
    // The legs step: hip pitch and knee sweep, and the applied command's leg targets are the
    // legs the gait put there (the servo follows them).
    for i in [0, 3, 6, 9] {
        let (lo, hi) = trace.iter().fold((f64::MAX, f64::MIN), |(lo, hi), t| {
            (lo.min(t.1[i]), hi.max(t.1[i]))
        });
        assert!(
            hi - lo > 0.2,
            "leg joint {i} moved over only {} rad",
            hi - lo
        );
    }
    let lag = trace
        .iter()
        .flat_map(|t| t.1.iter().zip(&t.2).map(|(q, a)| (q - a).abs()))
        .fold(0.0f64, f64::max);
    // The servo's 6 rad/s limit can hold a fast (the shortened first) swing back a little.
    eprintln!("largest lag of the reported legs behind the applied targets: {lag:.3} rad");
    assert!(
        lag < 0.1,
        "reported legs {lag} rad from the applied targets"
    );
    // Stopping: within two strides the robot stands still again on constant legs.
    let mut last = Vec::new();
    for t in 0..150 {
        w.apply(0, &stand).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
        let (q, _) = legs(&w, 0);
        if t >= 120 {
            if let Some(before) = last.last() {
                let change = q
                    .iter()
                    .zip(before)
                    .map(|(a, b): (&f64, &f64)| (a - b).abs())
                    .fold(0.0, f64::max);
                // Still settling from the walk (measured up to 1.8e-4 rad a tick 2.4 s after the stop);
                // the standing block above holds the posture while the base settles into its lean.
                assert!(
                    change < 1e-3,
                    "standing legs changed {change} rad in a tick"
                );
            }
            last.push(q);
        }
    }
    // Within the lean's share of the standing posture (the base leans ~0.02 rad, the hips and
    // ankles take it up, measured 0.031 rad at most).
    for (i, v) in last[0].iter().enumerate() {
        assert!(
            (v - model.default_body()[i]).abs() < 0.05,
            "leg joint {i} at {v}"
        );
    }
}
