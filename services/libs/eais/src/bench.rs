//! The paper-scale benchmark: 2,500 synthetic episodes of about 1,740 frames (≈ 4.35 M frames),
//! two robots, six scene variables, computed with the streaming form (each episode is
//! regenerated in each of the two passes, so generation time is included).

use std::fmt;
use std::time::Instant;

use crate::EaisError;
use crate::manifest::Category;
use crate::params::Params;
use crate::pipeline::{LoadSource, Mode, run};
use crate::synthetic;

/// What to benchmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchConfig {
    /// Dataset seed of the synthetic generator.
    pub seed: u64,
    /// Number of episodes.
    pub episodes: usize,
    /// Mean frames per episode.
    pub mean_frames: usize,
    /// Worker threads.
    pub threads: usize,
}

impl BenchConfig {
    /// The paper's dataset size: 2,500 episodes × 1,740 frames on average.
    pub fn paper_scale(threads: usize) -> Self {
        BenchConfig {
            seed: 2026,
            episodes: 2500,
            mean_frames: 1740,
            threads,
        }
    }
}

/// Figures of one benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// The configuration run.
    pub config: BenchConfig,
    /// Total frames of the dataset.
    pub frames: usize,
    /// (episode, robot) entries of the manifest.
    pub entries: usize,
    /// Eligible starts `Σ N`.
    pub candidates: usize,
    /// Positive-weight starts `Σ K`.
    pub positive: usize,
    /// Budgets `Σ M`.
    pub draws: usize,
    /// Planned draws `Σ m`.
    pub planned: usize,
    /// Events over all robots.
    pub events: usize,
    /// Entries whose ESS fraction met the bar.
    pub ess_met: usize,
    /// Entries whose plan sums to less than the budget (infeasible main part, see
    /// [`crate::plan`]).
    pub short_plans: usize,
    /// Entries that kept `α = 1`.
    pub alpha_one: usize,
    /// Windows (w > 0) per category, in the order acquisition, release, lead, transition,
    /// progress, resume.
    pub windows_by_category: [usize; 6],
    /// Events per kind, in the order acquisition, release, scene onset, robot onset, group change.
    pub events_by_kind: [usize; 5],
    /// Wall time of the whole computation (both passes, generation included).
    pub wall_secs: f64,
    /// Wall time of pass 1 (scales).
    pub scales_secs: f64,
    /// Wall time of pass 2 (events, scores, plans).
    pub plan_secs: f64,
    /// `frames / wall_secs`.
    pub frames_per_sec: f64,
    /// Peak resident set size of the process (`VmHWM` of `/proc/self/status`), where readable.
    pub peak_rss_bytes: Option<u64>,
}

/// Runs the benchmark of `config`.
pub fn run_bench(config: BenchConfig) -> Result<BenchReport, EaisError> {
    let params = Params::default();
    let source = LoadSource {
        n: config.episodes,
        load: |k| Ok(synthetic::episode(config.seed, k, config.mean_frames)),
    };
    let started = Instant::now();
    let (manifest, timings) = run(&source, &params, config.threads, Mode::Eais)?;
    let wall_secs = started.elapsed().as_secs_f64();
    let frames = (0..config.episodes)
        .map(|k| synthetic::episode_frames(config.seed, k, config.mean_frames))
        .sum();
    let e = &manifest.episodes;
    let mut windows_by_category = [0; 6];
    let mut events_by_kind = [0; 5];
    for entry in e {
        for w in &entry.windows {
            let k = match w.category {
                Category::Acquisition => 0,
                Category::Release => 1,
                Category::Lead => 2,
                Category::Transition => 3,
                Category::Progress => 4,
                Category::Resume | Category::Uniform => 5,
            };
            windows_by_category[k] += 1;
        }
        for ev in &entry.events {
            events_by_kind[ev.kind as usize] += 1;
        }
    }
    Ok(BenchReport {
        config,
        frames,
        entries: e.len(),
        candidates: e.iter().map(|x| x.eligible).sum(),
        positive: e.iter().map(|x| x.positive).sum(),
        draws: e.iter().map(|x| x.draws).sum(),
        planned: e.iter().map(|x| x.planned()).sum(),
        events: e.iter().map(|x| x.events.len()).sum(),
        ess_met: e.iter().filter(|x| x.ess_bar_met(&params)).count(),
        short_plans: e.iter().filter(|x| x.planned() < x.draws).count(),
        alpha_one: e.iter().filter(|x| x.alpha == 1.0).count(),
        windows_by_category,
        events_by_kind,
        wall_secs,
        scales_secs: timings.scales_secs,
        plan_secs: timings.plan_secs,
        frames_per_sec: frames as f64 / wall_secs,
        peak_rss_bytes: peak_rss_bytes(),
    })
}

