//! A streaming MCAP writer whose memory does not grow with the run.
//!
//! The `mcap` crate's writer keeps every chunk's index in memory until the
//! summary is written (about 130 B a chunk: 10 MB an hour at 20 chunks a
//! second). Here each chunk's index goes to a side file as the chunk is
//! written, and `finish` copies that file into the summary. Each chunk is
//! one `write` of one zstd-compressed chunk record, so a killed writer
//! leaves a file that readers read up to its last complete chunk; a failed
//! write is cut back to the last whole chunk. Records follow the MCAP
//! specification (<https://mcap.dev/spec>), little-endian, CRCs 0 ("not
//! computed").

use std::fs::File;
use std::io::{Seek as _, SeekFrom, Write as _};
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_CHUNK_INDEX: u8 = 0x08;
const OP_ATTACHMENT: u8 = 0x09;
const OP_ATTACHMENT_INDEX: u8 = 0x0A;
const OP_STATISTICS: u8 = 0x0B;
const OP_DATA_END: u8 = 0x0F;
/// Channels a file may have: the statistics stay fixed-size.
pub const MAX_CHANNELS: usize = 8;
/// zstd level 1: the float32 telemetry's 50 ms chunks came out 4 % smaller
/// than at level -1 (577 against 600 MB an hour of a realtime soak), at
/// 1.5× the writer's compression time (114 against 176 MB/s here: 0.3 %
/// of a core at 1 kHz); level 3 gained nothing more and made the lockstep
/// run end later (26–32 ms after the last sample, level 1: 15–23 ms).
const ZSTD_LEVEL: i32 = 1;

