//! A guard in front of the `mcap` crate for files that may be hostile.
//!
//! `mcap` 0.26 sizes two things by what a file claims before checking the claim against the
//! bytes there are (found by `tests/fuzz_readers.rs`):
//! - every string of a record (a schema or channel name, a metadata key, an attachment's name)
//!   is a `u32` length and bytes, and the reader allocates the length before reading: a 30-byte
//!   record allocates up to 4 GiB;
//! - a record inside an uncompressed chunk that claims more bytes than the chunk has left
//!   underflows the reader's remaining count (`linear_reader.rs:745`, a panic with overflow
//!   checks on).
//!
//! [`readable_prefix`] walks the file's records first, without parsing them through `mcap`, and
//! returns the bytes up to the first record that would trip either: the readers then see a file
//! cut short at that record, read what comes before it, and call it damaged. Offsets a file gives
//! (the footer's summary start, metadata indexes) are followed only to a record the walk checked
//! ([`Checked::is_record`]): a footer pointing elsewhere is cut off too. [`guarded`] runs a reader
//! and turns any other panic inside `mcap` into an error value.

use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;

/// Where and why a file stops being safe to hand to `mcap`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cut {
    /// Offset of the first top-level record not handed on.
    pub offset: usize,
    /// What is wrong with it.
    pub why: String,
}

/// Reads little-endian fields of one record's body; running out of bytes ends the check (the
/// `mcap` parser then fails on that record without allocating).
struct Body<'a> {
    rest: &'a [u8],
}

/// A string claims more bytes than its record has left.
struct Oversized;

impl Body<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.rest = self.rest.get(n..)?;
        Some(())
    }

    fn u32(&mut self) -> Option<u32> {
        let (head, rest) = self.rest.split_first_chunk::<4>()?;
        self.rest = rest;
        Some(u32::from_le_bytes(*head))
    }

    /// One string: `Err` if its length exceeds the record, `Ok(None)` if the record ends first.
    fn string(&mut self) -> Result<Option<()>, Oversized> {
        let Some(len) = self.u32() else {
            return Ok(None);
        };
        let len = usize::try_from(len).map_err(|_| Oversized)?;
        if len > self.rest.len() {
            return Err(Oversized);
        }
        self.rest = &self.rest[len..];
        Ok(Some(()))
    }

    /// A string-to-string map: a `u32` byte length, then key and value strings.
    fn string_map(&mut self) -> Result<Option<()>, Oversized> {
        let Some(byte_len) = self.u32() else {
            return Ok(None);
        };
        let start = self.rest.len();
        while start - self.rest.len() < byte_len as usize {
            if self.string()?.is_none() || self.string()?.is_none() {
                return Ok(None);
            }
        }
        Ok(Some(()))
    }
}

/// Whether every string of a record fits in it.
fn strings_fit(opcode: u8, body: &[u8]) -> bool {
    let mut b = Body { rest: body };
    let mut check = || -> Result<Option<()>, Oversized> {
        macro_rules! skip {
            ($n:expr) => {
                if b.skip($n).is_none() {
                    return Ok(None);
                }
            };
        }
        macro_rules! string {
            () => {
                if b.string()?.is_none() {
                    return Ok(None);
                }
            };
        }
        match opcode {
            op::HEADER => {
                string!();
                string!();
            }
            op::SCHEMA => {
                skip!(2);
                string!();
                string!();
            }
            op::CHANNEL => {
                skip!(4);
                string!();
                string!();
                b.string_map()?;
            }
            op::CHUNK => {
                skip!(8 + 8 + 8 + 4);
                string!();
            }
            op::CHUNK_INDEX => {
                skip!(8 * 4);
                let Some(map_len) = b.u32() else {
                    return Ok(None);
                };
                skip!(map_len as usize);
                skip!(8);
                string!();
            }
            op::ATTACHMENT => {
                skip!(8 + 8);
                string!();
                string!();
            }
            op::ATTACHMENT_INDEX => {
                skip!(8 * 5);
                string!();
                string!();
            }
            op::METADATA => {
                string!();
                b.string_map()?;
            }
            op::METADATA_INDEX => {
                skip!(8 + 8);
                string!();
            }
            _ => {}
        }
        Ok(Some(()))
    };
    check().is_ok()
}

