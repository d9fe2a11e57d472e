//! One joint episode's MCAP file.
//!
//! Channels are created on first use, one per key; every protobuf channel's schema is the whole
//! `mate.v1` FileDescriptorSet under the message's fully qualified name, which is what MCAP
//! readers (Foxglove, `mcap-protobuf-support`) expect. Chunks are zstd-compressed; log time is
//! sim time (tick × period), publish time is the recorder's wall clock at receipt. A file is
//! durable when [`EpisodeFile::finish`] returns: the file (its manifest included) is fsynced, and
//! so is its folder's entry when the file is created.

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Seek, Write};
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
    /// The file or its folder cannot be synced to the device.
    #[error("cannot sync {path}")]
    Sync {
        /// The file (or folder).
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

/// Default chunk size: what a crash can lose at most is the open chunk (shared/facts.md). At
/// 50 Hz with two robots a chunk closes every few seconds.
pub const CHUNK_SIZE_BYTES: u64 = 256 * 1024;

/// Storage an episode file is written to, which can be made durable.
pub trait Durable: Write + Seek {
    /// Returns once everything written is on the device (`fsync`).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl Durable for File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_all()
    }
}

/// In memory: nothing to sync.
impl Durable for std::io::Cursor<Vec<u8>> {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Fsyncs the folder holding `path`, so that a file created or renamed there survives a crash of
/// the host (the file's own fsync does not cover its directory entry).
pub(crate) fn sync_folder_of(path: &Path) -> std::io::Result<()> {
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    File::open(folder)?.sync_all()
}

/// An open episode file.
pub struct EpisodeFile<W: Durable = File> {
    path: PathBuf,
    writer: Writer<W>,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, (u16, u32)>,
    /// Messages written.
    pub messages: u64,
}

impl EpisodeFile {
    /// Creates `path`; it must not exist (an earlier file of the episode is never overwritten).
    pub fn create(path: &Path, chunk_size_bytes: u64) -> Result<Self, FileError> {
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|source| FileError::Create {
                path: path.to_owned(),
                source,
            })?;
        sync_folder_of(path).map_err(|source| FileError::Sync {
            path: path.to_owned(),
            source,
        })?;
        // Unbuffered on purpose: the MCAP writer assembles each chunk in memory and writes it in
        // one go, so a finished chunk is in the kernel the moment it is written and survives a
        // kill -9 of the recorder; a user-space buffer would hold back the last one.
        Self::with_writer(path, file, chunk_size_bytes)
    }
}

impl<W: Durable> EpisodeFile<W> {
    /// An episode file written to `writer`; `path` names it in errors and notices.
    pub fn with_writer(path: &Path, writer: W, chunk_size_bytes: u64) -> Result<Self, FileError> {
        let writer = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk_size_bytes))
            // The crate defaults to one zstd thread per core, which was slower here (facts.md).
            .compression_threads(0)
            .profile("mate")
            .library(concat!("mate-recorder ", env!("CARGO_PKG_VERSION")))
            .create(writer)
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

    /// Writes one `mate.v1` message on the channel of `topic` (created on first use).
    pub fn write(
        &mut self,
        topic: &str,
        zenoh_key: &str,
        schema: &str,
        payload: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), FileError> {
        self.write_with_schema(
            topic,
            zenoh_key,
            schema,
            mate_proto::FILE_DESCRIPTOR_SET,
            payload,
            log_time,
            publish_time,
        )
    }

    /// Writes one protobuf message whose schema is `schema` in the FileDescriptorSet `schema_data`.
    #[allow(clippy::too_many_arguments)]
    pub fn write_with_schema(
        &mut self,
        topic: &str,
        zenoh_key: &str,
        schema: &str,
        schema_data: &[u8],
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
                            .add_schema(schema, "protobuf", schema_data)
                            .map_err(|source| FileError::Write {
                                path: self.path.clone(),
                                source,
                            })?;
                        self.schemas.insert(schema.to_owned(), id);
                        id
                    }
                };
                let mut metadata = BTreeMap::new();
                if !zenoh_key.is_empty() {
                    metadata.insert("zenoh_key".to_owned(), zenoh_key.to_owned());
                }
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

    /// Writes metadata and attachments, then the summary, and fsyncs the file: it is complete and
    /// on the device after this.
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
        let mut storage = self.writer.into_inner();
        storage.sync().map_err(|source| FileError::Sync {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    /// A disk that fills up after `room` bytes.
    struct FullDisk {
        inner: Cursor<Vec<u8>>,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.inner.get_ref().len() + buf.len() > self.room {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "no space left on device",
                ));
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    impl Durable for FullDisk {
        fn sync(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// Storage that records, at each sync, how many bytes had been written.
    #[derive(Default)]
    struct SyncLog {
        inner: Cursor<Vec<u8>>,
        synced_at: std::rc::Rc<std::cell::RefCell<Vec<usize>>>,
    }

    impl Write for SyncLog {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.inner.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for SyncLog {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    impl Durable for SyncLog {
        fn sync(&mut self) -> std::io::Result<()> {
            self.synced_at.borrow_mut().push(self.inner.get_ref().len());
            Ok(())
        }
    }

    #[test]
    fn finish_fsyncs_the_file_after_its_manifest_and_summary() {
        let storage = SyncLog::default();
        let synced_at = storage.synced_at.clone();
        let mut file = EpisodeFile::with_writer(Path::new("e.mcap"), storage, 4 * 1024).unwrap();
        file.write("/x", "mate/v1/s/x", "mate.v1.Tick", &[8, 1], 0, 0)
            .unwrap();
        assert!(synced_at.borrow().is_empty());
        let manifest = Metadata {
            name: "mate.episode".into(),
            metadata: BTreeMap::from([("complete".to_owned(), "true".to_owned())]),
        };
        file.finish(vec![manifest], Vec::new()).unwrap();
        let synced_at = synced_at.borrow();
        assert_eq!(synced_at.len(), 1, "one fsync at close");
        assert!(synced_at[0] > 0);
    }

    #[test]
    fn a_created_file_is_durable_at_finish() {
        let dir = std::env::temp_dir().join(format!("mate-fsync-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("e.mcap");
        let _ = std::fs::remove_file(&path);
        let file = EpisodeFile::create(&path, 4 * 1024).unwrap();
        assert_eq!(file.finish(Vec::new(), Vec::new()).unwrap(), path);
        assert!(
            mcap::Summary::read(&std::fs::read(&path).unwrap())
                .unwrap()
                .is_some()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_full_disk_is_a_clear_error_naming_the_file_and_the_cause() {
        let disk = FullDisk {
            inner: Cursor::new(Vec::new()),
            room: 64 * 1024,
        };
        let mut file =
            EpisodeFile::with_writer(Path::new("full.mcap"), disk, 4 * 1024).expect("header fits");
        let payload = vec![7u8; 512];
        let mut error = None;
        for t in 0..10_000u64 {
            if let Err(e) = file.write("/x", "mate/v1/s/x", "mate.v1.Tick", &payload, t, t) {
                error = Some(e);
                break;
            }
        }
        let error = error.expect("the disk must fill up");
        assert!(
            error.to_string().contains("cannot write full.mcap"),
            "{error}"
        );
        let mut cause = String::new();
        let mut source = std::error::Error::source(&error);
        while let Some(e) = source {
            cause.push_str(&e.to_string());
            source = e.source();
        }
        assert!(cause.contains("no space left"), "{cause}");
    }
}
