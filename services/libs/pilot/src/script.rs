//! Scripts: a task role as a list of named steps, each a small controller that sets the body's
//! goals every tick and says when it is done. Steps are generic skills (wait, reach, grip,
//! release, walk) or task-specific closures.

use crate::body::{ArmGoal, BaseGoal, Body};
use crate::obs::View;
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// What a step says after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Flow {
    /// Keep running this step.
    Stay,
    /// Go on with the next step.
    Next,
    /// Jump to the step of this name (a retry).
    Goto(&'static str),
}

/// What a step sees.
pub(crate) struct Ctx<'a> {
    pub view: View<'a>,
    /// This robot's index and its partner's.
    pub me: usize,
    pub other: usize,
    /// Time since the step started (s).
    pub step_secs: f64,
    /// Measured body joint positions.
    pub q_measured: &'a [f64],
}

/// Values a script remembers between steps (grasp offsets, poses at a step's start).
pub(crate) type Memory = BTreeMap<&'static str, Vector3<f64>>;

/// A step's controller.
pub(crate) type StepFn = Box<dyn FnMut(&mut Body, &Ctx<'_>, &mut Memory) -> Flow + Send>;

/// One named step.
pub(crate) struct Step {
    pub name: &'static str,
    pub run: StepFn,
}

/// A step from a closure.
pub(crate) fn step(
    name: &'static str,
    run: impl FnMut(&mut Body, &Ctx<'_>, &mut Memory) -> Flow + Send + 'static,
) -> Step {
    Step {
        name,
        run: Box::new(run),
    }
}

/// Waits `secs` seconds.
pub(crate) fn wait_secs(name: &'static str, secs: f64) -> Step {
    step(name, move |_, ctx, _| {
        if ctx.step_secs >= secs {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}

/// Waits until `done` holds.
pub(crate) fn wait_until(
    name: &'static str,
    done: impl Fn(&Ctx<'_>, &Memory) -> bool + Send + 'static,
) -> Step {
    step(name, move |_, ctx, mem| {
        if done(ctx, mem) {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}

/// Moves the palm of `side` to a world point (palm facing inward, fingers forward) and waits
/// until the measured palm is within `tol_m` of it, or `timeout_secs` passed.
pub(crate) fn reach(
    name: &'static str,
    side: usize,
    target: impl Fn(&Ctx<'_>, &Memory) -> Vector3<f64> + Send + 'static,
    tol_m: f64,
    timeout_secs: f64,
) -> Step {
    step(name, move |body, ctx, mem| {
        let palm_m = target(ctx, mem);
        body.arm[side] = ArmGoal::World {
            palm_m,
            base_rot: body.grip_rot(side),
        };
        let measured = body.measured_palm_world(side, &ctx.view, ctx.q_measured);
        let arrived =
            body.target_lag_m(side, &ctx.view) < 1e-3 && (measured - palm_m).norm() < tol_m;
        if arrived || ctx.step_secs >= timeout_secs {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}

/// As [`reach`], with hand `side` already closing: the grasp assist then catches `object` at the
/// first touch (a cart or bed on casters rolls away from an open hand's touch), and the step
/// also ends when the world reports that grasp.
pub(crate) fn reach_closing(
    name: &'static str,
    side: usize,
    object: &'static str,
    target: impl Fn(&Ctx<'_>, &Memory) -> Vector3<f64> + Send + 'static,
    tol_m: f64,
    timeout_secs: f64,
) -> Step {
    let mut inner = reach(name, side, target, tol_m, timeout_secs);
    step(name, move |body, ctx, mem| {
        body.closed[side] = true;
        if ctx.view.held_with(ctx.me, side, object) {
            return Flow::Next;
        }
        (inner.run)(body, ctx, mem)
    })
}

/// Closes hand `side` on `object`; done when the world reports the grasp. After
/// `timeout_secs` without it the hand opens and the script goes back to `retry`.
pub(crate) fn grip(
    name: &'static str,
    side: usize,
    object: &'static str,
    timeout_secs: f64,
    retry: &'static str,
) -> Step {
    step(name, move |body, ctx, mem| {
        body.closed[side] = true;
        if ctx.view.held_with(ctx.me, side, object) {
            // Remember where the palm is relative to the object (world frame) at the grasp.
            let palm = body.measured_palm_world(side, &ctx.view, ctx.q_measured);
            mem.insert(grasp_key(side), palm - ctx.view.pos(object));
            Flow::Next
        } else if ctx.step_secs >= timeout_secs {
            body.closed[side] = false;
            Flow::Goto(retry)
        } else {
            Flow::Stay
        }
    })
}

/// Memory key of a hand's palm-from-object offset at its grasp.
pub(crate) fn grasp_key(side: usize) -> &'static str {
    if side == 0 {
        "grasp_offset_left"
    } else {
        "grasp_offset_right"
    }
}

/// Opens hand `side` and waits `secs`.
pub(crate) fn release(name: &'static str, side: usize, secs: f64) -> Step {
    step(name, move |body, ctx, _| {
        body.closed[side] = false;
        if ctx.step_secs >= secs {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}

/// Sends arm `side` back to its ready posture (rest, palm raised clear of table tops).
pub(crate) fn rest_arm(name: &'static str, side: usize) -> Step {
    step(name, move |body, _, _| {
        body.arm[side] = ArmGoal::Base(ready_palm(body, side, READY_LIFT_M));
        Flow::Next
    })
}

/// How far the palms are raised above their rest pose in the ready posture (m).
pub(crate) const READY_LIFT_M: f64 = 0.15;
/// How far the palms are pulled back towards the body in the ready posture (m).
const READY_PULL_M: f64 = 0.06;

/// The ready pose of palm `side`: above and behind its rest pose, clear of the table in front.
fn ready_palm(body: &Body, side: usize, lift_m: f64) -> nalgebra::Isometry3<f64> {
    let mut p = body.rest_palm(side);
    p.translation.vector.z += lift_m;
    p.translation.vector.x -= READY_PULL_M;
    p
}

/// Freezes arm `side` where its smoothed target is now, in the base frame (carrying).
pub(crate) fn hold_arm_in_base(name: &'static str, side: usize, lift_m: f64) -> Step {
    step(name, move |body, ctx, _| {
        body.freeze_in_base(side, &ctx.view, lift_m);
        Flow::Next
    })
}

/// Holds arm `side` where it is, relaxed onto the fixture its hand grips (see
/// [`Body::settle_on_grip`]).
pub(crate) fn hold_grip(name: &'static str, side: usize) -> Step {
    step(name, move |body, ctx, _| {
        body.settle_on_grip(side, &ctx.view, ctx.q_measured);
        Flow::Next
    })
}

/// Walks the base to a world pose (x, y, yaw) and waits until within `tol_m` and 0.1 rad.
pub(crate) fn walk(
    name: &'static str,
    pose: impl Fn(&Ctx<'_>, &Memory) -> [f64; 3] + Send + 'static,
    speed_mps: f64,
    tol_m: f64,
) -> Step {
    step(name, move |body, ctx, mem| {
        let [x_m, y_m, yaw_rad] = pose(ctx, mem);
        body.base = BaseGoal::Pose {
            x_m,
            y_m,
            yaw_rad,
            speed_mps,
        };
        let here = ctx.view.world_from_base.translation.vector;
        let close = (here.x - x_m).hypot(here.y - y_m) < tol_m
            && crate::body::wrap(yaw_rad - ctx.view.base_yaw()).abs() < 0.1;
        if close { Flow::Next } else { Flow::Stay }
    })
}

/// Stops the base.
pub(crate) fn stop(name: &'static str) -> Step {
    step(name, move |body, _, _| {
        body.base = BaseGoal::Stop;
        Flow::Next
    })
}

/// Raises both palms `lift_m` above their rest pose (clear of table tops) and waits until they
/// are there.
pub(crate) fn ready(name: &'static str, lift_m: f64) -> Step {
    step(name, move |body, ctx, _| {
        for side in 0..2 {
            body.arm[side] = ArmGoal::Base(ready_palm(body, side, lift_m));
        }
        if body.target_lag_m(0, &ctx.view) < 1e-3 && body.target_lag_m(1, &ctx.view) < 1e-3 {
            Flow::Next
        } else {
            Flow::Stay
        }
    })
}