/// The paper-scale benchmark on `threads` threads.
pub fn paper_scale(threads: usize) -> Result<BenchReport, EaisError> {
    run_bench(BenchConfig::paper_scale(threads))
}

/// `VmHWM` of `/proc/self/status` in bytes (Linux only).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.config;
        writeln!(
            f,
            "EAIS benchmark: {} episodes, mean {} frames, seed {}, {} thread(s)",
            c.episodes, c.mean_frames, c.seed, c.threads
        )?;
        writeln!(
            f,
            "  frames            {:>12}   ({} robots, {} scene variables)",
            self.frames,
            synthetic::ROBOTS,
            synthetic::SCENE_VARIABLES
        )?;
        writeln!(f, "  entries           {:>12}", self.entries)?;
        writeln!(f, "  candidates (ΣN)   {:>12}", self.candidates)?;
        writeln!(f, "  positive (ΣK)     {:>12}", self.positive)?;
        writeln!(f, "  budget (ΣM)       {:>12}", self.draws)?;
        writeln!(f, "  planned (Σm)      {:>12}", self.planned)?;
        let k = &self.events_by_kind;
        writeln!(
            f,
            "  events            {:>12}   (acquisition {}, release {}, scene onset {}, robot onset {}, group change {})",
            self.events, k[0], k[1], k[2], k[3], k[4]
        )?;
        let c = &self.windows_by_category;
        writeln!(
            f,
            "  windows           {:>12}   (acquisition {}, release {}, lead {}, transition {}, progress {}, resume {})",
            self.positive, c[0], c[1], c[2], c[3], c[4], c[5]
        )?;
        writeln!(
            f,
            "  ESS bar met       {:>12}   of {} entries; alpha = 1 kept by {}; {} plan(s) short of M",
            self.ess_met, self.entries, self.alpha_one, self.short_plans
        )?;
        writeln!(
            f,
            "  wall              {:>12.2} s  (scales pass {:.2} s, plan pass {:.2} s; generation included)",
            self.wall_secs, self.scales_secs, self.plan_secs
        )?;
        writeln!(
            f,
            "  throughput        {:>12.0} frames/s",
            self.frames_per_sec
        )?;
        match self.peak_rss_bytes {
            Some(b) => write!(
                f,
                "  peak RSS          {:>12.1} MiB",
                b as f64 / (1024.0 * 1024.0)
            ),
            None => write!(f, "  peak RSS          {:>12}", "unavailable"),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_small_benchmark_reports_consistent_figures() {
        let report = run_bench(BenchConfig {
            seed: 5,
            episodes: 6,
            mean_frames: 400,
            threads: 2,
        })
        .unwrap();
        assert_eq!(report.entries, 12);
        assert!(report.frames > 6 * 200);
        assert_eq!(
            report.candidates,
            (0..6)
                .map(|k| 2 * (synthetic::episode_frames(5, k, 400) + 1).saturating_sub(40))
                .sum::<usize>()
        );
        assert!(report.planned <= report.draws);
        assert!(report.positive <= report.candidates);
        let text = report.to_string();
        assert!(text.contains("frames/s"), "{text}");
    }
}
