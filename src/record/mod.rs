//! Recording to MCAP in the layout rosbag2 writes: a bag directory with `metadata.yaml` and
//! `<name>_<i>.mcap` files (profile `ros2`, `ros2msg` schemas, `cdr` messages, channel metadata
//! `offered_qos_profiles`, zstd chunks, a `rosbag2` metadata record with the bag's metadata).
//!
//! Written incrementally: every commit (when a chunk reaches `chunk_size`, at the latest each
//! `flush_interval` of log time) closes the open MCAP chunk, leaves the file valid (see committed_file.rs) and rewrites
//! `metadata.yaml` with the committed counts, so a crash loses at most the open chunk. Optional
//! split by size or by duration. Knows nothing of ROS beyond the byte layout.

mod committed_file;
mod metadata;
pub mod read;

use committed_file::CommittedFile;
pub use metadata::{BagMetadata, FileInfo, QosProfile, TopicInfo};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("bag directory {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("bag directory {0} already exists and is not empty: choose another name")]
    Exists(String),
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// How a bag is written.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    /// Uncompressed MCAP chunk size [bytes] at which a chunk is closed.
    pub chunk_size: u64,
    /// zstd level: 1 ..= 19, or negative for zstd's fast levels (no entropy coding of the
    /// literals); 0: chunks uncompressed.
    pub compression_level: i32,
    /// zstd worker threads (0: compress in the writing thread).
    pub compression_threads: u32,
    /// Commit at least this often [s of log time].
    pub flush_interval: f64,
    /// Start a new file when the current one reaches this size [bytes] (0 = never).
    pub split_size: u64,
    /// Start a new file after this much log time [s] (0 = never).
    pub split_duration: f64,
    /// ROS distribution named in the metadata.
    pub ros_distro: String,
    /// fsync the file and `metadata.yaml` at every commit (durable against a power cut).
    pub fsync: bool,
}

/// Index of a topic of the bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

struct Topic {
    info: TopicInfo,
    schema_text: String,
    /// Messages committed to finished files and to the current file.
    committed: u64,
    pending: u64,
    sequence: u32,
}

struct OpenFile {
    writer: mcap::Writer<CommittedFile>,
    file: CommittedFile,
    channels: Vec<u16>,
    info: FileInfo,
    pending_messages: u64,
    pending_end: u64,
    opened_at: u64,
}

/// A rosbag2-layout MCAP bag being written.
pub struct BagWriter {
    directory: PathBuf,
    name: String,
    options: BagOptions,
    topics: Vec<Topic>,
    files: Vec<FileInfo>,
    current: Option<OpenFile>,
    last_commit: u64,
    finished_bytes: u64,
}

impl BagWriter {
    /// Creates the bag directory (it must not exist, or be empty).
    pub fn create(directory: &Path, options: BagOptions) -> Result<Self, RecordError> {
        let io = |error| RecordError::Io {
            path: directory.display().to_string(),
            error,
        };
        if directory.exists() && std::fs::read_dir(directory).map_err(io)?.next().is_some() {
            return Err(RecordError::Exists(directory.display().to_string()));
        }
        std::fs::create_dir_all(directory).map_err(io)?;
        let name = directory
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        Ok(Self {
            directory: directory.to_path_buf(),
            name,
            options,
            topics: Vec::new(),
            files: Vec::new(),
            current: None,
            last_commit: 0,
            finished_bytes: 0,
        })
    }

    pub fn directory(&self) -> &Path {
        &self.directory
    }

    /// Declares a topic; `schema_text` is its `ros2msg` definition with dependencies.
    pub fn add_topic(&mut self, info: TopicInfo, schema_text: String) -> TopicId {
        self.topics.push(Topic {
            info,
            schema_text,
            committed: 0,
            pending: 0,
            sequence: 0,
        });
        TopicId(self.topics.len() - 1)
    }

