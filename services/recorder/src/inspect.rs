//! What an episode file holds (`mate inspect`): channels with their schemas and counts, the
//! metadata records (the episode manifest), attachments and the sim-time range; a file cut short
//! by a crash is read up to the damage.

use crate::verify::{VerifyError, read};
use std::collections::BTreeMap;
use std::path::Path;

/// Channels, counts and the episode manifest of one MCAP file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Inspection {
    /// The file.
    pub path: String,
    /// Whether the file has its summary (false: cut short, read up to the damage).
    pub finalized: bool,
    /// Messages per topic, with the topic's schema.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachment names.
    pub attachments: Vec<String>,
    /// First and last log time (ns of sim time).
    pub log_time_range_nanos: Option<(u64, u64)>,
    /// The operators' collection efficiency, from the manifest (absent in files recorded before
    /// the authority measured it, and in files cut short).
    pub collection: Option<Collection>,
}

/// What an episode cost its operators on the authority's wall clock (manifest keys
/// `collection_*` and `session_*`): the paper's amortized collection time per successful
/// episode counts the reset before each success and leaves failed attempts out.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Collection {
    /// Reset and set-up before the episode (s).
    pub reset_secs: f64,
    /// Reset plus run (s).
    pub collection_secs: f64,
    /// Whether the attempt counts (it succeeded).
    pub counted: bool,
    /// Successful episodes of the authority's session so far, this one included.
    pub session_successes: u64,
    /// The session's amortized wall time per successful episode so far (s).
    pub session_wall_per_success_secs: Option<f64>,
}

impl Collection {
    /// The figures of a `mate.episode` manifest, if it has them.
    pub fn from_manifest(manifest: &BTreeMap<String, String>) -> Option<Self> {
        let number = |key: &str| manifest.get(key)?.parse::<f64>().ok();
        Some(Self {
            reset_secs: number("collection_reset_secs")?,
            collection_secs: number("collection_secs")?,
            counted: manifest.get("collection_counted")?.parse().ok()?,
            session_successes: manifest.get("session_successes")?.parse().ok()?,
            session_wall_per_success_secs: number("session_wall_per_success_secs"),
        })
    }
}

/// One channel.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelInfo {
    /// Schema name.
    pub schema: String,
    /// Messages.
    pub messages: u64,
}

/// Reads `path`.
pub fn inspect(path: &Path) -> Result<Inspection, VerifyError> {
    let bytes = read(path)?;
    inspect_bytes(path, &bytes)
}

/// [`inspect`] of a file already in memory; `path` names it. A file is read up to its first
/// record that is unsafe to parse ([`crate::mcap_guard`]).
pub fn inspect_bytes(path: &Path, bytes: &[u8]) -> Result<Inspection, VerifyError> {
    crate::mcap_guard::guarded(bytes, |checked| inspect_prefix(path, checked)).map_err(
        |reason| VerifyError::Unreadable {
            path: path.to_owned(),
            reason,
        },
    )?
}

fn inspect_prefix(
    path: &Path,
    checked: &crate::mcap_guard::Checked<'_>,
) -> Result<Inspection, VerifyError> {
    let bytes = checked.prefix;
    let mut channels: BTreeMap<String, ChannelInfo> = BTreeMap::new();
    let mut range: Option<(u64, u64)> = None;
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|source| VerifyError::Mcap {
        path: path.to_owned(),
        source,
    })?;
    for message in stream {
        let Ok(message) = message else { break };
        let schema = message
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        channels
            .entry(message.channel.topic.clone())
            .or_insert(ChannelInfo {
                schema,
                messages: 0,
            })
            .messages += 1;
        let t = message.log_time;
        range = Some(range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
    }
    let summary = checked
        .summary_readable()
        .then(|| mcap::Summary::read(bytes).ok().flatten())
        .flatten();
    let mut metadata = BTreeMap::new();
    let mut attachments = Vec::new();
    if let Some(summary) = &summary {
        for index in &summary.metadata_indexes {
            if checked.is_record(index.offset, mcap::records::op::METADATA)
                && let Ok(m) = mcap::read::metadata(bytes, index)
            {
                metadata.insert(m.name.clone(), m.metadata.clone());
            }
        }
        for index in &summary.attachment_indexes {
            attachments.push(index.name.clone());
        }
    }
    let collection = metadata
        .get("mate.episode")
        .and_then(Collection::from_manifest);
    Ok(Inspection {
        collection,
        path: path.display().to_string(),
        finalized: summary.is_some(),
        channels,
        metadata,
        attachments,
        log_time_range_nanos: range,
    })
}

impl std::fmt::Display for Inspection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} ({})",
            self.path,
            if self.finalized {
                "finalized"
            } else {
                "NOT finalized: read up to the last complete chunk"
            }
        )?;
        if let Some((a, b)) = self.log_time_range_nanos {
            writeln!(
                f,
                "sim time {:.3} s .. {:.3} s",
                a as f64 / 1e9,
                b as f64 / 1e9
            )?;
        }
        writeln!(f, "channels:")?;
        for (topic, c) in &self.channels {
            writeln!(f, "  {topic:<40} {:<24} {:>8}", c.schema, c.messages)?;
        }
        for (name, m) in &self.metadata {
            writeln!(f, "metadata {name}:")?;
            for (k, v) in m {
                writeln!(f, "  {k:<26} {v}")?;
            }
        }
        for a in &self.attachments {
            writeln!(f, "attachment {a}")?;
        }
        if let Some(c) = &self.collection {
            write!(
                f,
                "collection {:.1} s for this attempt (reset {:.1} s + run {:.1} s), {}; session: {} successful",
                c.collection_secs,
                c.reset_secs,
                c.collection_secs - c.reset_secs,
                if c.counted {
                    "counted"
                } else {
                    "not counted (not a success)"
                },
                c.session_successes,
            )?;
            match c.session_wall_per_success_secs {
                Some(s) => writeln!(f, ", {s:.1} s of wall time per success")?,
                None => writeln!(f)?,
            }
        }
        Ok(())
    }
}
