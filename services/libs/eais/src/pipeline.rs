//! The two passes over a dataset: the activity scales (spec §2), then each episode's events,
//! scores and plan (spec §3-§10), assembled into the manifest (spec §11).

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use crate::EaisError;
use crate::activity::{ActivityScratch, evidence, robot_activity};
use crate::events::robot_events;
use crate::manifest::{
    Category, EpisodeEntry, GroupScales, MANIFEST_VERSION, Manifest, Scales, Window,
};
use crate::params::Params;
use crate::plan::{PlanCandidate, plan};
use crate::scales::{DatasetScales, ScaleCollector, coordinate_scales};
use crate::score::{RobotContext, positive_candidates};
use crate::signals::{EpisodeSignals, Group, Prepared};

/// Computes the EAIS manifest of a dataset held in memory (spec §11).
pub fn compute_manifest(
    episodes: &[EpisodeSignals],
    params: &Params,
) -> Result<Manifest, EaisError> {
    run(
        &SliceSource(episodes),
        params,
        default_threads(episodes.len()),
        Mode::Eais,
    )
    .map(|r| r.0)
}

/// The uniform ablation of a dataset held in memory (spec §11): the same manifest with every
/// eligible start at multiplicity 1. Interpretation: every window is
/// `[t, 1, 1.0, "uniform"]` (the uniform weight is 1), `positive = draws = N`, `alpha = 0`
/// (uniform weights are the fully tempered ones) and `ess_fraction = 1` (0 when `N = 0`); the
/// scales and the events are the EAIS ones.
pub fn uniform_manifest(
    episodes: &[EpisodeSignals],
    params: &Params,
) -> Result<Manifest, EaisError> {
    run(
        &SliceSource(episodes),
        params,
        default_threads(episodes.len()),
        Mode::Uniform,
    )
    .map(|r| r.0)
}

/// Computes the EAIS manifest without holding the dataset: `load(k)` is called once per
/// episode in each of the two passes (from several threads), and must return the same
/// episode both times. Uses every available core.
pub fn compute_manifest_streaming(
    n_episodes: usize,
    load: impl Fn(usize) -> Result<EpisodeSignals, EaisError> + Sync,
    params: &Params,
) -> Result<Manifest, EaisError> {
    compute_manifest_streaming_threads(n_episodes, load, params, default_threads(n_episodes))
}

/// [`compute_manifest_streaming`] on `threads` worker threads (at least 1). The manifest does
/// not depend on the thread count.
pub fn compute_manifest_streaming_threads(
    n_episodes: usize,
    load: impl Fn(usize) -> Result<EpisodeSignals, EaisError> + Sync,
    params: &Params,
    threads: usize,
) -> Result<Manifest, EaisError> {
    run(
        &LoadSource {
            n: n_episodes,
            load,
        },
        params,
        threads,
        Mode::Eais,
    )
    .map(|r| r.0)
}

/// The uniform ablation (see [`uniform_manifest`]) with a streaming loader.
pub fn uniform_manifest_streaming(
    n_episodes: usize,
    load: impl Fn(usize) -> Result<EpisodeSignals, EaisError> + Sync,
    params: &Params,
) -> Result<Manifest, EaisError> {
    let source = LoadSource {
        n: n_episodes,
        load,
    };
    run(&source, params, default_threads(n_episodes), Mode::Uniform).map(|r| r.0)
}

fn default_threads(n_episodes: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    cores.min(n_episodes).max(1)
}

/// Where the episodes come from.
pub(crate) trait Source: Sync {
    fn len(&self) -> usize;
    fn with<R>(
        &self,
        k: usize,
        f: impl FnOnce(&EpisodeSignals) -> Result<R, EaisError>,
    ) -> Result<R, EaisError>;
}

struct SliceSource<'a>(&'a [EpisodeSignals]);

impl Source for SliceSource<'_> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn with<R>(
        &self,
        k: usize,
        f: impl FnOnce(&EpisodeSignals) -> Result<R, EaisError>,
    ) -> Result<R, EaisError> {
        f(&self.0[k])
    }
}

pub(crate) struct LoadSource<F> {
    pub(crate) n: usize,
    pub(crate) load: F,
}

