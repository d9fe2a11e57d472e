//! `mate eval`: the paper's evaluation protocol on the embedded mesh (`mate-eval` plans and
//! tallies; `mate::evaluate` runs the trials).

use super::args;
use anyhow::Context;
use mate::evaluate::{
    PartnerReplay, PolicyChoice, TrialSetup, robots_of, run_trial, stage_starts, trials_dir,
};
use mate_eval::{EvalPlan, Report};
use mate_gateway::policy::PolicyConfig;
use std::path::PathBuf;

/// `mate eval`.
#[derive(clap::Args)]
pub struct Eval {
    /// Task (scene) to evaluate on.
    #[arg(long, default_value = "bottle-handoff")]
    task: String,
    /// The policy: `zero`, `hold`, `scripted` (the task's pilot through the protocol, the
    /// harness's upper bound) or `cmd:<program> <args>` (an external policy started per trial;
    /// `{endpoint}`, `{session}` and `{robot}` in its arguments are filled in).
    #[arg(long)]
    policy: String,
    /// Trials to run.
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Seed of the first trial (trial i runs seed + i, unless its partner episode has its own).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder of recorded episodes whose partner robots are replayed, a different episode per
    /// trial (drawn by --seed); without it the partners are scripted.
    #[arg(long)]
    partners: Option<PathBuf>,
    /// The evaluated role.
    #[arg(long, default_value = "focal")]
    role: String,
    /// Stage-conditioned trials of this stage of the role (the paper's Table 2, right of each
    /// `|`): each trial replays its partner episode (--partners, needed) for every robot up to
    /// the stage's entry tick (the scene file's `entry`), then hands the evaluated robot to the
    /// policy; the report adds the skill's completion and checks each handover world against
    /// the recording byte for byte.
    #[arg(long, requires = "partners")]
    stage: Option<String>,
    /// How the partners follow their recorded episode: `commands` (replayed through the
    /// physics; the handover of --stage is byte-identical only so) or `kinematic` (their
    /// recorded states imposed tick by tick).
    #[arg(long, value_enum, default_value = "commands", requires = "partners")]
    partner_replay: PartnerReplay,
    /// Ticks per trial (default: the scene's duration).
    #[arg(long)]
    ticks: Option<u64>,
    /// Steps of an action chunk executed before the policy is asked again.
    #[arg(long, default_value_t = 8)]
    execution_horizon: u32,
    /// Longest wait for the policy's answer to one observation (s); past it the trial ends as
    /// "policy timeout".
    #[arg(long, default_value_t = 10.0)]
    policy_timeout_secs: f64,
    /// Observations carry no camera frame (state-based policies; no renderer runs).
    #[arg(long)]
    no_image: bool,
    /// Output folder: the trials' recordings under trials/, and report.json, trials.csv,
    /// success.svg.
    #[arg(long, default_value = "eval")]
    out: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    json: bool,
}

impl Eval {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        let policy = PolicyChoice::parse(&self.policy)?;
        let (robot, role, partners, stages) = robots_of(&self.task, Some(&self.role))?;
        let mut partner_files = match &self.partners {
            Some(dir) => mate_eval::plan::partner_files(dir)?,
            None => Vec::new(),
        };
        let mut start_ticks = std::collections::BTreeMap::new();
        if let Some(stage) = &self.stage {
            start_ticks = stage_starts(&self.task, &role, stage, &partner_files)?
                .into_iter()
                .collect();
            partner_files.retain(|f| start_ticks.contains_key(f));
            anyhow::ensure!(
                !partner_files.is_empty(),
                "no episode in {} reached the entry of stage `{stage}` (run `mate inspect` on them to see their stages)",
                self.partners
                    .as_deref()
                    .unwrap_or(std::path::Path::new(""))
                    .display()
            );
        }
        let mut trials = EvalPlan {
            trials: self.trials,
            seed: self.seed,
            partners: partner_files,
        }
        .trials()?;
        for trial in &mut trials {
            if let Some(partner) = &trial.partner {
                trial.start_tick = start_ticks.get(partner).copied();
            }
        }
        let ticks = match self.ticks {
            Some(t) => t,
            None => args::scene_ticks(&self.task)?,
        };
        let setup = TrialSetup {
            task: self.task.clone(),
            robot,
            role: role.clone(),
            partners,
            ticks,
            policy: policy.clone(),
            policy_config: PolicyConfig {
                timeout_secs: self.policy_timeout_secs,
                execution_horizon: self.execution_horizon,
                camera: (!self.no_image).then(|| "head_stereo".to_owned()),
                ..PolicyConfig::default()
            },
            out: trials_dir(&self.out),
            partner_replay: self.partner_replay,
        };
        let mut results = Vec::new();
        for trial in &trials {
            let result = run_trial(&setup, trial)
                .await
                .with_context(|| format!("trial {}", trial.index))?;
            if !self.json {
                let from = trial
                    .start_tick
                    .map_or(String::new(), |t| format!(" from tick {t}"));
                eprintln!(
                    "trial {} seed {}{from}: {} {}",
                    trial.index, result.trial.seed, result.outcome, result.reason
                );
            }
            results.push(result);
        }
        let report = Report::new(
            &self.task,
            &role,
            &policy.name(),
            self.stage.as_deref(),
            &stages,
            results,
        );
        let files = mate_eval::write::write_report(&report, &self.out)?;
        if self.json {
            println!("{}", mate_eval::write::to_json(&report));
        } else {
            print!("{report}");
            for f in files {
                println!("  wrote {}", f.display());
            }
        }
        Ok(())
    }
}
