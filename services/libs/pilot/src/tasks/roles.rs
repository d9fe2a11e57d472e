//! The role scripts of each task (partner and focal robot), built from the skills.

use super::skills::*;
use super::*;

/// Bottle handoff, partner: pick the bottle with the right hand, hold it out over the table,
/// let go once the focal robot holds it, step back.
pub(super) fn handoff_partner(half_m: f64) -> Vec<Step> {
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
pub(super) fn handoff_focal(place: Vector3<f64>, half_m: f64, speed_mps: f64) -> Vec<Step> {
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

/// Bottle relay, partner: pick the bottle from the start table, carry it along the row to
/// `place` on the relay table (varied by the seed), put it down, walk back to `home`.
pub(super) fn relay_partner(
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
    s.extend(carry_to(
        [
            "carry",
            "step-out",
            "transport",
            "step-in",
            "stop",
            "over",
            "lower",
            "release",
            "retract",
            "rest",
            "step-back",
        ],
        RIGHT,
        "bottle",
        place,
        aisle,
        work_x_m,
        speed_mps,
    ));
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
pub(super) fn relay_focal(
    place: Vector3<f64>,
    work_x_m: f64,
    half_m: f64,
    speed_mps: f64,
    relay: Region,
) -> Vec<Step> {
    let aisle = work_x_m - AISLE_BACK_M;
    let mut s = vec![
        ready("ready", READY_LIFT_M),
        wait_until("wait-placed", move |c, _| {
            let partner = c.view.pos(&format!("robot{}/pelvis", c.other));
            // The partner's place-relay stage: the bottle lies on the relay table, let go.
            let bottle = c.view.pos("bottle");
            relay.contains(&bottle) && !c.view.held("bottle") && (partner.y - bottle.y).abs() > 0.7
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
    s.extend(carry_to(
        [
            "carry",
            "step-back",
            "transport",
            "step-in-target",
            "stop-at-target",
            "over",
            "lower",
            "place",
            "retract",
            "rest",
            "step-away",
        ],
        RIGHT,
        "bottle",
        place,
        aisle,
        work_x_m,
        speed_mps,
    ));
    s.push(stop("idle"));
    s
}

/// Bottle into cart, partner: walk up to the cart's handle end, grip it with both hands, push
/// it to `goal` (x, y), let go, back off.
pub(super) fn cart_partner(delay_secs: f64, goal: Vector3<f64>, speed_mps: f64) -> Vec<Step> {
    let handle = |c: &Ctx<'_>, side: usize| {
        let cart = c.view.pose("cart");
        let y = if side == LEFT { 0.12 } else { -0.12 };
        (cart * nalgebra::Point3::new(-0.3, y, 0.25)).coords
    };
    let mut s = vec![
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
    ];
    // Both hands on the handle, like the bed's foot: a single grip off the cart's centre line
    // let the pushed cart yaw around the hand until the arm diverged.
    s.extend(grip_both("cart", handle));
    s.extend([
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
    ]);
    s
}

/// Bottle into cart, focal: pick the bottle from the table, wait for the cart, turn to it and put
/// the bottle on its deck.
pub(super) fn cart_focal(half_m: f64, speed_mps: f64, cart_at: Region) -> Vec<Step> {
    let mut s = Vec::new();
    s.extend(pick(
        ["above", "beside", "approach", "grip"],
        RIGHT,
        "bottle",
        half_m,
        -0.03,
    ));
    s.push(hold_arm_in_base("carry", RIGHT, 0.12));
    // The partner's position-cart stage, and its hands off the cart.
    s.push(wait_until("wait-cart", move |c, _| {
        cart_at.contains(&c.view.pos("cart")) && !c.view.held("cart")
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
pub(super) struct DoorSpec {
    /// Hinge axis point (z = 0).
    pub(super) hinge: Vector3<f64>,
    /// x of the leaf's front face when closed.
    pub(super) front_x_m: f64,
    /// y and z of the grip point on the leaf when closed.
    pub(super) grip_y_m: f64,
    pub(super) grip_z_m: f64,
    /// Angle to open to (rad), and the opening rate (rad/s).
    pub(super) open_rad: f64,
    pub(super) rate_radps: f64,
}

/// Door partner (refrigerator and corridor): grip the leaf near its free edge with the left
/// hand, swing it open by moving with it around the hinge, then hold it there.
pub(super) fn door_partner(delay_secs: f64, d: DoorSpec) -> Vec<Step> {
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
pub(super) fn fridge_focal(
    place: Vector3<f64>,
    front_x_m: f64,
    half_m: f64,
    speed_mps: f64,
) -> Vec<Step> {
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
pub(super) fn bed_focal(half: Vector3<f64>, goal_x_m: f64, speed_mps: f64) -> Vec<Step> {
    let foot = move |c: &Ctx<'_>, side: usize| {
        let bed = c.view.pose("bed");
        let y = if side == LEFT { 0.2 } else { -0.2 };
        (bed * nalgebra::Point3::new(-half.x, y, half.z - 0.1)).coords
    };
    let mut s = vec![
        walk(
            "approach-bed",
            move |c, _| {
                let bed = c.view.pos("bed");
                // 0.31 m: the base leans back ~0.03 rad against its outstretched arms'
                // weight and takes the hands ~2 cm back (at 0.33 m they stopped short).
                [bed.x - half.x - 0.31, bed.y, 0.0]
            },
            0.3,
            0.02,
        ),
        stop("stop"),
    ];
    s.extend(grip_both("bed", foot));
    s.extend([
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
    ]);
    s
}
