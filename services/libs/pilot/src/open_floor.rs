//! The open-floor scene's role scripts: `pusher` walks into the crate and shoves it, `walker`
//! walks a wide circle; both swing their arms and open and close their hands. A script is a
//! function of tick, seed, robot and role only (it reads no state), which makes open-floor
//! lockstep episodes reproducible bit for bit.
//!
//! The robot is the built-in G1 (`sim-scenes/robots/g1.toml`, as `mate_kinematics::G1_TOML`):
//! the script commands its standing pelvis height and closes its hands by the file's per-joint
//! closure synergy (`closed_rad` of each hand joint).

use super::SplitMix64;
use mate_kinematics::HAND_JOINT_NAMES;
use mate_proto::domain::BodyCommand;
use mate_scene::robot::RobotFile;
use std::f64::consts::PI;

/// The built-in G1's standing pelvis height (m) and its hand joint targets, open and closed,
/// in command order.
fn g1_posture() -> (
    f64,
    [f64; mate_proto::HAND_JOINTS],
    [f64; mate_proto::HAND_JOINTS],
) {
    // The file is compiled in and tested to parse (mate-scene's and mate-kinematics' tests);
    // a file that did not would leave the hands open at 0 and the height at the G1's 0.778 m.
    let Ok(file) = RobotFile::from_toml_str(mate_kinematics::G1_TOML) else {
        return (
            0.778,
            [0.0; mate_proto::HAND_JOINTS],
            [0.0; mate_proto::HAND_JOINTS],
        );
    };
    let names = HAND_JOINT_NAMES.iter().copied();
    let side = |closure: f64| {
        let q = file.hand_closure(names.clone(), closure);
        std::array::from_fn(|i| q.get(i).copied().unwrap_or(0.0))
    };
    (file.robot.standing_base_height_m, side(0.0), side(1.0))
}

/// One robot's open-floor role; the seed varies speeds and phases.
#[derive(Debug, Clone)]
pub struct RoleScript {
    role: String,
    period_secs: f64,
    speed_mps: f64,
    phase_rad: f64,
    pause_secs: f64,
    /// The robot file's standing pelvis height (m).
    standing_height_m: f64,
    /// Hand targets open and closed (the synergy), in command order.
    hands_open: [f64; mate_proto::HAND_JOINTS],
    hands_closed: [f64; mate_proto::HAND_JOINTS],
}

impl RoleScript {
    /// A script for `role`, varied by `seed` and the robot index, at `period_secs` per tick.
    pub fn new(role: &str, seed: u64, robot: u32, period_secs: f64) -> Self {
        let mut rng = SplitMix64::new(seed ^ (u64::from(robot) << 32) ^ 0x4D41_5445);
        let (standing_height_m, hands_open, hands_closed) = g1_posture();
        Self {
            standing_height_m,
            hands_open,
            hands_closed,
            role: role.to_owned(),
            period_secs,
            speed_mps: 0.45 + 0.15 * rng.next_f64(),
            phase_rad: 2.0 * PI * rng.next_f64(),
            pause_secs: 0.5 + rng.next_f64(),
        }
    }

    /// The command aimed at `target_tick`.
    pub fn command(&self, target_tick: u64) -> BodyCommand {
        let t = target_tick as f64 * self.period_secs;
        let mut cmd = BodyCommand {
            base_height_m: self.standing_height_m,
            ..BodyCommand::default()
        };
        let moving = t > self.pause_secs;
        match self.role.as_str() {
            "pusher" => {
                // Walk up to the crate, push it for a few seconds, then stop and wait.
                if moving && t < self.pause_secs + 6.0 {
                    cmd.base_vx_mps = self.speed_mps;
                }
            }
            _ => {
                if moving {
                    cmd.base_vx_mps = self.speed_mps;
                    cmd.base_yaw_rate_radps = 0.35;
                }
            }
        }
        // Arm swing (shoulder pitch, elbow) and a hand that closes and opens every 4 s.
        let swing = 0.4 * (2.0 * PI * 0.5 * t + self.phase_rad).sin();
        cmd.body_target_rad[15] = swing;
        cmd.body_target_rad[22] = -swing;
        cmd.body_target_rad[18] = 0.6;
        cmd.body_target_rad[25] = 0.6;
        let closed = (t / 2.0).floor() as u64 % 2 == 1;
        cmd.hand_target_rad = if closed {
            self.hands_closed
        } else {
            self.hands_open
        };
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_are_deterministic_and_seed_dependent() {
        let period = mate_proto::DEFAULT_PERIOD_SECS;
        let a = RoleScript::new("pusher", 3, 0, period);
        let b = RoleScript::new("pusher", 3, 0, period);
        let c = RoleScript::new("pusher", 4, 0, period);
        let ca: Vec<_> = (0..300).map(|t| a.command(t)).collect();
        let cb: Vec<_> = (0..300).map(|t| b.command(t)).collect();
        let cc: Vec<_> = (0..300).map(|t| c.command(t)).collect();
        assert_eq!(ca, cb);
        assert_ne!(ca, cc);
        assert!(ca.iter().any(|c| c.base_vx_mps > 0.0));
    }

    #[test]
    fn scripts_stand_at_the_g1_height_and_close_by_the_synergy() {
        let script = RoleScript::new("walker", 1, 0, mate_proto::DEFAULT_PERIOD_SECS);
        let commands: Vec<_> = (0..300).map(|t| script.command(t)).collect();
        assert!(
            commands
                .iter()
                .all(|c| (c.base_height_m - 0.778).abs() < 1e-9)
        );
        let closed = commands
            .iter()
            .find(|c| c.hand_target_rad.iter().any(|q| *q != 0.0))
            .expect("the hands close");
        // Per joint: the thumb rotates less than the fingers curl, and the hands mirror.
        let q = &closed.hand_target_rad;
        assert!(q[0].abs() < q[3].abs(), "{q:?}");
        assert!(q[3] < 0.0 && q[10] > 0.0, "{q:?}");
        let distinct: std::collections::BTreeSet<u64> = q.iter().map(|v| v.to_bits()).collect();
        assert!(distinct.len() > 4, "{q:?}");
    }
}
