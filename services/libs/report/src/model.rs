//! What a report draws, taken out of a recorded episode: the header, the stage timeline per role,
//! contact and grasp intervals per robot, command age and status per tick, base paths from
//! above with the scene's static footprints, and the EAIS plan of each robot if a manifest is
//! beside the episode.
//!
//! The tick data (every robot's state and the world state of every tick, merged over the files
//! of the episode and checked complete) come from `mate_export::episode`, the reader the
//! training export uses, so the report shows the episode the datasets are built from. The events
//! (`/world/events`: start and end, stages, contacts, grasps, safe holds, falls, drops) are read
//! in one more pass over the same files ([`crate::read`]).

use mate_proto::v1;
use serde::Serialize;
use std::collections::BTreeMap;

/// How the command applied at a tick was obtained (`RobotState.command_status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// No command yet (tick 0, or before the first command).
    None,
    /// A command aimed at this tick arrived in time.
    Fresh,
    /// Arrived after its target tick and applied at this one.
    Late,
    /// No new command: the previous one held.
    Held,
    /// Watchdog safe hold.
    SafeHold,
}

impl Status {
    /// From the wire value.
    pub fn from_wire(status: i32) -> Self {
        match v1::CommandStatus::try_from(status) {
            Ok(v1::CommandStatus::Fresh) => Status::Fresh,
            Ok(v1::CommandStatus::Late) => Status::Late,
            Ok(v1::CommandStatus::Held) => Status::Held,
            Ok(v1::CommandStatus::SafeHold) => Status::SafeHold,
            _ => Status::None,
        }
    }

    /// The name shown in the page (`fresh`, `late`, `held`, `safe hold`, `none`).
    pub fn name(self) -> &'static str {
        match self {
            Status::None => "none",
            Status::Fresh => "fresh",
            Status::Late => "late",
            Status::Held => "held",
            Status::SafeHold => "safe hold",
        }
    }

    /// The CSS class of its band.
    pub fn class(self) -> &'static str {
        match self {
            Status::None => "st-none",
            Status::Fresh => "st-fresh",
            Status::Late => "st-late",
            Status::Held => "st-held",
            Status::SafeHold => "st-hold",
        }
    }

    /// Every status, in legend order.
    pub const ALL: [Status; 5] = [
        Status::Fresh,
        Status::Late,
        Status::Held,
        Status::SafeHold,
        Status::None,
    ];
}

/// Ticks `start..end` (end exclusive) with a label.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Span {
    /// First tick.
    pub start: u64,
    /// One past the last tick.
    pub end: u64,
    /// What held over the span (the other body, the held body, the stage name).
    pub label: String,
}

/// Runs of equal values of `per_tick` as spans, `None` values left out.
pub fn runs<T: PartialEq + Clone>(
    per_tick: impl IntoIterator<Item = Option<T>>,
    label: impl Fn(&T) -> String,
) -> Vec<(T, Span)> {
    let mut out: Vec<(T, Span)> = Vec::new();
    let mut open: Option<(T, u64)> = None;
    let mut t = 0u64;
    for value in per_tick {
        let same = matches!((&open, &value), (Some((a, _)), Some(b)) if a == b);
        if !same {
            if let Some((v, start)) = open.take() {
                let span = Span {
                    start,
                    end: t,
                    label: label(&v),
                };
                out.push((v, span));
            }
            if let Some(v) = value {
                open = Some((v, t));
            }
        }
        t += 1;
    }
    if let Some((v, start)) = open {
        let span = Span {
            start,
            end: t,
            label: label(&v),
        };
        out.push((v, span));
    }
    out
}

/// A stage reached (`StageReached`), with the role the scene tests it on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageMark {
    /// Tick it was reached.
    pub tick: u64,
    /// Stage index (1-based, as `WorldState.stage`).
    pub index: u32,
    /// Stage name.
    pub name: String,
    /// The role the scene's stage condition names, if any.
    pub role: Option<String>,
}

