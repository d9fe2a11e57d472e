//! The role scripts of every task scene. Each task has a `partner` and a `focal` role (the
//! paper's supplementary table of roles); steps aim at measured poses, so they follow the scene's
//! randomization, and wait for what the partner does.

mod roles;
mod skills;

use crate::PilotError;
use crate::body::BaseGoal;
use crate::script::{
    Ctx, Flow, Memory, READY_LIFT_M, Step, grasp_key, grip, hold_arm_in_base, hold_grip, reach,
    reach_closing, ready, release, rest_arm, step, stop, wait_secs, wait_until, walk,
};
use mate_rng::SplitMix64;
use mate_scene::Scene;
use nalgebra::Vector3;
use roles::*;
use skills::*;
use std::f64::consts::PI;

/// Tasks with scripts.
pub const TASKS: &[&str] = &[
    "bottle-handoff",
    "bottle-relay",
    "bottle-into-cart",
    "coke-in-refrigerator",
    "push-hospital-bed",
];

/// Integral gain of the set-down position loop (per tick) and its largest correction (m).
const SET_DOWN_GAIN_PER_TICK: f64 = 0.04;
const SET_DOWN_MAX_BIAS_M: f64 = 0.12;
/// Largest lean of a held object that setting it down corrects (rad).
const MAX_UPRIGHT_CORRECTION_RAD: f64 = 0.5;
/// How far inside a table's near edge objects are set down (m).
const PLACE_INSET_M: f64 = 0.13;
/// Distance from a table's edge to the base of a robot working at it (m).
const STAND_OFF_M: f64 = 0.17;

const LEFT: usize = 0;
const RIGHT: usize = 1;

