//! The writer thread: files, coverage, repair from history, resume, status.

use crate::RecorderConfig;
use crate::file::EpisodeFile;
use crate::foxglove_view;
use crate::manifest::{EpisodeFacts, scene_metadata};
use crate::sample::{Admitted, MAX_EPISODE_TICKS, Message, Refusal, admit};
use mate_keyspace::{Key, Keys};
use mate_mesh::health::Health;
use mate_mesh::{ChannelStats, Publisher, Received, Shutdown, error_chain, query, wall_nanos};
use mate_proto::v1;
use mcap::Attachment;
use mcap::records::Metadata;
use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::hash::{Hash, Hasher};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::Receiver;

/// Most ticks asked of the history in one query (keeps replies to a few MB).
const HISTORY_CHUNK_TICKS: u64 = 100;

/// Coverage entries reserved when an episode opens (10 minutes at 50 Hz); the table grows with
/// the ticks seen, up to [`MAX_EPISODE_TICKS`], never with the ticks the start event claims.
const PREALLOCATED_TICKS: u64 = 30_000;

/// Rows of the refusal table (key, reason) before further keys count under `(other)`.
const MAX_REFUSAL_ROWS: usize = 64;

/// The refusal table's key for keys beyond [`MAX_REFUSAL_ROWS`] and keys that are not the mesh's.
const OTHER_KEY: &str = "(other)";

struct OpenEpisode {
    file: EpisodeFile,
    started: v1::EpisodeStarted,
    scene: Option<v1::SceneDescription>,
    /// Per tick: (tick message seen, world state seen, robot states seen).
    ticks: Vec<(bool, bool, u32)>,
    newest_tick: u64,
    written: HashSet<u64>,
    stages: Vec<(u64, u32, String)>,
    robot_states: u64,
    commands: u64,
    repaired: u64,
    resumed_from: Option<u64>,
    /// Files of this episode already in the folder when this one opened (a restart), oldest
    /// first, and the ticks complete in them: they hold what the authority's history had
    /// dropped before this file opened. The recording is this file and those.
    earlier: Vec<PathBuf>,
    earlier_ticks: BTreeSet<u64>,
    earlier_problems: Vec<String>,
    ticks_since_repair: u64,
    last_sample: Instant,
    write_error: Option<String>,
    /// The derived Foxglove channels of this file.
    foxglove: foxglove_view::EpisodeView,
}

impl OpenEpisode {
    fn robots(&self) -> u32 {
        self.started.robots.len() as u32
    }

    fn complete(&self, tick: u64) -> bool {
        let robots = self.robots();
        self.ticks
            .get(tick as usize)
            .is_some_and(|&(t, w, r)| t && w && r >= robots)
    }

    /// Ticks up to `last` complete neither in this file nor in an earlier file of the episode:
    /// the recording's gaps.
    fn incomplete_up_to(&self, last: u64) -> Vec<u64> {
        (0..=last)
            .filter(|t| !self.complete(*t) && !self.earlier_ticks.contains(t))
            .collect()
    }

    /// Ticks up to `last` complete in this file alone.
    fn in_file_up_to(&self, last: u64) -> u64 {
        (0..=last).filter(|t| self.complete(*t)).count() as u64
    }
}

pub(crate) struct Writer {
    config: RecorderConfig,
    keys: Keys,
    session: mate_mesh::Session,
    open: Option<OpenEpisode>,
    stats: Arc<ChannelStats>,
    status: Publisher<v1::RecorderStatus>,
    handle: tokio::runtime::Handle,
    loss_state: u64,
    injected_losses: u64,
    prefix: String,
    /// Samples refused since start, per (key without the session prefix, reason).
    refusals: BTreeMap<(String, Refusal), u64>,
    refused: u64,
}

fn fingerprint(topic: &str, tick: u64, payload: &[u8]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    topic.hash(&mut h);
    tick.hash(&mut h);
    payload.hash(&mut h);
    h.finish()
}

impl Writer {
    pub fn new(
        config: RecorderConfig,
        keys: Keys,
        session: mate_mesh::Session,
        stats: Arc<ChannelStats>,
        status: Publisher<v1::RecorderStatus>,
        handle: tokio::runtime::Handle,
    ) -> Self {
        let prefix = format!("mate/v1/{}", keys.session());
        Self {
            config,
            keys,
            session,
            open: None,
            stats,
            status,
            handle,
            loss_state: 0x5EED,
            injected_losses: 0,
            prefix,
            refusals: BTreeMap::new(),
            refused: 0,
        }
    }

