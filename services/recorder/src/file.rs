//! One joint episode's MCAP file.
//!
//! Channels are created on first use, one per key; every protobuf channel's schema is the whole
//! `mate.v1` FileDescriptorSet under the message's fully qualified name, which is what MCAP
//! readers (Foxglove, `mcap-protobuf-support`) expect. Chunks are zstd-compressed; log time is
//! sim time (tick × period), publish time is the recorder's wall clock at receipt.

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why a file operation failed.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file cannot be created.
    #[error("cannot create {path}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed (disk full, I/O error).
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: mcap::McapError,
    },
}

/// Chunk size: what a crash can lose at most is the open chunk (shared/facts.md).
pub const CHUNK_SIZE_BYTES: u64 = 1 << 20;

/// An open episode file.
pub struct EpisodeFile {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, (u16, u32)>,
    /// Messages written.
    pub messages: u64,
}

impl EpisodeFile {
    /// Creates `path` (truncating an older file of the same episode).
    pub fn create(path: &Path) -> Result<Self, FileError> {
        let file = File::create(path).map_err(|source| FileError::Create {
            path: path.to_owned(),
            source,
        })?;
        let writer = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_SIZE_BYTES))
            // The crate defaults to one zstd thread per core, which was slower here (facts.md).
            .compression_threads(0)
            .profile("mate")
            .library(concat!("mate-recorder ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|source| FileError::Write {
                path: path.to_owned(),
                source,
            })?;
        Ok(Self {
            path: path.to_owned(),
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            messages: 0,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self) -> impl FnOnce(mcap::McapError) -> FileError + '_ {
        |source| FileError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Writes one message on the channel of `topic` (created on first use with `schema`).
    pub fn write(
        &mut self,
        topic: &str,
        zenoh_key: &str,
        schema: &str,
        payload: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), FileError> {
        let (channel_id, sequence) = match self.channels.get_mut(topic) {
            Some((id, seq)) => {
                *seq += 1;
                (*id, *seq)
            }
            None => {
                let schema_id = match self.schemas.get(schema) {
                    Some(id) => *id,
                    None => {
                        let id = self
                            .writer
                            .add_schema(schema, "protobuf", mate_proto::FILE_DESCRIPTOR_SET)
                            .map_err(|source| FileError::Write {
                                path: self.path.clone(),
                                source,
                            })?;
                        self.schemas.insert(schema.to_owned(), id);
                        id
                    }
                };
                let metadata = BTreeMap::from([("zenoh_key".to_owned(), zenoh_key.to_owned())]);
                let id = self
                    .writer
                    .add_channel(schema_id, topic, "protobuf", &metadata)
                    .map_err(|source| FileError::Write {
                        path: self.path.clone(),
                        source,
                    })?;
                self.channels.insert(topic.to_owned(), (id, 1));
                (id, 1)
            }
        };
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time,
            publish_time,
        };
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(|source| FileError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.messages += 1;
        Ok(())
    }

    /// Writes metadata and attachments, then the summary; the file is complete after this.
    pub fn finish(
        mut self,
        metadata: Vec<Metadata>,
        attachments: Vec<Attachment<'_>>,
    ) -> Result<PathBuf, FileError> {
        for m in &metadata {
            self.writer.write_metadata(m).map_err(self.err())?;
        }
        for a in &attachments {
            self.writer.attach(a).map_err(self.err())?;
        }
        self.writer.finish().map_err(self.err())?;
        Ok(self.path)
    }
}
