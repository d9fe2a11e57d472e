//! Recorded episode → EAIS signals (spec §1).
//!
//! Frames are the ticks `0..=last` of the recording. Per robot: base x, y, z and yaw from
//! `RobotState.world_from_base`, the 29 body and 14 hand joint positions, and contact = some
//! hand, palm, finger or wrist link of the robot touching a free object or an articulated part.
//! Scene: every free object's x, y, z, then every articulation's position, in the world state's
//! order (the scene file's declaration order). A tick missing from the recording repeats the
//! previous frame; the number of such ticks is reported. An episode recorded in several files (a
//! recorder restarted mid-episode writes `{episode}.rN.mcap`) is one episode: [`read_episodes`]
//! merges the files of one episode id tick by tick.
//!
//! The worker reads its growing dataset through a [`SignalCache`]: each file is read once per
//! version (length, modification time), so a new episode costs the reading of its own files
//! only, and a file that cannot be read is skipped and reported, never retried until it changes.

use mate_eais::{EpisodeSignals, RobotSignals};
use mate_proto::v1;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// Why an episode file cannot become signals.
#[derive(Debug, thiserror::Error)]
pub enum SignalsError {
    /// The file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP structure is broken before any message.
    #[error("{path} is not a readable MCAP file")]
    Mcap {
        /// The file.
        path: String,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// No robot state was recorded.
    #[error("{path} holds no robot states")]
    Empty {
        /// The file.
        path: String,
    },
}

/// Signals of one episode and what was filled in.
#[derive(Debug, Clone)]
pub struct Extracted {
    /// The signals.
    pub signals: EpisodeSignals,
    /// Ticks absent from the recording (filled with the previous frame).
    pub filled_ticks: usize,
}

fn yaw_of(q: &v1::Quat) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

fn is_hand_link(link: &str) -> bool {
    [
        "hand", "wrist", "palm", "finger", "thumb", "index", "middle",
    ]
    .iter()
    .any(|p| link.contains(p))
}

/// What one or more files hold of an episode, per tick.
struct Raw {
    name: String,
    episode_id: String,
    robots: BTreeMap<u32, BTreeMap<u64, v1::RobotState>>,
    worlds: BTreeMap<u64, v1::WorldState>,
}

impl Raw {
    /// Adds what `other` holds of the same episode (a tick both hold is the same sample).
    fn merge(&mut self, other: Raw) {
        for (robot, states) in other.robots {
            let mine = self.robots.entry(robot).or_default();
            for (tick, state) in states {
                mine.entry(tick).or_insert(state);
            }
        }
        for (tick, world) in other.worlds {
            self.worlds.entry(tick).or_insert(world);
        }
        self.name = format!("{} + {}", self.name, other.name);
    }
}

/// Reads one recorded episode. Reading stops at the first damaged record, so a file cut short
/// by a crash gives the signals of its complete chunks.
pub fn read_episode(path: &Path) -> Result<Extracted, SignalsError> {
    signals_of(read_raw(path)?)
}

/// Reads recorded episodes, one per episode id in the order first seen: the files of one
/// episode (`{episode}.mcap` and the `{episode}.rN.mcap` of a restarted recorder) merge into one.
/// `progress(files read, files)` is called after each file.
pub fn read_episodes(
    paths: &[PathBuf],
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<Extracted>, SignalsError> {
    let mut raws: Vec<Raw> = Vec::new();
    for (i, path) in paths.iter().enumerate() {
        let raw = read_raw(path)?;
        match raws.iter_mut().find(|r| r.episode_id == raw.episode_id) {
            Some(same) => same.merge(raw),
            None => raws.push(raw),
        }
        progress(i + 1, paths.len());
    }
    raws.into_iter().map(signals_of).collect()
}

/// A file's version as the cache knows it: length and modification time. The recorder never
/// rewrites a closed file (a restarted one writes `{episode}.rN.mcap`), so a file whose version
/// is unchanged holds what it held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Version {
    len: u64,
    modified: Option<SystemTime>,
}

fn version_of(path: &Path) -> Result<Version, SignalsError> {
    let meta = std::fs::metadata(path).map_err(|source| SignalsError::Read {
        path: path.display().to_string(),
        source,
    })?;
    Ok(Version {
        len: meta.len(),
        modified: meta.modified().ok(),
    })
}

/// What one version of one file gave: its episode id and its signals alone, or why it could not
/// be read.
#[derive(Debug, Clone)]
enum FileRead {
    Read {
        episode_id: String,
        alone: Result<Extracted, String>,
    },
    Unreadable(String),
}

/// A dataset's signals as [`SignalCache::read`] found them.
#[derive(Debug, Default)]
pub struct DatasetSignals {
    /// One per episode id, in the order first seen (as [`read_episodes`]).
    pub episodes: Vec<Extracted>,
    /// Files (or, for an episode whose files together give no signals, its first file) left
    /// out, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Per-file signals keyed by (path, length, modification time), so that only new or changed
/// files are read again.
#[derive(Debug, Default)]
pub struct SignalCache {
    files: BTreeMap<PathBuf, (Version, FileRead)>,
    /// Episodes of several files, by the versions of their files.
    merged: BTreeMap<Vec<(PathBuf, Version)>, Result<Extracted, String>>,
    reads: usize,
}

fn reason(err: &SignalsError) -> String {
    match std::error::Error::source(err) {
        Some(cause) => format!("{err}: {cause}"),
        None => err.to_string(),
    }
}

impl SignalCache {
    /// Files read from disk so far (a cached version is not read again).
    pub fn files_read(&self) -> usize {
        self.reads
    }

