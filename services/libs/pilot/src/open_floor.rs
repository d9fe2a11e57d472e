//! The open-floor scene's role scripts: `pusher` walks into the crate and shoves it, `walker`
//! walks a wide circle; both swing their arms and open and close their hands. A script is a
//! function of tick, seed, robot and role only (it reads no state), which makes open-floor
//! lockstep episodes reproducible bit for bit.
//!
//! The robot is the built-in G1 (`sim-scenes/robots/g1.toml`, as `mate_kinematics::G1_TOML`),
//! simulated whole-body by the articulated world (`mate_world::open_world` gives every scene,
//! the open floors included, the same G1 the tasks use): the script commands its standing
//! pelvis height and base velocities through the same command path as every operator, and
//! closes its hands by the file's per-joint closure synergy (`closed_rad` of each hand joint).

use super::SplitMix64;
use mate_kinematics::HAND_JOINT_NAMES;
use mate_proto::domain::BodyCommand;
use mate_scene::robot::RobotFile;
use std::f64::consts::PI;

/// The walker's yaw rate (rad/s): a circle of radius speed / yaw rate, 1.3–1.7 m.
const WALKER_YAW_RATE_RADPS: f64 = 0.35;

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
                    cmd.base_yaw_rate_radps = WALKER_YAW_RATE_RADPS;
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

    fn base_xy(world: &dyn mate_world::World, robot: usize) -> [f64; 2] {
        let p = world
            .robot_state(robot)
            .ok()
            .and_then(|s| s.world_from_base)
            .and_then(|p| p.position_m)
            .expect("a robot state with a base pose");
        [p.x, p.y]
    }

    fn body_xy(world: &dyn mate_world::World, name: &str) -> [f64; 2] {
        let p = world
            .world_state()
            .bodies
            .into_iter()
            .find(|b| b.name == name)
            .and_then(|b| b.world_from_body)
            .and_then(|p| p.position_m)
            .expect("the body is in the world state");
        [p.x, p.y]
    }

    /// The roles do what the scene file says on the articulated G1, through `World::apply`:
    /// the pusher's legs shove the crate ahead of it, the walker walks a circle of radius
    /// speed / yaw rate (0.45–0.6 m/s at 0.35 rad/s: 1.3–1.7 m) and comes back near its start.
    #[test]
    fn on_the_articulated_g1_the_pusher_shoves_the_crate_and_the_walker_circles() {
        let period = mate_proto::DEFAULT_PERIOD_SECS;
        let mut world = mate_world::open_world("open-floor", 1).expect("open-floor opens");
        let roles: Vec<String> = world
            .scene()
            .robots
            .iter()
            .map(|r| r.role.clone())
            .collect();
        assert_eq!(roles, ["pusher", "walker"]);
        let scripts: Vec<RoleScript> = roles
            .iter()
            .enumerate()
            .map(|(r, role)| RoleScript::new(role, 1, r as u32, period))
            .collect();
        let crate_start = body_xy(&*world, "crate");
        let walker_start = base_xy(&*world, 1);
        let walker = &scripts[1];
        // One full turn after the walker starts moving.
        let turn_ticks =
            ((walker.pause_secs + 2.0 * PI / WALKER_YAW_RATE_RADPS) / period).round() as u64;
        let mut farthest_m: f64 = 0.0;
        for tick in 1..=turn_ticks {
            for (r, script) in scripts.iter().enumerate() {
                world.apply(r, &script.command(tick)).expect("robot exists");
            }
            world.step(period);
            let p = base_xy(&*world, 1);
            farthest_m = farthest_m.max((p[0] - walker_start[0]).hypot(p[1] - walker_start[1]));
        }
        let crate_end = body_xy(&*world, "crate");
        assert!(
            crate_end[0] > crate_start[0] + 0.5,
            "the crate moved from {crate_start:?} to {crate_end:?}"
        );
        let radius_m = walker.speed_mps / WALKER_YAW_RATE_RADPS;
        let back = base_xy(&*world, 1);
        let gap_m = (back[0] - walker_start[0]).hypot(back[1] - walker_start[1]);
        assert!(
            farthest_m > 1.6 * radius_m && gap_m < 0.5 * radius_m,
            "walker: radius {radius_m:.2} m, farthest {farthest_m:.2} m, back within {gap_m:.2} m"
        );
        assert!(world.outcome().is_none(), "{:?}", world.outcome());
    }
}
