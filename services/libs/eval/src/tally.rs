//! Trial results folded into the report's figures.

use crate::plan::Trial;
use std::collections::BTreeMap;

/// What one trial did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrialResult {
    /// The trial.
    pub trial: Trial,
    /// `success`, `failure`, `completed` (ran out of ticks) or `stopped`.
    pub outcome: String,
    /// Why it ended, as the authority said.
    pub reason: String,
    /// The evaluated role's stages reached after the policy took over, by name, in the order
    /// reached.
    pub stages_reached: Vec<String>,
    /// Sim time from the policy's first tick to the end (s).
    pub sim_secs: f64,
    /// The trial's episode id (its recording is `{episode}.mcap`).
    pub episode: String,
    /// Stage-conditioned trials: whether the trial's world state at the handover tick is byte
    /// for byte the partner episode's at that tick (`None`: not checked, full horizon).
    pub handover_identical: Option<bool>,
}

impl TrialResult {
    /// Whether the task's success condition held.
    pub fn succeeded(&self) -> bool {
        self.outcome == "success"
    }

    /// The failure's reason class: the reason up to its first `:` (e.g. "policy timeout"), or
    /// what the outcome means when the authority gave none.
    pub fn failure_class(&self) -> Option<String> {
        if self.succeeded() {
            return None;
        }
        let head = self.reason.split(':').next().unwrap_or_default().trim();
        Some(if !head.is_empty() {
            head.chars().take(60).collect()
        } else if self.outcome == "completed" {
            "ran out of ticks".to_owned()
        } else {
            self.outcome.clone()
        })
    }
}

/// Success at one stage: the fraction of trials in which the evaluated role reached it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageRate {
    /// Stage name.
    pub stage: String,
    /// Trials that reached it.
    pub reached: usize,
    /// `reached / trials`.
    pub rate: f64,
}

/// Failures of one reason class.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FailureCount {
    /// The reason class ([`TrialResult::failure_class`]).
    pub reason: String,
    /// Trials that failed so.
    pub count: usize,
}

/// An evaluation's report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// Task.
    pub task: String,
    /// The evaluated role.
    pub role: String,
    /// The policy's name.
    pub policy: String,
    /// The stage the trials started at (`None`: full horizon, from the scene's start).
    pub start_stage: Option<String>,
    /// Trials run.
    pub trials: usize,
    /// Trials whose success condition held.
    pub successes: usize,
    /// `successes / trials` (the full-horizon column of Table 2).
    pub success_rate: f64,
    /// Per stage of the role, in the scene's order (Table 2's stage columns).
    pub stages: Vec<StageRate>,
    /// Stage-conditioned trials: completion of the skill they start at (Table 2's
    /// stage-conditioned entry, the right of each `|`).
    pub skill: Option<StageRate>,
    /// Stage-conditioned trials whose handover world was byte-identical to the recording's.
    pub handovers_identical: usize,
    /// Mean sim time of the successful trials (s; Table 3's time column).
    pub success_time_mean_secs: Option<f64>,
    /// Their sample standard deviation (s; `None` below two successes).
    pub success_time_std_secs: Option<f64>,
    /// Failures by reason, most frequent first.
    pub failures: Vec<FailureCount>,
    /// Every trial.
    pub results: Vec<TrialResult>,
}