/// A discrete happening drawn as a marker: safe hold in or out, a fall, a drop, a contact or
/// grasp change.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mark {
    /// Tick.
    pub tick: u64,
    /// Kind: `contact+`, `contact-`, `grasp+`, `grasp-`, `safe_hold+`, `safe_hold-`, `fell`,
    /// `dropped`.
    pub kind: String,
    /// Hover text.
    pub text: String,
}

/// One robot's part of the episode.
#[derive(Debug, Clone, Serialize)]
pub struct RobotView {
    /// Robot index.
    pub index: u32,
    /// Task role.
    pub role: String,
    /// Device that drove it.
    pub device: String,
    /// Age of the applied command per tick (ms); NaN where none was applied (serialized as
    /// `null`).
    pub age_ms: Vec<f64>,
    /// Command status per tick.
    pub status: Vec<Status>,
    /// Per other body (not the floor), the ticks a link of this robot touched it
    /// (`WorldState.contacts`).
    pub contacts: BTreeMap<String, Vec<Span>>,
    /// Per hand, the ticks it held a body through the grasp assist (`WorldState.grasps`).
    pub grasps: BTreeMap<String, Vec<Span>>,
    /// Events of this robot (contact and grasp changes, safe holds, falls).
    pub marks: Vec<Mark>,
    /// Base x, y in the world (m) per tick.
    pub path_m: Vec<(f64, f64)>,
    /// Ticks with a foot (or any link) on the floor only: counted, not drawn.
    pub floor_contact_ticks: u64,
    /// The authority's command statistics, if the end event was recorded.
    pub stats: Option<CommandStatsView>,
}

/// `CommandStats` of the end event, in the units shown.
#[derive(Debug, Clone, Serialize)]
pub struct CommandStatsView {
    /// Commands applied.
    pub applied: u64,
    /// Arrived after their target tick.
    pub late: u64,
    /// Rejected as malformed or hostile.
    pub rejected: u64,
    /// Ticks held.
    pub held_ticks: u64,
    /// Ticks in safe hold.
    pub safe_hold_ticks: u64,
    /// Age percentiles (ms).
    pub age_p50_ms: f64,
    /// 99th percentile (ms).
    pub age_p99_ms: f64,
    /// Largest (ms).
    pub age_max_ms: f64,
}

impl From<&v1::CommandStats> for CommandStatsView {
    fn from(s: &v1::CommandStats) -> Self {
        CommandStatsView {
            applied: s.applied,
            late: s.late,
            rejected: s.rejected,
            held_ticks: s.held_ticks,
            safe_hold_ticks: s.safe_hold_ticks,
            age_p50_ms: s.age_p50_nanos as f64 / 1e6,
            age_p99_ms: s.age_p99_nanos as f64 / 1e6,
            age_max_ms: s.age_max_nanos as f64 / 1e6,
        }
    }
}

/// A static box of the scene seen from above: centre and half extents in x, y (m).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Footprint {
    /// Its name.
    pub name: String,
    /// Centre x, y (m).
    pub center_m: (f64, f64),
    /// Half extents x, y (m).
    pub half_m: (f64, f64),
}

/// One robot's EAIS plan from the manifest.
#[derive(Debug, Clone, Serialize)]
pub struct EaisRobot {
    /// Robot index.
    pub robot: usize,
    /// Frames of the episode as the manifest counts them.
    pub frames: usize,
    /// Eligible window starts.
    pub eligible: usize,
    /// Draws planned (`Σ m`).
    pub planned: usize,
    /// Effective sample size fraction of the plan.
    pub ess_fraction: f64,
    /// Windows: start frame, multiplicity, weight, category.
    pub windows: Vec<(usize, u32, f64, String)>,
    /// Events: frame and kind.
    pub events: Vec<(usize, String)>,
}

