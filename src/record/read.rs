//! Reading a bag back: every `.mcap` file of a bag directory in order (memory-mapped), the
//! messages of each topic counted and, for the node's own types, decoded.

use super::RecordError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a bag holds, per topic.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TopicSummary {
    /// `package/msg/Type` (the schema name).
    pub type_name: String,
    pub messages: u64,
    /// Messages of a known type that did not decode.
    pub decode_errors: u64,
    /// First and last log time [ns since the epoch].
    pub first_log_time: u64,
    pub last_log_time: u64,
}

/// The `.mcap` files of a bag directory, ordered by their index (`<name>_<i>.mcap`).
pub fn bag_files(directory: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let io = |error| RecordError::Io {
        path: directory.display().to_string(),
        error,
    };
    let mut files: Vec<(u64, PathBuf)> = std::fs::read_dir(directory)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .map(|p| {
            let index = p
                .file_stem()
                .and_then(|s| s.to_str()?.rsplit('_').next()?.parse().ok())
                .unwrap_or(u64::MAX);
            (index, p)
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(RecordError::Io {
            path: directory.display().to_string(),
            error: std::io::Error::new(std::io::ErrorKind::NotFound, "no .mcap file in it"),
        });
    }
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

/// Calls `visit(topic, schema name, log time, payload)` for every message of the bag, in file
/// order; returns the per-topic summary.
pub fn read_bag(
    directory: &Path,
    mut visit: impl FnMut(&str, &str, u64, &[u8]) -> bool,
) -> Result<BTreeMap<String, TopicSummary>, RecordError> {
    let mut topics: BTreeMap<String, TopicSummary> = BTreeMap::new();
    for path in bag_files(directory)? {
        let file = std::fs::File::open(&path).map_err(|error| RecordError::Io {
            path: path.display().to_string(),
            error,
        })?;
        // SAFETY: the map lives no longer than the open file, and the recorder never shrinks a
        // file (only after a failed write, which ends its recording). A bag still being
        // written may show a half-written end: that reads as an error, not as data.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|error| RecordError::Io {
            path: path.display().to_string(),
            error,
        })?;
        for message in mcap::MessageStream::new(&map)? {
            let m = message?;
            let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            let t = topics.entry(m.channel.topic.clone()).or_default();
            if t.messages == 0 {
                t.type_name = schema.to_string();
                t.first_log_time = m.log_time;
            }
            t.messages += 1;
            t.last_log_time = t.last_log_time.max(m.log_time);
            if !visit(&m.channel.topic, schema, m.log_time, &m.data) {
                t.decode_errors += 1;
            }
        }
    }
    Ok(topics)
}
