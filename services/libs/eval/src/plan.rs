//! The trials of an evaluation.

use std::path::{Path, PathBuf};

/// Why a plan cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The partner folder cannot be listed.
    #[error("cannot list the partner episodes in {path}")]
    Partners {
        /// The folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The partner folder holds no episode file.
    #[error("{0} holds no episode file (*.mcap)")]
    NoPartners(PathBuf),
    /// No trial asked for.
    #[error("an evaluation needs at least one trial")]
    NoTrials,
}

/// One trial: its number, the seed of its world, and the partner episode it replays.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Trial {
    /// 0, 1, … in the order they run.
    pub index: usize,
    /// The world's seed (scene randomization).
    pub seed: u64,
    /// The recorded partner episode, if the partner is replayed.
    pub partner: Option<PathBuf>,
    /// Stage-conditioned trials: the tick of the partner episode at which the evaluated robot
    /// is handed to the policy (until then it replays its own recorded commands); `None`: the
    /// policy drives it from the first tick.
    pub start_tick: Option<u64>,
}

/// What to evaluate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalPlan {
    /// Trials.
    pub trials: usize,
    /// The first trial's seed; trial `i` runs seed `seed + i`.
    pub seed: u64,
    /// Partner episodes, in any order (the plan sorts them).
    pub partners: Vec<PathBuf>,
}

/// The episode files (`*.mcap`, first files of episodes only: not `*.rN.mcap` resumptions) of
/// `dir`, sorted by name.
pub fn partner_files(dir: &Path) -> Result<Vec<PathBuf>, PlanError> {
    let entries = std::fs::read_dir(dir).map_err(|source| PlanError::Partners {
        path: dir.to_owned(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|e| e == "mcap")
                && !p
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .is_some_and(is_resumption)
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(PlanError::NoPartners(dir.to_owned()));
    }
    Ok(files)
}

/// `name.r2` is the second file of a resumed episode, not an episode of its own.
fn is_resumption(stem: &str) -> bool {
    stem.rsplit_once(".r")
        .is_some_and(|(_, n)| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

impl EvalPlan {
    /// The trials: seeds `seed..seed + trials`; partners drawn without replacement in an order
    /// shuffled by `seed` (a different partner per trial while the folder lasts, then the same
    /// order again).
    pub fn trials(&self) -> Result<Vec<Trial>, PlanError> {
        if self.trials == 0 {
            return Err(PlanError::NoTrials);
        }
        let mut partners = self.partners.clone();
        partners.sort();
        let mut rng = mate_rng::SplitMix64::new(self.seed ^ 0x6576_616c_7061_7274);
        for i in (1..partners.len()).rev() {
            partners.swap(i, rng.int(0, i));
        }
        Ok((0..self.trials)
            .map(|index| Trial {
                index,
                seed: self.seed + index as u64,
                partner: (!partners.is_empty()).then(|| partners[index % partners.len()].clone()),
                start_tick: None,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(trials: usize, seed: u64, n: usize) -> EvalPlan {
        EvalPlan {
            trials,
            seed,
            partners: (0..n)
                .map(|i| PathBuf::from(format!("p{i}.mcap")))
                .collect(),
        }
    }

    #[test]
    fn every_trial_gets_a_different_partner_while_the_folder_lasts() {
        let trials = plan(10, 7, 10).trials().expect("plan");
        let mut partners: Vec<_> = trials.iter().map(|t| t.partner.clone()).collect();
        partners.sort();
        partners.dedup();
        assert_eq!(partners.len(), 10);
        assert_eq!(
            trials.iter().map(|t| t.seed).collect::<Vec<_>>(),
            (7..17).collect::<Vec<_>>()
        );
        // 12 trials over 5 partners: the shuffled order, then again.
        let t = plan(12, 3, 5).trials().expect("plan");
        assert_eq!(t[0].partner, t[5].partner);
        assert_eq!(t[1].partner, t[11].partner);
    }

    #[test]
    fn the_draw_depends_on_the_seed_and_on_nothing_else() {
        let a = plan(6, 1, 6).trials().expect("plan");
        let mut shuffled = plan(6, 1, 6);
        shuffled.partners.reverse();
        assert_eq!(a, shuffled.trials().expect("plan"));
        let b = plan(6, 2, 6).trials().expect("plan");
        assert_ne!(
            a.iter().map(|t| &t.partner).collect::<Vec<_>>(),
            b.iter().map(|t| &t.partner).collect::<Vec<_>>()
        );
    }

    #[test]
    fn no_partner_folder_means_no_replay_and_zero_trials_is_an_error() {
        let t = plan(3, 0, 0).trials().expect("plan");
        assert!(t.iter().all(|t| t.partner.is_none()));
        assert!(matches!(plan(0, 0, 2).trials(), Err(PlanError::NoTrials)));
    }

    #[test]
    fn resumed_files_are_not_partners_of_their_own() {
        let dir = std::env::temp_dir().join(format!("mate-eval-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        for name in ["a.mcap", "a.r1.mcap", "b.mcap", "notes.txt", "c.rx.mcap"] {
            std::fs::write(dir.join(name), b"").expect("file");
        }
        let files = partner_files(&dir).expect("files");
        let names: Vec<_> = files
            .iter()
            .map(|p| p.file_name().and_then(|n| n.to_str()).unwrap_or_default())
            .collect();
        assert_eq!(names, ["a.mcap", "b.mcap", "c.rx.mcap"]);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(matches!(
            partner_files(&dir),
            Err(PlanError::Partners { .. })
        ));
    }
}
