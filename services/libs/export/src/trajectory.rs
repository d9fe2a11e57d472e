//! One (episode, robot) trajectory as the model-facing view: per frame the robot's state, the
//! action it took, its bookkeeping columns and, apart from the state, the partner-conditioned
//! scene.
//!
//! **Frames and actions.** Frame `t` is tick `t`'s observation; its action is the command the
//! authority applied stepping from tick `t` to `t + 1` (`RobotState.applied_command` of tick
//! `t + 1`, after clamping), and its command status is that command's. An episode of ticks
//! `0..=last` therefore has `last` frames: the last tick's state has no action after it and is
//! not invented. Values are the recording's `f64`s cast to `f32` (LeRobot's and GR00T's dtype).
//!
//! **Dataset fps below the tick rate.** With a frame stride `k` (the tick rate divided by the
//! dataset fps, an integer: [`frame_stride`]), frame `j` is tick `j·k`: that tick's state, the
//! action applied at that tick (stepping to `j·k + 1`), its status and scene, and the image
//! rendered at that tick. No value is averaged or interpolated; the ticks in between are left
//! out. A trajectory of ticks `0..=last` has `ceil(last / k)` frames.

use crate::episode::Episode;
use mate_proto::{layout, v1};

/// Length of the ψ0-style state view: the 46-D state without projected gravity (body 29 |
/// hands 14). `mate_proto::layout` declares no such view, so it is derived here.
pub const STATE43_DIM: usize = layout::STATE_PROJECTED_GRAVITY.start;

/// Length of the partner's base pose column: x, y, z (m), qw, qx, qy, qz.
pub const PARTNER_POSE_DIM: usize = 7;

/// Per-frame values of one (episode, robot) trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The episode id.
    pub episode_id: String,
    /// The robot.
    pub robot: u32,
    /// The robot's task role.
    pub role: String,
    /// The task (scene name).
    pub task: String,
    /// Frame period (ns): the tick period times the frame stride.
    pub period_nanos: u64,
    /// The tick of each frame (`j·stride`).
    pub ticks: Vec<u64>,
    /// 46-D state per frame.
    pub state: Vec<[f32; layout::STATE_DIM]>,
    /// 78-D action per frame.
    pub action: Vec<[f32; layout::ACTION_DIM]>,
    /// Task stage reached per frame (`WorldState.stage`).
    pub stage: Vec<i64>,
    /// `CommandStatus` of the frame's action (1 fresh, 2 held, 3 safe hold, 4 late).
    pub command_status: Vec<i64>,
    /// Free objects' positions (x, y, z each, scene order) per frame.
    pub objects: Vec<Vec<f32>>,
    /// Articulation positions (scene order) per frame.
    pub articulations: Vec<Vec<f32>>,
    /// The partner's base pose per frame (zeros when the episode has one robot).
    pub partner_pose: Vec<[f32; PARTNER_POSE_DIM]>,
}

impl Trajectory {
    /// Frames of the trajectory.
    pub fn len(&self) -> usize {
        self.state.len()
    }

    /// Whether it has no frame.
    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }
}

/// The 46-D state of a robot state, in `layout` order; a state with short joint arrays (which
/// the recorder never admits) reads as zeros.
pub fn state46_of(s: &v1::RobotState) -> [f64; layout::STATE_DIM] {
    layout::state46_of(s).unwrap_or([0.0; layout::STATE_DIM])
}

/// The 78-D action of an applied command, in `layout` order (absent fields are zeros, as the
/// authority applies them).
pub fn action78_of(c: Option<&v1::WholeBodyCommand>) -> [f64; layout::ACTION_DIM] {
    let mut out = [0.0; layout::ACTION_DIM];
    let Some(c) = c else { return out };
    out[0] = c.base_vx_mps;
    out[1] = c.base_vy_mps;
    out[2] = c.base_yaw_rate_radps;
    out[layout::MOTION_BASE_HEIGHT] = c.base_height_m;
    out[layout::MOTION_TORSO.start] = c.torso_roll_rad;
    out[layout::MOTION_TORSO.start + 1] = c.torso_pitch_rad;
    let copy = |dst: &mut [f64], src: &[f64]| {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = *s;
        }
    };
    copy(
        &mut out[layout::MOTION_BODY_TARGET],
        &c.body_joint_target_rad,
    );
    copy(
        &mut out[layout::MOTION_BODY_VELOCITY],
        &c.body_joint_velocity_radps,
    );
    copy(
        &mut out[layout::ACTION_LEFT_HAND.start..layout::ACTION_RIGHT_HAND.end],
        &c.hand_joint_target_rad,
    );
    out
}

