//! The episode manifest written as MCAP metadata `mate.episode` (string values; lists and
//! tables as JSON), and the scene manifest `mate.scene`.

use mate_proto::v1;
use std::collections::BTreeMap;

fn mode_name(mode: i32) -> &'static str {
    mate_proto::domain::Pacing::from_wire(mode).name()
}

/// What the recorder knows of an episode when it closes the file.
pub struct EpisodeFacts<'a> {
    /// The start event.
    pub started: &'a v1::EpisodeStarted,
    /// The end event, if seen.
    pub ended: Option<&'a v1::EpisodeEnded>,
    /// Ticks complete in this file or in one of the earlier files of the episode.
    pub recorded: u64,
    /// Ticks of the episode complete in none of its files.
    pub missing: &'a [u64],
    /// Stage timeline: (tick, stage index, name).
    pub stages: &'a [(u64, u32, String)],
    /// Samples dropped by a full queue.
    pub dropped: u64,
    /// Samples written from the authority's history.
    pub repaired: u64,
    /// Samples dropped on purpose (loss injection).
    pub injected_losses: u64,
    /// First tick of the episode this file holds (0 unless resumed after a restart).
    pub resumed_from: Option<u64>,
    /// Files of the episode closed before this one, which together with it are the recording.
    pub earlier: &'a [std::path::PathBuf],
    /// Ticks complete in this file alone.
    pub ticks_in_file: u64,
    /// Ticks this file lacks that the earlier files hold.
    pub from_earlier: u64,
    /// Robot states and commands written.
    pub robot_states: u64,
    /// Commands written.
    pub commands: u64,
    /// Why the file is not complete, if it is not.
    pub problems: &'a [String],
}

impl EpisodeFacts<'_> {
    /// Whether the file, with the earlier files of the episode, holds the whole episode.
    pub fn complete(&self) -> bool {
        self.problems.is_empty() && self.missing.is_empty() && self.ended.is_some()
    }

    /// The `mate.episode` metadata.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let s = self.started;
        let robots: Vec<serde_json::Value> = s
            .robots
            .iter()
            .map(|r| serde_json::json!({"robot": r.robot_index, "device_id": r.device_id, "role": r.role}))
            .collect();
        let stats: Vec<serde_json::Value> = self
            .ended
            .map(|e| {
                e.command_stats
                    .iter()
                    .enumerate()
                    .map(|(i, c)| {
                        serde_json::json!({
                            "robot": i, "applied": c.applied, "late": c.late, "stale_dropped": c.stale_dropped,
                            "rejected": c.rejected, "held_ticks": c.held_ticks, "safe_hold_ticks": c.safe_hold_ticks,
                            "age_p50_nanos": c.age_p50_nanos, "age_p99_nanos": c.age_p99_nanos, "age_max_nanos": c.age_max_nanos,
                        })
                    })
                    .collect()
            })
            .unwrap_or_default();
        let stages: Vec<serde_json::Value> = self
            .stages
            .iter()
            .map(|(t, i, n)| serde_json::json!({"tick": t, "stage": i, "name": n}))
            .collect();
        let expected = self.recorded + self.missing.len() as u64;
        let coverage = if expected == 0 {
            0.0
        } else {
            self.recorded as f64 / expected as f64
        };
        BTreeMap::from([
            ("episode_id".into(), s.episode_id.clone()),
            ("task".into(), s.task.clone()),
            ("seed".into(), s.seed.to_string()),
            ("mode".into(), mode_name(s.mode).into()),
            ("period_nanos".into(), s.period_nanos.to_string()),
            ("planned_ticks".into(), s.planned_ticks.to_string()),
            ("scene_sha256".into(), s.scene_sha256.clone()),
            ("robots".into(), serde_json::Value::from(robots).to_string()),
            ("start_wall_nanos".into(), s.start_wall_nanos.to_string()),
            (
                "tags".into(),
                serde_json::Value::from(s.tags.clone()).to_string(),
            ),
            (
                "end_wall_nanos".into(),
                self.ended.map_or(0, |e| e.end_wall_nanos).to_string(),
            ),
            (
                "outcome".into(),
                mate_proto::domain::outcome_name(self.ended.map_or(0, |e| e.outcome)).into(),
            ),
            (
                "outcome_reason".into(),
                self.ended.map(|e| e.reason.clone()).unwrap_or_default(),
            ),
            ("last_tick".into(), expected.saturating_sub(1).to_string()),
            ("ticks_recorded".into(), self.recorded.to_string()),
            ("ticks_expected".into(), expected.to_string()),
            ("tick_coverage".into(), format!("{coverage:.6}")),
            (
                "missing_ticks".into(),
                serde_json::Value::from(self.missing.to_vec()).to_string(),
            ),
            (
                "stage_timeline".into(),
                serde_json::Value::from(stages).to_string(),
            ),
            ("robot_states".into(), self.robot_states.to_string()),
            ("commands".into(), self.commands.to_string()),
            (
                "command_stats".into(),
                serde_json::Value::from(stats).to_string(),
            ),
            ("recorder_dropped_samples".into(), self.dropped.to_string()),
            ("repaired_samples".into(), self.repaired.to_string()),
            ("injected_losses".into(), self.injected_losses.to_string()),
            (
                "earlier_files".into(),
                serde_json::Value::from(
                    self.earlier
                        .iter()
                        .map(|p| {
                            p.file_name()
                                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
                        })
                        .collect::<Vec<_>>(),
                )
                .to_string(),
            ),
            ("ticks_in_this_file".into(), self.ticks_in_file.to_string()),
            (
                "ticks_from_earlier_files".into(),
                self.from_earlier.to_string(),
            ),
            (
                "resumed_from_tick".into(),
                self.resumed_from.map(|t| t.to_string()).unwrap_or_default(),
            ),
            (
                "problems".into(),
                serde_json::Value::from(self.problems.to_vec()).to_string(),
            ),
            ("complete".into(), self.complete().to_string()),
        ])
        .into_iter()
        .chain(self.collection_metadata())
        .collect()
    }

    /// The collection-efficiency keys (`collection_*`, `session_*`; the authority's figures,
    /// `mate_authority::collection`), present once the episode has ended.
    fn collection_metadata(&self) -> Vec<(String, String)> {
        let Some(e) = self.ended else {
            return Vec::new();
        };
        let secs = |nanos: u64| format!("{:.3}", nanos as f64 / 1e9);
        let per_success = (e.session_successes > 0)
            .then(|| secs(e.session_success_collection_nanos / e.session_successes));
        vec![
            ("collection_reset_secs".into(), secs(e.reset_nanos)),
            ("collection_secs".into(), secs(e.collection_nanos)),
            (
                "collection_counted".into(),
                (e.outcome == v1::EpisodeOutcome::Success as i32).to_string(),
            ),
            ("session_successes".into(), e.session_successes.to_string()),
            (
                "session_wall_per_success_secs".into(),
                per_success.unwrap_or_default(),
            ),
        ]
    }
}

/// The `mate.scene` metadata.
pub fn scene_metadata(scene: &v1::SceneDescription) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("task".into(), scene.task.clone()),
        ("scene_sha256".into(), scene.scene_sha256.clone()),
        ("robot_count".into(), scene.robot_count.to_string()),
        (
            "roles".into(),
            serde_json::Value::from(scene.roles.clone()).to_string(),
        ),
        ("static_boxes".into(), scene.static_boxes.len().to_string()),
    ])
}
