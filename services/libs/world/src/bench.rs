//! Physics tick benchmark: one 50 Hz tick of [`ArticulatedWorld`] for each task scene with its
//! robots and for open floors with 2, 4 and 8 humanoids, with a breakdown of where the time goes
//! (rapier step, the world's own bookkeeping after the step, building and encoding the states).

use crate::{ArticulatedWorld, World, WorldError};
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_proto::domain::BodyCommand;
use mate_scene::load_scene;
use prost::Message;
use std::fmt;
use std::time::Instant;

/// Median timings of one scene (ms per tick).
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsBenchRow {
    /// Scene (task name, or `open-floor xN`).
    pub scene: String,
    /// Humanoids in it.
    pub robots: usize,
    /// Median of the whole tick: apply, step, states built and encoded (ms).
    pub tick_ms: f64,
    /// Median of the rapier step itself, all substeps (ms).
    pub step_ms: f64,
    /// Median of the world's work after the step: joints, colliders, contacts, grasps, task (ms).
    pub bookkeeping_ms: f64,
    /// Median of building and encoding the robot and world states (ms).
    pub state_ms: f64,
    /// 20 ms divided by the median tick.
    pub realtime_factor: f64,
}

/// Every row of one benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsBench {
    /// Ticks measured per scene.
    pub ticks: usize,
    /// One row per scene.
    pub rows: Vec<PhysicsBenchRow>,
}

impl fmt::Display for PhysicsBench {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "physics tick, medians of {} ticks (50 Hz, {} substeps), ms",
            self.ticks,
            crate::humanoid::SUBSTEPS
        )?;
        writeln!(
            f,
            "{:<26} {:>6} {:>8} {:>8} {:>8} {:>8} {:>9}",
            "scene", "robots", "tick", "step", "book", "state", "x realtime"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<26} {:>6} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>9.1}",
                r.scene,
                r.robots,
                r.tick_ms,
                r.step_ms,
                r.bookkeeping_ms,
                r.state_ms,
                r.realtime_factor
            )?;
        }
        Ok(())
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// A moving command: walk slowly in a circle, swing the arms, open and close the hands.
fn exercise(world: &ArticulatedWorld, r: usize, tick: usize) -> BodyCommand {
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
    let _ = world;
    c
}

fn run(world: &mut ArticulatedWorld, label: String, ticks: usize) -> PhysicsBenchRow {
    let (mut tick, mut step, mut book, mut state) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let robots = world.robot_count();
    for n in 0..ticks {
        let t0 = Instant::now();
        for r in 0..robots {
            let c = exercise(world, r, n);
            let _ = world.apply(r, &c);
        }
        world.step(DEFAULT_PERIOD_SECS);
        let t1 = Instant::now();
        let mut bytes = 0;
        for r in 0..robots {
            if let Ok(s) = world.robot_state(r) {
                bytes += s.encode_to_vec().len();
            }
        }
        bytes += world.world_state().encode_to_vec().len();
        std::hint::black_box(bytes);
        let _ = world.take_events();
        let t2 = Instant::now();
        tick.push((t2 - t0).as_secs_f64() * 1e3);
        state.push((t2 - t1).as_secs_f64() * 1e3);
        step.push(world.last_step_profile[0] * 1e3);
        book.push(world.last_step_profile[1] * 1e3);
    }
    let tick_ms = median(tick);
    PhysicsBenchRow {
        scene: label,
        robots,
        tick_ms,
        step_ms: median(step),
        bookkeeping_ms: median(book),
        state_ms: median(state),
        realtime_factor: DEFAULT_PERIOD_SECS * 1e3 / tick_ms.max(1e-9),
    }
}

/// Runs `ticks` ticks of every scene in `tasks` and of open floors with each of `crowds`
/// humanoids (robots on a 1.2 m grid, the open-floor scene's objects).
pub fn bench_physics(
    ticks: usize,
    tasks: &[&str],
    crowds: &[usize],
) -> Result<PhysicsBench, WorldError> {
    let mut rows = Vec::new();
    for task in tasks {
        let mut world = ArticulatedWorld::open(load_scene(task)?, 1)?;
        rows.push(run(&mut world, (*task).to_owned(), ticks));
    }
    for &n in crowds {
        let mut scene = load_scene("open-floor")?;
        let template = scene.robots[0].clone();
        scene.robots = (0..n)
            .map(|i| {
                let mut r = template.clone();
                r.spawn_m = [-2.0 + 1.2 * (i % 4) as f64, -3.0 + 1.5 * (i / 4) as f64];
                r
            })
            .collect();
        let mut world = ArticulatedWorld::open(scene, 1)?;
        rows.push(run(&mut world, format!("open-floor x{n}"), ticks));
    }
    Ok(PhysicsBench { ticks, rows })
}