    /// The signals of the episodes in `paths` (the files of one episode id merge, as in
    /// [`read_episodes`]). A file that cannot be read is skipped and listed, not an error:
    /// one bad file must not stop the dataset's manifest.
    pub fn read(&mut self, paths: &[PathBuf]) -> DatasetSignals {
        let mut out = DatasetSignals::default();
        // Episode ids in the order first seen, each with its files and their versions.
        let mut groups: Vec<(String, Vec<(PathBuf, Version)>)> = Vec::new();
        for path in paths {
            let version = match version_of(path) {
                Ok(v) => v,
                Err(err) => {
                    self.files.remove(path);
                    out.skipped.push((path.clone(), reason(&err)));
                    continue;
                }
            };
            let fresh = !matches!(self.files.get(path), Some((v, _)) if *v == version);
            if fresh {
                self.reads += 1;
                let read = match read_raw(path) {
                    Ok(raw) => FileRead::Read {
                        episode_id: raw.episode_id.clone(),
                        alone: signals_of(raw).map_err(|e| reason(&e)),
                    },
                    Err(err) => FileRead::Unreadable(reason(&err)),
                };
                self.files.insert(path.clone(), (version, read));
            }
            match &self.files[path].1 {
                FileRead::Unreadable(why) => out.skipped.push((path.clone(), why.clone())),
                FileRead::Read { episode_id, .. } => {
                    match groups.iter_mut().find(|(id, _)| id == episode_id) {
                        Some((_, files)) => files.push((path.clone(), version)),
                        None => groups.push((episode_id.clone(), vec![(path.clone(), version)])),
                    }
                }
            }
        }
        for (_, files) in groups {
            let extracted = if let [(path, _)] = files.as_slice() {
                match &self.files[path].1 {
                    FileRead::Read { alone, .. } => alone.clone(),
                    FileRead::Unreadable(why) => Err(why.clone()),
                }
            } else {
                if !self.merged.contains_key(&files) {
                    let paths: Vec<PathBuf> = files.iter().map(|(p, _)| p.clone()).collect();
                    self.reads += paths.len();
                    let merged = read_episodes(&paths, |_, _| {})
                        .map_err(|e| reason(&e))
                        .and_then(|mut e| e.pop().ok_or_else(|| "no episode".to_owned()));
                    self.merged.insert(files.clone(), merged);
                }
                self.merged[&files].clone()
            };
            match extracted {
                Ok(e) => out.episodes.push(e),
                Err(why) => out.skipped.push((files[0].0.clone(), why)),
            }
        }
        out
    }
}

/// `{episode}` of `{episode}.mcap` or `{episode}.rN.mcap` (the recorder's names).
fn episode_of_file_name(path: &Path) -> String {
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("episode");
    match stem.rsplit_once(".r") {
        Some((episode, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
            episode.to_owned()
        }
        _ => stem.to_owned(),
    }
}

fn read_raw(path: &Path) -> Result<Raw, SignalsError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| SignalsError::Read {
        path: name.clone(),
        source,
    })?;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|source| SignalsError::Mcap {
        path: name.clone(),
        source,
    })?;
    // A resumed file may no longer hold the start event: its name says the episode.
    let mut episode_id = episode_of_file_name(path);
    let mut robots: BTreeMap<u32, BTreeMap<u64, v1::RobotState>> = BTreeMap::new();
    let mut worlds: BTreeMap<u64, v1::WorldState> = BTreeMap::new();
    for message in stream {
        let Ok(message) = message else { break };
        let Some(schema) = message.channel.schema.as_ref().map(|s| s.name.clone()) else {
            continue;
        };
        match schema.as_str() {
            "mate.v1.RobotState" => {
                if let Ok(state) = mate_codec::decode_untagged::<v1::RobotState>(&message.data) {
                    robots
                        .entry(state.robot_index)
                        .or_default()
                        .insert(state.tick, state);
                }
            }
            "mate.v1.WorldState" => {
                if let Ok(world) = mate_codec::decode_untagged::<v1::WorldState>(&message.data) {
                    worlds.insert(world.tick, world);
                }
            }
            "mate.v1.Event" => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    episode_id = s.episode_id;
                }
            }
            _ => {}
        }
    }
    Ok(Raw {
        name,
        episode_id,
        robots,
        worlds,
    })
}