    /// Counts a refused sample under its key (session prefix stripped) and reason; the table is
    /// bounded, so a flood of distinct keys cannot grow it.
    fn refuse(&mut self, key: Option<&str>, why: Refusal) {
        self.refused += 1;
        let topic = key
            .map(|k| k.strip_prefix(&self.prefix).unwrap_or(k))
            .unwrap_or(OTHER_KEY);
        let row = (topic.to_owned(), why);
        let row = if self.refusals.contains_key(&row) || self.refusals.len() < MAX_REFUSAL_ROWS {
            row
        } else {
            (OTHER_KEY.to_owned(), why)
        };
        if self.refused.is_power_of_two() {
            tracing::warn!(key = %row.0, reason = why.name(), refused = self.refused, "sample refused");
        }
        *self.refusals.entry(row).or_default() += 1;
    }

    /// Decodes a sample by its key's schema, or counts its refusal.
    fn admit(
        &mut self,
        key: &str,
        tagged: Option<&str>,
        payload: &[u8],
    ) -> Option<(Key, Admitted)> {
        let Ok(parsed) = mate_keyspace::parse(key) else {
            self.refuse(None, Refusal::NoSchema);
            return None;
        };
        match admit(&parsed.key, tagged, payload) {
            Ok(admitted) => Some((parsed.key, admitted)),
            Err(why) => {
                self.refuse(Some(key), why);
                None
            }
        }
    }

    /// Writes until the channel closes or `shutdown`. A recorder (re)started while an episode runs
    /// needs no start-up check: the next tick of the unknown episode opens it from the history.
    /// Every turn (a sample, or half a second idle) beats `health`.
    pub fn run(mut self, mut rx: Receiver<Received>, shutdown: Shutdown, health: Health) {
        let mut last_status = Instant::now();
        enum Next {
            Sample(Received),
            Idle,
            Stop,
        }
        loop {
            health.beat();
            let next = self.handle.block_on(async {
                tokio::select! {
                    biased;
                    sample = rx.recv() => sample.map_or(Next::Stop, Next::Sample),
                    _ = shutdown.wait() => Next::Stop,
                    _ = tokio::time::sleep(Duration::from_millis(500)) => Next::Idle,
                }
            });
            match next {
                Next::Sample(sample) => self.on_sample(sample),
                Next::Idle => {}
                Next::Stop => break,
            }
            if last_status.elapsed() >= Duration::from_secs(1) {
                last_status = Instant::now();
                self.publish_status(rx.len() as u64);
                self.close_if_ended_silently();
            }
        }
        while let Ok(sample) = rx.try_recv() {
            self.on_sample(sample);
        }
        if self.open.is_some() {
            self.close(None, "recorder shut down before the episode ended");
        }
    }

    /// Deterministic loss injection (SplitMix64 over the sample count).
    fn inject_loss(&mut self) -> bool {
        if self.config.inject_loss_fraction <= 0.0 {
            return false;
        }
        self.loss_state = self.loss_state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.loss_state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let u = ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64;
        u < self.config.inject_loss_fraction
    }