fn u16le(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn u32le(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn u64le(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn string(b: &mut Vec<u8>, s: &str) {
    u32le(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
}

/// Append one record: opcode, u64 length, body (written by `body`).
fn record(b: &mut Vec<u8>, op: u8, body: impl FnOnce(&mut Vec<u8>)) {
    b.push(op);
    let at = b.len();
    u64le(b, 0);
    body(b);
    let len = (b.len() - at - 8) as u64;
    b[at..at + 8].copy_from_slice(&len.to_le_bytes());
}

/// Where one chunk is, for the summary (no message indexes: readers scan
/// the chunk): the one layout of [`McapFile::flush`] and [`recover`].
struct ChunkIndex<'a> {
    start: u64,
    end: u64,
    offset: u64,
    length: u64,
    compression: &'a str,
    compressed: u64,
    uncompressed: u64,
}

fn chunk_index(b: &mut Vec<u8>, c: &ChunkIndex) {
    record(b, OP_CHUNK_INDEX, |b| {
        u64le(b, c.start);
        u64le(b, c.end);
        u64le(b, c.offset);
        u64le(b, c.length);
        u32le(b, 0);
        u64le(b, 0);
        string(b, c.compression);
        u64le(b, c.compressed);
        u64le(b, c.uncompressed);
    });
}

/// Where one attachment is (log and create time 0), for the summary.
fn attachment_index(
    b: &mut Vec<u8>,
    offset: u64,
    length: u64,
    size: u64,
    name: &str,
    media_type: &str,
) {
    record(b, OP_ATTACHMENT_INDEX, |i| {
        u64le(i, offset);
        u64le(i, length);
        u64le(i, 0);
        u64le(i, 0);
        u64le(i, size);
        string(i, name);
        string(i, media_type);
    });
}

/// The open chunk's bounds and what the summary's statistics count.
#[derive(Default)]
struct Counts {
    messages: u64,
    chunks: u32,
    start: Option<u64>,
    end: u64,
    per_channel: [u64; MAX_CHANNELS],
}

pub struct McapFile {
    path: PathBuf,
    file: File,
    index_path: PathBuf,
    index: File,
    /// Bytes of the file that hold whole records.
    len: u64,
    /// Schema and channel records, repeated in the summary.
    defs: Vec<u8>,
    /// Attachment index records, for the summary.
    attachments: Vec<u8>,
    attachment_count: u32,
    channels: u16,
    schemas: u16,
    chunk: Vec<u8>,
    chunk_bounds: Option<(u64, u64)>,
    out: Vec<u8>,
    compressor: zstd::bulk::Compressor<'static>,
    counts: Counts,
}

impl McapFile {
    /// Create `path` (and its chunk-index side file beside it) with the
    /// header written.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        let index_path = path.with_file_name(format!(".{name}.index"));
        let mut f = Self {
            path: path.to_path_buf(),
            file: File::create(path)?,
            index: File::options()
                .read(true)
                .write(true)
                .create(true)
                .truncate(true)
                .open(&index_path)?,
            index_path,
            len: 0,
            defs: Vec::new(),
            attachments: Vec::new(),
            attachment_count: 0,
            channels: 0,
            schemas: 0,
            chunk: Vec::with_capacity(1 << 16),
            chunk_bounds: None,
            out: Vec::with_capacity(1 << 16),
            compressor: zstd::bulk::Compressor::new(ZSTD_LEVEL)?,
            counts: Counts::default(),
        };
        let mut head = MAGIC.to_vec();
        record(&mut head, OP_HEADER, |b| {
            string(b, "");
            string(b, "rrr-supervisor");
        });
        f.append(&head)?;
        Ok(f)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write whole records to the file, or cut it back to what it held.
    fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match self.file.write_all(bytes) {
            Ok(()) => {
                self.len += bytes.len() as u64;
                Ok(())
            }
            Err(e) => {
                let _ = self.file.set_len(self.len);
                Err(e)
            }
        }
    }

    /// A file attached outside the chunks (log and create time 0), indexed
    /// in the summary.
    pub fn attachment(&mut self, name: &str, media_type: &str, data: &[u8]) -> std::io::Result<()> {
        let mut b = Vec::with_capacity(data.len() + 64);
        record(&mut b, OP_ATTACHMENT, |b| {
            u64le(b, 0);
            u64le(b, 0);
            string(b, name);
            string(b, media_type);
            u64le(b, data.len() as u64);
            b.extend_from_slice(data);
            u32le(b, 0);
        });
        let offset = self.len;
        self.append(&b)?;
        attachment_index(
            &mut self.attachments,
            offset,
            b.len() as u64,
            data.len() as u64,
            name,
            media_type,
        );
        self.attachment_count += 1;
        Ok(())
    }

    /// A schema and a channel that uses it; the channel's id.
    pub fn add_channel(
        &mut self,
        schema_name: &str,
        schema_encoding: &str,
        schema: &[u8],
        topic: &str,
        message_encoding: &str,
    ) -> std::io::Result<u16> {
        if self.channels as usize >= MAX_CHANNELS {
            return Err(std::io::Error::other("more than 8 MCAP channels"));
        }
        self.schemas += 1;
        let schema_id = self.schemas;
        let channel_id = self.channels;
        self.channels += 1;
        let mut b = Vec::new();
        record(&mut b, OP_SCHEMA, |b| {
            u16le(b, schema_id);
            string(b, schema_name);
            string(b, schema_encoding);
            u32le(b, schema.len() as u32);
            b.extend_from_slice(schema);
        });
        record(&mut b, OP_CHANNEL, |b| {
            u16le(b, channel_id);
            u16le(b, schema_id);
            string(b, topic);
            string(b, message_encoding);
            u32le(b, 0);
        });
        self.append(&b)?;
        self.defs.extend_from_slice(&b);
        Ok(channel_id)
    }

    /// Bytes in the open chunk, uncompressed.
    pub fn buffered_bytes(&self) -> usize {
        self.chunk.len()
    }

    /// One message into the open chunk.
    pub fn message(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) {
        record(&mut self.chunk, OP_MESSAGE, |b| {
            u16le(b, channel_id);
            u32le(b, sequence);
            u64le(b, log_time);
            u64le(b, publish_time);
            b.extend_from_slice(data);
        });
        self.chunk_bounds = Some(match self.chunk_bounds {
            None => (log_time, log_time),
            Some((s, e)) => (s.min(log_time), e.max(log_time)),
        });
        let c = &mut self.counts;
        c.messages += 1;
        c.start = Some(c.start.map_or(log_time, |s| s.min(log_time)));
        c.end = c.end.max(log_time);
        c.per_channel[channel_id as usize] += 1;
    }

    /// Close the open chunk: compress it, write it in one piece, and note
    /// its index in the side file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        let Some((start, end)) = self.chunk_bounds.take() else {
            return Ok(());
        };
        let compressed = self.compressor.compress(&self.chunk)?;
        let mut out = std::mem::take(&mut self.out);
        out.clear();
        record(&mut out, OP_CHUNK, |b| {
            u64le(b, start);
            u64le(b, end);
            u64le(b, self.chunk.len() as u64);
            u32le(b, 0);
            string(b, "zstd");
            u64le(b, compressed.len() as u64);
            b.extend_from_slice(&compressed);
        });
        let offset = self.len;
        let written = self.append(&out);
        let chunk_length = out.len() as u64;
        self.out = out;
        written?;
        let mut idx = Vec::with_capacity(80);
        chunk_index(
            &mut idx,
            &ChunkIndex {
                start,
                end,
                offset,
                length: chunk_length,
                compression: "zstd",
                compressed: compressed.len() as u64,
                uncompressed: self.chunk.len() as u64,
            },
        );
        self.index.write_all(&idx)?;
        self.chunk.clear();
        self.counts.chunks += 1;
        Ok(())
    }

    /// The last chunk, the data end, the summary (schemas, channels,
    /// statistics, chunk indexes) and the footer; the side file goes.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.flush()?;
        let (tail, summary_start) = summary_head(
            self.len,
            &self.defs,
            &self.counts,
            (self.schemas, self.channels),
            (self.attachment_count, &self.attachments),
        );
        self.append(&tail)?;
        self.index.seek(SeekFrom::Start(0))?;
        let copied = std::io::copy(&mut self.index, &mut self.file);
        match copied {
            Ok(n) => self.len += n,
            Err(e) => {
                let _ = self.file.set_len(self.len);
                return Err(e);
            }
        }
        self.append(&footer(summary_start))?;
        let _ = std::fs::remove_file(&self.index_path);
        Ok(())
    }
}

