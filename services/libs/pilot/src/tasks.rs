//! The role scripts of every task scene. Each task has a `partner` and a `focal` role (the
//! paper's supplementary table of roles); steps aim at measured poses, so they follow the scene's
//! randomization, and wait for what the partner does.

use crate::PilotError;
use crate::body::BaseGoal;
use crate::script::{
    Ctx, Flow, Memory, READY_LIFT_M, Step, grasp_key, grip, hold_arm_in_base, hold_grip, reach,
    ready, release, rest_arm, step, stop, wait_secs, wait_until, walk,
};
use mate_world::{Scene, SplitMix64};
use nalgebra::Vector3;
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
            Ok(relay_focal(
                Vector3::new(set_down_x("target-table", true) + 0.05, place.y, top + 0.1),
                work_x,
                half("bottle"),
                speed_mps,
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
            s.extend(cart_focal(half("bottle"), speed_mps));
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

/// Waits `delay_secs`, raises the palms clear of table tops and walks up to `x_m` (keeping its
/// y), facing `yaw_rad`; facing +x towards an object it will pick, no closer than
/// [`PICK_REACH_M`] behind it.
fn walk_up(x_m: f64, yaw_rad: f64, delay_secs: f64, pick: Option<&'static str>) -> Vec<Step> {
    vec![
        wait_secs("wait", delay_secs),
        ready("ready", READY_LIFT_M),
        walk(
            "walk-up",
            move |c, _| {
                let x = pick.map_or(x_m, |o| x_m.min(c.view.pos(o).x - PICK_REACH_M));
                [x, c.view.world_from_base.translation.vector.y, yaw_rad]
            },
            0.25,
            0.02,
        ),
        stop("at-table"),
    ]
}

/// Bottle handoff, partner: pick the bottle with the right hand, hold it out over the table,
/// let go once the focal robot holds it, step back.
fn handoff_partner(half_m: f64) -> Vec<Step> {
    let handover = v(0.64, 0.0, 0.98);
    let mut s = pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "bottle",
        half_m,
        -0.03,
    );
    s.extend([
        reach(
            "lift",
            RIGHT,
            |c, m| c.view.pos("bottle") + offset(m, RIGHT) + v(0.0, 0.0, 0.08),
            0.03,
            1.5,
        ),
        reach(
            "present",
            RIGHT,
            move |_, m| handover + offset(m, RIGHT),
            0.02,
            3.0,
        ),
        wait_until("wait-receiver", |c, _| c.view.held_by(c.other, "bottle")),
        wait_secs("both-hold", 0.3),
        release("let-go", RIGHT, 0.6),
        reach(
            "retract",
            RIGHT,
            |c, _| c.view.pos("bottle") + v(-0.08, -0.12, -0.03),
            0.05,
            1.0,
        ),
        rest_arm("rest", RIGHT),
        walk("step-back", |_, _| [0.15, 0.0, 0.0], 0.2, 0.03),
        stop("idle"),
    ]);
    s
}

/// Bottle handoff, focal: once the partner holds the bottle out, take it with the right hand,
/// wait for the partner to let go, walk sideways to the side table and put it down.
fn handoff_focal(place: Vector3<f64>, half_m: f64, speed_mps: f64) -> Vec<Step> {
    let mut s = vec![
        wait_until("wait-offer", |c, _| {
            c.view.held_by(c.other, "bottle") && c.view.pos("bottle").z > 0.93
        }),
        wait_secs("settle", 0.6),
    ];
    s.extend(pick(
        ["above", "beside", "approach", "receive"],
        RIGHT,
        "bottle",
        half_m,
        0.05,
    ));
    s.extend([
        wait_until("wait-release", |c, _| !c.view.held_by(c.other, "bottle")),
        hold_arm_in_base("carry", RIGHT, 0.03),
        walk(
            "transport",
            move |c, _| {
                // Stand so that the held bottle comes over the place point.
                let here = c.view.world_from_base.translation.vector;
                let held = c.view.pos("bottle") - here;
                [here.x, place.y - held.y, std::f64::consts::PI]
            },
            speed_mps,
            0.03,
        ),
        stop("stop"),
    ]);
    s.extend(place_at(
        ["over-target", "lower", "place", "retract", "rest"],
        RIGHT,
        "bottle",
        move |_| place,
    ));
    s.extend([stop("idle")]);
    s
}

/// The palm-from-object offset of hand `side` at its grasp (zero if it never gripped).
fn offset(m: &Memory, side: usize) -> Vector3<f64> {
    m.get(grasp_key(side)).copied().unwrap_or_default()
}

/// The world direction of the robot's `side` (left: +y of the base, right: -y).
fn side_dir(c: &Ctx<'_>, side: usize) -> Vector3<f64> {
    let y = c.view.world_from_base.rotation * Vector3::y();
    let y = Vector3::new(y.x, y.y, 0.0).normalize();
    if side == LEFT { y } else { -y }
}

/// Picks `object` (half width `half_m`) with hand `side`, approaching from that side of the
/// robot, palm `dz_m` above the object's centre, the palm pressing 3 mm into its side (a deeper
/// press pushes the object over before the fingers close). Names: above, beside, approach,
/// grip (a failed grip retries from `above`).
fn pick(
    names: [&'static str; 4],
    side: usize,
    object: &'static str,
    half_m: f64,
    dz_m: f64,
) -> Vec<Step> {
    let touch_m = half_m + 0.004;
    vec![
        // Beside and above the object first, then down beside it, then in: the open fingers
        // never sweep through it.
        reach(
            names[0],
            side,
            move |c, _| c.view.pos(object) + side_dir(c, side) * 0.14 + v(0.0, 0.0, dz_m + 0.08),
            0.04,
            3.0,
        ),
        reach(
            names[1],
            side,
            move |c, _| c.view.pos(object) + side_dir(c, side) * 0.12 + v(0.0, 0.0, dz_m),
            0.02,
            2.0,
        ),
        reach(
            names[2],
            side,
            move |c, _| c.view.pos(object) + side_dir(c, side) * touch_m + v(0.0, 0.0, dz_m),
            0.01,
            1.5,
        ),
        grip(names[3], side, object, 1.5, names[0]),
    ]
}

/// Puts the held object (hand `side`) at `place` (its centre), lets go and pulls the hand out
/// sideways. Names: `{tag}-over`, `{tag}-lower`, `{tag}-release`, `{tag}-retract`, `{tag}-rest`.
fn place_at(
    names: [&'static str; 5],
    side: usize,
    object: &'static str,
    place: impl Fn(&Ctx<'_>) -> Vector3<f64> + Send + Sync + Clone + 'static,
) -> Vec<Step> {
    vec![
        set_down(names[0], side, object, place.clone(), 0.05, 0.02, 3.0),
        set_down(names[1], side, object, place, 0.005, 0.01, 1.5),
        release(names[2], side, 0.6),
        reach(
            names[3],
            side,
            move |c, _| c.view.pos(object) + side_dir(c, side) * 0.14 + v(0.0, 0.0, 0.12),
            0.05,
            1.5,
        ),
        rest_arm(names[4], side),
    ]
}

/// Moves the held object (hand `side`) upright to `place` + `dz_m`: the palm goal is the pose that
/// puts the object there, upright, given where the object sits in the hand (measured at the step's
/// start, the grasp holds it fixed). Done when the object is within `tol_m`, or after
/// `timeout_secs`.
fn set_down(
    name: &'static str,
    side: usize,
    object: &'static str,
    place: impl Fn(&Ctx<'_>) -> Vector3<f64> + Send + 'static,
    dz_m: f64,
    tol_m: f64,
    timeout_secs: f64,
) -> Step {
    step(name, move |body, c, m| {
        let palm = body.measured_palm_pose_world(side, &c.view, c.q_measured);
        let obj = c.view.pose(object);
        if c.step_secs == 0.0 || !m.contains_key("palm_from_object_t") {
            let pfo = palm.inverse() * obj;
            m.insert("palm_from_object_t", pfo.translation.vector);
            m.insert("palm_from_object_r", pfo.rotation.scaled_axis());
            // Stand the object up if it leans a little in the hand; a large lean would take a
            // contorted wrist, so it is set down as it is held. Decided once per step.
            let up = Vector3::z();
            let upright = nalgebra::UnitQuaternion::rotation_between(&(obj.rotation * up), &up)
                .filter(|t| t.angle() < MAX_UPRIGHT_CORRECTION_RAD)
                .unwrap_or_else(nalgebra::UnitQuaternion::identity);
            m.insert("object_goal_r", (upright * obj.rotation).scaled_axis());
            m.entry("set_down_bias").or_insert_with(Vector3::zeros);
        }
        let pfo = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(m["palm_from_object_t"]),
            nalgebra::UnitQuaternion::from_scaled_axis(m["palm_from_object_r"]),
        );
        let goal = place(c) + v(0.0, 0.0, dz_m);
        let world_from_object = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(goal),
            nalgebra::UnitQuaternion::from_scaled_axis(m["object_goal_r"]),
        );
        // The arm sags under the load and the grasp is compliant: an integral term on the
        // object's measured position moves the palm goal until the object is where it should be.
        let error = goal - obj.translation.vector;
        let bias = m["set_down_bias"] + error * SET_DOWN_GAIN_PER_TICK;
        let bias = bias.map(|b| b.clamp(-SET_DOWN_MAX_BIAS_M, SET_DOWN_MAX_BIAS_M));
        m.insert("set_down_bias", bias);
        let palm_goal = world_from_object * pfo.inverse();
        body.arm[side] = crate::body::ArmGoal::World {
            palm_m: palm_goal.translation.vector + bias,
            base_rot: c.view.world_from_base.rotation.inverse() * palm_goal.rotation,
        };
        let arrived = body.target_lag_m(side, &c.view) < 2e-3 && error.norm() < tol_m;
        if arrived || c.step_secs >= timeout_secs {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}

/// Walks the base along the row of tables to `y_m` (standing back at `aisle_x_m`, clear of
/// what stands on them) and steps in to `work_x_m`, facing +x.
fn along_tables(
    names: [&'static str; 2],
    aisle_x_m: f64,
    work_x_m: f64,
    y_m: impl Fn(&Ctx<'_>) -> f64 + Send + Clone + 'static,
    speed_mps: f64,
) -> Vec<Step> {
    let y2 = y_m.clone();
    vec![
        walk(
            names[0],
            move |c, _| [aisle_x_m, y_m(c), 0.0],
            speed_mps,
            0.03,
        ),
        walk(names[1], move |c, _| [work_x_m, y2(c), 0.0], 0.2, 0.02),
    ]
}

/// Steps back from the tables to `aisle_x_m`.
fn step_out(name: &'static str, aisle_x_m: f64) -> Step {
    walk(
        name,
        move |c, _| [aisle_x_m, c.view.world_from_base.translation.vector.y, 0.0],
        0.25,
        0.03,
    )
}

/// Forward distance from the base to an object a robot picks from a table (m).
const PICK_REACH_M: f64 = 0.42;
/// How far behind the working position robots walk along a row of tables (m).
const AISLE_BACK_M: f64 = 0.2;

/// Bottle relay, partner: pick the bottle from the start table, carry it along the row to
/// `place` on the relay table (varied by the seed), put it down, walk back to `home`.
fn relay_partner(
    place: Vector3<f64>,
    work_x_m: f64,
    home: [f64; 2],
    half_m: f64,
    speed_mps: f64,
) -> Vec<Step> {
    let aisle = work_x_m - AISLE_BACK_M;
    let mut s = pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "bottle",
        half_m,
        -0.03,
    );
    s.push(hold_arm_in_base("carry", RIGHT, 0.06));
    s.push(step_out("step-out", aisle));
    s.extend(along_tables(
        ["transport", "step-in"],
        aisle,
        work_x_m,
        move |c| {
            let here = c.view.world_from_base.translation.vector;
            place.y - (c.view.pos("bottle").y - here.y)
        },
        speed_mps,
    ));
    s.push(stop("stop"));
    s.extend(place_at(
        ["over", "lower", "release", "retract", "rest"],
        RIGHT,
        "bottle",
        move |_| place,
    ));
    s.push(step_out("step-back", aisle));
    s.push(walk(
        "go-home",
        move |_, _| [home[0], home[1], 0.0],
        0.3,
        0.05,
    ));
    s.push(stop("idle"));
    s
}

/// Bottle relay, focal: once the bottle is on the relay table and the partner has walked away,
/// walk up to the bottle, pick it, carry it along the row to `place` on the target table, put it
/// down.
fn relay_focal(place: Vector3<f64>, work_x_m: f64, half_m: f64, speed_mps: f64) -> Vec<Step> {
    let aisle = work_x_m - AISLE_BACK_M;
    let mut s = vec![
        ready("ready", READY_LIFT_M),
        wait_until("wait-placed", move |c, _| {
            let partner = c.view.pos(&format!("robot{}/pelvis", c.other));
            c.view.stage() >= 2 && (partner.y - c.view.pos("bottle").y).abs() > 0.7
        }),
    ];
    s.push(step_out("step-out", aisle));
    // The right palm rests about 0.19 m right of the base; stand far enough back that the open
    // fingers pass beside the bottle, not through it.
    s.push(walk(
        "approach-bottle",
        move |c, _| [aisle, c.view.pos("bottle").y + 0.19, 0.0],
        0.35,
        0.03,
    ));
    s.push(walk(
        "step-in",
        move |c, _| {
            let b = c.view.pos("bottle");
            [work_x_m.min(b.x - PICK_REACH_M), b.y + 0.19, 0.0]
        },
        0.2,
        0.02,
    ));
    s.push(stop("stop"));
    s.extend(pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "bottle",
        half_m,
        -0.03,
    ));
    s.push(hold_arm_in_base("carry", RIGHT, 0.06));
    s.push(step_out("step-back", aisle));
    s.extend(along_tables(
        ["transport", "step-in-target"],
        aisle,
        work_x_m,
        move |c| {
            let here = c.view.world_from_base.translation.vector;
            place.y - (c.view.pos("bottle").y - here.y)
        },
        speed_mps,
    ));
    s.push(stop("stop-at-target"));
    s.extend(place_at(
        ["over", "lower", "place", "retract", "rest"],
        RIGHT,
        "bottle",
        move |_| place,
    ));
    s.push(step_out("step-away", aisle));
    s.push(stop("idle"));
    s
}

/// Bottle into cart, partner: walk up to the cart's handle end, grip it with both hands, push
/// it to `goal` (x, y), let go, back off.
fn cart_partner(delay_secs: f64, goal: Vector3<f64>, speed_mps: f64) -> Vec<Step> {
    let handle = |c: &Ctx<'_>, side: usize| {
        let cart = c.view.pose("cart");
        let y = if side == LEFT { 0.12 } else { -0.12 };
        (cart * nalgebra::Point3::new(-0.3, y, 0.25)).coords
    };
    vec![
        wait_secs("wait", delay_secs),
        walk(
            "approach-cart",
            |c, _| {
                let cart = c.view.pos("cart");
                [cart.x - 0.62, cart.y, 0.0]
            },
            0.3,
            0.02,
        ),
        stop("stop"),
        // Both hands on the handle, like the bed's foot: a single grip off the cart's centre line
        // let the pushed cart yaw around the hand until the arm diverged.
        reach(
            "pre-left",
            LEFT,
            move |c, _| handle(c, LEFT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "pre-right",
            RIGHT,
            move |c, _| handle(c, RIGHT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "touch-left",
            LEFT,
            move |c, _| handle(c, LEFT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        reach(
            "touch-right",
            RIGHT,
            move |c, _| handle(c, RIGHT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        grip("grip-left", LEFT, "cart", 1.5, "pre-left"),
        grip("grip-right", RIGHT, "cart", 1.5, "pre-right"),
        hold_grip("hold-left", LEFT),
        hold_grip("hold-right", RIGHT),
        walk(
            "push",
            move |c, _| {
                let cart = c.view.pos("cart");
                let here = c.view.world_from_base.translation.vector;
                [here.x + goal.x - cart.x, here.y + goal.y - cart.y, 0.0]
            },
            speed_mps,
            0.02,
        ),
        stop("stop-cart"),
        wait_secs("settle", 0.5),
        release("let-go-left", LEFT, 0.0),
        release("let-go-right", RIGHT, 0.5),
        rest_arm("rest-left", LEFT),
        rest_arm("rest-right", RIGHT),
        walk(
            "back-off",
            |c, _| {
                let here = c.view.world_from_base.translation.vector;
                [here.x - 0.4, here.y, 0.0]
            },
            0.3,
            0.05,
        ),
        stop("idle"),
    ]
}

/// Bottle into cart, focal: pick the bottle from the table, wait for the cart, turn to it and put
/// the bottle on its deck.
fn cart_focal(half_m: f64, speed_mps: f64) -> Vec<Step> {
    let mut s = Vec::new();
    s.extend(pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "bottle",
        half_m,
        -0.03,
    ));
    s.push(hold_arm_in_base("carry", RIGHT, 0.12));
    s.push(wait_until("wait-cart", |c, _| {
        c.view.stage() >= 2 && !c.view.held("cart")
    }));
    s.push(walk(
        "face-cart",
        |c, _| {
            let cart = c.view.pos("cart");
            // Facing -y, the cart in front; the held bottle (right hand) over the deck's middle.
            [cart.x - 0.18, cart.y + 0.52, -std::f64::consts::FRAC_PI_2]
        },
        speed_mps,
        0.03,
    ));
    s.push(stop("stop"));
    s.extend(place_at(
        ["over", "lower", "release", "retract", "rest"],
        RIGHT,
        "bottle",
        |c| {
            let cart = c.view.pose("cart");
            (cart * nalgebra::Point3::new(0.0, 0.1, 0.46)).coords
        },
    ));
    s.push(stop("idle"));
    s
}

/// A door the partner opens.
#[derive(Debug, Clone, Copy)]
struct DoorSpec {
    /// Hinge axis point (z = 0).
    hinge: Vector3<f64>,
    /// x of the leaf's front face when closed.
    front_x_m: f64,
    /// y and z of the grip point on the leaf when closed.
    grip_y_m: f64,
    grip_z_m: f64,
    /// Angle to open to (rad), and the opening rate (rad/s).
    open_rad: f64,
    rate_radps: f64,
}

/// Door partner (refrigerator and corridor): grip the leaf near its free edge with the left
/// hand, swing it open by moving with it around the hinge, then hold it there.
fn door_partner(delay_secs: f64, d: DoorSpec) -> Vec<Step> {
    let grip_point = move |c: &Ctx<'_>| {
        // The grip point on the leaf, rotated with the leaf's current angle.
        let a = c.view.artic("door");
        let r = v(d.front_x_m - d.hinge.x, d.grip_y_m - d.hinge.y, 0.0);
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), a);
        let p = d.hinge + rot * r;
        v(p.x, p.y, d.grip_z_m)
    };
    vec![
        wait_secs("wait", delay_secs),
        walk(
            "approach-door",
            move |_, _| [d.front_x_m - 0.42, d.grip_y_m - 0.18, 0.0],
            0.3,
            0.02,
        ),
        stop("stop"),
        reach(
            "pre",
            LEFT,
            move |c, _| grip_point(c) - v(0.1, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "touch",
            LEFT,
            move |c, _| grip_point(c) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        grip("grip", LEFT, "door", 1.5, "pre"),
        hold_grip("hold", LEFT),
        step("open", move |body, c, m| {
            // Move rigidly with the leaf around the hinge: the base's pose at the grip,
            // rotated by the planned opening angle.
            let here = c.view.world_from_base.translation.vector;
            let start = *m
                .entry("door_start")
                .or_insert_with(|| v(here.x - d.hinge.x, here.y - d.hinge.y, c.view.base_yaw()));
            let a0 = *m
                .entry("door_angle0")
                .or_insert_with(|| v(c.view.artic("door"), 0.0, 0.0));
            let planned = (a0.x + d.rate_radps * c.step_secs).min(d.open_rad);
            let turn = planned - a0.x;
            let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), turn);
            let p = d.hinge + rot * v(start.x, start.y, 0.0);
            let w = if planned < d.open_rad {
                d.rate_radps
            } else {
                0.0
            };
            let r = p - d.hinge;
            body.base = BaseGoal::Track {
                x_m: p.x,
                y_m: p.y,
                yaw_rad: start.z + turn,
                vx_mps: -w * r.y,
                vy_mps: w * r.x,
                yaw_rate_radps: w,
            };
            if planned >= d.open_rad && c.view.artic("door") >= d.open_rad - 0.15 {
                Flow::Next
            } else {
                Flow::Stay
            }
        }),
        // Hold the door open for the rest of the episode (the base keeps its Track goal).
        wait_until("hold-open", |_, _| false),
    ]
}

/// Coke in refrigerator, focal: pick the can, carry it in front of the refrigerator, wait for
/// the door, put the can on the shelf.
fn fridge_focal(place: Vector3<f64>, front_x_m: f64, half_m: f64, speed_mps: f64) -> Vec<Step> {
    let mut s = Vec::new();
    s.extend(pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "coke",
        half_m,
        0.0,
    ));
    s.push(hold_arm_in_base("carry", RIGHT, 0.1));
    s.push(step_out("back-up", front_x_m - 1.05));
    s.push(walk(
        "to-fridge",
        move |_, _| [front_x_m - 0.6, place.y + 0.19, 0.0],
        speed_mps,
        0.03,
    ));
    s.push(wait_until("wait-door", |c, _| c.view.artic("door") >= 1.2));
    s.push(walk(
        "step-in",
        move |_, _| [front_x_m - 0.32, place.y + 0.19, 0.0],
        0.2,
        0.02,
    ));
    s.push(stop("stop"));
    s.extend(place_at(
        ["over", "lower", "release", "retract", "rest"],
        RIGHT,
        "coke",
        move |_| place,
    ));
    s.push(walk(
        "step-out",
        move |_, _| [front_x_m - 0.7, place.y + 0.19, 0.0],
        0.2,
        0.03,
    ));
    s.push(stop("idle"));
    s
}

/// Push hospital bed, focal: grip the bed's foot with both hands, wait until the door is open,
/// push the bed straight through the doorway until its centre passes `goal_x_m`.
fn bed_focal(half: Vector3<f64>, goal_x_m: f64, speed_mps: f64) -> Vec<Step> {
    let foot = move |c: &Ctx<'_>, side: usize| {
        let bed = c.view.pose("bed");
        let y = if side == LEFT { 0.2 } else { -0.2 };
        (bed * nalgebra::Point3::new(-half.x, y, half.z - 0.1)).coords
    };
    vec![
        walk(
            "approach-bed",
            move |c, _| {
                let bed = c.view.pos("bed");
                [bed.x - half.x - 0.33, bed.y, 0.0]
            },
            0.3,
            0.02,
        ),
        stop("stop"),
        reach(
            "pre-left",
            LEFT,
            move |c, _| foot(c, LEFT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "pre-right",
            RIGHT,
            move |c, _| foot(c, RIGHT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "touch-left",
            LEFT,
            move |c, _| foot(c, LEFT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        reach(
            "touch-right",
            RIGHT,
            move |c, _| foot(c, RIGHT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        grip("grip-left", LEFT, "bed", 1.5, "pre-left"),
        grip("grip-right", RIGHT, "bed", 1.5, "pre-right"),
        hold_grip("hold-left", LEFT),
        hold_grip("hold-right", RIGHT),
        wait_until("wait-door", |c, _| c.view.artic("door") >= 1.35),
        step("push", move |body, c, _| {
            let bed = c.view.pos("bed");
            let here = c.view.world_from_base.translation.vector;
            // A carrot ahead on the doorway's centre line, steering the bed's centre to y = 0.
            body.base = BaseGoal::Pose {
                x_m: here.x + 0.6,
                y_m: here.y - bed.y,
                yaw_rad: 0.0,
                speed_mps,
            };
            if c.view.artic("bed/x") >= goal_x_m {
                Flow::Next
            } else {
                Flow::Stay
            }
        }),
        stop("idle"),
    ]
}