    /// Records one CDR payload (with its encapsulation header); times in ns since the epoch.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time: u64,
        publish_time: u64,
        payload: &[u8],
    ) -> Result<(), RecordError> {
        if self.should_split(log_time) {
            self.close_file()?;
        }
        if self.current.is_none() {
            self.open_file(log_time)?;
        }
        let t = &mut self.topics[topic.0];
        let file = self.current.as_mut().expect("opened above");
        file.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: file.channels[topic.0],
                sequence: t.sequence,
                log_time,
                publish_time,
            },
            payload,
        )?;
        t.sequence = t.sequence.wrapping_add(1);
        // The MCAP writer hands over whole chunks only, and closes a full chunk before it
        // writes the next message: something pending now is a closed chunk holding everything
        // before this message. Committing it at once keeps the memory to one chunk.
        if file.file.pending() > 0 {
            self.commit_handed_over()?;
        }
        let t = &mut self.topics[topic.0];
        let file = self.current.as_mut().expect("opened above");
        t.pending += 1;
        file.pending_messages += 1;
        file.pending_end = file.pending_end.max(log_time);
        file.info.start = file.info.start.min(log_time);
        if log_time.saturating_sub(self.last_commit) as f64 >= self.options.flush_interval * 1e9 {
            self.commit()?;
        }
        Ok(())
    }

    /// Closes the open chunk, makes the file valid up to here and rewrites `metadata.yaml`.
    pub fn commit(&mut self) -> Result<(), RecordError> {
        if let Some(file) = &mut self.current {
            file.writer.flush()?;
        }
        self.commit_handed_over()
    }

    /// Commits what the MCAP writer has handed over (whole records) and counts the messages
    /// written so far as committed.
    ///
    /// The MCAP file and `metadata.yaml` cannot change in one step, so the metadata of the
    /// state after this commit is written aside first and only renamed into place once the
    /// MCAP block is on its way: a kill in between finds `metadata.yaml` one commit behind
    /// the file (never ahead of it), and the window is a single rename.
    fn commit_handed_over(&mut self) -> Result<(), RecordError> {
        let staged = self.stage_metadata(&self.metadata_with(true))?;
        if let Some(file) = &mut self.current {
            if let Err(error) = file.file.commit(false) {
                let _ = std::fs::remove_file(&staged);
                return Err(RecordError::Io {
                    path: self.directory.display().to_string(),
                    error,
                });
            }
            file.info.message_count += file.pending_messages;
            file.info.end = file.info.end.max(file.pending_end);
            file.pending_messages = 0;
            self.last_commit = file.info.end;
            for t in &mut self.topics {
                t.committed += t.pending;
                t.pending = 0;
            }
        }
        self.publish_metadata(&staged)
    }

    /// Bytes written so far (all files).
    pub fn bytes(&self) -> u64 {
        self.finished_bytes + self.current.as_ref().map_or(0, |f| f.file.len())
    }

    /// Finishes the open file (summary, indexes) and writes the final `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagMetadata, RecordError> {
        self.close_file()?;
        self.write_metadata()?;
        Ok(self.metadata())
    }

    /// The bag's metadata as committed so far.
    pub fn metadata(&self) -> BagMetadata {
        self.metadata_with(false)
    }

    /// The bag's metadata as committed so far, or (`with_pending`) as it will be once what
    /// is pending is committed.
    fn metadata_with(&self, with_pending: bool) -> BagMetadata {
        let mut files = self.files.clone();
        if let Some(f) = &self.current {
            let mut info = f.info.clone();
            if with_pending {
                info.message_count += f.pending_messages;
                info.end = info.end.max(f.pending_end);
            }
            files.push(info);
        }
        BagMetadata {
            topics: self
                .topics
                .iter()
                .map(|t| {
                    let pending = if with_pending { t.pending } else { 0 };
                    (t.info.clone(), t.committed + pending)
                })
                .collect(),
            files,
            ros_distro: self.options.ros_distro.clone(),
        }
    }

    fn should_split(&self, log_time: u64) -> bool {
        let Some(f) = &self.current else {
            return false;
        };
        let by_size = self.options.split_size > 0 && f.file.len() >= self.options.split_size;
        let by_time = self.options.split_duration > 0.0
            && log_time.saturating_sub(f.opened_at) as f64 >= self.options.split_duration * 1e9;
        by_size || by_time
    }

    fn open_file(&mut self, log_time: u64) -> Result<(), RecordError> {
        let file_name = format!("{}_{}.mcap", self.name, self.files.len());
        let path = self.directory.join(&file_name);
        let file =
            CommittedFile::create(&path, self.options.fsync).map_err(|error| RecordError::Io {
                path: path.display().to_string(),
                error,
            })?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("wheelrail ", env!("CARGO_PKG_VERSION")))
            .compression((self.options.compression_level != 0).then_some(mcap::Compression::Zstd))
            .compression_level(mcap_zstd_level(self.options.compression_level))
            .compression_threads(self.options.compression_threads)
            .chunk_size(Some(self.options.chunk_size))
            .disable_seeking(true)
            .create(file.clone())?;
        let mut channels = Vec::with_capacity(self.topics.len());
        for t in &self.topics {
            let schema =
                writer.add_schema(&t.info.type_name, "ros2msg", t.schema_text.as_bytes())?;
            let mut meta = BTreeMap::new();
            meta.insert(
                "offered_qos_profiles".to_string(),
                metadata::qos_yaml(&t.info.qos),
            );
            channels.push(writer.add_channel(schema, &t.info.name, "cdr", &meta)?);
        }
        self.current = Some(OpenFile {
            writer,
            file,
            channels,
            info: FileInfo {
                path: file_name,
                start: log_time,
                end: log_time,
                message_count: 0,
            },
            pending_messages: 0,
            pending_end: log_time,
            opened_at: log_time,
        });
        Ok(())
    }

    fn close_file(&mut self) -> Result<(), RecordError> {
        self.commit()?;
        let Some(mut f) = self.current.take() else {
            return Ok(());
        };
        let mut bag = self.metadata();
        bag.files.push(f.info.clone());
        let mut meta = BTreeMap::new();
        meta.insert("serialized_metadata".to_string(), bag.to_yaml());
        f.writer.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: meta,
        })?;
        f.writer.finish()?;
        let size = f.file.commit(true).map_err(|error| RecordError::Io {
            path: self.directory.display().to_string(),
            error,
        })?;
        self.finished_bytes += size;
        self.files.push(f.info);
        Ok(())
    }

    fn write_metadata(&self) -> Result<(), RecordError> {
        let staged = self.stage_metadata(&self.metadata())?;
        self.publish_metadata(&staged)
    }

    /// Writes `metadata` beside `metadata.yaml` (a failed write leaves the previous one).
    fn stage_metadata(&self, metadata: &BagMetadata) -> Result<PathBuf, RecordError> {
        let tmp = self.directory.join(".metadata.yaml.tmp");
        let fsync = self.options.fsync;
        let write = || -> std::io::Result<()> {
            let mut f = std::fs::File::create(&tmp)?;
            std::io::Write::write_all(&mut f, metadata.to_yaml().as_bytes())?;
            if fsync {
                f.sync_data()?;
            }
            Ok(())
        };
        write().map_err(|error| {
            let _ = std::fs::remove_file(&tmp);
            self.metadata_error(error)
        })?;
        Ok(tmp)
    }

    /// Renames the staged metadata into place.
    fn publish_metadata(&self, staged: &Path) -> Result<(), RecordError> {
        std::fs::rename(staged, self.directory.join("metadata.yaml")).map_err(|error| {
            let _ = std::fs::remove_file(staged);
            self.metadata_error(error)
        })
    }

    fn metadata_error(&self, error: std::io::Error) -> RecordError {
        RecordError::Io {
            path: self.directory.join("metadata.yaml").display().to_string(),
            error,
        }
    }
}