/// The data end, then the summary's schemas, channels, statistics and
/// attachment indexes, for a file whose records end at `len`; and where
/// the summary starts. The chunk indexes and the footer follow it.
fn summary_head(
    len: u64,
    defs: &[u8],
    c: &Counts,
    (schemas, channels): (u16, u16),
    (attachment_count, attachments): (u32, &[u8]),
) -> (Vec<u8>, u64) {
    let mut tail = Vec::new();
    record(&mut tail, OP_DATA_END, |b| u32le(b, 0));
    let summary_start = len + tail.len() as u64;
    tail.extend_from_slice(defs);
    record(&mut tail, OP_STATISTICS, |b| {
        u64le(b, c.messages);
        u16le(b, schemas);
        u32le(b, channels as u32);
        u32le(b, attachment_count);
        u32le(b, 0);
        u32le(b, c.chunks);
        u64le(b, c.start.unwrap_or(0));
        u64le(b, c.end);
        u32le(b, channels as u32 * 10);
        for (id, n) in c.per_channel[..channels as usize].iter().enumerate() {
            u16le(b, id as u16);
            u64le(b, *n);
        }
    });
    tail.extend_from_slice(attachments);
    (tail, summary_start)
}

fn footer(summary_start: u64) -> Vec<u8> {
    let mut foot = Vec::new();
    record(&mut foot, OP_FOOTER, |b| {
        u64le(b, summary_start);
        u64le(b, 0);
        u32le(b, 0);
    });
    foot.extend_from_slice(MAGIC);
    foot
}