/// The EAIS part of a report.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum Eais {
    /// No `manifest.json` beside the episode.
    NoManifest,
    /// A manifest that cannot be read, with the reason.
    Unreadable {
        /// The manifest's path.
        path: String,
        /// Why.
        reason: String,
    },
    /// A manifest without this episode.
    NotInManifest {
        /// The manifest's path.
        path: String,
    },
    /// The episode's entries.
    Plan {
        /// The manifest's path.
        path: String,
        /// Window length `H` (frames).
        horizon: usize,
        /// One per robot.
        robots: Vec<EaisRobot>,
    },
}

/// Everything one episode's page shows.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeView {
    /// Episode id.
    pub episode_id: String,
    /// The files it was read from.
    pub files: Vec<String>,
    /// Task (scene name).
    pub task: String,
    /// Seed, from the start event.
    pub seed: Option<u64>,
    /// Pacing name.
    pub mode: String,
    /// `success`, `completed`, `stopped`, `failure` or `unknown` (no end event).
    pub outcome: String,
    /// Why it ended, as the authority said.
    pub reason: String,
    /// Ticks (`last + 1`).
    pub ticks: u64,
    /// Planned ticks (0: until stopped).
    pub planned_ticks: u64,
    /// Tick period (ns).
    pub period_nanos: u64,
    /// Authority wall time from start to end (s), when both events were recorded.
    pub wall_secs: Option<f64>,
    /// Start wall time (UNIX ns), if recorded.
    pub start_wall_nanos: Option<u64>,
    /// What the attempt cost its operators, as the authority measured it (s): the reset since
    /// the session's previous episode plus the run (`EpisodeEnded.collection_nanos`); `None` in
    /// recordings made before the authority measured it.
    pub collection_secs: Option<f64>,
    /// The robots.
    pub robots: Vec<RobotView>,
    /// The scene's stages in order, with their roles (empty when the scene is unknown).
    pub stage_plan: Vec<(String, Option<String>)>,
    /// Stages reached, in order.
    pub stages: Vec<StageMark>,
    /// Episode-wide events (drops).
    pub marks: Vec<Mark>,
    /// Static geometry from above, from the scene file of the task.
    pub footprints: Vec<Footprint>,
    /// Free objects' x, y per tick (m), by name.
    pub object_paths_m: BTreeMap<String, Vec<(f64, f64)>>,
    /// A note on the scene (not found, or not the recorded one).
    pub scene_note: Option<String>,
    /// The EAIS plan.
    pub eais: Eais,
}

impl EpisodeView {
    /// Sim time of a tick (s).
    pub fn secs(&self, tick: u64) -> f64 {
        tick as f64 * self.period_nanos as f64 / 1e9
    }

    /// Sim time of the episode (s).
    pub fn sim_secs(&self) -> f64 {
        self.secs(self.ticks.saturating_sub(1))
    }

    /// Whether the task's success condition held.
    pub fn succeeded(&self) -> bool {
        self.outcome == "success"
    }
}

/// The name of an outcome as manifests write it.
pub fn outcome_name(outcome: Option<v1::EpisodeOutcome>) -> &'static str {
    mate_proto::domain::outcome_name(outcome.map_or(0, |o| o as i32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_changes_and_leave_out_none() {
        let r = runs(
            [None, Some(1), Some(1), None, Some(2), Some(3), Some(3)],
            |v| v.to_string(),
        );
        let spans: Vec<(u64, u64, String)> = r
            .iter()
            .map(|(_, s)| (s.start, s.end, s.label.clone()))
            .collect();
        assert_eq!(
            spans,
            vec![(1, 3, "1".into()), (4, 5, "2".into()), (5, 7, "3".into())]
        );
        assert!(runs(Vec::<Option<u8>>::new(), |v| v.to_string()).is_empty());
    }

    #[test]
    fn statuses_come_from_the_wire() {
        assert_eq!(
            Status::from_wire(v1::CommandStatus::SafeHold as i32),
            Status::SafeHold
        );
        assert_eq!(Status::from_wire(99), Status::None);
    }
}
