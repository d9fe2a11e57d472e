//! The skills task scripts are built from: walking up to a table, picking, setting down,
//! walking along a row of tables, gripping a fixture with both hands.

use super::*;

/// Waits `delay_secs`, raises the palms clear of table tops and walks up to `x_m` (keeping its
/// y), facing `yaw_rad`; facing +x towards an object it will pick, no closer than
/// [`PICK_REACH_M`] behind it.
pub(super) fn walk_up(
    x_m: f64,
    yaw_rad: f64,
    delay_secs: f64,
    pick: Option<&'static str>,
) -> Vec<Step> {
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

/// The palm-from-object offset of hand `side` at its grasp (zero if it never gripped).
pub(super) fn offset(m: &Memory, side: usize) -> Vector3<f64> {
    m.get(grasp_key(side)).copied().unwrap_or_default()
}

/// The world direction of the robot's `side` (left: +y of the base, right: -y).
pub(super) fn side_dir(c: &Ctx<'_>, side: usize) -> Vector3<f64> {
    let y = c.view.world_from_base.rotation * Vector3::y();
    let y = Vector3::new(y.x, y.y, 0.0).normalize();
    if side == LEFT { y } else { -y }
}

/// Picks `object` (half width `half_m`) with hand `side`, approaching from that side of the
/// robot, palm `dz_m` above the object's centre, the palm pressing 3 mm into its side (a deeper
/// press pushes the object over before the fingers close). Names: above, beside, approach,
/// grip (a failed grip retries from `above`).
pub(super) fn pick(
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
pub(super) fn place_at(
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
pub(super) fn set_down(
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
pub(super) fn along_tables(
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

/// Carries the object held in hand `side` to `place` on the row of tables and sets it down: arm
/// held still in the base, out to the aisle (`aisle_x_m`), along it until the object is level with
/// `place`, in to `work_x_m`, stop, [`place_at`], back out to the aisle. Names: carry, step-out,
/// transport, step-in, stop, then the five of [`place_at`], then step-back.
pub(super) fn carry_to(
    names: [&'static str; 11],
    side: usize,
    object: &'static str,
    place: Vector3<f64>,
    aisle_x_m: f64,
    work_x_m: f64,
    speed_mps: f64,
) -> Vec<Step> {
    let mut s = vec![
        hold_arm_in_base(names[0], side, 0.06),
        step_out(names[1], aisle_x_m),
    ];
    s.extend(along_tables(
        [names[2], names[3]],
        aisle_x_m,
        work_x_m,
        move |c| {
            let here = c.view.world_from_base.translation.vector;
            place.y - (c.view.pos(object).y - here.y)
        },
        speed_mps,
    ));
    s.push(stop(names[4]));
    s.extend(place_at(
        [names[5], names[6], names[7], names[8], names[9]],
        side,
        object,
        move |_| place,
    ));
    s.push(step_out(names[10], aisle_x_m));
    s
}

/// Steps back from the tables to `aisle_x_m`.
pub(super) fn step_out(name: &'static str, aisle_x_m: f64) -> Step {
    walk(
        name,
        move |c, _| [aisle_x_m, c.view.world_from_base.translation.vector.y, 0.0],
        0.25,
        0.03,
    )
}

/// Forward distance from the base to an object a robot picks from a table (m).
pub(super) const PICK_REACH_M: f64 = 0.42;
/// How far behind the working position robots walk along a row of tables (m).
pub(super) const AISLE_BACK_M: f64 = 0.2;

/// Grips `fixture` with both hands at `point(ctx, side)` (pre-grip 8 cm short of it, touch 1.5 cm
/// into it), then relaxes each arm onto its grip (see `Body::settle_on_grip`).
pub(super) fn grip_both(
    fixture: &'static str,
    point: impl Fn(&Ctx<'_>, usize) -> Vector3<f64> + Copy + Send + 'static,
) -> Vec<Step> {
    vec![
        reach(
            "pre-left",
            LEFT,
            move |c, _| point(c, LEFT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach(
            "pre-right",
            RIGHT,
            move |c, _| point(c, RIGHT) - v(0.08, 0.0, 0.0),
            0.03,
            2.0,
        ),
        reach_closing(
            "touch-left",
            LEFT,
            fixture,
            move |c, _| point(c, LEFT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        reach_closing(
            "touch-right",
            RIGHT,
            fixture,
            move |c, _| point(c, RIGHT) + v(0.015, 0.0, 0.0),
            0.01,
            1.0,
        ),
        grip("grip-left", LEFT, fixture, 1.5, "pre-left"),
        grip("grip-right", RIGHT, fixture, 1.5, "pre-right"),
        hold_grip("hold-left", LEFT),
        hold_grip("hold-right", RIGHT),
    ]
}
