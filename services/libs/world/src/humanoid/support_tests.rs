//! Tests of the base support: loads tilt the base, a push past the feet's hold fells it.

use super::tests::{stand, stand_all};
use super::*;
use mate_scene::load_scene;

fn world(task: &str, seed: u64) -> ArticulatedWorld {
    let model = Arc::new(RobotModel::builtin_g1().unwrap());
    ArticulatedWorld::with_support(
        load_scene(task).unwrap(),
        model,
        seed,
        SupportModel::Balancing,
    )
}

/// The tilt of robot `r`'s base from its published projected gravity (rad).
fn tilt_rad(w: &ArticulatedWorld, r: usize) -> f64 {
    let g = w.robot_state(r).unwrap().projected_gravity.unwrap();
    (-g.z / (g.x * g.x + g.y * g.y + g.z * g.z).sqrt())
        .clamp(-1.0, 1.0)
        .acos()
}

/// What a push of `force_n` for `secs` at robot 0's chest does: a weightless 5 kg plate pressed
/// against the torso from the front with that force, through real contacts. Returns the largest
/// tilt (rad), how far the base moved (m) and whether robot 0 fell (a `RobotFell` event and a
/// failed episode). The plate's colliders carry no entity tag (the floor's), so it makes no
/// contact events; the support measures its push like any other contact on the base.
fn push(force_n: f32, secs: f64) -> (f64, f64, bool) {
    let mut w = world("bottle-handoff", 1);
    stand_all(&mut w, 50);
    let base = w.robots[0].base;
    let (start, forward) = {
        let b = w.physics.bodies.get(base).unwrap();
        (b.translation(), *b.rotation() * Vector::X)
    };
    let chest = start + forward * 0.124 + Vector::new(0.0, 0.0, 0.35);
    let plate = w.physics.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(chest)
            .rotation(Vector::new(
                0.0,
                0.0,
                convert::yaw_and_tilt(w.physics.bodies.get(base).unwrap().rotation()).0 as f32,
            ))
            .gravity_scale(0.0)
            .lock_rotations()
            .can_sleep(false),
    );
    w.physics.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.05, 0.2, 0.1)
            .mass(5.0)
            .collision_groups(InteractionGroups::new(
                GROUP_OBJECT,
                Group::ALL,
                InteractionTestMode::And,
            )),
        plate,
        &mut w.physics.bodies,
    );
    let mut max_tilt = 0.0f64;
    let mut fell = false;
    let ticks = (secs / DEFAULT_PERIOD_SECS) as usize;
    for k in 0..ticks {
        if let Some(p) = w.physics.bodies.get_mut(plate) {
            p.reset_forces(true);
            // Ramped up over 0.2 s: a push, not a blow.
            let ramp = (k as f32 * DEFAULT_PERIOD_SECS as f32 / 0.2).min(1.0);
            p.add_force(-forward * (force_n * ramp), true);
        }
        stand_all(&mut w, 1);
        max_tilt = max_tilt.max(tilt_rad(&w, 0));
        fell |= w
            .take_events()
            .iter()
            .any(|e| matches!(e, WorldEvent::Fell(f) if f.robot_index == 0));
    }
    let moved = (w.physics.bodies.get(base).unwrap().translation() - start).length();
    let failed = matches!(w.outcome(), Some((v1::EpisodeOutcome::Failure, _)));
    assert_eq!(fell, failed, "a fall is the episode's failure");
    for r in 0..w.robot_count() {
        let s = w.robot_state(r).unwrap();
        assert!(
            s.body_joint_position_rad.iter().all(|q| q.is_finite()),
            "robot {r}"
        );
    }
    (max_tilt, f64::from(moved), fell)
}

#[test]
fn a_push_the_feet_can_hold_tilts_the_base_and_a_harder_one_fells_it() {
    let (tilt_light, moved_light, fell_light) = push(20.0, 2.0);
    let (tilt_hard, moved_hard, fell_hard) = push(300.0, 2.0);
    eprintln!(
        "20 N: tilt {tilt_light:.4} rad, moved {moved_light:.3} m, fell {fell_light}; \
         300 N: tilt {tilt_hard:.3} rad, moved {moved_hard:.3} m, fell {fell_hard}"
    );
    assert!(!fell_light, "a 20 N push at the chest must not fell a G1");
    assert!(tilt_light > 1e-3, "the pushed base must tilt: {tilt_light}");
    assert!(tilt_light < 0.2, "{tilt_light}");
    assert!(
        fell_hard,
        "a 300 N push at the chest fells a G1 (tilt {tilt_hard})"
    );
}

#[test]
fn a_standing_robot_leans_into_its_arms_weight_and_projected_gravity_shows_it() {
    let mut w = world("bottle-handoff", 1);
    stand_all(&mut w, 100);
    for r in 0..2 {
        let t = tilt_rad(&w, r);
        eprintln!(
            "robot {r}: tilt {t:.2e} rad, support load {:?}",
            w.robots[r].support_load
        );
        // The arms' 7.9 kg hang ahead of the pelvis: the base leans ~0.02 rad, not more.
        assert!(t > 1e-3 && t < 0.05, "robot {r} tilts {t} rad standing");
    }
}

/// Walking backwards while turning and swinging an arm: the base sways and leans (measured up
/// to 0.064 rad) but stays up.
#[test]
fn a_walking_turning_robot_sways_but_stays_up() {
    let mut w = world("bottle-handoff", 2);
    let mut max_tilt = 0.0f64;
    let model = Arc::clone(&w.model);
    for t in 0..200 {
        let mut c = BodyCommand {
            base_vx_mps: -0.3,
            base_yaw_rate_radps: 0.4,
            ..stand(&model)
        };
        c.body_target_rad[15] = -0.8 * (t as f64 * 0.05).sin();
        c.body_target_rad[18] = 0.9;
        c.body_target_rad[13] = 0.1;
        w.apply(0, &c).unwrap();
        w.step(DEFAULT_PERIOD_SECS);
        max_tilt = max_tilt.max(tilt_rad(&w, 0));
    }
    eprintln!("largest tilt {max_tilt:.3} rad");
    assert!(w.outcome().is_none(), "{:?}", w.outcome());
    assert!(max_tilt > 1e-3 && max_tilt < 0.15, "{max_tilt}");
}