fn to_f32<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

/// Objects' positions and articulation positions of a world state, in its (the scene's) order.
fn scene_of(w: &v1::WorldState) -> (Vec<f32>, Vec<f32>) {
    let objects = w
        .bodies
        .iter()
        .filter(|b| b.kind == v1::BodyKind::Object as i32)
        .flat_map(|b| {
            let p = b
                .world_from_body
                .as_ref()
                .and_then(|p| p.position_m.as_ref());
            p.map_or([0.0; 3], |p| [p.x as f32, p.y as f32, p.z as f32])
        })
        .collect();
    let articulations = w.articulations.iter().map(|a| a.position as f32).collect();
    (objects, articulations)
}

fn pose_of(s: &v1::RobotState) -> [f32; PARTNER_POSE_DIM] {
    let Some(pose) = s.world_from_base.as_ref() else {
        return [0.0; PARTNER_POSE_DIM];
    };
    let p = pose.position_m.unwrap_or_default();
    let q = pose.orientation.unwrap_or(v1::Quat {
        w: 1.0,
        ..Default::default()
    });
    [p.x, p.y, p.z, q.w, q.x, q.y, q.z].map(|v| v as f32)
}

/// Why a dataset fps is refused for a recording's tick period.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "a dataset at {fps} fps cannot take every k-th tick of a recording at {tick_rate} ticks/s; valid --fps: {valid:?}"
)]
pub struct FpsError {
    /// The fps asked for.
    pub fps: u32,
    /// The recording's tick rate (ticks/s).
    pub tick_rate: f64,
    /// The rates that divide it.
    pub valid: Vec<u32>,
}

/// The integer rates (frames/s) whose frame period is a whole number of ticks of `period_nanos`,
/// highest first (50 Hz ticks: 50, 25, 10, 5, 2, 1).
pub fn valid_fps(period_nanos: u64) -> Vec<u32> {
    let period = u128::from(period_nanos.max(1));
    let tick_rate = (1_000_000_000u128 / period).max(1);
    (1..=tick_rate as u32)
        .rev()
        .filter(|f| {
            let frame_nanos = 1_000_000_000u128 / u128::from(*f);
            1_000_000_000u128.is_multiple_of(u128::from(*f)) && frame_nanos.is_multiple_of(period)
        })
        .collect()
}

/// Ticks per frame for a dataset at `fps` of a recording with `period_nanos` ticks, or why not.
pub fn frame_stride(period_nanos: u64, fps: u32) -> Result<usize, FpsError> {
    let valid = valid_fps(period_nanos);
    if valid.contains(&fps) {
        Ok((1_000_000_000u64 / u64::from(fps) / period_nanos.max(1)) as usize)
    } else {
        Err(FpsError {
            fps,
            tick_rate: 1e9 / period_nanos.max(1) as f64,
            valid,
        })
    }
}

/// The trajectory of `robot` in `episode` at one frame per `stride` ticks (1: every tick); the
/// partner is the lowest-indexed other robot.
pub fn trajectory(episode: &Episode, robot: u32, stride: usize) -> Option<Trajectory> {
    let states = episode.states.get(&robot)?;
    let partner = episode
        .states
        .iter()
        .find(|(r, _)| **r != robot)
        .map(|(_, s)| s);
    let stride = stride.max(1);
    let frames = (episode.ticks() - 1).div_ceil(stride);
    let mut t = Trajectory {
        episode_id: episode.episode_id.clone(),
        robot,
        role: episode.roles.get(&robot).cloned().unwrap_or_default(),
        task: episode.task.clone(),
        period_nanos: episode.period_nanos * stride as u64,
        ticks: Vec::with_capacity(frames),
        state: Vec::with_capacity(frames),
        action: Vec::with_capacity(frames),
        stage: Vec::with_capacity(frames),
        command_status: Vec::with_capacity(frames),
        objects: Vec::with_capacity(frames),
        articulations: Vec::with_capacity(frames),
        partner_pose: Vec::with_capacity(frames),
    };
    for tick in (0..frames).map(|j| j * stride) {
        t.ticks.push(tick as u64);
        let (now, next) = (&states[tick], &states[tick + 1]);
        t.state.push(to_f32(state46_of(now)));
        t.action
            .push(to_f32(action78_of(next.applied_command.as_ref())));
        t.command_status.push(i64::from(next.command_status));
        let world = &episode.worlds[tick];
        t.stage.push(i64::from(world.stage));
        let (objects, articulations) = scene_of(world);
        t.objects.push(objects);
        t.articulations.push(articulations);
        t.partner_pose.push(
            partner
                .map(|p| pose_of(&p[tick]))
                .unwrap_or([0.0; PARTNER_POSE_DIM]),
        );
    }
    Some(t)
}

