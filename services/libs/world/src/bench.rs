//! Physics tick benchmark: one 50 Hz tick of a world (the articulated G1 that [`crate::open_world`]
//! builds for every scene, or the old capsule [`ServoWorld`] as the baseline) under the same
//! exercise, with a breakdown of where the articulated world's time goes (rapier step, the
//! world's own bookkeeping after the step, building and encoding the states).
//!
//! The `physics_bench` example runs these rows in interleaved rounds beside MuJoCo on the same
//! robot file (`bench/mujoco_tick.py`), so every figure it prints is a same-run ratio.

use crate::{ArticulatedWorld, ServoWorld, World, WorldError};
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_proto::domain::BodyCommand;
use mate_scene::Scene;
use prost::Message;
use std::time::Instant;

/// Physics substeps per tick of the articulated world (for the benchmark's header).
pub const ARTICULATED_SUBSTEPS: usize = crate::humanoid::SUBSTEPS;

/// Which world a row measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum BenchWorld {
    /// The old support model: capsule bases and servo joints ([`ServoWorld`]), which open-floor
    /// and bench-8 ran before they moved to the articulated G1. Kept only as this baseline.
    Servo,
    /// The world every scene runs ([`ArticulatedWorld`]).
    Articulated,
}

impl BenchWorld {
    /// A short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Servo => "servo (old)",
            Self::Articulated => "articulated",
        }
    }
}

/// Median timings of one scene in one world (ms per tick).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsBenchRow {
    /// Scene (task name).
    pub scene: String,
    /// The world measured.
    pub world: BenchWorld,
    /// Humanoids in it.
    pub robots: usize,
    /// Median of the whole tick: apply, step, states built and encoded (ms).
    pub tick_ms: f64,
    /// Median of the rapier step itself, all substeps (ms; the articulated world only).
    pub step_ms: Option<f64>,
    /// Median of the world's work after the step: joints, colliders, contacts, grasps, task
    /// (ms; the articulated world only).
    pub bookkeeping_ms: Option<f64>,
    /// Median of building and encoding the robot and world states (ms).
    pub state_ms: f64,
    /// The first tick at which the world reported an outcome, and the outcome's reason: a
    /// diverged world stops stepping, and its later ticks cost nothing, so a row with one is
    /// not a timing of the physics.
    pub ended: Option<(usize, String)>,
}

impl PhysicsBenchRow {
    /// 20 ms divided by the median tick.
    pub fn realtime_factor(&self) -> f64 {
        DEFAULT_PERIOD_SECS * 1e3 / self.tick_ms.max(1e-9)
    }
}

/// The median of `v` (the upper one of an even count; 0 when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The benchmark's exercise for robot `r` at `tick`: walk slowly in a circle (0.3 m/s, 0.3 rad/s),
/// swing the arms, bend the elbows, open and close the hands every 1.5 s. `mujoco_tick.py`
/// commands the same.
pub fn exercise(r: usize, tick: usize) -> BodyCommand {
    let t = tick as f64 * DEFAULT_PERIOD_SECS;
    let mut c = BodyCommand {
        base_vx_mps: 0.3,
        base_yaw_rate_radps: 0.3,
        base_height_m: 0.75,
        ..BodyCommand::default()
    };
    let swing = 0.5 * (t + r as f64).sin();
    c.body_target_rad[15] = swing;
    c.body_target_rad[22] = -swing;
    c.body_target_rad[18] = 0.8;
    c.body_target_rad[25] = 0.8;
    let grip = if ((t / 1.5) as u64).is_multiple_of(2) {
        0.0
    } else {
        1.0
    };
    for (i, q) in c.hand_target_rad.iter_mut().enumerate() {
        let sign = if i < 7 { -1.0 } else { 1.0 };
        *q = sign * grip;
    }
    c
}

/// Per-tick samples of one run (ms).
#[derive(Default)]
struct Samples {
    tick: Vec<f64>,
    step: Vec<f64>,
    book: Vec<f64>,
    state: Vec<f64>,
    ended: Option<(usize, String)>,
}

/// Runs `ticks` ticks of the exercise in `world`; `profile` reads the step's own split (s).
fn run<W: World>(world: &mut W, ticks: usize, profile: impl Fn(&W) -> Option<[f64; 2]>) -> Samples {
    let mut s = Samples::default();
    let robots = world.robot_count();
    for n in 0..ticks {
        let t0 = Instant::now();
        for r in 0..robots {
            let _ = world.apply(r, &exercise(r, n));
        }
        world.step(DEFAULT_PERIOD_SECS);
        let t1 = Instant::now();
        let mut bytes = 0;
        for r in 0..robots {
            if let Ok(state) = world.robot_state(r) {
                bytes += state.encode_to_vec().len();
            }
        }
        bytes += world.world_state().encode_to_vec().len();
        std::hint::black_box(bytes);
        let _ = world.take_events();
        let t2 = Instant::now();
        s.tick.push((t2 - t0).as_secs_f64() * 1e3);
        s.state.push((t2 - t1).as_secs_f64() * 1e3);
        if let Some([step, book]) = profile(world) {
            s.step.push(step * 1e3);
            s.book.push(book * 1e3);
        }
        if s.ended.is_none()
            && let Some((_, reason)) = world.outcome()
        {
            s.ended = Some((n, reason));
        }
    }
    s
}

/// Times `ticks` ticks of `scene` (seed 1) in `world`.
pub fn bench_world(
    world: BenchWorld,
    scene: &Scene,
    ticks: usize,
) -> Result<PhysicsBenchRow, WorldError> {
    let samples = match world {
        BenchWorld::Servo => run(&mut ServoWorld::new(scene.clone(), 1), ticks, |_| None),
        // The split is the articulated world's own, read through the concrete type rather than
        // widening the `World` trait for a benchmark.
        BenchWorld::Articulated => {
            run(&mut ArticulatedWorld::open(scene.clone(), 1)?, ticks, |w| {
                Some(w.last_step_profile)
            })
        }
    };
    let profiled = !samples.step.is_empty();
    Ok(PhysicsBenchRow {
        scene: scene.scene.name.clone(),
        world,
        robots: scene.robots.len(),
        tick_ms: median(samples.tick),
        step_ms: profiled.then(|| median(samples.step)),
        bookkeeping_ms: profiled.then(|| median(samples.book)),
        state_ms: median(samples.state),
        ended: samples.ended,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn both_worlds_step_every_scene_row_with_its_robots() {
        let scene = mate_scene::load_scene("open-floor").unwrap();
        for world in [BenchWorld::Servo, BenchWorld::Articulated] {
            let row = bench_world(world, &scene, 3).unwrap();
            assert_eq!(row.robots, 2);
            assert!(row.tick_ms > 0.0 && row.tick_ms.is_finite(), "{row:?}");
            assert_eq!(row.step_ms.is_some(), world == BenchWorld::Articulated);
        }
    }
}