/// The records of one chunk record (`opcode`, length, body): decompressed by `mcap`'s own
/// bounded reader, or walked directly when uncompressed. `Err` names the first bad one.
/// `truncated`: the chunk is the file's last record, cut short (a crash): what is there is read.
fn check_chunk(record: &[u8], body: &[u8], limit: usize, truncated: bool) -> Result<(), String> {
    let mut b = Body { rest: body };
    let compression = (|| {
        b.skip(8 + 8 + 8 + 4)?;
        let len = b.u32()? as usize;
        let name = b.rest.get(..len)?;
        b.skip(len)?;
        let records_len = u64::from_le_bytes(*b.rest.split_first_chunk::<8>()?.0);
        b.skip(8)?;
        Some((name, records_len))
    })();
    let Some((compression, records_len)) = compression else {
        return Ok(());
    };
    if records_len > b.rest.len() as u64 && !truncated {
        // The reader would take the records that follow the chunk for its own.
        return Err("a chunk claims more records than it holds".to_owned());
    }
    if compression.is_empty() {
        let available = b
            .rest
            .len()
            .min(usize::try_from(records_len).unwrap_or(usize::MAX));
        return walk_uncompressed(&b.rest[..available], records_len);
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_emit_chunks(false)
            .with_record_length_limit(limit),
    );
    let mut fed = 0;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                // All of the chunk fed: end of input (the reader then ends, or fails inside a
                // record, below).
                let n = n.min(record.len() - fed);
                reader.insert(n).copy_from_slice(&record[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                if !strings_fit(opcode, data) {
                    return Err(format!(
                        "a record (opcode {opcode:#04x}) in a chunk claims a string longer than itself"
                    ));
                }
            }
            // The end of a chunk cut short: `mcap` stops there too, having read the same.
            Err(mcap::McapError::UnexpectedEof) if truncated => return Ok(()),
            // `MessageStream` reads chunks without a record length limit: a chunk this bounded
            // reader refuses (a record or a decompressed size past the file's length, a bad
            // compression) is not handed to it.
            Err(err) => return Err(format!("unreadable chunk: {err}")),
        }
    }
    Ok(())
}

/// The records of an uncompressed chunk that claims `claimed` bytes of them (`records` holds
/// them, or fewer if the chunk was cut short). `mcap` reads records while the claim has bytes
/// left and subtracts each record from it: a record larger than what is left underflows.
fn walk_uncompressed(records: &[u8], claimed: u64) -> Result<(), String> {
    let mut at = 0usize;
    let mut left = claimed;
    while left > 0 {
        if left < 9 {
            return Err("a chunk's records end inside a record header".to_owned());
        }
        let Some(head) = records.get(at..at + 9) else {
            return Ok(());
        };
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().map_err(|_| String::new())?);
        if len > left - 9 {
            return Err(format!(
                "a record (opcode {opcode:#04x}) overruns its chunk"
            ));
        }
        let Some(body) = records.get(at + 9..at + 9 + len as usize) else {
            return Ok(());
        };
        if !strings_fit(opcode, body) {
            return Err(format!(
                "a record (opcode {opcode:#04x}) in a chunk claims a string longer than itself"
            ));
        }
        at += 9 + len as usize;
        left -= 9 + len;
    }
    Ok(())
}

/// Walks the top-level records of `bytes` from `at`. Returns the first record not to hand on;
/// notes the checked records' offsets and opcodes in `seen`.
fn walk(bytes: &[u8], mut at: usize, seen: &mut BTreeMap<usize, u8>) -> Option<Cut> {
    loop {
        let head = bytes.get(at..at + 9)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().ok()?);
        let body_start = at + 9;
        let remaining = (bytes.len() - body_start) as u64;
        if len > remaining {
            // A last record cut short is what `mcap` expects of a crashed file; of a chunk it
            // streams what is there.
            if opcode == op::CHUNK
                && let Err(why) = check_chunk(&bytes[at..], &bytes[body_start..], bytes.len(), true)
            {
                return Some(Cut { offset: at, why });
            }
            return None;
        }
        let body = &bytes[body_start..body_start + len as usize];
        if !strings_fit(opcode, body) {
            return Some(Cut {
                offset: at,
                why: format!("a record (opcode {opcode:#04x}) claims a string longer than itself"),
            });
        }
        if opcode == op::CHUNK
            && let Err(why) = check_chunk(
                &bytes[at..body_start + len as usize],
                body,
                bytes.len(),
                false,
            )
        {
            return Some(Cut { offset: at, why });
        }
        if opcode == op::FOOTER {
            // The summary is read from where the footer says it starts: a record checked here.
            let summary_start = body
                .first_chunk::<8>()
                .map_or(0, |b| u64::from_le_bytes(*b));
            if summary_start != 0
                && !usize::try_from(summary_start).is_ok_and(|s| seen.contains_key(&s))
            {
                return Some(Cut {
                    offset: at,
                    why: "the footer's summary start is not a record".to_owned(),
                });
            }
            seen.insert(at, opcode);
            return None;
        }
        seen.insert(at, opcode);
        at = body_start + len as usize;
    }
}

