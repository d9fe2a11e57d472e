//! Integrity and coverage of episode files (`mate verify`), and the rewrite of a file cut short
//! by a crash into a complete one (`mate recover`). The recorder reads the same coverage when a
//! restarted recorder closes the file it resumed: the ticks the authority's history no longer
//! held are looked up in the episode's earlier files.
//!
//! Files are hostile input: a message counts only if it decodes as the schema of its channel's
//! key (`mate_keyspace::parse_topic`), whatever schema the channel claims, and every tick count a
//! file claims is bounded by [`MAX_EPISODE_TICKS`] before anything is sized by it.

use crate::sample::MAX_EPISODE_TICKS;
use mate_proto::v1;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// Why an episode file could not be read or rewritten.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// The file cannot be read, or the output cannot be created.
    #[error("cannot {what} {path}")]
    Io {
        /// "read" or "create".
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start like an MCAP file, or the rewrite failed.
    #[error("{path}: MCAP error")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        #[source]
        source: mcap::McapError,
    },
    /// The MCAP reader failed on the file (a bug of the `mcap` crate on crafted bytes, caught).
    #[error("{path}: the MCAP reader failed: {reason}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// The reader's panic message.
        reason: String,
    },
    /// The rewritten file cannot be synced to the device.
    #[error("cannot sync {path}")]
    Sync {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>, VerifyError> {
    std::fs::read(path).map_err(|source| VerifyError::Io {
        what: "read",
        path: path.to_owned(),
        source,
    })
}

fn mcap_err(path: &Path) -> impl FnOnce(mcap::McapError) -> VerifyError + '_ {
    move |source| VerifyError::Mcap {
        path: path.to_owned(),
        source,
    }
}

/// The most missing ticks a [`Verification`] lists (a crafted file can claim millions).
pub const MAX_LISTED_MISSING: usize = 10_000;

/// What one file holds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FileCheck {
    /// The file.
    pub path: String,
    /// Whether it has its summary and footer (false: cut short).
    pub finalized: bool,
    /// Messages read.
    pub messages: u64,
    /// Messages whose payload does not decode with its schema.
    pub decode_errors: u64,
    /// Why reading stopped before the end, if it did (a truncated last chunk).
    pub damaged: Option<String>,
    /// Ticks complete in this file (tick, world state and every robot state).
    pub complete_ticks: u64,
    /// The recorder's `complete` flag in the file's manifest, if it has one.
    pub manifest_complete: Option<bool>,
}

/// The verdict over the files of one episode.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Verification {
    /// Episode id (from the start event).
    pub episode_id: String,
    /// Per-file results.
    pub files: Vec<FileCheck>,
    /// Ticks the episode has (from the manifest or the start event).
    pub ticks_expected: u64,
    /// Ticks complete in at least one of the files.
    pub ticks_covered: u64,
    /// Ticks complete in none of them, the first [`MAX_LISTED_MISSING`] of them; how many there
    /// are is `ticks_expected - ticks_covered`.
    pub missing_ticks: Vec<u64>,
    /// Everything there and decodable.
    pub ok: bool,
}

#[derive(Default)]
struct Coverage {
    robots: u32,
    per_tick: BTreeMap<u64, (bool, bool, u32)>,
}

impl Coverage {
    fn complete(&self) -> impl Iterator<Item = u64> + '_ {
        self.per_tick
            .iter()
            .filter(|(_, (t, w, r))| *t && *w && *r >= self.robots)
            .map(|(k, _)| *k)
    }
}

/// The number of ticks `last_tick` claims (`last_tick + 1`), bounded.
fn ticks_through(last_tick: u64) -> u64 {
    last_tick.min(MAX_EPISODE_TICKS).saturating_add(1)
}

/// The schema a message of `topic` is read as: its key's for a mesh key (a channel claiming
/// another is refused by `decodes`), else what its channel claims (derived Foxglove views).
fn schema_for<'a>(topic: &str, claimed: &'a str) -> Result<&'a str, ()> {
    match mate_keyspace::parse_topic(topic).and_then(|key| key.schema()) {
        Some(schema) if schema == claimed => Ok(claimed),
        Some(_) => Err(()),
        None => Ok(claimed),
    }
}

fn decodes(schema: &str, data: &[u8]) -> bool {
    use mate_codec::decode_untagged as d;
    match schema {
        "mate.v1.Tick" => d::<v1::Tick>(data).is_ok(),
        "mate.v1.RobotState" => d::<v1::RobotState>(data).is_ok(),
        "mate.v1.WorldState" => d::<v1::WorldState>(data).is_ok(),
        "mate.v1.Command" => d::<v1::Command>(data).is_ok(),
        "mate.v1.Event" => d::<v1::Event>(data).is_ok(),
        "mate.v1.CameraFrame" => d::<v1::CameraFrame>(data).is_ok(),
        "mate.v1.CameraCalibration" => d::<v1::CameraCalibration>(data).is_ok(),
        _ => true,
    }
}

