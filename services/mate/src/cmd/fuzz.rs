//! `mate fuzz`: the fuzz targets of `mate-fuzz` (the same generators and checks as its tests),
//! run in-process for a counted run that does not stop at the first failure.

use clap::Args;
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
}

impl Fuzz {
    pub fn run(self) -> anyhow::Result<()> {
        let targets = mate_fuzz::all();
        if self.list {
            for t in &targets {
                println!("{:<12} {}", t.name, t.about);
            }
            return Ok(());
        }
        for name in &self.target {
            anyhow::ensure!(
                targets.iter().any(|t| t.name == name.as_str()),
                "no fuzz target `{name}` (mate fuzz --list)"
            );
        }
        // A panic is counted, not printed once per input: the first failing input is shown.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        println!(
            "{:<12} {:>10} {:>10} {:>7} {:>7} {:>10} {:>9} {:>10}",
            "target", "inputs", "accepted", "panics", "NaN", "violations", "time_s", "inputs/s"
        );
        let mut failures = Vec::new();
        for target in targets
            .iter()
            .filter(|t| self.target.is_empty() || self.target.iter().any(|n| n.as_str() == t.name))
        {
            let f = target.run(self.cases, self.seed);
            let secs = f.elapsed.max(Duration::from_nanos(1)).as_secs_f64();
            println!(
                "{:<12} {:>10} {:>10} {:>7} {:>7} {:>10} {:>9.1} {:>10.0}",
                f.target,
                f.inputs,
                f.accepted,
                f.panics,
                f.non_finite,
                f.violations,
                secs,
                f.inputs as f64 / secs
            );
            if let Some(input) = &f.first_failure {
                failures.push(format!("{}: first failing input: {input}", f.target));
            }
        }
        std::panic::set_hook(hook);
        for failure in &failures {
            eprintln!("{failure}");
        }
        anyhow::ensure!(failures.is_empty(), "{} target(s) failed", failures.len());
        Ok(())
    }
}