    fn on_sample(&mut self, sample: Received) {
        if let Ok(parsed) = mate_keyspace::parse(&sample.key)
            && matches!(
                parsed.key,
                Key::RecordingClosed(_)
                    | Key::EaisManifest
                    | Key::RecordingStatus
                    | Key::PolicyObservation(_)
                    | Key::PolicyAction(_)
            )
        {
            return;
        }
        let tagged = mate_codec::schema_of(&sample.encoding);
        let Some((key, admitted)) = self.admit(&sample.key, tagged.as_deref(), &sample.payload)
        else {
            return;
        };
        if self.inject_loss() {
            self.injected_losses += 1;
            return;
        }
        let mut ended = None;
        match &admitted.message {
            Message::Event(event) => match &event.kind {
                Some(v1::event::Kind::EpisodeStarted(started))
                    if self
                        .open
                        .as_ref()
                        .is_none_or(|o| o.started.episode_id != started.episode_id) =>
                {
                    self.open_episode(started.clone(), None);
                }
                Some(v1::event::Kind::EpisodeEnded(end)) => ended = Some(end.clone()),
                _ => {}
            },
            // A tick of an episode we have no file for: its start event was lost (or we
            // restarted). The history knows the episode.
            Message::Tick(tick)
                if self
                    .open
                    .as_ref()
                    .is_none_or(|o| o.started.episode_id != tick.episode_id)
                    && !tick.episode_id.is_empty() =>
            {
                let id = tick.episode_id.clone();
                self.adopt_from_history(&id);
            }
            _ => {}
        }
        self.write(&sample.key, &key, &admitted, &sample.payload, false);
        if let Some(open) = &mut self.open {
            open.last_sample = Instant::now();
        }
        self.repair_periodically();
        if let Some(end) = ended {
            self.finish(end);
        }
    }

    /// Writes a sample of the authority's history: admitted like a live one.
    fn write_from_history(&mut self, sample: &v1::HistorySample) {
        if let Some((key, admitted)) =
            self.admit(&sample.key, Some(&sample.schema), &sample.payload)
        {
            self.write(&sample.key, &key, &admitted, &sample.payload, true);
        }
    }

    /// Writes one sample into the open file unless it is already there; updates coverage.
    fn write(
        &mut self,
        key: &str,
        parsed: &Key,
        admitted: &Admitted,
        payload: &[u8],
        repaired: bool,
    ) {
        let payload = admitted.recorded.as_deref().unwrap_or(payload);
        if matches!(admitted.message, Message::NotRecorded) {
            return;
        }
        let Some(open) = self.open.as_mut() else {
            return;
        };
        let (schema, tick) = (admitted.schema, admitted.tick);
        // A command aimed past the episode's last tick can never apply: it is not part of it.
        if schema == "mate.v1.Command" && tick >= open.started.planned_ticks {
            return;
        }
        let topic = key.strip_prefix(&self.prefix).unwrap_or(key);
        if !open.written.insert(fingerprint(topic, tick, payload)) {
            return;
        }
        // `admit` bounded the tick (at most MAX_EPISODE_TICKS): the table grows by what was seen.
        let slot = tick as usize;
        if open.ticks.len() <= slot
            && matches!(parsed, Key::Tick | Key::WorldState | Key::RobotState(_))
        {
            open.ticks.resize(slot + 1, (false, false, 0));
        }
        match (parsed, &admitted.message) {
            (Key::Tick, _) => {
                open.ticks[slot].0 = true;
                open.newest_tick = open.newest_tick.max(tick);
                open.ticks_since_repair += 1;
            }
            (Key::WorldState, Message::WorldState(world)) => {
                open.ticks[slot].1 = true;
                let last_stage = open.stages.last().map_or(0, |s| s.1);
                if world.stage != last_stage && world.stage != 0 {
                    open.stages.push((tick, world.stage, String::new()));
                }
            }
            (Key::RobotState(_), _) => {
                open.ticks[slot].2 += 1;
                open.robot_states += 1;
            }
            (Key::RobotCmd(_), _) => open.commands += 1,
            _ => {}
        }
        if repaired {
            open.repaired += 1;
        }
        if open.write_error.is_some() {
            return;
        }
        let log_time = tick.saturating_mul(open.started.period_nanos);
        let now = wall_nanos();
        let mut result = open.file.write(topic, key, schema, payload, log_time, now);
        // Foxglove's view of the same tick, derived once per source message.
        let derived = open.foxglove.derive(&admitted.message, log_time);
        for d in derived {
            if result.is_ok() {
                result = open.file.write_with_schema(
                    &d.topic,
                    "",
                    &d.schema,
                    &d.schema_data,
                    &d.payload,
                    log_time,
                    now,
                );
            }
        }
        if let Err(err) = result {
            let text = error_chain(&err);
            tracing::error!(error = %text, "episode file write failed; the episode is marked incomplete");
            open.write_error = Some(text);
        }
    }

    fn history(&self, episode_id: &str, from_tick: u64, to_tick: u64) -> Option<v1::HistoryReply> {
        self.history_within(episode_id, from_tick, to_tick, Duration::from_secs(5))
    }

