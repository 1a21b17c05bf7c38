//! An MCAP file that is valid after every commit: what the MCAP writer produced since the last
//! commit is appended, followed by a provisional Data End and Footer (summary offset 0, which
//! readers treat as "no summary: scan the data section"); the next commit overwrites the
//! provisional end. A process killed between commits leaves a readable file holding everything
//! up to the last commit.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Arc, Mutex};

/// MCAP magic bytes.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Data End record (opcode 0x0F, data section CRC 0 = not computed) + Footer record
/// (opcode 0x02, summary start 0, summary offset start 0, summary CRC 0) + magic.
fn provisional_end() -> Vec<u8> {
    let mut end = Vec::with_capacity(13 + 29 + 8);
    end.push(0x0F);
    end.extend(4u64.to_le_bytes());
    end.extend(0u32.to_le_bytes());
    end.push(0x02);
    end.extend(20u64.to_le_bytes());
    end.extend([0u8; 20]);
    end.extend(MAGIC);
    end
}

#[derive(Debug)]
struct Inner {
    file: File,
    /// Bytes of the file that belong to the MCAP stream (the provisional end excluded).
    committed: u64,
    pending: Vec<u8>,
    /// A commit failed: the file holds the last good commit and takes no more.
    failed: bool,
    /// Each commit waits until the data is on the device (`fsync`).
    sync: bool,
}

/// The shared file: one handle is the MCAP writer's output, another commits.
#[derive(Debug, Clone)]
pub struct CommittedFile(Arc<Mutex<Inner>>);

impl CommittedFile {
    /// With `sync`, every commit is on the device when it returns (fsync), not only in the
    /// page cache: what a power cut cannot take away, at the cost of a disk flush per commit.
    pub fn create(path: &Path, sync: bool) -> io::Result<Self> {
        let file = File::create(path)?;
        Ok(Self(Arc::new(Mutex::new(Inner {
            file,
            committed: 0,
            pending: Vec::new(),
            failed: false,
            sync,
        }))))
    }

    fn inner(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Writes what is pending and, unless `last`, a provisional end. Returns the file size.
    pub fn commit(&self, last: bool) -> io::Result<u64> {
        let mut inner = self.inner();
        if inner.failed {
            return Err(io::Error::other(
                "an earlier commit failed: the file is closed",
            ));
        }
        let mut block = std::mem::take(&mut inner.pending);
        let stream_len = inner.committed + block.len() as u64;
        if !last {
            block.extend(provisional_end());
        }
        let at = inner.committed;
        let file = &mut inner.file;
        // One write of the whole block: the old provisional end is replaced in a single step
        // (the block is always longer than the end it overwrites, so the file only grows).
        let written = file
            .seek(SeekFrom::Start(at))
            .and_then(|_| file.write_all(&block))
            .and_then(|()| file.flush());
        let sync = inner.sync;
        let file = &mut inner.file;
        let written = written.and_then(|()| if sync { file.sync_data() } else { Ok(()) });
        if let Err(e) = written {
            // Disk full or similar: cut the partial block off and write the end of the last
            // commit back where it was (those bytes are allocated already, so this needs no new
            // space); later commits are refused, so the file stays as the last commit left it.
            let end = provisional_end();
            let _ = file.set_len(at + end.len() as u64);
            let _ = file
                .seek(SeekFrom::Start(at))
                .and_then(|_| file.write_all(&end));
            inner.failed = true;
            return Err(e);
        }
        inner.committed = stream_len;
        let size = at + block.len() as u64;
        // The buffer goes back for the next commit's bytes: growing a fresh one every commit
        // cost a copy per doubling and page faults on new memory.
        block.clear();
        inner.pending = block;
        Ok(size)
    }

    /// Bytes of MCAP stream so far (committed or not).
    pub fn len(&self) -> u64 {
        let inner = self.inner();
        inner.committed + inner.pending.len() as u64
    }

    /// Bytes written by the MCAP writer since the last commit.
    pub fn pending(&self) -> usize {
        self.inner().pending.len()
    }
}

impl Write for CommittedFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner().pending.extend_from_slice(buf);
        Ok(buf.len())
    }

    /// Commits are explicit ([`CommittedFile::commit`]).
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for CommittedFile {
    /// Only position queries: the MCAP writer is run with seeking disabled.
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let len = self.len();
        match pos {
            SeekFrom::Current(0) | SeekFrom::End(0) => Ok(len),
            SeekFrom::Start(p) if p == len => Ok(len),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "append-only MCAP output cannot seek",
            )),
        }
    }
}
