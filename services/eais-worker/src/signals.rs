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

use mate_eais::{EpisodeSignals, RobotSignals};
use mate_proto::v1;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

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
#[derive(Debug)]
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
mod tests {
    use super::*;
    use std::borrow::Cow;
    use std::collections::BTreeMap as Map;
    use std::sync::Arc;

    /// An episode file with the robot and world states of `ticks` (the start event only if
    /// `with_start`), as the recorder writes them.
    fn write_file(path: &Path, ticks: std::ops::Range<u64>, with_start: bool) {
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
}
