//! The recording's file, which changes only at flushes and is a complete
//! MCAP file after every one.
//!
//! The mcap crate's writer normally writes a chunk's header with a
//! placeholder length (`u64::MAX`) as soon as the chunk opens, streams the
//! messages after it and seeks back to fill the length in when the chunk
//! closes. A recorder killed between the two leaves that placeholder on disk,
//! and standard readers stop there (`CHUNK record has length
//! 18446744073709551615`). [`FlushFile`] is driven the other way: the writer
//! runs with seeking disabled, so it builds each chunk in memory and hands it
//! over whole, and `FlushFile` keeps everything it is given in memory until
//! the writer flushes. A flush then puts at the end of the data already on
//! disk:
//!
//! * the records since the last flush (closed chunks, their message indexes,
//!   metadata), and
//! * a provisional end: a `DataEnd` record (CRC 0, "not computed"), a `Footer`
//!   without a summary section, and the closing magic.
//!
//! So after every flush the file is a complete MCAP file without a summary
//! (readers fall back to a linear scan), and the next flush writes over the
//! provisional end. [`FlushFile::close`] cuts the last provisional end off
//! after the writer's real summary and footer.
//!
//! ## A kill in the middle of a flush
//! Linux may stop a large write to a regular file between two pages when the
//! process is killed, so one write over the old provisional end could leave it
//! half overwritten. A flush therefore writes in two steps: first everything
//! from the end of the old provisional end's page on (the old end is not
//! touched, and the new bytes end in a provisional end of their own), then the
//! head, from the old end to that page's end, in one write within one page,
//! which a kill cannot split. A kill between or before the steps leaves the
//! file as the last flush made it, to its old provisional end; after the
//! second step it is the new one. The rare old end that straddles a page
//! boundary (50 of 4096 positions), and a flush whose bytes reach fewer than
//! 50 past that page, are written in one write that may span two pages: the
//! window a kill could split is one page copy, microseconds long.
//!
//! A failed write (a full disk) puts the previous provisional end back and cuts
//! the file after it: the file then still holds, complete and readable,
//! everything up to the last flush that fit, and every later write fails.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// `DataEnd` (opcode, length 4, CRC 0), `Footer` (opcode, length 20, no
/// summary, no summary offsets, CRC 0) and the closing magic: 50 bytes.
const PROVISIONAL_END: [u8; 50] = provisional_end();

const fn provisional_end() -> [u8; 50] {
    let mut end = [0u8; 50];
    end[0] = mcap::records::op::DATA_END;
    end[1] = 4; // record length, u64 little endian; then the u32 CRC 0
    end[13] = mcap::records::op::FOOTER;
    end[14] = 20; // summary_start, summary_offset_start (u64) and CRC (u32): 0
    let mut i = 0;
    while i < mcap::MAGIC.len() {
        end[42 + i] = mcap::MAGIC[i];
        i += 1;
    }
    end
}

/// The page size a write is split at when its process is killed.
const PAGE_BYTES: u64 = 4096;

/// How many bytes of a flush of `len` bytes at `committed` go in its second,
/// single-page step: from the old provisional end to the end of its page (two
/// pages when the old end straddles a boundary); all of them when the file is
/// still empty (there is no old end to keep), when they fit, or when the
/// first step would not hold a whole provisional end.
fn head_len(committed: u64, len: usize) -> usize {
    if committed == 0 {
        return len;
    }
    let mut room = PAGE_BYTES - committed % PAGE_BYTES;
    if room < PROVISIONAL_END.len() as u64 {
        room += PAGE_BYTES;
    }
    let head = len.min(usize::try_from(room).unwrap_or(len));
    if len - head < PROVISIONAL_END.len() {
        // The first step would not end in a provisional end of its own.
        return len;
    }
    head
}

/// A file written only at flushes, each time as a complete MCAP file (see
/// the module documentation). Positions are those of the MCAP data; the
/// provisional end is not part of it.
#[derive(Debug)]
pub struct FlushFile {
    file: File,
    /// Bytes handed over since the last flush.
    pending: Vec<u8>,
    /// Bytes of MCAP data on disk (the provisional end follows them).
    committed: u64,
    /// The OS error of a failed write: every later write fails with it.
    failed: Option<i32>,
    /// `pending.len()`, readable by whoever drives the writer that owns
    /// this file (the Foxglove SDK's MCAP writer keeps it behind a lock).
    pending_gauge: Arc<AtomicUsize>,
}

