//! `mate fuzz`: the fuzz targets of `mate-fuzz` (the same generators and checks as its tests),
//! run in-process for a counted run that does not stop at the first failure.

use clap::Args;
use serde::Serialize;
use std::time::Duration;

/// `mate fuzz`.
#[derive(Args)]
pub struct Fuzz {
    /// Inputs per target.
    #[arg(long, default_value_t = 10_000)]
    cases: u64,
    /// Run only this target (repeatable); default: all. `--list` names them.
    #[arg(long)]
    target: Vec<String>,
    /// Seed of the generators (the same seed draws the same inputs).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// List the targets and exit.
    #[arg(long)]
    list: bool,
    /// Print JSON (the targets with --list; else one object per target with its figures and
    /// first failing input) instead of text.
    #[arg(long)]
    json: bool,
}

/// One target's figures as `--json` prints them (`mate_fuzz::Figures` with its time in
/// seconds).
#[derive(Serialize)]
struct FiguresJson<'a> {
    target: &'a str,
    inputs: u64,
    accepted: u64,
    panics: u64,
    non_finite: u64,
    violations: u64,
    time_secs: f64,
    inputs_per_sec: f64,
    clean: bool,
    first_failure: Option<&'a str>,
}

impl<'a> FiguresJson<'a> {
    fn new(f: &'a mate_fuzz::Figures) -> Self {
        let time_secs = f.elapsed.max(Duration::from_nanos(1)).as_secs_f64();
        FiguresJson {
            target: f.target,
            inputs: f.inputs,
            accepted: f.accepted,
            panics: f.panics,
            non_finite: f.non_finite,
            violations: f.violations,
            time_secs,
            inputs_per_sec: f.inputs as f64 / time_secs,
            clean: f.clean(),
            first_failure: f.first_failure.as_deref(),
        }
    }
}

impl Fuzz {
    pub fn run(self) -> anyhow::Result<()> {
        let targets = mate_fuzz::all();
        if self.list {
            if self.json {
                let listed: Vec<_> = targets
                    .iter()
                    .map(|t| serde_json::json!({"name": t.name, "about": t.about}))
                    .collect();
                println!("{}", serde_json::to_string_pretty(&listed)?);
            } else {
                for t in &targets {
                    println!("{:<12} {}", t.name, t.about);
                }
            }
            return Ok(());
        }
        let names: Vec<&str> = targets.iter().map(|t| t.name).collect();
        for name in &self.target {
            anyhow::ensure!(
                names.contains(&name.as_str()),
                "no fuzz target `{name}`; the targets are: {}",
                names.join(", ")
            );
        }
        let chosen: Vec<_> = targets
            .iter()
            .filter(|t| self.target.is_empty() || self.target.iter().any(|n| n.as_str() == t.name))
            .collect();
        // A panic is counted, not printed once per input: the first failing input is shown.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        if !self.json {
            println!(
                "{:<12} {:>10} {:>10} {:>7} {:>7} {:>10} {:>9} {:>10}",
                "target", "inputs", "accepted", "panics", "NaN", "violations", "time_s", "inputs/s"
            );
        }
        let bar = super::progress::bar(
            self.cases.saturating_mul(chosen.len() as u64),
            "inputs",
            self.json,
        );
        let mut figures = Vec::new();
        for (i, target) in chosen.iter().enumerate() {
            bar.set_prefix(target.name);
            let before = self.cases.saturating_mul(i as u64);
            let f = target.run_with_progress(self.cases, self.seed, &|done| {
                bar.set_position(before + done);
            });
            if !self.json {
                let shown = FiguresJson::new(&f);
                bar.suspend(|| {
                    println!(
                        "{:<12} {:>10} {:>10} {:>7} {:>7} {:>10} {:>9.1} {:>10.0}",
                        shown.target,
                        shown.inputs,
                        shown.accepted,
                        shown.panics,
                        shown.non_finite,
                        shown.violations,
                        shown.time_secs,
                        shown.inputs_per_sec
                    )
                });
            }
            figures.push(f);
        }
        bar.finish_and_clear();
        std::panic::set_hook(hook);
        let failed: Vec<&mate_fuzz::Figures> = figures.iter().filter(|f| !f.clean()).collect();
        if self.json {
            let shown: Vec<_> = figures.iter().map(FiguresJson::new).collect();
            println!("{}", serde_json::to_string_pretty(&shown)?);
        } else {
            for f in &failed {
                if let Some(input) = &f.first_failure {
                    eprintln!("{}: first failing input: {input}", f.target);
                }
            }
        }
        anyhow::ensure!(failed.is_empty(), "{} target(s) failed", failed.len());
        Ok(())
    }
}