/// What one file holds: its check and the ticks complete in it.
pub fn complete_ticks(path: &Path) -> Result<(FileCheck, BTreeSet<u64>), VerifyError> {
    let (mut expected, mut episode) = (0, String::new());
    check_file(path, &mut expected, &mut episode)
}

fn check_file(
    path: &Path,
    expected: &mut u64,
    episode: &mut String,
) -> Result<(FileCheck, BTreeSet<u64>), VerifyError> {
    let bytes = read(path)?;
    check_bytes(path, &bytes, expected, episode)
}

fn check_bytes(
    path: &Path,
    bytes: &[u8],
    expected: &mut u64,
    episode: &mut String,
) -> Result<(FileCheck, BTreeSet<u64>), VerifyError> {
    crate::mcap_guard::guarded(bytes, |checked| {
        check_prefix(path, checked, expected, episode)
    })
    .map_err(|reason| VerifyError::Unreadable {
        path: path.to_owned(),
        reason,
    })?
}

/// [`check_bytes`] of the part of a file that is safe to read; `cut`: why the rest is not.
fn check_prefix(
    path: &Path,
    checked: &crate::mcap_guard::Checked<'_>,
    expected: &mut u64,
    episode: &mut String,
) -> Result<(FileCheck, BTreeSet<u64>), VerifyError> {
    let bytes = checked.prefix;
    let cut = checked.cut.as_ref().map(|c| c.why.as_str());
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(mcap_err(path))?;
    let mut check = FileCheck {
        path: path.display().to_string(),
        finalized: false,
        messages: 0,
        decode_errors: 0,
        damaged: None,
        complete_ticks: 0,
        manifest_complete: None,
    };
    let mut cov = Coverage::default();
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(err) => {
                check.damaged = Some(err.to_string());
                break;
            }
        };
        check.messages += 1;
        let claimed = message
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or_default();
        let Ok(schema) = schema_for(&message.channel.topic, claimed) else {
            check.decode_errors += 1;
            continue;
        };
        if !decodes(schema, &message.data) {
            check.decode_errors += 1;
            continue;
        }
        let tick = mate_codec::tick_of(schema, &message.data).unwrap_or(0);
        if tick > MAX_EPISODE_TICKS {
            check.decode_errors += 1;
            continue;
        }
        let slot = cov.per_tick.entry(tick).or_default();
        match schema {
            "mate.v1.Tick" => slot.0 = true,
            "mate.v1.WorldState" => slot.1 = true,
            "mate.v1.RobotState" => slot.2 += 1,
            "mate.v1.Event" => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    cov.robots = s.robots.len() as u32;
                    *expected = (*expected).max(ticks_through(s.planned_ticks));
                    *episode = s.episode_id;
                }
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeEnded(e)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    *expected = ticks_through(e.last_tick);
                }
            }
            _ => {}
        }
    }
    if checked.summary_readable()
        && let Ok(Some(summary)) = mcap::Summary::read(bytes)
    {
        check.finalized = true;
        for index in &summary.metadata_indexes {
            if checked.is_record(index.offset, mcap::records::op::METADATA)
                && let Ok(m) = mcap::read::metadata(bytes, index)
                && m.name == "mate.episode"
            {
                check.manifest_complete = m.metadata.get("complete").map(|v| v == "true");
                if let Some(n) = m
                    .metadata
                    .get("ticks_expected")
                    .and_then(|v| v.parse::<u64>().ok())
                {
                    *expected = n.min(ticks_through(MAX_EPISODE_TICKS));
                }
                if cov.robots == 0 {
                    cov.robots = m
                        .metadata
                        .get("robots")
                        .and_then(|r| serde_json::from_str::<Vec<serde_json::Value>>(r).ok())
                        .map_or(0, |v| v.len() as u32);
                }
            }
        }
    }
    if let Some(why) = cut {
        check.damaged = Some(why.to_owned());
    }
    let complete: BTreeSet<u64> = cov.complete().collect();
    check.complete_ticks = complete.len() as u64;
    Ok((check, complete))
}

/// Verifies the files of one episode (an original and any `.rN` resumed after a restart).
pub fn verify(paths: &[PathBuf]) -> Result<Verification, VerifyError> {
    let mut union = BTreeSet::new();
    let mut expected = 0;
    let mut episode_id = String::new();
    let mut files = Vec::new();
    for path in paths {
        let (check, complete) = check_file(path, &mut expected, &mut episode_id)?;
        files.push(check);
        union.extend(complete);
    }
    Ok(verdict(episode_id, files, expected, &union))
}

/// [`verify`] of files already in memory, each with the path that names it.
pub fn verify_bytes(files: &[(&Path, &[u8])]) -> Result<Verification, VerifyError> {
    let mut union = BTreeSet::new();
    let mut expected = 0;
    let mut episode_id = String::new();
    let mut checks = Vec::new();
    for (path, bytes) in files {
        let (check, complete) = check_bytes(path, bytes, &mut expected, &mut episode_id)?;
        checks.push(check);
        union.extend(complete);
    }
    Ok(verdict(episode_id, checks, expected, &union))
}

