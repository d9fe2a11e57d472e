//! Reading recorded episodes: every file of an episode id (`{episode}.mcap` and the
//! `{episode}.rN.mcap` of a restarted recorder) merged tick by tick, as the EAIS worker and
//! `mate verify` merge them, and checked complete before anything of it is exported.

use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why an episode is not exported. The episode is skipped and listed in the summary.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// A file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file does not start like an MCAP file.
    #[error("{path} is not an MCAP file")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// No file of the episode holds its start event (no task, roles or period).
    #[error("no EpisodeStarted event in the files of episode {episode}")]
    NoStart {
        /// The episode id.
        episode: String,
    },
    /// Fewer than two ticks: no (state, action) pair.
    #[error("episode {episode} holds {ticks} ticks; at least 2 are needed")]
    TooShort {
        /// The episode id.
        episode: String,
        /// Ticks found.
        ticks: u64,
    },
    /// A tick between 0 and the last one lacks its world state or a robot's state in every file.
    #[error(
        "episode {episode} is incomplete: {missing} of {ticks} ticks lack a state (first: {first})"
    )]
    Incomplete {
        /// The episode id.
        episode: String,
        /// Ticks lacking a world or robot state.
        missing: u64,
        /// Ticks the episode has.
        ticks: u64,
        /// The first such tick.
        first: u64,
    },
    /// A state has the wrong joint counts.
    #[error("episode {episode}, robot {robot}, tick {tick}: {what}")]
    Malformed {
        /// The episode id.
        episode: String,
        /// The robot.
        robot: u32,
        /// The tick.
        tick: u64,
        /// What is wrong.
        what: String,
    },
}

/// One recorded episode, merged over its files and complete: ticks `0..=last` each with their
/// world state and every robot's state.
#[derive(Debug, Clone)]
pub struct Episode {
    /// The episode id.
    pub episode_id: String,
    /// The files it was read from, in the order given.
    pub files: Vec<PathBuf>,
    /// The task (scene name).
    pub task: String,
    /// Tick period (ns).
    pub period_nanos: u64,
    /// The robots and their roles, by robot index.
    pub roles: BTreeMap<u32, String>,
    /// Per robot, its state of every tick `0..=last`.
    pub states: BTreeMap<u32, Vec<v1::RobotState>>,
    /// The world state of every tick `0..=last`.
    pub worlds: Vec<v1::WorldState>,
    /// Live camera frames recorded: (robot, camera) → ticks that have one.
    pub live_frames: BTreeMap<(u32, String), usize>,
    /// The outcome, if an `EpisodeEnded` was recorded.
    pub outcome: Option<v1::EpisodeOutcome>,
}

impl Episode {
    /// Ticks of the episode (`last + 1`).
    pub fn ticks(&self) -> usize {
        self.worlds.len()
    }
}

/// What one or more files hold of one episode, before the completeness check.
#[derive(Default)]
struct Raw {
    episode_id: String,
    files: Vec<PathBuf>,
    started: Option<v1::EpisodeStarted>,
    ended: Option<v1::EpisodeEnded>,
    robots: BTreeMap<u32, BTreeMap<u64, v1::RobotState>>,
    worlds: BTreeMap<u64, v1::WorldState>,
    live: BTreeMap<(u32, String), std::collections::BTreeSet<u64>>,
}

impl Raw {
    /// Adds what `other` holds of the same episode; a tick both hold is the same sample, the
    /// first file's copy is kept.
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
        for (key, ticks) in other.live {
            self.live.entry(key).or_default().extend(ticks);
        }
        if self.started.is_none() {
            self.started = other.started;
        }
        if other.ended.is_some() {
            self.ended = other.ended;
        }
        self.files.extend(other.files);
    }
}

/// `{episode}` of `{episode}.mcap` or `{episode}.rN.mcap` (the recorder's names).
pub fn episode_of_file_name(path: &Path) -> String {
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

fn read_raw(path: &Path) -> Result<Raw, EpisodeError> {
    let bytes = std::fs::read(path).map_err(|source| EpisodeError::Read {
        path: path.to_owned(),
        source,
    })?;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|source| EpisodeError::Mcap {
        path: path.to_owned(),
        source,
    })?;
    let mut raw = Raw {
        // A resumed file may no longer hold the start event: its name says the episode.
        episode_id: episode_of_file_name(path),
        files: vec![path.to_owned()],
        ..Raw::default()
    };
    // Reading stops at the first damaged record: a file cut short by a crash gives its complete
    // chunks, and the completeness check below decides whether the episode is whole.
    for message in stream {
        let Ok(message) = message else { break };
        let Some(schema) = message.channel.schema.as_ref().map(|s| s.name.as_str()) else {
            continue;
        };
        match schema {
            "mate.v1.RobotState" => {
                if let Ok(state) = mate_codec::decode_untagged::<v1::RobotState>(&message.data) {
                    raw.robots
                        .entry(state.robot_index)
                        .or_default()
                        .insert(state.tick, state);
                }
            }
            "mate.v1.WorldState" => {
                if let Ok(world) = mate_codec::decode_untagged::<v1::WorldState>(&message.data) {
                    raw.worlds.insert(world.tick, world);
                }
            }
            "mate.v1.CameraFrame" => {
                if let Ok(frame) = mate_codec::decode_untagged::<v1::CameraFrame>(&message.data) {
                    raw.live
                        .entry((frame.robot_index, frame.camera))
                        .or_default()
                        .insert(frame.tick);
                }
            }
            "mate.v1.Event" => match mate_codec::decode_untagged::<v1::Event>(&message.data) {
                Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) => {
                    raw.episode_id = s.episode_id.clone();
                    raw.started = Some(s);
                }
                Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeEnded(e)),
                    ..
                }) => raw.ended = Some(e),
                _ => {}
            },
            _ => {}
        }
    }
    Ok(raw)
}

