//! The bag written in a thread of its own: the chunk loop hands over encoded messages in
//! batches, and the MCAP writing (zstd, the file) overlaps with building and publishing the
//! next ones. As fast as possible, recording was most of the chunk loop's time, so on two
//! cores it no longer waits for it.
//!
//! A batch goes to the thread once its first message has waited [`BATCH_AGE`] (looked at
//! after every publication and every time requests are served) or it holds [`BATCH_BYTES`]:
//! what a crash can lose is the open MCAP chunk, as before, plus the messages on their way
//! (at real time the last ~10 ms of them; as fast as possible at most the
//! [`BATCHES_IN_FLIGHT`] batches in the channel and the one being filled). The channel is
//! bounded: a recorder that falls behind slows the loop down instead of growing the memory.

use super::status_line::clear_line;
use crate::record::{BagMetadata, BagWriter, RecordError, TopicId};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Batches the channel holds before the loop waits for the recorder.
const BATCHES_IN_FLIGHT: usize = 8;

/// A batch is sent once it holds this many bytes.
const BATCH_BYTES: usize = 1 << 20;

/// ... or once its first message waited this long (wall clock).
const BATCH_AGE: Duration = Duration::from_millis(5);

/// Messages for the bag, their CDR payloads back to back in one buffer. Batches go back to
/// the loop once written and are filled again: no allocation per message, and none freed
/// in another thread than the one that made it (which, through the allocator's locks, made
/// the two threads wait on each other).
#[derive(Default)]
struct Batch {
    payloads: Vec<u8>,
    messages: Vec<Entry>,
}

/// One message of a batch; times in ns since the epoch.
struct Entry {
    topic: TopicId,
    log_time: u64,
    publish_time: u64,
    /// Its payload is `payloads[previous end .. end]`.
    end: usize,
}

impl Batch {
    fn clear(&mut self) {
        self.payloads.clear();
        self.messages.clear();
    }

    fn write_to(&self, writer: &mut BagWriter) -> Result<(), RecordError> {
        let mut start = 0;
        for m in &self.messages {
            let payload = &self.payloads[start..m.end];
            writer.write(m.topic, m.log_time, m.publish_time, payload)?;
            start = m.end;
        }
        Ok(())
    }
}

/// What the recorder thread tells the loop.
#[derive(Default)]
struct Shared {
    /// Bytes written to the bag so far.
    bytes: AtomicU64,
    /// A write failed: recording stopped (the bag holds everything up to its last commit).
    failed: AtomicBool,
    /// Wall-clock time spent writing batches [ns].
    busy_ns: AtomicU64,
}

/// The loop's handle on the recorder thread.
pub(super) struct Recorder {
    directory: PathBuf,
    batch: Batch,
    /// When the batch's first message came.
    batch_started: Instant,
    sender: Option<SyncSender<Batch>>,
    /// Written batches, back from the thread.
    spare: Receiver<Batch>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Option<Result<BagMetadata, RecordError>>>>,
}

impl Recorder {
    /// Moves `writer` (its topics declared) into a recorder thread.
    pub fn spawn(writer: BagWriter) -> std::io::Result<Self> {
        let directory = writer.directory().to_path_buf();
        let shared = Arc::new(Shared::default());
        let (sender, batches) = sync_channel::<Batch>(BATCHES_IN_FLIGHT);
        // Room for every batch there can be, so that handing one back never waits.
        let (give_back, spare) = sync_channel::<Batch>(BATCHES_IN_FLIGHT + 2);
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("wheelrail-recorder".into())
            .spawn(move || {
                let mut writer = Some(writer);
                // After a failure the batches are still taken (and dropped), so that the loop
                // never waits on a full channel.
                for mut batch in batches {
                    if let Some(w) = writer.as_mut() {
                        let started = Instant::now();
                        let written = batch.write_to(w);
                        thread_shared.bytes.store(w.bytes(), Ordering::Relaxed);
                        let busy = started.elapsed().as_nanos() as u64;
                        thread_shared.busy_ns.fetch_add(busy, Ordering::Relaxed);
                        if let Err(e) = written {
                            eprintln!(
                                "{}error: recording to {} failed ({e}); recording stops, the simulation goes on",
                                clear_line(),
                                w.directory().display()
                            );
                            thread_shared.failed.store(true, Ordering::SeqCst);
                            writer = None;
                        }
                    }
                    batch.clear();
                    let _ = give_back.try_send(batch);
                }
                writer.map(BagWriter::finish)
            })?;
        Ok(Self {
            directory,
            batch: Batch::default(),
            batch_started: Instant::now(),
            sender: Some(sender),
            spare,
            shared,
            thread: Some(thread),
        })
    }