fn verdict(
    episode_id: String,
    files: Vec<FileCheck>,
    expected: u64,
    union: &BTreeSet<u64>,
) -> Verification {
    let ticks_covered = union.range(..expected).count() as u64;
    let missing_ticks: Vec<u64> = (0..expected)
        .filter(|t| !union.contains(t))
        .take(MAX_LISTED_MISSING)
        .collect();
    let ok = expected > 0
        && missing_ticks.is_empty()
        && files.iter().all(|f| f.decode_errors == 0)
        && files.iter().any(|f| f.finalized);
    Verification {
        episode_id,
        files,
        ticks_expected: expected,
        ticks_covered,
        missing_ticks,
        ok,
    }
}

impl std::fmt::Display for Verification {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "episode {}: {}",
            self.episode_id,
            if self.ok { "OK" } else { "NOT OK" }
        )?;
        writeln!(
            f,
            "  ticks {}/{} covered, {} missing",
            self.ticks_covered,
            self.ticks_expected,
            self.ticks_expected - self.ticks_covered
        )?;
        for c in &self.files {
            let state = match (&c.damaged, c.finalized) {
                (_, true) => "finalized".to_owned(),
                (Some(why), false) => format!("cut short ({why}); `mate recover` rewrites it"),
                (None, false) => "not finalized".to_owned(),
            };
            writeln!(
                f,
                "  {}: {state}; {} messages, {} undecodable, {} complete ticks",
                c.path, c.messages, c.decode_errors, c.complete_ticks
            )?;
        }
        Ok(())
    }
}

/// Rewrites a file cut short by a crash into a complete file at `out`: every message of its
/// finished chunks, then a `mate.episode` manifest marked `recovered`. The new file is fsynced
/// (and its folder) before it is verified.
pub fn recover(path: &Path, out: &Path) -> Result<Verification, VerifyError> {
    let bytes = read(path)?;
    let file = std::fs::File::options()
        .write(true)
        .create_new(true)
        .open(out)
        .map_err(|source| VerifyError::Io {
            what: "create",
            path: out.to_owned(),
            source,
        })?;
    let sync_err = |source| VerifyError::Sync {
        path: out.to_owned(),
        source,
    };
    let written = recover_into(path, &bytes, out, std::io::BufWriter::new(file))?;
    let file = written
        .into_inner()
        .map_err(|err| sync_err(err.into_error()))?;
    file.sync_all().map_err(sync_err)?;
    crate::file::sync_folder_of(out).map_err(sync_err)?;
    verify(&[out.to_owned()])
}

/// The rewrite of [`recover`] from the bytes of `path` into `writer` (named `out` in errors);
/// returns the writer, finished.
pub fn recover_into<W: Write + Seek>(
    path: &Path,
    bytes: &[u8],
    out: &Path,
    writer: W,
) -> Result<W, VerifyError> {
    crate::mcap_guard::guarded(bytes, |checked| {
        let cut = checked.cut.as_ref().map(|c| c.why.as_str());
        rewrite(path, checked.prefix, cut, out, writer)
    })
    .map_err(|reason| VerifyError::Unreadable {
        path: path.to_owned(),
        reason,
    })?
}

fn rewrite<W: Write + Seek>(
    path: &Path,
    bytes: &[u8],
    cut: Option<&str>,
    out: &Path,
    writer: W,
) -> Result<W, VerifyError> {
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("mate")
        .create(writer)
        .map_err(mcap_err(out))?;
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(mcap_err(path))?;
    let mut kept = 0u64;
    let mut stopped = String::new();
    let mut started: Option<v1::EpisodeStarted> = None;
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(err) => {
                stopped = err.to_string();
                break;
            }
        };
        if started.is_none()
            && message
                .channel
                .schema
                .as_ref()
                .is_some_and(|s| s.name == "mate.v1.Event")
            && let Ok(v1::Event {
                kind: Some(v1::event::Kind::EpisodeStarted(s)),
                ..
            }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
        {
            started = Some(s);
        }
        writer.write(&message).map_err(mcap_err(out))?;
        kept += 1;
    }
    if let Some(why) = cut {
        stopped = why.to_owned();
    }
    let mut manifest = BTreeMap::from([
        ("recovered_from".to_owned(), path.display().to_string()),
        ("recovered_messages".to_owned(), kept.to_string()),
        ("recovery_stopped_at".to_owned(), stopped),
        ("complete".to_owned(), "false".to_owned()),
    ]);
    if let Some(s) = &started {
        manifest.insert("episode_id".into(), s.episode_id.clone());
        manifest.insert("task".into(), s.task.clone());
        manifest.insert("seed".into(), s.seed.to_string());
        manifest.insert("planned_ticks".into(), s.planned_ticks.to_string());
        let robots: Vec<serde_json::Value> = s.robots.iter().map(|r| serde_json::json!({"robot": r.robot_index, "device_id": r.device_id, "role": r.role})).collect();
        manifest.insert("robots".into(), serde_json::Value::from(robots).to_string());
    }
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "mate.episode".into(),
            metadata: manifest,
        })
        .map_err(mcap_err(out))?;
    writer.finish().map_err(mcap_err(out))?;
    Ok(writer.into_inner())
}