fn complete(raw: Raw) -> Result<Episode, EpisodeError> {
    let episode = raw.episode_id.clone();
    let started = raw.started.ok_or_else(|| EpisodeError::NoStart {
        episode: episode.clone(),
    })?;
    // The last tick: the end event's when recorded, else the newest state any file holds.
    let newest = raw
        .robots
        .values()
        .filter_map(|m| m.keys().next_back().copied())
        .chain(raw.worlds.keys().next_back().copied())
        .max();
    let last = match (&raw.ended, newest) {
        (Some(e), _) => Some(e.last_tick),
        (None, n) => n,
    };
    let ticks = last.map_or(0, |l| l + 1);
    if ticks < 2 {
        return Err(EpisodeError::TooShort { episode, ticks });
    }
    let mut robot_ids: Vec<u32> = started.robots.iter().map(|r| r.robot_index).collect();
    if robot_ids.is_empty() {
        robot_ids = raw.robots.keys().copied().collect();
    }
    let mut missing = 0u64;
    let mut first = None;
    for t in 0..ticks {
        let whole = raw.worlds.contains_key(&t)
            && robot_ids
                .iter()
                .all(|r| raw.robots.get(r).is_some_and(|m| m.contains_key(&t)));
        if !whole {
            missing += 1;
            first.get_or_insert(t);
        }
    }
    if let Some(first) = first {
        return Err(EpisodeError::Incomplete {
            episode,
            missing,
            ticks,
            first,
        });
    }
    let mut states = BTreeMap::new();
    let mut robots = raw.robots;
    for r in &robot_ids {
        let per_tick = robots.remove(r).unwrap_or_default();
        let list: Vec<v1::RobotState> = per_tick.into_values().take(ticks as usize).collect();
        for s in &list {
            let bad = if s.body_joint_position_rad.len() != mate_proto::BODY_JOINTS {
                Some("body_joint_position_rad does not hold 29 values")
            } else if s.hand_joint_position_rad.len() != mate_proto::HAND_JOINTS {
                Some("hand_joint_position_rad does not hold 14 values")
            } else {
                None
            };
            if let Some(what) = bad {
                return Err(EpisodeError::Malformed {
                    episode,
                    robot: *r,
                    tick: s.tick,
                    what: what.into(),
                });
            }
        }
        states.insert(*r, list);
    }
    let worlds: Vec<v1::WorldState> = raw.worlds.into_values().take(ticks as usize).collect();
    let roles = robot_ids
        .iter()
        .map(|r| {
            let role = started
                .robots
                .iter()
                .find(|a| a.robot_index == *r)
                .map(|a| a.role.clone())
                .unwrap_or_default();
            (*r, role)
        })
        .collect();
    Ok(Episode {
        episode_id: episode,
        files: raw.files,
        task: started.task,
        period_nanos: if started.period_nanos == 0 {
            mate_proto::DEFAULT_PERIOD_NANOS
        } else {
            started.period_nanos
        },
        roles,
        states,
        worlds,
        live_frames: raw.live.into_iter().map(|(k, v)| (k, v.len())).collect(),
        outcome: raw
            .ended
            .and_then(|e| v1::EpisodeOutcome::try_from(e.outcome).ok()),
    })
}

/// The episodes of `files`, one per episode id in the order first seen. Each is either read
/// whole or refused with its reason; a refused one never stops the others.
pub fn read_episodes(
    files: &[PathBuf],
    mut progress: impl FnMut(usize, usize),
) -> Vec<Result<Episode, (Vec<PathBuf>, EpisodeError)>> {
    let mut raws: Vec<Result<Raw, (Vec<PathBuf>, EpisodeError)>> = Vec::new();
    for (i, path) in files.iter().enumerate() {
        match read_raw(path) {
            Ok(raw) => {
                let same = raws
                    .iter_mut()
                    .filter_map(|r| r.as_mut().ok())
                    .find(|r| r.episode_id == raw.episode_id);
                match same {
                    Some(same) => same.merge(raw),
                    None => raws.push(Ok(raw)),
                }
            }
            Err(e) => raws.push(Err((vec![path.clone()], e))),
        }
        progress(i + 1, files.len());
    }
    raws.into_iter()
        .map(|r| {
            r.and_then(|raw| {
                let files = raw.files.clone();
                complete(raw).map_err(|e| (files, e))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resumed_file_names_name_their_episode() {
        assert_eq!(episode_of_file_name(Path::new("d/ep-1.r2.mcap")), "ep-1");
        assert_eq!(episode_of_file_name(Path::new("d/ep-1.mcap")), "ep-1");
        assert_eq!(episode_of_file_name(Path::new("a.rx.mcap")), "a.rx");
    }
}