    fn history_within(
        &self,
        episode_id: &str,
        from_tick: u64,
        to_tick: u64,
        timeout: Duration,
    ) -> Option<v1::HistoryReply> {
        let request = v1::HistoryRequest {
            episode_id: episode_id.to_owned(),
            from_tick,
            to_tick,
        };
        let result = self.handle.block_on(query::<_, v1::HistoryReply>(
            &self.session,
            &self.keys.control_history(),
            &request,
            timeout,
        ));
        match result {
            Ok(reply) => Some(reply),
            Err(err) => {
                tracing::warn!(error = %error_chain(&err), "history not available");
                None
            }
        }
    }

    /// Writes every sample the history holds for `ticks` (coalesced into ranges).
    fn repair(&mut self, ticks: &[u64]) {
        let Some(id) = self.open.as_ref().map(|o| o.started.episode_id.clone()) else {
            return;
        };
        let mut ranges: Vec<(u64, u64)> = Vec::new();
        for &t in ticks {
            match ranges.last_mut() {
                Some((lo, hi)) if *hi + 1 == t && t - *lo < HISTORY_CHUNK_TICKS => *hi = t,
                _ => ranges.push((t, t)),
            }
        }
        for (lo, hi) in ranges {
            let Some(reply) = self.history(&id, lo, hi) else {
                return;
            };
            if reply.episode_id != id {
                return;
            }
            for s in &reply.samples {
                self.write_from_history(s);
            }
        }
    }

    fn repair_periodically(&mut self) {
        let every = self.config.repair_every_ticks.max(1);
        let Some(open) = self.open.as_ref() else {
            return;
        };
        if open.ticks_since_repair < every {
            return;
        }
        // The newest ticks may still be in flight; repair up to a few ticks behind.
        let upto = open.newest_tick.saturating_sub(3);
        let missing = open.incomplete_up_to(upto);
        if let Some(open) = self.open.as_mut() {
            open.ticks_since_repair = 0;
        }
        if !missing.is_empty() {
            tracing::debug!(missing = missing.len(), "repairing from history");
            self.repair(&missing);
        }
    }

    /// Whole-window reconciliation: every sample the history still holds that the file lacks.
    fn reconcile(&mut self) {
        let Some(id) = self.open.as_ref().map(|o| o.started.episode_id.clone()) else {
            return;
        };
        let Some(status) = self.history(&id, 1, 0) else {
            return;
        };
        if status.episode_id != id {
            return;
        }
        let mut lo = status.oldest_tick;
        while lo <= status.newest_tick {
            let hi = (lo + HISTORY_CHUNK_TICKS - 1).min(status.newest_tick);
            let Some(reply) = self.history(&id, lo, hi) else {
                return;
            };
            for s in &reply.samples {
                self.write_from_history(s);
            }
            lo = hi + 1;
        }
    }

    fn adopt_from_history(&mut self, episode_id: &str) {
        let Some(status) = self.history(episode_id, 1, 0) else {
            return;
        };
        if let Some(started) = status.started.filter(|s| s.episode_id == episode_id) {
            tracing::warn!(episode = %episode_id, "episode already running (start event missed, or recorder restarted): opening it from history and backfilling");
            self.open_episode(started, Some(status.oldest_tick));
            self.reconcile();
        }
    }

    fn close_if_ended_silently(&mut self) {
        let Some(open) = self.open.as_ref() else {
            return;
        };
        if open.last_sample.elapsed() < Duration::from_secs(2) {
            return;
        }
        let id = open.started.episode_id.clone();
        if let Some(status) = self.history(&id, 1, 0)
            && status.episode_id == id
            && !status.running
            && let Some(ended) = status.ended
        {
            tracing::warn!(episode = %id, "end event missed: closing from history");
            self.finish(ended);
        }
    }