/// What the walk found safe to hand to `mcap`.
#[derive(Debug, Clone)]
pub struct Checked<'a> {
    /// All of the file, or the bytes before the first record that would make `mcap` allocate by
    /// a claim or underflow.
    pub prefix: &'a [u8],
    /// Why the rest was cut off, if it was.
    pub cut: Option<Cut>,
    records: BTreeMap<usize, u8>,
    summary_readable: bool,
}

impl Checked<'_> {
    /// Whether `mcap::Summary::read` may run on the prefix: the walk checked the footer that
    /// ends it (the summary reader finds the footer from the end of the file, and follows its
    /// summary start, which the walk checked too).
    pub fn summary_readable(&self) -> bool {
        self.summary_readable
    }

    /// Whether a top-level record with `opcode` that the walk checked starts at `offset` (an
    /// index's offset may be followed only then).
    pub fn is_record(&self, offset: u64, opcode: u8) -> bool {
        usize::try_from(offset).is_ok_and(|o| self.records.get(&o) == Some(&opcode))
    }
}

/// Walks `file` ([`Checked`]).
pub fn readable_prefix(file: &[u8]) -> Checked<'_> {
    let mut records = BTreeMap::new();
    if !file.starts_with(mcap::MAGIC) {
        return Checked {
            prefix: file,
            cut: None,
            records,
            summary_readable: false,
        };
    }
    let cut = walk(file, mcap::MAGIC.len(), &mut records);
    let summary_readable = cut.is_none()
        && records.iter().next_back().is_some_and(|(&at, &opcode)| {
            let len = file
                .get(at + 1..at + 9)
                .and_then(|b| b.try_into().ok())
                .map_or(u64::MAX, u64::from_le_bytes);
            opcode == op::FOOTER
                && usize::try_from(len).is_ok_and(|len| {
                    at.checked_add(9 + len)
                        .is_some_and(|end| file.get(end..) == Some(mcap::MAGIC))
                })
        });
    Checked {
        prefix: cut.as_ref().map_or(file, |c| &file[..c.offset]),
        cut,
        records,
        summary_readable,
    }
}

/// Runs `read` on what [`readable_prefix`] found safe in `file`; a panic inside it (a bug of
/// `mcap` on bytes the guard let through) becomes `Err` with the panic's message instead of
/// unwinding the caller.
pub fn guarded<T>(file: &[u8], read: impl FnOnce(&Checked<'_>) -> T) -> Result<T, String> {
    let checked = readable_prefix(file);
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(&checked)))
        .map_err(|payload| mate_mesh::panic::panic_message(payload.as_ref()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend((body.len() as u64).to_le_bytes());
        r.extend(body);
        r
    }

    #[test]
    fn a_string_claiming_4_gib_cuts_the_file_before_its_record() {
        let mut file = mcap::MAGIC.to_vec();
        let mut header = Vec::new();
        header.extend(4u32.to_le_bytes());
        header.extend(b"mate");
        header.extend(0u32.to_le_bytes());
        file.extend(record(op::HEADER, &header));
        let at = file.len();
        let mut metadata = Vec::new();
        metadata.extend(u32::MAX.to_le_bytes());
        metadata.extend(b"x");
        file.extend(record(op::METADATA, &metadata));
        let checked = readable_prefix(&file);
        assert_eq!(checked.prefix.len(), at);
        assert_eq!(checked.cut.map(|c| c.offset), Some(at));
        // And the parser would have allocated by that claim: the guard is what stops it.
        assert!(strings_fit(op::HEADER, &header));
        assert!(!strings_fit(op::METADATA, &metadata));
    }

    #[test]
    fn a_record_overrunning_an_uncompressed_chunk_cuts_the_file() {
        let mut inner = record(op::MESSAGE, &[0; 22]);
        // Claim 1,000 bytes where the chunk has 22.
        inner[1..9].copy_from_slice(&1000u64.to_le_bytes());
        let mut chunk = Vec::new();
        chunk.extend([0u8; 8 + 8 + 8 + 4]);
        chunk.extend(0u32.to_le_bytes());
        chunk.extend((inner.len() as u64).to_le_bytes());
        chunk.extend(&inner);
        let mut file = mcap::MAGIC.to_vec();
        let at = file.len();
        file.extend(record(op::CHUNK, &chunk));
        file.extend([0u8; 64]);
        let checked = readable_prefix(&file);
        assert_eq!(checked.prefix.len(), at, "{:?}", checked.cut);
    }

    #[test]
    fn a_panic_inside_a_reader_is_an_error() {
        let result = guarded(b"", |_| -> u32 {
            panic!("attempt to subtract with overflow")
        });
        assert_eq!(result, Err("attempt to subtract with overflow".to_owned()));
    }
}
