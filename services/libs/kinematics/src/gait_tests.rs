//! Tests of the gait and the leg IK ([`super`]).

use super::*;

fn model() -> RobotModel {
    RobotModel::builtin_g1().unwrap()
}

/// A base at standing height somewhere on the floor, turned.
fn base_at_standing(m: &RobotModel) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(0.3, -0.2, m.standing_base_height_m()),
        Vector3::z() * 0.4,
    )
}

/// The sole of `side` through the whole model's FK, with `q_leg` on that leg.
fn model_sole(m: &RobotModel, side: Side, q_leg: &[f64; LEG_JOINTS]) -> Isometry3<f64> {
    let mut q = m.default_body();
    let (range, name) = match side {
        Side::Left => (LEFT_LEG, "left_sole"),
        Side::Right => (RIGHT_LEG, "right_sole"),
    };
    q[range].copy_from_slice(q_leg);
    *m.forward(&q, &m.default_hands())
        .base_from_name(name)
        .unwrap()
}

fn legs_of(q: &[f64; 12], side: Side) -> [f64; LEG_JOINTS] {
    std::array::from_fn(|k| q[side.index() * LEG_JOINTS + k])
}

#[test]
fn the_leg_chain_is_the_model_fk() {
    let m = model();
    for side in [Side::Left, Side::Right] {
        let chain = LegChain::new(&m, side).unwrap();
        for t in 0..50 {
            let q: [f64; LEG_JOINTS] =
                std::array::from_fn(|k| 0.6 * ((t * 7 + k * 3) as f64 * 0.37).sin());
            let q = chain.clamp(&q);
            let (a, b) = (chain.forward(&q), model_sole(&m, side, &q));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        }
    }
}

/// Foot poses from a grid of leg configurations spanning walking and crouching, solved from
/// the standing posture: the model's FK of every solution is within 1 mm and 1 mrad of the
/// target, and every solution is within the joint limits.
#[test]
fn ik_round_trips_fk_within_a_millimetre_over_a_grid_of_reachable_poses() {
    let m = model();
    let (mut worst_m, mut worst_rad, mut n) = (0.0f64, 0.0f64, 0);
    for side in [Side::Left, Side::Right] {
        let chain = LegChain::new(&m, side).unwrap();
        // Roll and yaw are mirrored on the right leg, as are their limits.
        let mirror = if side == Side::Left { 1.0 } else { -1.0 };
        for hp in [-0.8, -0.4, 0.0, 0.3] {
            for hr in [-0.15, 0.0, 0.3] {
                for hy in [-0.3, 0.0, 0.3] {
                    for kn in [0.15, 0.7, 1.4] {
                        for ap in [-0.5, 0.0, 0.3] {
                            for ar in [-0.2, 0.0, 0.2] {
                                let q = [hp, mirror * hr, mirror * hy, kn, ap, mirror * ar];
                                let target = chain.forward(&q);
                                let sol = chain.solve(&target, &chain.default_rad());
                                let reached = model_sole(&m, side, &sol.q_rad);
                                let e_m =
                                    (reached.translation.vector - target.translation.vector).norm();
                                let e_rad = reached.rotation.angle_to(&target.rotation);
                                assert!(
                                    e_m < 1e-3 && e_rad < 1e-3,
                                    "{side:?} {q:?}: {e_m} m, {e_rad} rad"
                                );
                                assert_eq!(sol.q_rad, chain.clamp(&sol.q_rad));
                                for k in 0..LEG_JOINTS {
                                    let j = m.body_joint(side.index() * 6 + k).unwrap();
                                    assert!((j.lower_rad..=j.upper_rad).contains(&sol.q_rad[k]));
                                }
                                worst_m = worst_m.max(e_m);
                                worst_rad = worst_rad.max(e_rad);
                                n += 1;
                            }
                        }
                    }
                }
            }
        }
    }
    eprintln!("{n} poses, worst {worst_m:e} m, {worst_rad:e} rad");
}

#[test]
fn ik_of_unreachable_targets_stays_within_the_limits() {
    let m = model();
    let chain = LegChain::new(&m, Side::Left).unwrap();
    let standing = chain.forward(&chain.default_rad());
    let far = [
        Isometry3::new(Vector3::new(0.0, 0.1, -1.2), Vector3::zeros()),
        Isometry3::new(Vector3::new(0.6, 0.1, -0.4), Vector3::zeros()),
        Isometry3::new(Vector3::new(0.0, -0.4, -0.6), Vector3::zeros()),
        standing * Isometry3::rotation(Vector3::x() * 3.0),
    ];
    for target in far {
        let sol = chain.solve(&target, &chain.default_rad());
        assert!(sol.q_rad.iter().all(|v| v.is_finite()));
        assert_eq!(sol.q_rad, chain.clamp(&sol.q_rad), "{target:?}");
        assert!(sol.position_error_m > 0.01 || sol.rotation_error_rad > 0.1);
    }
}