    fn open_episode(&mut self, started: v1::EpisodeStarted, resumed_from: Option<u64>) {
        if self.open.is_some() {
            self.close(None, "a new episode started before this one ended");
        }
        let scene = self
            .handle
            .block_on(query::<_, v1::SceneDescription>(&self.session, &self.keys.control_scene(), &v1::SceneDescription::default(), Duration::from_secs(2)))
            .map_err(|err| tracing::warn!(error = %error_chain(&err), "scene not available; recording without it"))
            .ok();
        // Never overwrite: a restarted recorder writes the next free `{episode}.r{n}.mcap`.
        let mut path = self
            .config
            .out_dir
            .join(format!("{}.mcap", started.episode_id));
        let mut n = 1;
        let mut earlier = Vec::new();
        while path.exists() {
            earlier.push(path);
            path = self
                .config
                .out_dir
                .join(format!("{}.r{n}.mcap", started.episode_id));
            n += 1;
        }
        let (earlier_ticks, earlier_problems) = earlier_coverage(&earlier);
        if !earlier.is_empty() {
            tracing::info!(earlier = ?earlier, ticks = earlier_ticks.len(), "resuming: ticks held by the episode's earlier files");
        }
        match EpisodeFile::create(&path, self.config.chunk_size_bytes) {
            Ok(file) => {
                tracing::info!(episode = %started.episode_id, path = %path.display(), "recording");
                // Reserved by a bounded hint only: `planned_ticks` is whatever the start claims.
                let planned = started.planned_ticks.min(PREALLOCATED_TICKS) as usize + 1;
                let foxglove = foxglove_view::EpisodeView::new(scene.as_ref());
                self.open = Some(OpenEpisode {
                    file,
                    started,
                    scene,
                    ticks: vec![(false, false, 0); planned],
                    newest_tick: 0,
                    written: HashSet::new(),
                    stages: Vec::new(),
                    robot_states: 0,
                    commands: 0,
                    repaired: 0,
                    resumed_from,
                    earlier,
                    earlier_ticks,
                    earlier_problems,
                    ticks_since_repair: 0,
                    last_sample: Instant::now(),
                    write_error: None,
                    foxglove,
                });
            }
            Err(err) => tracing::error!(error = %error_chain(&err), "cannot record episode"),
        }
    }

    fn finish(&mut self, ended: v1::EpisodeEnded) {
        // Repair everything the history still holds, then close.
        self.reconcile();
        self.close(Some(ended), "");
    }

    fn publish_status(&self, queue_depth: u64) {
        let (episode_id, messages, newest, recorded, missing, repaired) = match &self.open {
            Some(o) => {
                let upto = o.newest_tick.saturating_sub(3);
                let missing = o.incomplete_up_to(upto).len() as u64;
                let recorded = o.newest_tick + 1 - o.incomplete_up_to(o.newest_tick).len() as u64;
                (
                    o.started.episode_id.clone(),
                    o.file.messages,
                    o.newest_tick,
                    recorded,
                    missing,
                    o.repaired,
                )
            }
            None => Default::default(),
        };
        let dropped = self.stats.dropped();
        if dropped > 0 {
            tracing::warn!(
                dropped,
                queue_depth,
                "recorder queue overflowed; gaps are being repaired from history"
            );
        }
        let status = v1::RecorderStatus {
            episode_id,
            messages,
            newest_tick: newest,
            ticks_recorded: recorded,
            ticks_missing: missing,
            dropped_samples: dropped,
            repaired_samples: repaired,
            queue_depth,
            injected_losses: self.injected_losses,
            refused_samples: self.refused,
            refusals: self
                .refusals
                .iter()
                .map(|((key, why), count)| v1::recorder_status::Refusals {
                    key: key.clone(),
                    reason: why.name().to_owned(),
                    count: *count,
                })
                .collect(),
        };
        if let Err(err) = self.handle.block_on(self.status.put(&status)) {
            tracing::debug!(error = %error_chain(&err), "status not published");
        }
    }