/// The script of `role` in `scene`.
pub(crate) fn script(
    scene: &Scene,
    robot_index: usize,
    rng: &mut SplitMix64,
) -> Result<Vec<Step>, PilotError> {
    let role = scene
        .robots
        .get(robot_index)
        .map_or("", |r| r.role.as_str());
    let task = scene.scene.name.as_str();
    let missing = |reason: String| PilotError::Scene {
        task: task.to_owned(),
        reason,
    };
    let need = |names: &[&str]| -> Result<(), PilotError> {
        for n in names {
            let known = scene.objects.iter().any(|o| o.name == *n)
                || scene.statics.iter().any(|s| s.name == *n)
                || scene.articulations.iter().any(|a| a.name == *n);
            if !known {
                return Err(missing(format!("no body named `{n}`")));
            }
        }
        Ok(())
    };
    let static_center = |name: &str| -> Vector3<f64> {
        scene
            .statics
            .iter()
            .find(|s| s.name == name)
            .map_or(Vector3::zeros(), |s| Vector3::from(s.center_m))
    };
    let static_top = |name: &str| -> f64 {
        scene
            .statics
            .iter()
            .find(|s| s.name == name)
            .map_or(0.0, |s| s.center_m[2] + s.half_extents_m[2])
    };
    // Where a robot stands at a table: its torso clear of the table's edge.
    let near_edge = |name: &str, facing_plus_x: bool| -> f64 {
        scene
            .statics
            .iter()
            .find(|s| s.name == name)
            .map_or(0.0, |s| {
                if facing_plus_x {
                    s.center_m[0] - s.half_extents_m[0] - STAND_OFF_M
                } else {
                    s.center_m[0] + s.half_extents_m[0] + STAND_OFF_M
                }
            })
    };
    // Where a robot facing a table sets an object down: inside its near edge, within reach.
    let set_down_x = |name: &str, facing_plus_x: bool| -> f64 {
        scene
            .statics
            .iter()
            .find(|s| s.name == name)
            .map_or(0.0, |s| {
                if facing_plus_x {
                    s.center_m[0] - s.half_extents_m[0] + PLACE_INSET_M
                } else {
                    s.center_m[0] + s.half_extents_m[0] - PLACE_INSET_M
                }
            })
    };
    // Half width of an object (its smaller horizontal half extent).
    let half = |name: &str| -> f64 {
        scene
            .objects
            .iter()
            .find(|o| o.name == name)
            .map_or(0.03, |o| o.half_extents_m[0].min(o.half_extents_m[1]))
    };
    let delay_secs = 0.3 + 1.2 * rng.next_f64();
    let speed_mps = 0.3 + 0.1 * rng.next_f64();
    match (task, role) {
        ("bottle-handoff", "partner") => {
            need(&["bottle", "table"])?;
            let mut s = walk_up(near_edge("table", true), 0.0, delay_secs, Some("bottle"));
            s.extend(handoff_partner(half("bottle")));
            Ok(s)
        }
        ("bottle-handoff", "focal") => {
            need(&["bottle", "side-table"])?;
            let place = static_center("side-table");
            let top = static_top("side-table");
            let mut s = walk_up(near_edge("table", false), PI, 0.0, None);
            s.extend(handoff_focal(
                Vector3::new(set_down_x("side-table", false), place.y, top + 0.1),
                half("bottle"),
                speed_mps,
            ));
            Ok(s)
        }
        ("bottle-relay", "partner") => {
            need(&["bottle", "start-table", "relay-table"])?;
            let relay = static_center("relay-table");
            let top = static_top("relay-table");
            // Where and when the bottle is put down varies with the seed.
            let y = relay.y + rng.symmetric(0.12);
            let x = set_down_x("relay-table", true) + 0.05 + rng.symmetric(0.03);
            let work_x = near_edge("start-table", true);
            let home = scene
                .robots
                .get(robot_index)
                .map_or([0.0; 2], |r| r.spawn_m);
            let mut s = walk_up(work_x, 0.0, delay_secs, Some("bottle"));
            s.extend(relay_partner(
                Vector3::new(x, y, top + 0.1),
                work_x,
                home,
                half("bottle"),
                speed_mps,
            ));
            Ok(s)
        }
        ("bottle-relay", "focal") => {
            need(&["bottle", "target-table"])?;
            let place = static_center("target-table");
            let top = static_top("target-table");
            let work_x = near_edge("target-table", true);
            let relay = stage_region(scene, "place-relay")
                .ok_or_else(|| missing("no `place-relay` stage with a region".into()))?;
            Ok(relay_focal(
                Vector3::new(set_down_x("target-table", true) + 0.05, place.y, top + 0.1),
                work_x,
                half("bottle"),
                speed_mps,
                relay,
            ))
        }
        ("bottle-into-cart", "partner") => {
            need(&["cart"])?;
            let stage = scene
                .stages
                .iter()
                .find(|s| s.name == "position-cart")
                .and_then(|s| s.region_center_m)
                .ok_or_else(|| missing("no `position-cart` stage with a region".into()))?;
            let goal = Vector3::new(stage[0] + rng.symmetric(0.05), stage[1], 0.0);
            Ok(cart_partner(delay_secs, goal, speed_mps))
        }
        ("bottle-into-cart", "focal") => {
            need(&["bottle", "cart", "table"])?;
            let mut s = walk_up(near_edge("table", true), 0.0, 0.3, Some("bottle"));
            let cart_at = stage_region(scene, "position-cart")
                .ok_or_else(|| missing("no `position-cart` stage with a region".into()))?;
            s.extend(cart_focal(half("bottle"), speed_mps, cart_at));
            Ok(s)
        }
        ("coke-in-refrigerator", "partner") | ("push-hospital-bed", "partner") => {
            let door = scene
                .articulations
                .iter()
                .find(|a| a.name == "door")
                .ok_or_else(|| missing("no articulation named `door`".into()))?;
            let hinge = door.hinge_m.unwrap_or(door.center_m);
            let hinge = Vector3::new(hinge[0], hinge[1], 0.0);
            let center = Vector3::from(door.center_m);
            let open_rad = if task == "push-hospital-bed" {
                1.55
            } else {
                1.45
            };
            Ok(door_partner(
                delay_secs,
                DoorSpec {
                    hinge,
                    front_x_m: center.x - door.half_extents_m[0],
                    grip_y_m: center.y + door.half_extents_m[1] - 0.1,
                    grip_z_m: 0.85,
                    open_rad,
                    rate_radps: 0.25 + 0.1 * rng.next_f64(),
                },
            ))
        }
        ("coke-in-refrigerator", "focal") => {
            need(&["coke", "fridge-shelf"])?;
            let shelf = scene
                .statics
                .iter()
                .find(|s| s.name == "fridge-shelf")
                .map(|s| s.center_m)
                .unwrap_or_default();
            let front_x = scene
                .articulations
                .iter()
                .find(|a| a.name == "door")
                .map_or(shelf[0] - 0.25, |a| a.center_m[0]);
            let mut s = walk_up(near_edge("side-table", true), 0.0, 0.3, Some("coke"));
            s.extend(fridge_focal(
                Vector3::new(shelf[0] - 0.06, shelf[1], static_top("fridge-shelf") + 0.06),
                front_x,
                half("coke"),
                speed_mps,
            ));
            Ok(s)
        }
        ("push-hospital-bed", "focal") => {
            let bed = scene
                .articulations
                .iter()
                .find(|a| a.name == "bed")
                .ok_or_else(|| missing("no articulation named `bed`".into()))?;
            let goal_x = scene
                .success
                .as_ref()
                .and_then(|s| s.value)
                .ok_or_else(|| missing("the success condition has no `value`".into()))?;
            Ok(bed_focal(
                Vector3::from(bed.half_extents_m),
                goal_x + 0.15,
                0.3 + 0.08 * rng.next_f64(),
            ))
        }
        _ => Err(PilotError::UnknownTask(format!("{task} (role {role})"))),
    }
}

/// A world offset.
fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// The region (centre, half extents, world frame, m) of the scene's stage `name`, if it has one.
fn stage_region(scene: &Scene, name: &str) -> Option<Region> {
    let stage = scene.stages.iter().find(|s| s.name == name)?;
    Some(Region {
        center_m: stage.region_center_m?,
        half_extents_m: stage.region_half_extents_m?,
    })
}

/// An axis-aligned box of the world (m).
#[derive(Debug, Clone, Copy)]
pub(super) struct Region {
    center_m: [f64; 3],
    half_extents_m: [f64; 3],
}

impl Region {
    /// Whether `p` lies in the box.
    pub(super) fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|k| (p[k] - self.center_m[k]).abs() <= self.half_extents_m[k])
    }
}
