//! Operator sources: where a gateway's whole-body commands come from.
//!
//! A source is asked once per tick for the command aimed at the next tick, given the robot's
//! latest state. [`Scripted`] plays a deterministic role script (a function of tick, seed and
//! role only), which is what makes lockstep episodes reproducible bit for bit. [`Task`] plays a
//! task scene's role with `mate-pilot` (reaching, grasping, carrying, pushing, holding doors
//! through the IK), from the robot's and the world's state of the tick.

use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use mate_world::SplitMix64;
use std::f64::consts::PI;

/// Produces one whole-body command per tick.
pub trait OperatorSource: Send {
    /// The command for `target_tick`, knowing the robot's latest state (if any yet).
    fn command(&mut self, target_tick: u64, state: Option<&v1::RobotState>) -> BodyCommand;

    /// Whether the source reads world states (the gateway then subscribes to them).
    fn wants_world(&self) -> bool {
        false
    }

    /// The world state of the latest tick, given before [`OperatorSource::command`] is asked
    /// for the command answering that tick.
    fn observe_world(&mut self, _world: &v1::WorldState) {}
}

/// A task scene's scripted role (`mate-pilot`). Without the robot and world state of the tick
/// it answers (a tick whose states were lost), it repeats its previous command.
#[derive(Debug)]
pub struct Task {
    pilot: mate_pilot::TaskPilot,
    world: Option<v1::WorldState>,
    last: BodyCommand,
}

impl Task {
    /// The pilot playing `pilot`'s role.
    pub fn new(pilot: mate_pilot::TaskPilot, standing_height_m: f64) -> Self {
        Self {
            pilot,
            world: None,
            last: BodyCommand {
                base_height_m: standing_height_m,
                ..BodyCommand::default()
            },
        }
    }
}

impl OperatorSource for Task {
    fn command(&mut self, target_tick: u64, state: Option<&v1::RobotState>) -> BodyCommand {
        if let (Some(robot), Some(world)) = (state, self.world.as_ref())
            && world.tick == robot.tick
        {
            self.last = self
                .pilot
                .command(target_tick, &mate_pilot::Observation { robot, world });
        }
        self.last.clone()
    }

    fn wants_world(&self) -> bool {
        true
    }

    fn observe_world(&mut self, world: &v1::WorldState) {
        self.world = Some(world.clone());
    }
}

/// A scripted operator for one role of the open-floor scene: `pusher` walks into the crate and
/// shoves it, `walker` walks a wide circle; both swing their arms and open and close their hands.
/// The seed varies speeds and phases.
#[derive(Debug, Clone)]
pub struct Scripted {
    role: String,
    period_secs: f64,
    speed_mps: f64,
    phase_rad: f64,
    pause_secs: f64,
}

impl Scripted {
    /// A script for `role`, varied by `seed` and the robot index.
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
}

impl OperatorSource for Scripted {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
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
        let mut a = Scripted::new("pusher", 3, 0, 0.02);
        let mut b = Scripted::new("pusher", 3, 0, 0.02);
        let mut c = Scripted::new("pusher", 4, 0, 0.02);
        let ca: Vec<_> = (0..300).map(|t| a.command(t, None)).collect();
        let cb: Vec<_> = (0..300).map(|t| b.command(t, None)).collect();
        let cc: Vec<_> = (0..300).map(|t| c.command(t, None)).collect();
        assert_eq!(ca, cb);
        assert_ne!(ca, cc);
        assert!(ca.iter().any(|c| c.base_vx_mps > 0.0));
    }
}