/// The 43-D ψ0-style view of a 46-D state: body 29 | hands 14.
pub fn state43(s: &[f32; layout::STATE_DIM]) -> &[f32] {
    &s[..STATE43_DIM]
}

/// Names of the 46 state dimensions.
pub fn state_names() -> Vec<String> {
    let mut names: Vec<String> = layout::BODY_JOINT_NAMES
        .iter()
        .chain(layout::HAND_JOINT_NAMES.iter())
        .map(|s| (*s).to_owned())
        .collect();
    names.extend(["gravity_x", "gravity_y", "gravity_z"].map(String::from));
    names
}

/// Names of the 78 action dimensions.
pub fn action_names() -> Vec<String> {
    let mut names: Vec<String> = [
        "base_vx_mps",
        "base_vy_mps",
        "base_yaw_rate_radps",
        "base_height_m",
        "torso_roll_rad",
        "torso_pitch_rad",
    ]
    .map(String::from)
    .to_vec();
    names.extend(
        layout::BODY_JOINT_NAMES
            .iter()
            .map(|n| format!("{n}.target_rad")),
    );
    names.extend(
        layout::BODY_JOINT_NAMES
            .iter()
            .map(|n| format!("{n}.velocity_radps")),
    );
    names.extend(
        layout::HAND_JOINT_NAMES
            .iter()
            .map(|n| format!("{n}.target_rad")),
    );
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fps_must_divide_the_tick_rate() {
        let p = mate_proto::DEFAULT_PERIOD_NANOS;
        assert_eq!(valid_fps(p), vec![50, 25, 10, 5, 2, 1]);
        assert_eq!(frame_stride(p, 50), Ok(1));
        assert_eq!(frame_stride(p, 25), Ok(2));
        assert_eq!(frame_stride(p, 10), Ok(5));
        let e = frame_stride(p, 30).unwrap_err();
        assert!(e.to_string().contains("[50, 25, 10, 5, 2, 1]"), "{e}");
        assert!(frame_stride(p, 100).is_err());
    }

    #[test]
    fn names_match_the_layout_dimensions() {
        assert_eq!(state_names().len(), layout::STATE_DIM);
        assert_eq!(action_names().len(), layout::ACTION_DIM);
        assert_eq!(STATE43_DIM, 43);
        assert_eq!(
            state_names()[layout::STATE_LEFT_HAND.start],
            "left_hand_thumb_0_joint"
        );
        assert_eq!(
            action_names()[layout::MOTION_BODY_TARGET.start],
            "left_hip_pitch_joint.target_rad"
        );
        assert_eq!(
            action_names()[layout::ACTION_RIGHT_HAND.end - 1],
            "right_hand_index_1_joint.target_rad"
        );
    }

    #[test]
    fn action78_of_matches_the_layout_function() {
        let c = v1::WholeBodyCommand {
            base_vx_mps: 0.1,
            base_vy_mps: 0.2,
            base_yaw_rate_radps: 0.3,
            base_height_m: 0.7,
            torso_roll_rad: 0.01,
            torso_pitch_rad: 0.02,
            body_joint_target_rad: (0..29).map(|i| i as f64 * 0.1).collect(),
            body_joint_velocity_radps: (0..29).map(|i| -(i as f64)).collect(),
            hand_joint_target_rad: (0..14).map(|i| i as f64 * 0.5).collect(),
        };
        let domain = mate_proto::domain::BodyCommand {
            base_vx_mps: 0.1,
            base_vy_mps: 0.2,
            base_yaw_rate_radps: 0.3,
            base_height_m: 0.7,
            torso_roll_rad: 0.01,
            torso_pitch_rad: 0.02,
            body_target_rad: std::array::from_fn(|i| i as f64 * 0.1),
            body_velocity_radps: std::array::from_fn(|i| -(i as f64)),
            hand_target_rad: std::array::from_fn(|i| i as f64 * 0.5),
        };
        assert_eq!(action78_of(Some(&c)), layout::action78(&domain));
    }
}
