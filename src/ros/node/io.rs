//! The node's topics: DDS topics and QoS, published outputs, command inputs without
//! duplicates, and what goes into the bag.

use super::recorder::Recorder;
use super::system::now_ns;
use super::{ros_err, NodeError};
use crate::record::TopicId;
use crate::ros::msgs::{append_cdr, Interface};
use ros2_client::qos::{Durability, History, QosProfile as Qos, WhenFull};
use ros2_client::{Gid, MessageInfo, MessageTypeName, Name, Node, Publisher, Subscription};
use std::collections::HashMap;

pub(super) fn qos(depth: u32, transient_local: bool) -> Qos {
    Qos::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(if transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        })
        .history(History::KeepLast {
            depth: depth as usize,
        })
}

/// The DDS topic of a ROS topic name (absolute) for message type `M`.
pub(super) fn create_topic<M: Interface>(
    node: &Node,
    name: &str,
    depth: u32,
) -> Result<rustdds::Topic, NodeError> {
    node.create_topic(
        &Name::parse(name).map_err(ros_err)?,
        MessageTypeName::new(M::package(), M::type_name()),
        &qos(depth, false),
    )
    .map_err(ros_err)
}

/// A published topic, optionally recorded.
pub(super) struct Output<M: Interface> {
    pub publisher: Publisher<M>,
    pub recorded: Option<TopicId>,
    /// Set for a topic this participant also reads itself (see [`ReadHereToo`]).
    pub read_here_too: Option<ReadHereToo>,
}

impl<M: Interface> Output<M> {
    /// Whether anyone would receive a message sent now: a matched subscription (for a
    /// [`ReadHereToo`] topic, one of another participant).
    pub fn has_subscriber(&self, node: &Node) -> bool {
        let matched = self.publisher.get_subscription_count(node);
        match &self.read_here_too {
            None => matched > 0,
            Some(own) => own.has_other_reader(self.publisher.guid(), matched),
        }
    }
}

/// `/clock` is read on this participant too: ros2-client's spinner subscribes to it for its
/// own simulated time, and DDS matches that reader to our writer, so with nobody else
/// listening every message would still be serialised and sent through the loopback to
/// ourselves (at 100 messages per simulated second, about a fifth of the node's CPU time when
/// it runs as fast as it can). Such a topic counts as subscribed only when a reader of another
/// participant is on it: looked up in DDS discovery whenever the matched count changes (a
/// remote reader is in discovery before it can be matched).
pub(super) struct ReadHereToo {
    participant: rustdds::DomainParticipant,
    /// The topic's DDS name (`rt/...`).
    dds_name: String,
    /// The matched count when last looked at, and whether another participant read then.
    last: std::cell::Cell<(usize, bool)>,
}

impl ReadHereToo {
    /// For the topic of ROS name `topic` (absolute).
    pub fn new(participant: rustdds::DomainParticipant, topic: &str) -> Self {
        Self {
            participant,
            dds_name: format!("rt/{}", topic.trim_start_matches('/')),
            last: std::cell::Cell::new((0, false)),
        }
    }

    fn has_other_reader(&self, publisher: rustdds::GUID, matched: usize) -> bool {
        let (seen, other) = self.last.get();
        if seen == matched {
            return other;
        }
        // Discovery lists this participant's own readers as well: told apart by GUID prefix.
        let other = matched > 0
            && self.participant.discovered_readers().iter().any(|r| {
                r.subscription_topic_data.topic_name == self.dds_name
                    && r.reader_proxy.remote_reader_guid.prefix != publisher.prefix
            });
        self.last.set((matched, other));
        other
    }
}

/// A command topic: two readers and the last sequence number seen per writer.
pub(super) struct Input<M> {
    pub readers: [Subscription<M>; 2],
    pub recorded: Option<TopicId>,
    pub last_seen: HashMap<Gid, i64>,
}

impl<M: 'static + serde::de::DeserializeOwned> Input<M> {
    /// Takes every new sample of both readers, without duplicates; Err for an undecodable one.
    pub fn take_all(&mut self) -> Vec<Result<(M, MessageInfo), String>> {
        let mut out = Vec::new();
        for reader in &self.readers {
            loop {
                match reader.take() {
                    Ok(Some((m, info))) => {
                        let seen = self.last_seen.entry(info.publisher_gid()).or_insert(0);
                        if info.sequence_number() > *seen {
                            *seen = info.sequence_number();
                            out.push(Ok((m, info)));
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        // The rest waits for the next chunk (no spinning on a reader that fails).
                        out.push(Err(e.to_string()));
                        break;
                    }
                }
            }
        }
        out
    }
}

/// Hands a message to the recorder (a no-op when not recording or the topic is not
/// recorded); `encode` appends its CDR payload.
pub(super) fn record(
    bag: &mut Option<Recorder>,
    topic: Option<TopicId>,
    log_time: u64,
    publish_time: u64,
    encode: impl FnOnce(&mut Vec<u8>),
) {
    if let (Some(recorder), Some(topic)) = (bag.as_mut(), topic) {
        recorder.write(topic, log_time, publish_time, encode);
    }
}

/// Records a received input with its source timestamp as the publish time.
pub(super) fn record_input<M: serde::Serialize>(
    bag: &mut Option<Recorder>,
    topic: Option<TopicId>,
    msg: &M,
    info: &MessageInfo,
) {
    if topic.is_some() {
        let t = now_ns();
        let published = info
            .source_timestamp()
            .map(|s| s.to_nanos().max(0) as u64)
            .unwrap_or(t);
        record(bag, topic, t, published, |out| append_cdr(out, msg));
    }
}
