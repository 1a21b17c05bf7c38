//! `metadata.yaml` of a rosbag2 bag (version 9) and the QoS profile YAML that rosbag2 stores
//! per topic (string enums; "infinite" durations as rosbag2 writes them).

use std::fmt::Write;

/// The QoS a topic was offered with (what `offered_qos_profiles` records).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QosProfile {
    pub depth: u32,
    pub reliable: bool,
    pub transient_local: bool,
}

impl QosProfile {
    pub fn reliable_volatile(depth: u32) -> Self {
        Self {
            depth,
            reliable: true,
            transient_local: false,
        }
    }
}

/// A recorded topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Full topic name, e.g. `/wheel_rail/signals`.
    pub name: String,
    /// `package/msg/Type`.
    pub type_name: String,
    pub qos: QosProfile,
}

/// One `.mcap` file of the bag.
#[derive(Debug, Clone, PartialEq)]
pub struct FileInfo {
    /// File name, relative to the bag directory.
    pub path: String,
    /// First and last log time [ns since the epoch].
    pub start: u64,
    pub end: u64,
    pub message_count: u64,
}

/// What `metadata.yaml` says.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    pub topics: Vec<(TopicInfo, u64)>,
    pub files: Vec<FileInfo>,
    pub ros_distro: String,
}

/// rosbag2's spelling of an infinite duration.
const INFINITE: &str = "{sec: 9223372036, nsec: 854775807}";

/// The YAML list of one offered QoS profile, each line prefixed by `indent`.
pub fn qos_yaml(q: &QosProfile, indent: &str) -> String {
    let reliability = if q.reliable {
        "reliable"
    } else {
        "best_effort"
    };
    let durability = if q.transient_local {
        "transient_local"
    } else {
        "volatile"
    };
    format!(
        "{indent}- history: keep_last\n\
         {indent}  depth: {}\n\
         {indent}  reliability: {reliability}\n\
         {indent}  durability: {durability}\n\
         {indent}  deadline: {INFINITE}\n\
         {indent}  lifespan: {INFINITE}\n\
         {indent}  liveliness: automatic\n\
         {indent}  liveliness_lease_duration: {INFINITE}\n\
         {indent}  avoid_ros_namespace_conventions: false\n",
        q.depth
    )
}

impl BagMetadata {
    pub fn message_count(&self) -> u64 {
        self.files.iter().map(|f| f.message_count).sum()
    }

    fn bounds(&self) -> (u64, u64) {
        let counted = || self.files.iter().filter(|f| f.message_count > 0);
        let start = counted().map(|f| f.start).min().unwrap_or(0);
        let end = counted().map(|f| f.end).max().unwrap_or(start);
        (start, end)
    }

    /// The `metadata.yaml` text (rosbag2 bag format version 9).
    pub fn to_yaml(&self) -> String {
        let (start, end) = self.bounds();
        let mut y = String::new();
        let w = &mut y;
        let _ = writeln!(w, "rosbag2_bagfile_information:");
        let _ = writeln!(w, "  version: 9");
        let _ = writeln!(w, "  storage_identifier: mcap");
        let _ = writeln!(w, "  duration:\n    nanoseconds: {}", end - start);
        let _ = writeln!(w, "  starting_time:\n    nanoseconds_since_epoch: {start}");
        let _ = writeln!(w, "  message_count: {}", self.message_count());
        let _ = writeln!(w, "  topics_with_message_count:");
        for (t, count) in &self.topics {
            let _ = writeln!(w, "    - topic_metadata:");
            let _ = writeln!(w, "        name: {}", t.name);
            let _ = writeln!(w, "        type: {}", t.type_name);
            let _ = writeln!(w, "        serialization_format: cdr");
            let _ = writeln!(w, "        offered_qos_profiles:");
            w.push_str(&qos_yaml(&t.qos, "          "));
            let _ = writeln!(w, "        type_description_hash: \"\"");
            let _ = writeln!(w, "      message_count: {count}");
        }
        let _ = writeln!(w, "  compression_format: \"\"");
        let _ = writeln!(w, "  compression_mode: \"\"");
        let _ = writeln!(w, "  relative_file_paths:");
        for f in &self.files {
            let _ = writeln!(w, "    - {}", f.path);
        }
        let _ = writeln!(w, "  files:");
        for f in &self.files {
            let _ = writeln!(w, "    - path: {}", f.path);
            let _ = writeln!(
                w,
                "      starting_time:\n        nanoseconds_since_epoch: {}",
                f.start
            );
            let _ = writeln!(
                w,
                "      duration:\n        nanoseconds: {}",
                f.end.saturating_sub(f.start)
            );
            let _ = writeln!(w, "      message_count: {}", f.message_count);
        }
        let _ = writeln!(w, "  custom_data: ~");
        let _ = writeln!(w, "  ros_distro: {}", self.ros_distro);
        y
    }
}