    pub fn directory(&self) -> &Path {
        &self.directory
    }

    /// Bytes in the bag as of the recorder's last batch.
    pub fn bytes(&self) -> u64 {
        self.shared.bytes.load(Ordering::Relaxed)
    }

    /// Wall-clock time the recorder thread has spent writing so far [s].
    pub fn busy_seconds(&self) -> f64 {
        self.shared.busy_ns.load(Ordering::Relaxed) as f64 * 1e-9
    }

    /// A write to the bag failed and recording stopped.
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::SeqCst)
    }

    /// Queues one message for the bag: `encode` appends its CDR payload to the buffer it gets.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time: u64,
        publish_time: u64,
        encode: impl FnOnce(&mut Vec<u8>),
    ) {
        if self.batch.messages.is_empty() {
            self.batch_started = Instant::now();
        }
        encode(&mut self.batch.payloads);
        self.batch.messages.push(Entry {
            topic,
            log_time,
            publish_time,
            end: self.batch.payloads.len(),
        });
        if self.batch.payloads.len() >= BATCH_BYTES {
            self.send();
        }
    }

    /// Hands the queued messages to the recorder thread once the first of them has waited
    /// [`BATCH_AGE`]. As fast as possible a chunk's messages come every quarter millisecond:
    /// handed over each time, the recorder thread was woken (and an idle virtual CPU with it)
    /// thousands of times a second.
    pub fn send_due(&mut self) {
        if self.batch_started.elapsed() >= BATCH_AGE {
            self.send();
        }
    }

    /// Hands the queued messages to the recorder thread.
    fn send(&mut self) {
        if self.batch.messages.is_empty() {
            return;
        }
        let next = self.spare.try_recv().unwrap_or_default();
        let batch = std::mem::replace(&mut self.batch, next);
        if let Some(sender) = &self.sender {
            // The thread only ends once the sender is dropped.
            let _ = sender.send(batch);
        }
    }

    /// Writes what is queued, finishes the bag and returns its metadata; None when a write
    /// had failed (the bag then ends at its last commit).
    pub fn finish(mut self) -> Option<Result<BagMetadata, RecordError>> {
        self.send();
        self.sender = None;
        self.thread.take().and_then(|t| {
            t.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
    }
}

impl Drop for Recorder {
    /// Not finished (a panic unwinding): what is queued still goes to the thread, which
    /// writes it and finishes the bag before the process goes on.
    fn drop(&mut self) {
        if let Some(thread) = self.thread.take() {
            self.send();
            self.sender = None;
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{QosProfile, TopicInfo};

    /// Every message handed over is in the bag, in the order handed over.
    #[test]
    fn the_bag_holds_every_message_in_order() {
        let dir = std::env::temp_dir().join(format!("wheelrail_recorder_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // The node's bag options, as the embedded configuration has them.
        let options = crate::config::Config::paper_default()
            .node
            .record
            .bag_options();
        let mut writer = BagWriter::create(&dir, options).unwrap();
        let topic = writer.add_topic(
            TopicInfo {
                name: "/t".into(),
                type_name: "std_msgs/msg/Float64".into(),
                qos: QosProfile::reliable_volatile(10),
            },
            "float64 data".into(),
        );
        let mut recorder = Recorder::spawn(writer).unwrap();
        // 1.5 MB in all: batches go out on their size, on their age and at the finish.
        let n = 3000u64;
        // 512 bytes a message, each its own (the bag does not look inside payloads).
        let payload = |i: u64| (i as u32).to_le_bytes().repeat(128);
        for i in 0..n {
            recorder.write(topic, 1_000_000 + i, 1_000_000 + i, |out| {
                out.extend(payload(i))
            });
            if i % 1000 == 999 {
                // Old enough: this batch goes out on its age.
                std::thread::sleep(BATCH_AGE);
                recorder.send_due();
            }
        }
        let metadata = recorder.finish().expect("no write failed").unwrap();
        assert_eq!(metadata.topics[0].1, n);
        let file = std::fs::read(dir.join(&metadata.files[0].path)).unwrap();
        let messages: Vec<(u64, Vec<u8>)> = mcap::MessageStream::new(&file)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.log_time, m.data.into_owned())
            })
            .collect();
        let expected: Vec<(u64, Vec<u8>)> = (0..n).map(|i| (1_000_000 + i, payload(i))).collect();
        assert!(
            messages == expected,
            "messages differ from what was handed over"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