    fn close(&mut self, ended: Option<v1::EpisodeEnded>, why_incomplete: &str) {
        let Some(open) = self.open.take() else { return };
        let claimed_last_tick = ended.as_ref().map_or(open.newest_tick, |e| e.last_tick);
        // Coverage is followed up to MAX_EPISODE_TICKS; an end claiming more is not complete.
        let last_tick = claimed_last_tick.min(MAX_EPISODE_TICKS);
        let first = open.resumed_from.unwrap_or(0);
        let missing: Vec<u64> = open.incomplete_up_to(last_tick);
        let recorded = last_tick + 1 - missing.len() as u64;
        let ticks_in_file = open.in_file_up_to(last_tick);
        let from_earlier = recorded - ticks_in_file;
        // An earlier file that could not be read matters only if its ticks are needed.
        let mut problems = if missing.is_empty() {
            Vec::new()
        } else {
            open.earlier_problems.clone()
        };
        if !why_incomplete.is_empty() {
            problems.push(why_incomplete.to_owned());
        }
        if claimed_last_tick > last_tick {
            problems.push(format!(
                "the episode claims {claimed_last_tick} as its last tick; the recorder follows ticks up to {MAX_EPISODE_TICKS}"
            ));
        }
        if let Some(err) = &open.write_error {
            problems.push(err.clone());
        }
        if first > 0 && !missing.is_empty() {
            problems.push(format!(
                "recorder restarted; {} ticks were neither in the authority's history (it held ticks {first} on) nor in the earlier files",
                missing.len()
            ));
        }
        let facts = EpisodeFacts {
            started: &open.started,
            ended: ended.as_ref(),
            recorded,
            missing: &missing,
            stages: &open.stages,
            dropped: self.stats.dropped(),
            repaired: open.repaired,
            injected_losses: self.injected_losses,
            resumed_from: open.resumed_from,
            earlier: &open.earlier,
            ticks_in_file,
            from_earlier,
            robot_states: open.robot_states,
            commands: open.commands,
            problems: &problems,
        };
        let mut complete = facts.complete();
        let mut metadata = vec![Metadata {
            name: "mate.episode".into(),
            metadata: facts.to_metadata(),
        }];
        let mut attachments = Vec::new();
        if let Some(scene) = &open.scene {
            metadata.push(Metadata {
                name: "mate.scene".into(),
                metadata: scene_metadata(scene),
            });
            attachments.push(Attachment {
                log_time: 0,
                create_time: 0,
                name: format!("sim-scenes/{}.toml", scene.task),
                media_type: "application/toml".into(),
                data: Cow::Owned(scene.scene_toml.clone().into_bytes()),
            });
            for f in &scene.robot_files {
                attachments.push(Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: format!("sim-scenes/{}", f.name),
                    media_type: "application/toml".into(),
                    data: Cow::Owned(f.text.clone().into_bytes()),
                });
            }
        }
        let episode_id = open.started.episode_id.clone();
        let messages = open.file.messages;
        let path = open.file.path().to_owned();
        if open.write_error.is_some() {
            // Finishing would append to a file whose last write failed; its finished chunks stay
            // readable (`mate verify`, `mate recover`).
            complete = false;
        } else if let Err(err) = open.file.finish(metadata, attachments) {
            tracing::error!(episode = %episode_id, error = %error_chain(&err), "episode file not finalized");
            complete = false;
        }
        tracing::info!(episode = %episode_id, recorded, ticks_in_file, from_earlier, missing = missing.len(), repaired = open.repaired, complete, "episode closed");
        let outcome = ended
            .as_ref()
            .map_or(v1::EpisodeOutcome::Unspecified as i32, |e| e.outcome);
        let notice = v1::EpisodeClosed {
            episode_id: episode_id.clone(),
            path: path.display().to_string(),
            ticks_recorded: recorded,
            ticks_expected: last_tick + 1,
            messages,
            missing_ticks: missing,
            outcome,
            complete,
            earlier_paths: open
                .earlier
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            ticks_in_file,
        };
        let result = self.handle.block_on(async {
            let key = self.keys.recording_closed(&episode_id)?;
            let publisher: Publisher<v1::EpisodeClosed> =
                Publisher::declare(&self.session, key).await?;
            publisher.put(&notice).await
        });
        if let Err(err) = result {
            tracing::warn!(error = %error_chain(&err), "cannot publish the episode-closed notice");
        }
    }
}

/// The ticks complete in the earlier files of an episode, and a problem for each file that could
/// not be read (it supplies nothing).
fn earlier_coverage(earlier: &[PathBuf]) -> (BTreeSet<u64>, Vec<String>) {
    let mut held = BTreeSet::new();
    let mut problems = Vec::new();
    for path in earlier {
        match crate::verify::complete_ticks(path) {
            Ok((_, ticks)) => held.extend(ticks),
            Err(err) => problems.push(format!("earlier file unreadable: {}", error_chain(&err))),
        }
    }
    (held, problems)
}
