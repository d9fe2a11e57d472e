//! The one command clamp both worlds apply: every value of a [`BodyCommand`] is brought within
//! the world's limits before it is stored, and each value that had to move is counted (the
//! authority reports the count per robot in `EpisodeEnded.command_stats`).
//!
//! The base limits are the same in every world; the joint ranges are the world's own (the servo
//! world's uniform ranges, or the robot model's limits per joint).

use mate_proto::domain::BodyCommand;
use mate_proto::{BODY_JOINTS, HAND_JOINTS};

/// Planar base speed limit (m/s).
pub(crate) const MAX_SPEED_MPS: f64 = 1.5;
/// Base yaw-rate limit (rad/s).
pub(crate) const MAX_YAW_RATE_RADPS: f64 = 2.0;
/// Base height range (m).
pub(crate) const BASE_HEIGHT_RANGE_M: (f64, f64) = (0.45, 0.85);
/// Torso roll and pitch limit (rad).
pub(crate) const TORSO_TILT_LIMIT_RAD: f64 = 0.5;

/// The ranges a command is clamped to; `None` leaves that value as commanded.
pub(crate) struct CommandLimits {
    /// Clamp vx and vy to ±[`MAX_SPEED_MPS`] each before the planar speed (articulated world):
    /// huge components then cannot overflow the speed to infinity and zero the velocity.
    pub clamp_axes_first: bool,
    /// Body joint position targets (rad), `(lower, upper)`.
    pub body_target_rad: [Option<(f64, f64)>; BODY_JOINTS],
    /// Body joint velocity feed-forward (rad/s), symmetric.
    pub body_velocity_radps: [Option<f64>; BODY_JOINTS],
    /// Hand joint position targets (rad), `(lower, upper)`.
    pub hand_target_rad: [Option<(f64, f64)>; HAND_JOINTS],
}

/// `value` within `[lo, hi]`, counting a change in `clamped`. A NaN compares false both ways: it
/// is replaced by the range's midpoint and counted.
pub(crate) fn clamp_count(value: f64, lo: f64, hi: f64, clamped: &mut usize) -> f64 {
    if value.is_nan() {
        *clamped += 1;
        return 0.5 * (lo + hi);
    }
    if value < lo {
        *clamped += 1;
        lo
    } else if value > hi {
        *clamped += 1;
        hi
    } else {
        value
    }
}

/// The command clamped to `limits`, and how many values were clamped.
pub(crate) fn clamp_command(command: &BodyCommand, limits: &CommandLimits) -> (BodyCommand, usize) {
    let mut clamped = 0;
    let mut c = command.clone();
    if limits.clamp_axes_first {
        c.base_vx_mps = clamp_count(c.base_vx_mps, -MAX_SPEED_MPS, MAX_SPEED_MPS, &mut clamped);
        c.base_vy_mps = clamp_count(c.base_vy_mps, -MAX_SPEED_MPS, MAX_SPEED_MPS, &mut clamped);
    }
    let speed = c.base_vx_mps.hypot(c.base_vy_mps);
    if speed > MAX_SPEED_MPS {
        clamped += 1;
        c.base_vx_mps *= MAX_SPEED_MPS / speed;
        c.base_vy_mps *= MAX_SPEED_MPS / speed;
    }
    c.base_yaw_rate_radps = clamp_count(
        c.base_yaw_rate_radps,
        -MAX_YAW_RATE_RADPS,
        MAX_YAW_RATE_RADPS,
        &mut clamped,
    );
    c.base_height_m = clamp_count(
        c.base_height_m,
        BASE_HEIGHT_RANGE_M.0,
        BASE_HEIGHT_RANGE_M.1,
        &mut clamped,
    );
    for v in [&mut c.torso_roll_rad, &mut c.torso_pitch_rad] {
        *v = clamp_count(
            *v,
            -TORSO_TILT_LIMIT_RAD,
            TORSO_TILT_LIMIT_RAD,
            &mut clamped,
        );
    }
    for (q, range) in c.body_target_rad.iter_mut().zip(&limits.body_target_rad) {
        if let Some((lo, hi)) = *range {
            *q = clamp_count(*q, lo, hi, &mut clamped);
        }
    }
    for (qd, limit) in c
        .body_velocity_radps
        .iter_mut()
        .zip(&limits.body_velocity_radps)
    {
        if let Some(v) = *limit {
            *qd = clamp_count(*qd, -v, v, &mut clamped);
        }
    }
    for (q, range) in c.hand_target_rad.iter_mut().zip(&limits.hand_target_rad) {
        if let Some((lo, hi)) = *range {
            *q = clamp_count(*q, lo, hi, &mut clamped);
        }
    }
    (c, clamped)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform(clamp_axes_first: bool) -> CommandLimits {
        CommandLimits {
            clamp_axes_first,
            body_target_rad: [Some((-1.0, 1.0)); BODY_JOINTS],
            body_velocity_radps: [Some(2.0); BODY_JOINTS],
            hand_target_rad: [None; HAND_JOINTS],
        }
    }

    #[test]
    fn in_range_commands_pass_unchanged() {
        let cmd = BodyCommand {
            base_vx_mps: 1.0,
            base_height_m: 0.7,
            ..BodyCommand::default()
        };
        let (c, clamped) = clamp_command(&cmd, &uniform(true));
        assert_eq!((c, clamped), (cmd, 0));
    }

    #[test]
    fn axes_first_counts_each_axis_then_the_speed() {
        let cmd = BodyCommand {
            base_vx_mps: 3.0,
            base_vy_mps: 3.0,
            base_height_m: 0.7,
            ..BodyCommand::default()
        };
        // Speed only: one clamp.
        assert_eq!(clamp_command(&cmd, &uniform(false)).1, 1);
        // Both axes, then the speed of (1.5, 1.5).
        let (c, clamped) = clamp_command(&cmd, &uniform(true));
        assert_eq!(clamped, 3);
        assert!(c.base_vx_mps.hypot(c.base_vy_mps) <= MAX_SPEED_MPS + 1e-12);
    }

    #[test]
    fn joints_without_a_range_are_left_alone_and_nan_goes_to_the_midpoint() {
        let mut cmd = BodyCommand {
            base_height_m: f64::NAN,
            ..BodyCommand::default()
        };
        cmd.body_target_rad[3] = 10.0;
        cmd.body_velocity_radps[4] = -9.0;
        cmd.hand_target_rad[0] = 10.0;
        let (c, clamped) = clamp_command(&cmd, &uniform(false));
        assert_eq!(clamped, 3);
        assert_eq!(c.base_height_m, 0.5 * (0.45 + 0.85));
        assert_eq!(c.body_target_rad[3], 1.0);
        assert_eq!(c.body_velocity_radps[4], -2.0);
        assert_eq!(c.hand_target_rad[0], 10.0);
    }
}