#[test]
fn standing_still_gives_the_standing_posture_exactly() {
    let m = model();
    let base = base_at_standing(&m);
    let mut gait = Gait::new(&m, GaitConfig::default(), &base).unwrap();
    let standing = gait.standing_legs_rad();
    assert_eq!(&standing[..], &m.default_body()[..12]);
    // Below the idle thresholds is still standing.
    let creep = GaitCommand {
        vx_mps: 0.01,
        vy_mps: 0.0,
        yaw_rate_radps: 0.02,
    };
    for (t, cmd) in [GaitCommand::default(), creep]
        .iter()
        .cycle()
        .take(200)
        .enumerate()
    {
        let out = gait.step(0.02, &base, cmd);
        assert_eq!(out.q_legs_rad, standing, "tick {t}");
        assert_eq!(out.stance, [true, true]);
        assert!(!out.walking);
    }
}

/// Steps `gait` for `secs` with a base that moves exactly as commanded; every tick's output
/// with the base pose it was computed for.
fn walk(
    gait: &mut Gait,
    base: &mut Isometry3<f64>,
    cmd: GaitCommand,
    secs: f64,
) -> Vec<(GaitOutput, Isometry3<f64>)> {
    let dt = 0.02;
    (0..(secs / dt).round() as usize)
        .map(|_| {
            *base *= planar_motion(&cmd, dt);
            (gait.step(dt, base, &cmd), *base)
        })
        .collect()
}

/// Each foot's swing intervals, as (first tick, last tick).
fn swings(ticks: &[(GaitOutput, Isometry3<f64>)], s: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (t, (o, _)) in ticks.iter().enumerate() {
        match (o.stance[s], start) {
            (false, None) => start = Some(t),
            (true, Some(a)) => {
                out.push((a, t - 1));
                start = None;
            }
            _ => {}
        }
    }
    out
}

#[test]
fn a_forward_walk_at_the_tasks_top_speed_alternates_stance_and_swing() {
    let m = model();
    let mut base = base_at_standing(&m);
    let start = base;
    let mut gait = Gait::new(&m, GaitConfig::default(), &base).unwrap();
    // The scripted pilots walk at 0.3-0.4 m/s (`mate_pilot::tasks`).
    let cmd = GaitCommand {
        vx_mps: 0.4,
        ..GaitCommand::default()
    };
    let ticks = walk(&mut gait, &mut base, cmd, 5.0);
    let (left, right) = (swings(&ticks, 0), swings(&ticks, 1));
    assert!(left.len() >= 4 && right.len() >= 4, "{left:?} {right:?}");
    // Never both feet up, and the swings alternate: left, right, left, ...
    assert!(ticks.iter().all(|(o, _)| o.stance[0] || o.stance[1]));
    let mut starts: Vec<(usize, usize)> = left.iter().map(|w| (w.0, 0)).collect();
    starts.extend(right.iter().map(|w| (w.0, 1)));
    starts.sort();
    assert!(starts.windows(2).all(|w| w[0].1 != w[1].1), "{starts:?}");
    // Each swing takes 45 % of the 0.8 s stride: 18 ticks, give or take the tick grid.
    for w in left.iter().skip(1).chain(&right) {
        assert!((17..=19).contains(&(w.1 - w.0 + 1)), "{w:?}");
    }
    let standing = gait.standing_legs_rad();
    for side in [Side::Left, Side::Right] {
        let s = side.index();
        // A stance foot does not move in the world (the model's FK of the joints), a swing
        // foot clears the ground by about the step height.
        let mut anchor: Option<Vector3<f64>> = None;
        let mut apex: f64 = 0.0;
        // The largest slide of each stance, with the tick it started.
        let mut slides: Vec<(usize, f64)> = Vec::new();
        let ground = (start * gait.base_from_standing_sole[s]).translation.z;
        for (t, (o, b)) in ticks.iter().enumerate() {
            let sole = (b * model_sole(&m, side, &legs_of(&o.q_legs_rad, side)))
                .translation
                .vector;
            if o.stance[s] {
                let a = *anchor.get_or_insert_with(|| {
                    slides.push((t, 0.0));
                    sole
                });
                if let Some(last) = slides.last_mut() {
                    last.1 = last.1.max((sole - a).norm());
                }
            } else {
                anchor = None;
                apex = apex.max(sole.z - ground);
            }
        }
        assert!((apex - 0.06).abs() < 0.005, "{side:?} apex {apex}");
        eprintln!("{side:?} stance slides (start tick, m): {slides:?}");
        // The trailing foot of the first stride carries the base from a standstill to full
        // speed and may run out of reach; a later stance needs ±0.088 m at this speed, at the
        // edge of a level sole's reach at standing height (measured: 1.8 mm of slide).
        for (i, (t, slid)) in slides.iter().enumerate() {
            let bound = if i == 0 { 0.02 } else { 0.005 };
            assert!(*slid < bound, "{side:?} stance from tick {t} slid {slid} m");
        }
        // The legs really move: hip pitch and knee sweep.
        for k in [0, 3] {
            let i = s * LEG_JOINTS + k;
            let range = ticks
                .iter()
                .map(|(o, _)| o.q_legs_rad[i] - standing[i])
                .fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
            assert!(range.1 - range.0 > 0.2, "joint {i} range {range:?}");
        }
    }
    // Stopping: within two and a half strides the feet are down under the hips.
    let stop = walk(&mut gait, &mut base, GaitCommand::default(), 3.0);
    let stopped = stop.iter().position(|(o, _)| !o.walking).unwrap();
    assert!(stopped <= 125, "stopped after {stopped} ticks");
    let (last, _) = stop.last().unwrap();

    assert_eq!(last.stance, [true, true]);
    for (q, d) in last.q_legs_rad.iter().zip(standing) {
        assert!((q - d).abs() < 1e-4, "{:?}", last.q_legs_rad);
    }
    // The base travelled 2 m while walking.
    let travelled = (base.translation.vector - start.translation.vector)
        .xy()
        .norm();
    assert!((travelled - 2.0).abs() < 1e-6, "{travelled}");
}