impl Report {
    /// Tallies `results` of `policy` playing `role` in `task`, whose stages are `stages` (the
    /// role's list, in the scene's order).
    pub fn new(
        task: &str,
        role: &str,
        policy: &str,
        start_stage: Option<&str>,
        stages: &[String],
        results: Vec<TrialResult>,
    ) -> Self {
        let trials = results.len();
        let rate = |n: usize| {
            if trials == 0 {
                0.0
            } else {
                n as f64 / trials as f64
            }
        };
        let successes = results.iter().filter(|r| r.succeeded()).count();
        let stage_rates = stages
            .iter()
            .map(|stage| {
                let reached = results
                    .iter()
                    .filter(|r| r.stages_reached.iter().any(|s| s == stage))
                    .count();
                StageRate {
                    stage: stage.clone(),
                    reached,
                    rate: rate(reached),
                }
            })
            .collect::<Vec<StageRate>>();
        let skill = start_stage.map(|stage| {
            stage_rates
                .iter()
                .find(|s| s.stage == stage)
                .cloned()
                .unwrap_or(StageRate {
                    stage: stage.to_owned(),
                    reached: 0,
                    rate: 0.0,
                })
        });
        let handovers_identical = results
            .iter()
            .filter(|r| r.handover_identical == Some(true))
            .count();
        let times: Vec<f64> = results
            .iter()
            .filter(|r| r.succeeded())
            .map(|r| r.sim_secs)
            .collect();
        let mean = (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64);
        let std = mean.filter(|_| times.len() > 1).map(|m| {
            (times.iter().map(|t| (t - m).powi(2)).sum::<f64>() / (times.len() - 1) as f64).sqrt()
        });
        let mut by_reason: BTreeMap<String, usize> = BTreeMap::new();
        for class in results.iter().filter_map(TrialResult::failure_class) {
            *by_reason.entry(class).or_default() += 1;
        }
        let mut failures: Vec<FailureCount> = by_reason
            .into_iter()
            .map(|(reason, count)| FailureCount { reason, count })
            .collect();
        failures.sort_by(|a, b| b.count.cmp(&a.count).then(a.reason.cmp(&b.reason)));
        Self {
            task: task.to_owned(),
            role: role.to_owned(),
            policy: policy.to_owned(),
            start_stage: start_stage.map(str::to_owned),
            trials,
            successes,
            success_rate: rate(successes),
            stages: stage_rates,
            skill,
            handovers_identical,
            success_time_mean_secs: mean,
            success_time_std_secs: std,
            failures,
            results,
        }
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} as {} in {}{}: {}/{} successful ({:.0} %)",
            self.policy,
            self.role,
            self.task,
            self.start_stage
                .as_ref()
                .map_or(String::new(), |s| format!(" from stage {s}")),
            self.successes,
            self.trials,
            100.0 * self.success_rate
        )?;
        if let Some(skill) = &self.skill {
            writeln!(
                f,
                "  skill {} completed {}/{} ({:.0} %); handover world identical to the recording in {}/{}",
                skill.stage,
                skill.reached,
                self.trials,
                100.0 * skill.rate,
                self.handovers_identical,
                self.trials
            )?;
        }
        for s in &self.stages {
            writeln!(
                f,
                "  stage {:<24} {:>3}/{} ({:.0} %)",
                s.stage,
                s.reached,
                self.trials,
                100.0 * s.rate
            )?;
        }
        if let Some(mean) = self.success_time_mean_secs {
            write!(f, "  time of successful trials {mean:.2} s")?;
            match self.success_time_std_secs {
                Some(sd) => writeln!(f, " ± {sd:.2} s")?,
                None => writeln!(f)?,
            }
        }
        for fail in &self.failures {
            writeln!(f, "  failed: {} × {}", fail.count, fail.reason)?;
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn result(
        i: usize,
        outcome: &str,
        reason: &str,
        stages: &[&str],
        secs: f64,
    ) -> TrialResult {
        TrialResult {
            trial: Trial {
                index: i,
                seed: i as u64,
                partner: None,
                start_tick: None,
            },
            outcome: outcome.into(),
            reason: reason.into(),
            stages_reached: stages.iter().map(|s| (*s).to_owned()).collect(),
            sim_secs: secs,
            episode: format!("ep-{i}"),
            handover_identical: None,
        }
    }

    #[test]
    fn stages_success_time_and_failures_tally_as_table_2_counts_them() {
        let stages = ["approach", "grasp", "place"].map(str::to_owned);
        let results = vec![
            result(
                0,
                "success",
                "success condition held",
                &["approach", "grasp", "place"],
                20.0,
            ),
            result(1, "success", "", &["approach", "grasp", "place"], 24.0),
            result(
                2,
                "stopped",
                "policy timeout: robot 1's policy gave no action",
                &["approach"],
                9.0,
            ),
            result(
                3,
                "failure",
                "object dropped: bottle",
                &["approach", "grasp"],
                12.0,
            ),
            result(4, "completed", "", &[], 40.0),
        ];
        let r = Report::new("bottle-handoff", "receiver", "act", None, &stages, results);
        assert_eq!((r.trials, r.successes), (5, 2));
        assert!((r.success_rate - 0.4).abs() < 1e-12);
        let reached: Vec<usize> = r.stages.iter().map(|s| s.reached).collect();
        assert_eq!(reached, [4, 3, 2]);
        assert_eq!(r.success_time_mean_secs, Some(22.0));
        let sd = r.success_time_std_secs.expect("two successes");
        assert!((sd - 8.0f64.sqrt()).abs() < 1e-12, "{sd}");
        let classes: Vec<(&str, usize)> = r
            .failures
            .iter()
            .map(|f| (f.reason.as_str(), f.count))
            .collect();
        assert_eq!(
            classes,
            [
                ("object dropped", 1),
                ("policy timeout", 1),
                ("ran out of ticks", 1)
            ]
        );
        let text = r.to_string();
        assert!(text.contains("2/5 successful (40 %)"), "{text}");
        assert!(text.contains("22.00 s ± 2.83 s"), "{text}");
    }

    #[test]
    fn stage_conditioned_trials_tally_their_skill_and_handover_checks() {
        let stages = ["receive", "transport", "place"].map(str::to_owned);
        let mut results = vec![
            result(0, "success", "", &["transport", "place"], 8.0),
            result(1, "failure", "object dropped: bottle", &["transport"], 5.0),
            result(2, "completed", "", &[], 30.0),
        ];
        for (r, same) in results.iter_mut().zip([true, true, false]) {
            r.handover_identical = Some(same);
        }
        let r = Report::new(
            "bottle-handoff",
            "focal",
            "act",
            Some("transport"),
            &stages,
            results,
        );
        let skill = r.skill.as_ref().expect("a skill");
        assert_eq!((skill.stage.as_str(), skill.reached), ("transport", 2));
        assert_eq!(r.handovers_identical, 2);
        let text = r.to_string();
        assert!(text.contains("from stage transport"), "{text}");
        assert!(
            text.contains("skill transport completed 2/3 (67 %); handover world identical to the recording in 2/3"),
            "{text}"
        );
        assert!(
            Report::new("t", "r", "zero", None, &stages, Vec::new())
                .skill
                .is_none()
        );
    }

    #[test]
    fn no_trial_and_no_success_give_no_time() {
        let r = Report::new("t", "r", "zero", None, &[], Vec::new());
        assert_eq!((r.trials, r.success_rate), (0, 0.0));
        let r = Report::new(
            "t",
            "r",
            "zero",
            None,
            &[],
            vec![result(0, "failure", "", &[], 3.0)],
        );
        assert_eq!(r.success_time_mean_secs, None);
        assert_eq!(r.failures[0].reason, "failure");
    }
}