/// What [`recover`] did to a file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Recovery {
    /// It had its summary and footer already: left as it was.
    pub already_complete: bool,
    /// Bytes cut off after the last whole record.
    pub cut_bytes: u64,
    pub chunks: u32,
    pub messages: u64,
}

/// A little-endian reader over one record's body.
struct Body<'a>(&'a [u8]);

impl<'a> Body<'a> {
    fn take(&mut self, n: usize) -> std::io::Result<&'a [u8]> {
        if self.0.len() < n {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "short record",
            ));
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }
    fn u16(&mut self) -> std::io::Result<u16> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().unwrap_or_default(),
        ))
    }
    fn u32(&mut self) -> std::io::Result<u32> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().unwrap_or_default(),
        ))
    }
    fn u64(&mut self) -> std::io::Result<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().unwrap_or_default(),
        ))
    }
    fn string(&mut self) -> std::io::Result<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?)
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "bad string"))
    }
}

/// The summary of a file as its records so far give it: what [`McapFile`]
/// keeps while it writes, rebuilt by a scan.
#[derive(Default)]
struct Scan {
    defs: Vec<u8>,
    schemas: u16,
    channels: u16,
    attachments: Vec<u8>,
    attachment_count: u32,
    chunk_indexes: Vec<u8>,
    counts: Counts,
}

impl Scan {
    /// One whole record at `offset`; false: it ends the data (a data end,
    /// an unknown record, a chunk that does not decompress).
    fn record(&mut self, offset: u64, op: u8, body: &[u8]) -> bool {
        let whole = |b: &mut Vec<u8>| record(b, op, |r| r.extend_from_slice(body));
        match op {
            OP_HEADER => true,
            OP_SCHEMA => {
                whole(&mut self.defs);
                self.schemas += 1;
                true
            }
            OP_CHANNEL if self.channels < MAX_CHANNELS as u16 => {
                whole(&mut self.defs);
                self.channels += 1;
                true
            }
            OP_ATTACHMENT => self.attachment(offset, body).is_ok(),
            OP_CHUNK => self.chunk(offset, body).is_ok(),
            _ => false,
        }
    }

    fn attachment(&mut self, offset: u64, body: &[u8]) -> std::io::Result<()> {
        let mut b = Body(body);
        let (_log, _create) = (b.u64()?, b.u64()?);
        let (name, media_type) = (b.string()?, b.string()?);
        let size = b.u64()?;
        let length = 9 + body.len() as u64;
        attachment_index(
            &mut self.attachments,
            offset,
            length,
            size,
            name,
            media_type,
        );
        self.attachment_count += 1;
        Ok(())
    }

    /// Decompress the chunk, count its messages, and index it as
    /// [`McapFile::flush`] does.
    fn chunk(&mut self, offset: u64, body: &[u8]) -> std::io::Result<()> {
        let mut b = Body(body);
        let (start, end, size, _crc) = (b.u64()?, b.u64()?, b.u64()?, b.u32()?);
        let compression = b.string()?;
        let n = b.u64()? as usize;
        let compressed = b.take(n)?;
        let records = match compression {
            "zstd" => zstd::bulk::decompress(compressed, size as usize)?,
            "" => compressed.to_vec(),
            other => return Err(std::io::Error::other(format!("compression {other}"))),
        };
        let mut counted = Counts::default();
        let mut r = Body(&records);
        while !r.0.is_empty() {
            let op = r.take(1)?[0];
            let len = r.u64()? as usize;
            let mut m = Body(r.take(len)?);
            if op == OP_MESSAGE {
                let channel = m.u16()? as usize;
                let (_seq, log_time) = (m.u32()?, m.u64()?);
                *counted
                    .per_channel
                    .get_mut(channel)
                    .ok_or_else(|| std::io::Error::other("unknown channel"))? += 1;
                counted.messages += 1;
                counted.start = Some(counted.start.map_or(log_time, |s| s.min(log_time)));
                counted.end = counted.end.max(log_time);
            }
        }
        let c = &mut self.counts;
        c.messages += counted.messages;
        if let Some(s) = counted.start {
            c.start = Some(c.start.map_or(s, |t| t.min(s)));
        }
        c.end = c.end.max(counted.end);
        for (all, n) in c.per_channel.iter_mut().zip(counted.per_channel) {
            *all += n;
        }
        c.chunks += 1;
        chunk_index(
            &mut self.chunk_indexes,
            &ChunkIndex {
                start,
                end,
                offset,
                length: 9 + body.len() as u64,
                compression,
                compressed: n as u64,
                uncompressed: size,
            },
        );
        Ok(())
    }
}