impl FlushFile {
    /// Takes over `file` (empty), keeping up to `capacity` bytes between
    /// flushes without reallocating.
    pub fn new(file: File, capacity: usize) -> Self {
        Self {
            file,
            pending: Vec::with_capacity(capacity),
            committed: 0,
            failed: None,
            pending_gauge: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// A gauge of [`FlushFile::pending`] that stays readable after the file
    /// was handed to a writer.
    pub fn pending_gauge(&self) -> Arc<AtomicUsize> {
        Arc::clone(&self.pending_gauge)
    }

    fn update_gauge(&self) {
        self.pending_gauge
            .store(self.pending.len(), Ordering::Relaxed);
    }

    /// Bytes of MCAP data on disk, complete up to the last flush.
    pub fn committed(&self) -> u64 {
        self.committed
    }

    /// Bytes waiting for the next flush.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    fn check(&self) -> io::Result<()> {
        match self.failed {
            Some(code) => Err(io::Error::from_raw_os_error(code)),
            None => Ok(()),
        }
    }

    /// Writes what waits without a provisional end and cuts the file there
    /// (after the writer's own summary and footer), then syncs it.
    pub fn close(mut self) -> io::Result<()> {
        self.check()?;
        self.file.write_all_at(&self.pending, self.committed)?;
        self.committed += self.pending.len() as u64;
        self.pending.clear();
        self.file.set_len(self.committed)?;
        self.file.sync_data()
    }

    /// The first step of a flush: the bytes of `pending` from `head` on, at
    /// their place after the old provisional end's page.
    fn write_tail(&self, head: usize) -> io::Result<()> {
        match self.pending.get(head..) {
            Some(tail) if !tail.is_empty() => {
                self.file.write_all_at(tail, self.committed + head as u64)
            }
            _ => Ok(()),
        }
    }

    /// After a failed write: the previous provisional end again, and nothing
    /// after it (rewriting bytes that were on disk needs no new space).
    fn restore(&mut self) {
        if self.committed == 0 {
            let _ = self.file.set_len(0);
        } else {
            let _ = self.file.write_all_at(&PROVISIONAL_END, self.committed);
            let _ = self
                .file
                .set_len(self.committed + PROVISIONAL_END.len() as u64);
        }
    }
}

impl Write for FlushFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.check()?;
        self.pending.extend_from_slice(buf);
        self.update_gauge();
        Ok(buf.len())
    }

    /// Writes what waits and a provisional end, in the two steps the module
    /// documentation gives.
    fn flush(&mut self) -> io::Result<()> {
        self.check()?;
        let data = self.pending.len();
        self.pending.extend_from_slice(&PROVISIONAL_END);
        let head = head_len(self.committed, self.pending.len());
        let written = self.write_tail(head).and_then(|()| {
            self.file
                .write_all_at(&self.pending[..head], self.committed)
        });
        self.pending.truncate(data);
        match written {
            Ok(()) => {
                self.committed += data as u64;
                self.pending.clear();
                self.update_gauge();
                Ok(())
            }
            Err(e) => {
                self.restore();
                self.failed = Some(e.raw_os_error().unwrap_or(libc::EIO));
                Err(e)
            }
        }
    }
}

impl Seek for FlushFile {
    /// Only reports the position: the file is written front to back.
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => self.stream_position(),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "a recording is written front to back",
            )),
        }
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.committed + self.pending.len() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flushed(file: &mut FlushFile, bytes: &[u8]) {
        file.write_all(bytes).unwrap();
        file.flush().unwrap();
    }

    /// The file's bytes as they would be after a kill between the two steps
    /// of a flush: the old data and its provisional end are unchanged, and the
    /// file still ends in a provisional end (for readers that seek to it).
    #[test]
    fn a_kill_between_the_two_steps_of_a_flush_leaves_the_last_flush_intact() {
        for first in [10usize, 4000, 4046, 4050, 4090, 4096, 5000, 8190] {
            for second in [1usize, 30, 100, 5000, 20_000] {
                let path = std::env::temp_dir().join(format!(
                    "pointwise-flushfile-{}-{first}-{second}",
                    std::process::id()
                ));
                let mut file = FlushFile::new(File::create(&path).unwrap(), 1024);
                let old: Vec<u8> = (0..first).map(|i| (i % 251) as u8).collect();
                flushed(&mut file, &old);
                let mut before = old.clone();
                before.extend_from_slice(&PROVISIONAL_END);
                assert_eq!(std::fs::read(&path).unwrap(), before);

                let new: Vec<u8> = (0..second).map(|i| (i % 241) as u8 + 7).collect();
                file.write_all(&new).unwrap();
                let data = file.pending.len();
                file.pending.extend_from_slice(&PROVISIONAL_END);
                let head = head_len(file.committed, file.pending.len());
                file.write_tail(head).unwrap();
                let on_disk = std::fs::read(&path).unwrap();
                assert_eq!(&on_disk[..before.len()], &before[..], "{first}+{second}");
                // Split flushes: the first step ends in a provisional end, and
                // the second covers the old end within one page unless that
                // end straddles a page boundary.
                let start = file.committed;
                let split = head < file.pending.len();
                let end = start + head as u64 - 1;
                let straddles = start / PAGE_BYTES != (start + 49) / PAGE_BYTES;
                if split {
                    assert!(on_disk.ends_with(&PROVISIONAL_END), "{first}+{second}");
                    assert!(head >= PROVISIONAL_END.len());
                    assert!(straddles || start / PAGE_BYTES == end / PAGE_BYTES);
                }
                // Every flush that spans more than two pages is split.
                assert!(split || end / PAGE_BYTES - start / PAGE_BYTES <= 1 || start == 0);

                file.pending.truncate(data);
                file.flush().unwrap();
                let mut after = old.clone();
                after.extend_from_slice(&new);
                after.extend_from_slice(&PROVISIONAL_END);
                assert_eq!(std::fs::read(&path).unwrap(), after, "{first}+{second}");
                std::fs::remove_file(&path).unwrap();
            }
        }
    }

    #[test]
    fn the_provisional_end_is_a_data_end_a_footer_and_the_magic() {
        let end = PROVISIONAL_END;
        assert_eq!(end[0], 0x0F);
        assert_eq!(u64::from_le_bytes(end[1..9].try_into().unwrap()), 4);
        assert_eq!(end[13], 0x02);
        assert_eq!(u64::from_le_bytes(end[14..22].try_into().unwrap()), 20);
        assert_eq!(&end[42..], mcap::MAGIC);
    }
}