fn signals_of(raw: Raw) -> Result<Extracted, SignalsError> {
    let Raw {
        name,
        episode_id,
        robots,
        worlds,
    } = raw;
    let last = robots
        .values()
        .filter_map(|m| m.keys().next_back().copied())
        .max()
        .ok_or(SignalsError::Empty { path: name })?;
    let frames = last as usize + 1;
    let mut filled = BTreeSet::new();
    let mut out_robots = Vec::new();
    for states in robots.values() {
        let mut r = RobotSignals {
            base: Vec::with_capacity(frames),
            body: Vec::with_capacity(frames),
            hands: Vec::with_capacity(frames),
            contact: Vec::with_capacity(frames),
        };
        let mut prev: Option<&v1::RobotState> = None;
        for t in 0..=last {
            let state = match states.get(&t) {
                Some(s) => Some(s),
                None => {
                    filled.insert(t);
                    prev.or_else(|| states.values().next())
                }
            };
            prev = state;
            let Some(state) = state else { continue };
            let (p, q) = state.world_from_base.as_ref().map_or((None, None), |pose| {
                (pose.position_m.as_ref(), pose.orientation.as_ref())
            });
            let (x, y, z) = p.map_or((0.0, 0.0, 0.0), |p| (p.x, p.y, p.z));
            r.base.push([x, y, z, q.map_or(0.0, yaw_of)]);
            let mut body = [0.0; 29];
            for (dst, src) in body.iter_mut().zip(&state.body_joint_position_rad) {
                *dst = *src;
            }
            let mut hands = [0.0; 14];
            for (dst, src) in hands.iter_mut().zip(&state.hand_joint_position_rad) {
                *dst = *src;
            }
            r.body.push(body);
            r.hands.push(hands);
        }
        out_robots.push(r);
    }
    let robot_ids: Vec<u32> = robots.keys().copied().collect();
    let mut scene = Vec::with_capacity(frames);
    let mut prev_world: Option<&v1::WorldState> = None;
    for t in 0..=last {
        let world = worlds
            .get(&t)
            .or(prev_world)
            .or_else(|| worlds.values().next());
        if !worlds.contains_key(&t) {
            filled.insert(t);
        }
        prev_world = world;
        let mut row = Vec::new();
        let mut non_robot = BTreeSet::new();
        if let Some(w) = world {
            for b in &w.bodies {
                if b.kind == v1::BodyKind::Object as i32
                    || b.kind == v1::BodyKind::Articulated as i32
                {
                    non_robot.insert(b.name.as_str());
                }
                if b.kind == v1::BodyKind::Object as i32 {
                    let p = b
                        .world_from_body
                        .as_ref()
                        .and_then(|p| p.position_m.as_ref());
                    row.extend(p.map_or([0.0; 3], |p| [p.x, p.y, p.z]));
                }
            }
            row.extend(w.articulations.iter().map(|a| a.position));
        }
        for (slot, robot) in out_robots.iter_mut().zip(&robot_ids) {
            let prefix = format!("robot{robot}/");
            let touching = world.is_some_and(|w| {
                w.contacts.iter().any(|c| {
                    let hand_on = |me: &str, other: &str| {
                        me.strip_prefix(&prefix).is_some_and(is_hand_link)
                            && non_robot.contains(other)
                    };
                    hand_on(&c.body_a, &c.body_b) || hand_on(&c.body_b, &c.body_a)
                })
            });
            slot.contact.push(touching);
        }
        scene.push(row);
    }
    // The scene row must have one width for the whole episode: objects never leave a world.
    let width = scene.iter().map(Vec::len).max().unwrap_or(0);
    for row in &mut scene {
        row.resize(width, 0.0);
    }
    Ok(Extracted {
        signals: EpisodeSignals {
            episode_id,
            robots: out_robots,
            scene,
        },
        filled_ticks: filled.len(),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use super::*;
    use std::borrow::Cow;
    use std::collections::BTreeMap as Map;
    use std::sync::Arc;

    /// An episode file with the robot and world states of `ticks` (the start event only if
    /// `with_start`), as the recorder writes them.
    pub(crate) fn write_file(path: &Path, ticks: std::ops::Range<u64>, with_start: bool) {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(path).unwrap(),
        ))
        .unwrap();
        let channel = |id: u16, name: &str, topic: &str| {
            Arc::new(mcap::Channel {
                id,
                topic: topic.into(),
                schema: Some(Arc::new(mcap::Schema {
                    id,
                    name: name.into(),
                    encoding: "protobuf".into(),
                    data: Cow::Borrowed(&[]),
                })),
                message_encoding: "protobuf".into(),
                metadata: Map::new(),
            })
        };
        let (robot, world, events) = (
            channel(1, "mate.v1.RobotState", "robot/0/state"),
            channel(2, "mate.v1.WorldState", "world/state"),
            channel(3, "mate.v1.Event", "world/events"),
        );
        let mut put = |channel: &Arc<mcap::Channel>, tick: u64, data: Vec<u8>| {
            w.write(&mcap::Message {
                channel: channel.clone(),
                sequence: 0,
                log_time: tick,
                publish_time: tick,
                data: Cow::Owned(data),
            })
            .unwrap();
        };
        if with_start {
            let start = v1::Event {
                kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
                    episode_id: "ep-7".into(),
                    ..Default::default()
                })),
                ..Default::default()
            };
            put(&events, 0, mate_codec::encode(&start));
        }
        for t in ticks {
            let state = v1::RobotState {
                tick: t,
                robot_index: 0,
                body_joint_position_rad: vec![t as f64; 29],
                ..Default::default()
            };
            put(&robot, t, mate_codec::encode(&state));
            let world_state = v1::WorldState {
                tick: t,
                ..Default::default()
            };
            put(&world, t, mate_codec::encode(&world_state));
        }
        w.finish().unwrap();
    }

    #[test]
    fn the_files_of_a_resumed_episode_are_one_episode() {
        let dir = std::env::temp_dir().join(format!("mate-signals-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (first, resumed) = (dir.join("ep-7.mcap"), dir.join("ep-7.r1.mcap"));
        // The first file ends at tick 59; the resumed one starts at 40 (no start event left in
        // the history) and runs to the end.
        write_file(&first, 0..60, true);
        write_file(&resumed, 40..100, false);
        let episodes = read_episodes(&[first.clone(), resumed.clone()], |_, _| {}).unwrap();
        assert_eq!(episodes.len(), 1);
        let e = &episodes[0];
        assert_eq!(e.signals.episode_id, "ep-7");
        assert_eq!(
            e.filled_ticks, 0,
            "no tick is missing from the two files together"
        );
        let body = &e.signals.robots[0].body;
        assert_eq!(body.len(), 100);
        assert!(body.iter().enumerate().all(|(t, b)| b[0] == t as f64));
        // Alone, the resumed file is an episode whose first 40 ticks are filled in.
        let alone = read_episode(&resumed).unwrap();
        assert_eq!(alone.signals.episode_id, "ep-7");
        assert_eq!(alone.filled_ticks, 40);
        assert_eq!(episode_of_file_name(Path::new("a.rx.mcap")), "a.rx");
        let _ = std::fs::remove_dir_all(dir);
    }

    /// One file that could not be read once wedged every later manifest of the worker, which
    /// also read the whole dataset again on every episode close.
    #[test]
    fn an_unreadable_file_is_skipped_and_only_new_or_changed_files_are_read() {
        let dir = std::env::temp_dir().join(format!("mate-signal-cache-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, bad, b) = (dir.join("a.mcap"), dir.join("bad.mcap"), dir.join("b.mcap"));
        write_file(&a, 0..10, false);
        std::fs::write(&bad, b"not an episode file").unwrap();
        let mut cache = SignalCache::default();
        let got = cache.read(&[a.clone(), bad.clone()]);
        assert_eq!(got.episodes.len(), 1);
        assert_eq!(got.skipped.len(), 1);
        assert_eq!(got.skipped[0].0, bad);
        assert!(
            got.skipped[0].1.contains("bad.mcap"),
            "{}",
            got.skipped[0].1
        );
        assert_eq!(cache.files_read(), 2);
        // A new episode: only its file is read; the bad one is not retried.
        write_file(&b, 0..20, false);
        let got = cache.read(&[a.clone(), b.clone(), bad.clone()]);
        assert_eq!(got.episodes.len(), 2);
        assert_eq!(got.skipped.len(), 1);
        assert_eq!(cache.files_read(), 3);
        // A changed file is read again, and what it holds now counts.
        write_file(&a, 0..30, false);
        let got = cache.read(&[a.clone(), b.clone(), bad.clone()]);
        assert_eq!(cache.files_read(), 4);
        assert_eq!(got.episodes[0].signals.robots[0].body.len(), 30);
        // A file gone is skipped with its reason.
        std::fs::remove_file(&b).unwrap();
        let got = cache.read(&[a.clone(), b.clone()]);
        assert_eq!((got.episodes.len(), got.skipped.len()), (1, 1));
        // The same signals as reading the files afresh.
        let afresh = read_episodes(std::slice::from_ref(&a), |_, _| {}).unwrap();
        assert_eq!(afresh[0].signals, got.episodes[0].signals);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_resumed_episode_is_merged_from_the_cache_too() {
        let dir = std::env::temp_dir().join(format!("mate-signal-merge-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (first, resumed) = (dir.join("ep-7.mcap"), dir.join("ep-7.r1.mcap"));
        write_file(&first, 0..60, true);
        write_file(&resumed, 40..100, false);
        let files = [first.clone(), resumed.clone()];
        let mut cache = SignalCache::default();
        let got = cache.read(&files);
        assert_eq!(got.episodes.len(), 1);
        assert_eq!(got.episodes[0].signals.robots[0].body.len(), 100);
        let read = cache.files_read();
        let again = cache.read(&files);
        assert_eq!(cache.files_read(), read, "nothing changed, nothing read");
        assert_eq!(again.episodes[0].signals, got.episodes[0].signals);
        let _ = std::fs::remove_dir_all(dir);
    }
}