/// The zstd level as the `mcap` crate takes it: a u32 that it hands to zstd as `level as
/// i32` (mcap 0.26, `ChunkWriter::zstd_encoder`), so a negative level goes through as its
/// two's complement. Unit test `negative_zstd_levels_reach_zstd` checks that it arrives as a
/// fast level (a larger chunk than level 1's), not as a large positive one.
fn mcap_zstd_level(level: i32) -> u32 {
    level as u32
}

impl Drop for BagWriter {
    /// A bag dropped without [`BagWriter::finish`] (an error path) is still finished.
    fn drop(&mut self) {
        if self.current.is_some() {
            let _ = self.close_file();
            let _ = self.write_metadata();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> BagOptions {
        BagOptions {
            chunk_size: 1 << 20,
            compression_level: 3,
            compression_threads: 0,
            flush_interval: 1.0,
            split_size: 0,
            split_duration: 0.0,
            ros_distro: "jazzy".into(),
            fsync: false,
        }
    }

    fn topic(name: &str) -> TopicInfo {
        TopicInfo {
            name: name.into(),
            type_name: "std_msgs/msg/Float64".into(),
            qos: QosProfile::reliable_volatile(10),
        }
    }

    fn read_all(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
        let bytes = std::fs::read(path).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.to_vec())
            })
            .collect()
    }

    /// A negative zstd level reaches zstd as a fast level: the same messages make a file
    /// larger than level 1's and smaller than an uncompressed one, and read back unchanged.
    /// (Were it read as a large positive level, zstd would take its strongest level, 19 or 22,
    /// and the file would come out smaller than level 1's, at many times the cost.)
    #[test]
    fn negative_zstd_levels_reach_zstd() {
        let size = |level: i32| {
            let dir = std::env::temp_dir().join(format!(
                "wheelrail_zstd_level_{level}_{}",
                std::process::id()
            ));
            let _ = std::fs::remove_dir_all(&dir);
            let mut bag = BagWriter::create(
                &dir,
                BagOptions {
                    compression_level: level,
                    ..options()
                },
            )
            .unwrap();
            let t = bag.add_topic(topic("/x"), "float64 data\n".into());
            // Slowly varying f64 samples with a repeated header, like the node's signals.
            let mut written = Vec::new();
            for i in 0..20_000u64 {
                let mut payload = vec![0u8, 1, 0, 0];
                payload.extend_from_slice(&(1e-4 * (i as f64 * 0.01).sin()).to_le_bytes());
                bag.write(t, 1_000 + i, 1_000 + i, &payload).unwrap();
                written.push(payload);
            }
            bag.finish().unwrap();
            let file = dir.join(format!(
                "{}_0.mcap",
                dir.file_name().unwrap().to_string_lossy()
            ));
            let read: Vec<Vec<u8>> = read_all(&file).into_iter().map(|m| m.2).collect();
            assert_eq!(read, written, "level {level}: the messages read back");
            let bytes = std::fs::metadata(&file).unwrap().len();
            std::fs::remove_dir_all(&dir).unwrap();
            bytes
        };
        let (fast, one, none) = (size(-3), size(1), size(0));
        assert!(
            one < fast && fast < none,
            "level 1 {one}, -3 {fast}, uncompressed {none} bytes"
        );
    }

    #[test]
    fn file_is_valid_after_each_commit_and_after_finish() {
        // Also with fsync at each commit, and a name that needs quoting in YAML.
        for (fsync, name) in [(false, "plain"), (true, "run #1: test")] {
            valid_after_each_commit(fsync, name);
        }
    }

    fn valid_after_each_commit(fsync: bool, name: &str) {
        let parent = std::env::temp_dir().join(format!("wheelrail-bag-{}", std::process::id()));
        let dir = parent.join(name);
        let _ = std::fs::remove_dir_all(&dir);
        let mut bag = BagWriter::create(&dir, BagOptions { fsync, ..options() }).unwrap();
        let a = bag.add_topic(
            topic("/a"),
            crate::ros::msgs::schema_text("std_msgs/Float64"),
        );
        for i in 0..10u64 {
            bag.write(a, 1_000_000_000 + i, 0, &[0, 1, 0, 0, i as u8])
                .unwrap();
        }
        bag.commit().unwrap();
        for i in 10..15u64 {
            bag.write(a, 1_000_000_000 + i, 0, &[0, 1, 0, 0, i as u8])
                .unwrap();
        }
        // Committed part: readable, the uncommitted 5 messages are not in the file yet.
        let file = dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        ));
        let committed = read_all(&file);
        assert_eq!(committed.len(), 10);
        assert!(std::fs::read_to_string(dir.join("metadata.yaml"))
            .unwrap()
            .contains("message_count: 10"));
        let yaml: serde_yaml_ng::Value =
            serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap())
                .unwrap();
        assert_eq!(
            yaml["rosbag2_bagfile_information"]["files"][0]["path"].as_str(),
            Some(format!("{name}_0.mcap").as_str())
        );
        let meta = bag.finish().unwrap();
        let all = read_all(&file);
        assert_eq!(all.len(), 15);
        assert_eq!(all[14].2, [0, 1, 0, 0, 14]);
        assert_eq!(meta.files[0].message_count, 15);
        // A finished file has a summary: the indexed reader sees the counts.
        let bytes = std::fs::read(&file).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 15);
        std::fs::remove_dir_all(&parent).unwrap();
    }

    #[test]
    fn split_by_size_keeps_every_message() {
        let dir = std::env::temp_dir().join(format!("wheelrail-split-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut o = options();
        o.split_size = 20_000;
        o.chunk_size = 4_000;
        o.flush_interval = 1e-6;
        let mut bag = BagWriter::create(&dir, o).unwrap();
        let a = bag.add_topic(
            topic("/a"),
            crate::ros::msgs::schema_text("std_msgs/Float64"),
        );
        // Incompressible payloads, so that the files grow.
        let mut state = 12345u64;
        for i in 0..100u64 {
            bag.write(a, 1_000_000_000 + i * 1000, 0, &noise(&mut state, 1000))
                .unwrap();
        }
        let meta = bag.finish().unwrap();
        assert!(meta.files.len() >= 3, "{} files", meta.files.len());
        let total: usize = meta
            .files
            .iter()
            .map(|f| read_all(&dir.join(&f.path)).len())
            .sum();
        assert_eq!(total, 100);
        assert_eq!(meta.files.iter().map(|f| f.message_count).sum::<u64>(), 100);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Incompressible payloads (a linear congruential sequence).
    fn noise(state: &mut u64, n: usize) -> Vec<u8> {
        (0..n)
            .map(|_| {
                *state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (*state >> 56) as u8
            })
            .collect()
    }

    #[test]
    fn each_closed_chunk_is_committed_at_once() {
        // With no flush interval in sight, a full chunk alone makes a commit: the pending
        // memory stays one chunk, and the file already holds the chunk's messages.
        let dir = std::env::temp_dir().join(format!("wheelrail-chunks-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut o = options();
        o.chunk_size = 4_000;
        o.flush_interval = 1e6;
        let mut bag = BagWriter::create(&dir, o).unwrap();
        let a = bag.add_topic(
            topic("/a"),
            crate::ros::msgs::schema_text("std_msgs/Float64"),
        );
        let mut state = 1;
        for i in 0..20u64 {
            bag.write(a, 1_000_000_000 + i, 0, &noise(&mut state, 1000))
                .unwrap();
        }
        let file = dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        ));
        let committed = read_all(&file).len();
        // 1000-byte messages in 4000-byte chunks: a chunk closes every 5 messages.
        assert!(
            (15..20).contains(&committed),
            "{committed} messages committed"
        );
        let meta = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(
            meta.contains(&format!("message_count: {committed}")),
            "{meta}"
        );
        assert_eq!(bag.finish().unwrap().message_count(), 20);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn split_by_duration_starts_a_file_per_interval() {
        let dir = std::env::temp_dir().join(format!("wheelrail-split-t-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut o = options();
        o.split_duration = 1.0;
        let mut bag = BagWriter::create(&dir, o).unwrap();
        let a = bag.add_topic(
            topic("/a"),
            crate::ros::msgs::schema_text("std_msgs/Float64"),
        );
        // 3.5 s of log time, a message every 0.1 s: files [0, 1), [1, 2), [2, 3), [3, 3.5].
        for i in 0..36u64 {
            bag.write(
                a,
                5_000_000_000 + i * 100_000_000,
                0,
                &[0, 1, 0, 0, i as u8],
            )
            .unwrap();
        }
        let meta = bag.finish().unwrap();
        let counts: Vec<u64> = meta.files.iter().map(|f| f.message_count).collect();
        assert_eq!(counts, [10, 10, 10, 6]);
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(
            yaml.contains("message_count: 36") && yaml.contains("_3.mcap"),
            "{yaml}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn refuses_a_non_empty_directory() {
        let dir = std::env::temp_dir().join(format!("wheelrail-exists-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("x"), "keep me").unwrap();
        let err = BagWriter::create(&dir, options()).err().unwrap();
        assert!(err.to_string().contains("already exists"), "{err}");
        assert_eq!(std::fs::read_to_string(dir.join("x")).unwrap(), "keep me");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
