//! The open-floor scene's role scripts: `pusher` walks into the crate and shoves it, `walker`
//! walks a wide circle; both swing their arms and open and close their hands. A script is a
//! function of tick, seed, robot and role only (it reads no state), which makes open-floor
//! lockstep episodes reproducible bit for bit.

use super::SplitMix64;
use mate_proto::domain::BodyCommand;
use std::f64::consts::PI;

/// One robot's open-floor role; the seed varies speeds and phases.
#[derive(Debug, Clone)]
pub struct RoleScript {
    role: String,
    period_secs: f64,
    speed_mps: f64,
    phase_rad: f64,
    pause_secs: f64,
}

impl RoleScript {
    /// A script for `role`, varied by `seed` and the robot index, at `period_secs` per tick.
    pub fn new(role: &str, seed: u64, robot: u32, period_secs: f64) -> Self {
        let mut rng = SplitMix64::new(seed ^ (u64::from(robot) << 32) ^ 0x4D41_5445);
        Self {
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
            base_height_m: 0.65,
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
        let grip = if (t / 2.0).floor() as u64 % 2 == 1 {
            1.2
        } else {
            0.0
        };
        for j in 0..mate_proto::HAND_JOINTS {
            cmd.hand_target_rad[j] = grip;
        }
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
}
