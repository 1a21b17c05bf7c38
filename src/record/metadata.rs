//! `metadata.yaml` of a rosbag2 bag (version 9) and the QoS profile YAML that rosbag2 stores
//! per topic (string enums; "infinite" durations as rosbag2 writes them).

use serde::Serialize;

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
const INFINITE: RosDuration = RosDuration {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

#[derive(Serialize)]
struct RosDuration {
    sec: i64,
    nsec: i64,
}

/// One offered QoS profile as rosbag2 stores it (string enums).
#[derive(Serialize)]
struct QosYaml {
    history: &'static str,
    depth: u32,
    reliability: &'static str,
    durability: &'static str,
    deadline: RosDuration,
    lifespan: RosDuration,
    liveliness: &'static str,
    liveliness_lease_duration: RosDuration,
    avoid_ros_namespace_conventions: bool,
}

impl From<&QosProfile> for QosYaml {
    fn from(q: &QosProfile) -> Self {
        QosYaml {
            history: "keep_last",
            depth: q.depth,
            reliability: if q.reliable {
                "reliable"
            } else {
                "best_effort"
            },
            durability: if q.transient_local {
                "transient_local"
            } else {
                "volatile"
            },
            deadline: INFINITE,
            lifespan: INFINITE,
            liveliness: "automatic",
            liveliness_lease_duration: INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }
}

fn to_yaml<T: Serialize>(value: &T) -> String {
    serde_yaml_ng::to_string(value).expect("plain structs always serialize to YAML")
}

/// The YAML list of one offered QoS profile (what a channel's `offered_qos_profiles` holds).
pub fn qos_yaml(q: &QosProfile) -> String {
    to_yaml(&[QosYaml::from(q)])
}

#[derive(Serialize)]
struct Nanoseconds {
    nanoseconds: u64,
}

#[derive(Serialize)]
struct SinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Serialize)]
struct TopicMetadata<'a> {
    name: &'a str,
    r#type: &'a str,
    serialization_format: &'static str,
    offered_qos_profiles: Vec<QosYaml>,
    type_description_hash: &'static str,
}

#[derive(Serialize)]
struct TopicWithCount<'a> {
    topic_metadata: TopicMetadata<'a>,
    message_count: u64,
}

#[derive(Serialize)]
struct FileYaml<'a> {
    path: &'a str,
    starting_time: SinceEpoch,
    duration: Nanoseconds,
    message_count: u64,
}

#[derive(Serialize)]
struct Information<'a> {
    version: u32,
    storage_identifier: &'static str,
    duration: Nanoseconds,
    starting_time: SinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicWithCount<'a>>,
    compression_format: &'static str,
    compression_mode: &'static str,
    relative_file_paths: Vec<&'a str>,
    files: Vec<FileYaml<'a>>,
    custom_data: Option<()>,
    ros_distro: &'a str,
}

#[derive(Serialize)]
struct MetadataFile<'a> {
    rosbag2_bagfile_information: Information<'a>,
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

    /// The `metadata.yaml` text (rosbag2 bag format version 9), written by a YAML serializer
    /// so that any topic or bag name stays valid YAML (`run #1: test` is quoted).
    pub fn to_yaml(&self) -> String {
        let (start, end) = self.bounds();
        to_yaml(&MetadataFile {
            rosbag2_bagfile_information: Information {
                version: 9,
                storage_identifier: "mcap",
                duration: Nanoseconds {
                    nanoseconds: end - start,
                },
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: start,
                },
                message_count: self.message_count(),
                topics_with_message_count: self
                    .topics
                    .iter()
                    .map(|(t, count)| TopicWithCount {
                        topic_metadata: TopicMetadata {
                            name: &t.name,
                            r#type: &t.type_name,
                            serialization_format: "cdr",
                            offered_qos_profiles: vec![QosYaml::from(&t.qos)],
                            type_description_hash: "",
                        },
                        message_count: *count,
                    })
                    .collect(),
                compression_format: "",
                compression_mode: "",
                relative_file_paths: self.files.iter().map(|f| f.path.as_str()).collect(),
                files: self
                    .files
                    .iter()
                    .map(|f| FileYaml {
                        path: &f.path,
                        starting_time: SinceEpoch {
                            nanoseconds_since_epoch: f.start,
                        },
                        duration: Nanoseconds {
                            nanoseconds: f.end.saturating_sub(f.start),
                        },
                        message_count: f.message_count,
                    })
                    .collect(),
                custom_data: None,
                ros_distro: &self.ros_distro,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn awkward_names_stay_valid_yaml() {
        let name = "run #1: test";
        let meta = BagMetadata {
            topics: vec![(
                TopicInfo {
                    name: "/a: b #c".into(),
                    type_name: "std_msgs/msg/Float64".into(),
                    qos: QosProfile::reliable_volatile(10),
                },
                3,
            )],
            files: vec![FileInfo {
                path: format!("{name}_0.mcap"),
                start: 5,
                end: 9,
                message_count: 3,
            }],
            ros_distro: "jazzy".into(),
        };
        let back: serde_yaml_ng::Value = serde_yaml_ng::from_str(&meta.to_yaml()).unwrap();
        let info = &back["rosbag2_bagfile_information"];
        assert_eq!(
            info["relative_file_paths"][0].as_str(),
            Some("run #1: test_0.mcap")
        );
        assert_eq!(
            info["files"][0]["path"].as_str(),
            Some("run #1: test_0.mcap")
        );
        let topic = &info["topics_with_message_count"][0];
        assert_eq!(topic["topic_metadata"]["name"].as_str(), Some("/a: b #c"));
        assert_eq!(topic["message_count"].as_u64(), Some(3));
        assert_eq!(info["duration"]["nanoseconds"].as_u64(), Some(4));
        let qos = &topic["topic_metadata"]["offered_qos_profiles"][0];
        assert_eq!(qos["reliability"].as_str(), Some("reliable"));
        assert_eq!(qos["deadline"]["sec"].as_i64(), Some(9_223_372_036));
        assert!(info["custom_data"].is_null());
    }
}