/// Finish a file whose writer never did (a SIGKILLed supervisor): cut it
/// back to its last whole record, then write the data end, the summary
/// (schemas, channels, statistics, attachment and chunk indexes, rebuilt by
/// a scan of the chunks) and the footer, so that readers that seek to the
/// summary open it too. A file with its footer is left as it is, so it can
/// be run again; the messages are the same before and after.
pub fn recover(path: &Path) -> std::io::Result<Recovery> {
    let bytes = std::fs::read(path)?;
    let footer_len = 9 + 20 + MAGIC.len();
    let tail = bytes.len().checked_sub(footer_len).map(|i| &bytes[i..]);
    if tail.is_some_and(|t| t[0] == OP_FOOTER && t.ends_with(MAGIC)) {
        return Ok(Recovery {
            already_complete: true,
            ..Recovery::default()
        });
    }
    if !bytes.starts_with(MAGIC) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: not an MCAP file", path.display()),
        ));
    }
    let mut scan = Scan::default();
    let mut at = MAGIC.len();
    while let Some(head) = bytes.get(at..at + 9) {
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default()) as usize;
        let Some(body) = bytes.get(at + 9..(at + 9).saturating_add(len)) else {
            break;
        };
        if !scan.record(at as u64, op, body) {
            break;
        }
        at += 9 + len;
    }
    let (head, summary_start) = summary_head(
        at as u64,
        &scan.defs,
        &scan.counts,
        (scan.schemas, scan.channels),
        (scan.attachment_count, &scan.attachments),
    );
    let mut file = File::options().write(true).open(path)?;
    file.set_len(at as u64)?;
    file.seek(SeekFrom::End(0))?;
    file.write_all(&head)?;
    file.write_all(&scan.chunk_indexes)?;
    file.write_all(&footer(summary_start))?;
    file.sync_all()?;
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let _ = std::fs::remove_file(path.with_file_name(format!(".{name}.index")));
    Ok(Recovery {
        already_complete: false,
        cut_bytes: (bytes.len() - at) as u64,
        chunks: scan.counts.chunks,
        messages: scan.counts.messages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, chunks: u64, per_chunk: u64) -> McapFile {
        let mut f = McapFile::create(path).unwrap();
        let a = f
            .add_channel("a/A", "ros2msg", b"uint64 k", "/a", "cdr")
            .unwrap();
        let b = f
            .add_channel("b/B", "ros2msg", b"uint64 k", "/b", "cdr")
            .unwrap();
        for c in 0..chunks {
            for i in 0..per_chunk {
                let k = c * per_chunk + i;
                f.message(a, k as u32, k * 1000, k, &k.to_le_bytes());
                f.message(b, k as u32, k * 1000, k, &(k * 2).to_le_bytes());
            }
            f.flush().unwrap();
        }
        f
    }

    fn ks(bytes: &[u8], topic: &str) -> Vec<u64> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map_while(Result::ok)
            .filter(|m| m.channel.topic == topic)
            .map(|m| u64::from_le_bytes(m.data[..8].try_into().unwrap()))
            .collect()
    }

    #[test]
    fn the_reference_reader_reads_messages_summary_and_indexed_chunks() {
        let dir = std::env::temp_dir().join(format!("rrr-mcapfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("full.mcap");
        write(&path, 5, 40).finish().unwrap();
        assert!(!dir.join(".full.mcap.index").exists());
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(ks(&bytes, "/a"), (0..200).collect::<Vec<_>>());
        assert_eq!(
            ks(&bytes, "/b"),
            (0..200).map(|k| k * 2).collect::<Vec<_>>()
        );
        let s = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = s.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, 400);
        assert_eq!(stats.chunk_count, 5);
        assert_eq!(stats.channel_message_counts[&0], 200);
        assert_eq!(
            (stats.message_start_time, stats.message_end_time),
            (0, 199_000)
        );
        assert_eq!(s.channels.len(), 2);
        assert_eq!(s.chunk_indexes.len(), 5);
        // Seek to the third chunk through its index.
        let idx = &s.chunk_indexes[2];
        assert_eq!(
            (idx.message_start_time, idx.compression.as_str()),
            (80_000, "zstd")
        );
        let msgs: Vec<_> = s
            .stream_chunk(&bytes, idx)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(msgs.len(), 80);
        assert_eq!(msgs[0].log_time, 80_000);
    }

    #[test]
    fn a_file_cut_anywhere_reads_up_to_its_last_complete_chunk() {
        let dir = std::env::temp_dir().join(format!("rrr-mcapfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cut.mcap");
        let f = write(&path, 4, 25);
        drop(f); // killed: no summary, no footer
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(ks(&bytes, "/a").len(), 100);
        for cut in [bytes.len() - 1, bytes.len() - 200, bytes.len() / 2] {
            let got = ks(&bytes[..cut], "/a");
            assert!(
                !got.is_empty() && got.len().is_multiple_of(25),
                "{cut}: {}",
                got.len()
            );
            assert!(got.iter().enumerate().all(|(i, k)| *k == i as u64));
        }
    }

    /// A killed writer's file, cut at several points: recovered, the
    /// seeking reader opens it (summary, statistics, chunk indexes), the
    /// messages are those of the cut file, and a second recover changes
    /// nothing.
    #[test]
    fn a_cut_file_is_finished_for_the_seeking_reader_and_keeps_its_messages() {
        let dir = std::env::temp_dir().join(format!("rrr-mcaprec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut f = write(&path, 6, 30);
        f.attachment("config.toml", "application/toml", b"x = 1")
            .unwrap();
        drop(f);
        let killed = std::fs::read(&path).unwrap();
        for cut in [
            killed.len(),
            killed.len() - 1,
            killed.len() - 300,
            killed.len() / 2,
            200,
        ] {
            std::fs::write(&path, &killed[..cut]).unwrap();
            let before = ks(&killed[..cut], "/a");
            let r = recover(&path).unwrap();
            assert!(!r.already_complete);
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(ks(&bytes, "/a"), before, "cut at {cut}");
            let s = mcap::Summary::read(&bytes).unwrap().expect("a summary");
            let stats = s.stats.as_ref().unwrap();
            assert_eq!(stats.message_count, 2 * before.len() as u64, "cut at {cut}");
            assert_eq!(s.chunk_indexes.len() as u32, stats.chunk_count);
            assert_eq!(r.messages, stats.message_count);
            let indexed: usize = s
                .chunk_indexes
                .iter()
                .map(|i| s.stream_chunk(&bytes, i).unwrap().count())
                .sum();
            assert_eq!(indexed as u64, stats.message_count);
            if !before.is_empty() {
                assert_eq!(s.channels.len(), 2);
            }
            let again = recover(&path).unwrap();
            assert!(again.already_complete);
            assert_eq!(
                std::fs::read(&path).unwrap(),
                bytes,
                "a second recover changes nothing"
            );
        }
    }
}