#[test]
fn turning_in_place_turns_the_feet_with_the_base() {
    let m = model();
    let mut base = base_at_standing(&m);
    let mut gait = Gait::new(&m, GaitConfig::default(), &base).unwrap();
    let cmd = GaitCommand {
        yaw_rate_radps: 0.5,
        ..GaitCommand::default()
    };
    let ticks = walk(&mut gait, &mut base, cmd, 4.0);
    assert!(swings(&ticks, 0).len() >= 3 && swings(&ticks, 1).len() >= 3);
    walk(&mut gait, &mut base, GaitCommand::default(), 3.0);
    let out = gait.step(0.02, &base, &GaitCommand::default());
    assert!(!out.walking);
    for s in 0..2 {
        let turn = wrap_angle(yaw_of(&out.world_from_sole[s]) - yaw_of(&base));
        assert!(
            turn.abs() < 1e-6,
            "foot {s} turned {turn} rad from the base"
        );
    }
}

#[test]
fn a_standing_foot_pushed_from_under_its_hip_is_re_placed() {
    let m = model();
    let mut base = base_at_standing(&m);
    let mut gait = Gait::new(&m, GaitConfig::default(), &base).unwrap();
    // The base is pushed 6 cm sideways while the command stays idle.
    base *= Isometry3::translation(0.0, 0.06, 0.0);
    let out = gait.step(0.02, &base, &GaitCommand::default());
    assert!(out.walking);
    let ticks = walk(&mut gait, &mut base, GaitCommand::default(), 3.0);
    assert!(!ticks.last().unwrap().0.walking);
    assert_eq!(swings(&ticks, 0).len(), 1);
    assert_eq!(swings(&ticks, 1).len(), 1);
    let standing = gait.standing_legs_rad();
    for (q, d) in ticks.last().unwrap().0.q_legs_rad.iter().zip(standing) {
        assert!((q - d).abs() < 1e-4);
    }
}

/// An imposed state moves the base: replanted there, the gait stands on the imposed legs under
/// the new base instead of reaching back to its old footholds a metre away.
#[test]
fn a_replanted_gait_stands_on_the_replanted_legs() {
    let m = model();
    let base = base_at_standing(&m);
    let mut gait = Gait::new(&m, GaitConfig::default(), &base).unwrap();
    let legs = gait.standing_legs_rad();
    let moved = Isometry3::translation(1.0, -0.5, 0.0) * base;
    gait.replant(&moved, &legs);
    let out = gait.step(0.02, &moved, &GaitCommand::default());
    for (k, (got, want)) in out.q_legs_rad.iter().zip(&legs).enumerate() {
        assert!((got - want).abs() < 1e-6, "leg joint {k}: {got} vs {want}");
    }
    for side in [Side::Left, Side::Right] {
        let planted = moved * model_sole(&m, side, &legs_of(&legs, side));
        let d = (out.world_from_sole[side.index()].translation.vector - planted.translation.vector)
            .norm();
        assert!(d < 1e-6, "{side:?} sole {d} m from where the legs put it");
    }
}