impl<F: Fn(usize) -> Result<EpisodeSignals, EaisError> + Sync> Source for LoadSource<F> {
    fn len(&self) -> usize {
        self.n
    }
    fn with<R>(
        &self,
        k: usize,
        f: impl FnOnce(&EpisodeSignals) -> Result<R, EaisError>,
    ) -> Result<R, EaisError> {
        let episode = (self.load)(k)?;
        f(&episode)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mode {
    Eais,
    Uniform,
}

/// Wall time of the two passes.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Timings {
    pub(crate) scales_secs: f64,
    pub(crate) plan_secs: f64,
}

/// Runs `work(k, state)` for every `k` in `0..n` on `threads` named threads, each with its own
/// `state`; returns the states and the per-episode outputs in index order. On failure, the
/// error of the smallest failing index.
fn parallel<S: Send, T: Send>(
    name: &str,
    n: usize,
    threads: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(usize, &mut S) -> Result<T, EaisError> + Sync,
) -> Result<(Vec<S>, Vec<T>), EaisError> {
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<(usize, EaisError)>> = Mutex::new(None);
    let worker = || {
        let mut state = init();
        let mut outputs = Vec::new();
        while !failed.load(Ordering::Relaxed) {
            let k = next.fetch_add(1, Ordering::Relaxed);
            if k >= n {
                break;
            }
            match work(k, &mut state) {
                Ok(out) => outputs.push((k, out)),
                Err(err) => {
                    failed.store(true, Ordering::Relaxed);
                    let mut slot = first_error.lock().unwrap_or_else(|e| e.into_inner());
                    if slot.as_ref().is_none_or(|(j, _)| k < *j) {
                        *slot = Some((k, err));
                    }
                }
            }
        }
        (state, outputs)
    };
    let threads = threads.clamp(1, n.max(1));
    let results: Vec<(S, Vec<(usize, T)>)> = std::thread::scope(|scope| {
        let worker = &worker;
        let mut handles = Vec::new();
        let mut inline = Vec::new();
        for i in 1..threads {
            match std::thread::Builder::new()
                .name(format!("eais-{name}-{i}"))
                .spawn_scoped(scope, worker)
            {
                Ok(handle) => handles.push(handle),
                // Cannot start a thread: this thread does the work instead.
                Err(_) => break,
            }
        }
        inline.push(worker());
        for handle in handles {
            match handle.join() {
                Ok(r) => inline.push(r),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        inline
    });
    if let Some((_, err)) = first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(err);
    }
    let mut states = Vec::with_capacity(results.len());
    let mut indexed = Vec::with_capacity(n);
    for (state, outputs) in results {
        states.push(state);
        indexed.extend(outputs);
    }
    indexed.sort_unstable_by_key(|(k, _)| *k);
    Ok((states, indexed.into_iter().map(|(_, t)| t).collect()))
}

/// Both passes; also returns their wall times (for the benchmark).
pub(crate) fn run(
    source: &impl Source,
    params: &Params,
    threads: usize,
    mode: Mode,
) -> Result<(Manifest, Timings), EaisError> {
    params.validate()?;
    let n = source.len();
    let started = Instant::now();
    // Pass 1 (spec §2): the positive v_g, d_g of every frame; remember each episode's shape.
    let (collectors, shapes) = parallel(
        "scales",
        n,
        threads,
        ScaleCollector::default,
        |k, collector: &mut ScaleCollector| {
            source.with(k, |signals| {
                let episode = Prepared::new(signals)?;
                collector.add_episode(&episode, params);
                Ok((episode.frames, episode.robots()))
            })
        },
    )?;
    let mut collectors = collectors.into_iter();
    let mut all = collectors.next().unwrap_or_default();
    for c in collectors {
        all.merge(c);
    }
    let scales = all.finish(params);
    let scales_secs = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let (_, entries) = parallel(
        "plan",
        n,
        threads,
        EpisodeScratch::default,
        |k, scratch: &mut EpisodeScratch| {
            source.with(k, |signals| {
                let episode = Prepared::new(signals)?;
                if (episode.frames, episode.robots()) != shapes[k] {
                    return Err(EaisError::LoaderNotDeterministic {
                        index: k,
                        what: format!(
                            "(frames, robots) was {:?} in the first pass, {:?} in the second",
                            shapes[k],
                            (episode.frames, episode.robots())
                        ),
                    });
                }
                Ok(process_episode(&episode, &scales, params, mode, scratch))
            })
        },
    )?;
    let plan_secs = started.elapsed().as_secs_f64();
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        params: params.clone(),
        scales: Scales {
            velocity: GroupScales::from_array(scales.velocity),
            displacement: GroupScales::from_array(scales.displacement),
        },
        episodes: entries.into_iter().flatten().collect(),
    };
    Ok((
        manifest,
        Timings {
            scales_secs,
            plan_secs,
        },
    ))
}

#[derive(Default)]
struct EpisodeScratch {
    activity: ActivityScratch,
    scene_activity: Vec<f64>,
    column: Vec<f64>,
    coord: [Vec<f64>; 4],
}

/// Events, scores and plans of every robot of one episode.
fn process_episode(
    episode: &Prepared<'_>,
    scales: &DatasetScales,
    params: &Params,
    mode: Mode,
    scratch: &mut EpisodeScratch,
) -> Vec<EpisodeEntry> {
    let frames = episode.frames;
    let eligible = (frames + 1).saturating_sub(params.horizon);
    let eps = params.eps();
    evidence(
        episode.scene(),
        Group::Scene,
        frames,
        params.displacement_lag,
        scales,
        &mut scratch.activity,
        &mut scratch.scene_activity,
    );
    let [base_c, body_c, hands_c, scene_c] = &mut scratch.coord;
    coordinate_scales(
        episode.scene(),
        frames,
        eps[3],
        params,
        &mut scratch.column,
        scene_c,
    );
    let mut entries = Vec::with_capacity(episode.robots());
    for robot in 0..episode.robots() {
        let groups = [
            episode.group(robot, Group::Base),
            episode.group(robot, Group::Body),
            episode.group(robot, Group::Hands),
            episode.scene(),
        ];
        let activity = robot_activity(
            [groups[0], groups[1], groups[2]],
            frames,
            params.displacement_lag,
            scales,
            &mut scratch.activity,
        );
        let events = robot_events(
            episode.contact(robot),
            &activity.a,
            &activity.dom,
            &scratch.scene_activity,
            params,
        );
        let mut entry = EpisodeEntry {
            episode: episode.signals.episode_id.clone(),
            robot,
            frames,
            eligible,
            positive: 0,
            draws: 0,
            alpha: 0.0,
            ess_fraction: 0.0,
            events: Vec::new(),
            windows: Vec::new(),
        };
        if mode == Mode::Uniform {
            entry.positive = eligible;
            entry.draws = eligible;
            entry.ess_fraction = if eligible > 0 { 1.0 } else { 0.0 };
            entry.windows = (0..eligible)
                .map(|t| Window {
                    t,
                    m: 1,
                    w: 1.0,
                    category: Category::Uniform,
                })
                .collect();
            entry.events = events;
            entries.push(entry);
            continue;
        }
        coordinate_scales(
            groups[0],
            frames,
            eps[0],
            params,
            &mut scratch.column,
            base_c,
        );
        coordinate_scales(
            groups[1],
            frames,
            eps[1],
            params,
            &mut scratch.column,
            body_c,
        );
        coordinate_scales(
            groups[2],
            frames,
            eps[2],
            params,
            &mut scratch.column,
            hands_c,
        );
        let ctx = RobotContext {
            frames,
            groups,
            coord: [base_c, body_c, hands_c, scene_c],
            a: &activity.a,
            events: &events,
        };
        let scored = positive_candidates(&ctx, params);
        let candidates: Vec<PlanCandidate> = scored
            .iter()
            .map(|c| PlanCandidate {
                t: c.t,
                w: c.w,
                resume: c.resume,
                covers: c.covers,
            })
            .collect();
        let plan = plan(eligible, &candidates, params);
        entry.positive = scored.len();
        entry.draws = plan.budget;
        entry.alpha = plan.alpha;
        entry.ess_fraction = plan.ess_fraction;
        entry.windows = scored
            .iter()
            .zip(&plan.m)
            .map(|(c, &m)| Window {
                t: c.t,
                m,
                w: c.w,
                category: c.category,
            })
            .collect();
        entry.events = events;
        entries.push(entry);
    }
    entries
}

#[cfg(test)]
#[path = "pipeline_tests.rs"]
mod tests;
