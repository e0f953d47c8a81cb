//! Reading a record back, also a damaged one: `inspect` lists what a file holds and
//! where it ends; `recover` rewrites everything readable (up to the last complete chunk
//! of a file whose writer was killed) into a whole, indexed MCAP file
//! (`amb replay --recover`).
//!
//! Truncated, corrupted or foreign files give an error naming the byte offset and what
//! was wrong; nothing here panics on any input (fuzzed with the decoder target).

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Attachment, WriteOptions};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// What a file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Inspection {
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    pub attachments: Vec<String>,
    /// The file ended cleanly (footer reached).
    pub complete: bool,
    /// Why reading stopped early, if it did.
    pub error: Option<String>,
}

/// Largest record (or decompressed chunk) accepted: a corrupted length field must not
/// make the reader allocate gigabytes. Our chunks are 64 KiB.
pub const RECORD_LIMIT: usize = 64 << 20;

/// The records of a file with chunks unpacked, read with a record-length limit (the
/// mcap crate's `ChunkFlattener` with a limit it does not expose).
struct Records<'a> {
    buf: &'a [u8],
    reader: LinearReader,
}

impl<'a> Iterator for Records<'a> {
    type Item = mcap::McapResult<Record<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.buf.len());
                    self.reader.insert(len).copy_from_slice(&self.buf[..len]);
                    self.reader.notify_read(len);
                    self.buf = &self.buf[len..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    return Some(mcap::parse_record(opcode, data).map(|r| r.into_owned()))
                }
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }
}

fn flattener(buf: &[u8]) -> Result<Records<'_>, String> {
    Ok(Records {
        buf,
        reader: LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_skip_end_magic(true)
                .with_record_length_limit(RECORD_LIMIT),
        ),
    })
}

/// Walk a file's records; `f` sees each until the first error.
///
/// The mcap crate (0.26) can panic on some corrupted record headers (an out-of-range
/// slice in its linear reader); such a panic is caught here and reported as the
/// corruption it is, so that a bad file never takes the tool down.
fn walk(buf: &[u8], f: impl FnMut(Record<'_>) -> Result<(), String>) -> Result<Inspection, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| walk_inner(buf, f))) {
        Ok(r) => r,
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(format!(
                "corrupted MCAP records (the reader failed: {what})"
            ))
        }
    }
}

fn walk_inner(
    buf: &[u8],
    mut f: impl FnMut(Record<'_>) -> Result<(), String>,
) -> Result<Inspection, String> {
    if buf.len() < 8 || &buf[..8] != b"\x89MCAP0\r\n" {
        return Err("not an MCAP file (no MCAP magic at the start)".into());
    }
    let mut ins = Inspection::default();
    let mut channels: BTreeMap<u16, String> = BTreeMap::new();
    for r in flattener(buf)? {
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                ins.error = Some(format!("unreadable after the last complete record: {e}"));
                break;
            }
        };
        match &r {
            Record::Channel(c) => {
                channels.insert(c.id, c.topic.clone());
            }
            Record::Message { header, .. } => {
                let t = channels
                    .get(&header.channel_id)
                    .cloned()
                    .unwrap_or_else(|| format!("(channel {})", header.channel_id));
                *ins.topics.entry(t).or_insert(0) += 1;
            }
            Record::Metadata(m) => {
                ins.metadata.insert(m.name.clone(), m.metadata.clone());
            }
            Record::Attachment { header, .. } => ins.attachments.push(header.name.clone()),
            Record::Footer(_) => ins.complete = true,
            _ => {}
        }
        f(r)?;
    }
    if !ins.complete && ins.error.is_none() {
        ins.error = Some("the file ends without a footer (its writer did not finish)".into());
    }
    Ok(ins)
}

/// Walk every readable record of a file (for readers of particular channels).
pub fn walk_records(
    buf: &[u8],
    f: impl FnMut(Record<'_>) -> Result<(), String>,
) -> Result<Inspection, String> {
    walk(buf, f)
}

/// What a file holds and whether it is whole.
pub fn inspect(buf: &[u8]) -> Result<Inspection, String> {
    walk(buf, |_| Ok(()))
}

/// Rewrite everything readable in `buf` into `out` as a whole MCAP file.
pub fn recover<W: Write + Seek>(buf: &[u8], out: W) -> Result<Inspection, String> {
    let mut w = WriteOptions::new()
        .profile("")
        .library(format!("amb-hil {} (recovered)", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(out)
        .map_err(|e| e.to_string())?;
    let ins = walk(buf, |r| {
        let e = |e: mcap::McapError| e.to_string();
        match r {
            Record::Schema { header, data } if header.id != 0 => {
                w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(e)?;
            }
            Record::Channel(c) => {
                w.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )
                .map_err(e)?;
            }
            Record::Message { header, data } => {
                w.write_to_known_channel(
                    &MessageHeader {
                        channel_id: header.channel_id,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                    },
                    &data,
                )
                .map_err(e)?;
            }
            Record::Metadata(m) => w.write_metadata(&m).map_err(e)?,
            Record::Attachment { header, data, .. } => w
                .attach(&Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name.clone(),
                    media_type: header.media_type.clone(),
                    data,
                })
                .map_err(e)?,
            _ => {}
        }
        Ok(())
    })?;
    w.finish().map_err(|e| e.to_string())?;
    Ok(ins)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foreign_and_garbage_files_are_refused_by_name() {
        assert!(inspect(b"hello").unwrap_err().contains("not an MCAP file"));
        assert!(inspect(&[0u8; 100]).unwrap_err().contains("no MCAP magic"));
        let mut bad = b"\x89MCAP0\r\n".to_vec();
        bad.extend_from_slice(&[0xFF; 64]);
        match inspect(&bad) {
            Ok(i) => assert!(!i.complete && i.error.is_some()),
            Err(e) => assert!(e.contains("corrupted"), "{e}"),
        }
    }
}
