//! ROS 2 topics live, over DDS (RustDDS, pure Rust: no ROS installation): ROS 2's naming (topic
//! `/robot_0/map` is DDS topic `rt/robot_0/map` of type `nav_msgs::msg::dds_::OccupancyGrid_`)
//! and QoS profiles, and typed readers and writers whose messages travel in the same CDR codec
//! as the bags' ([`super::msgs`]), so the wire and the bags cannot disagree on a layout.
//!
//! Samples reach a reader as raw CDR and are decoded here, not inside RustDDS: a malformed
//! message from somebody else's robot is then an error this program names and drops, never a
//! sample lost without a word.

use super::bag_writer::Qos;
use super::cdr::CdrError;
use super::graph::{self, NodeName};
use super::msgs::RosMessage;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DomainParticipant, QosPolicies, QosPolicyBuilder, RTPSEntity, RepresentationIdentifier,
    TopicKind,
};
use std::marker::PhantomData;

/// Why the wire failed (creating a participant, a topic, a reader or a writer, or a write).
#[derive(Debug, thiserror::Error)]
#[error("DDS: {0}")]
pub struct WireError(String);

impl From<WireError> for crate::Error {
    fn from(e: WireError) -> Self {
        crate::Error::Middleware(e.to_string())
    }
}

fn wire_error(what: &str, e: impl std::fmt::Display) -> WireError {
    WireError(format!("{what}: {e}"))
}

/// The DDS topic of a ROS 2 topic name (`/robot_0/map` → `rt/robot_0/map`).
pub fn dds_topic(ros_name: &str) -> String {
    format!("rt/{}", ros_name.trim_start_matches('/'))
}

/// The ROS 2 topic of a DDS topic, if it is one (`rt/robot_0/map` → `/robot_0/map`).
pub fn ros_topic(dds_name: &str) -> Option<String> {
    dds_name.strip_prefix("rt/").map(|t| format!("/{t}"))
}

/// The DDS type of a ROS 2 message type (`nav_msgs/msg/OccupancyGrid` →
/// `nav_msgs::msg::dds_::OccupancyGrid_`).
pub fn dds_type(ros_type: &str) -> String {
    let mut parts: Vec<&str> = ros_type.split('/').collect();
    let name = parts.pop().unwrap_or_default();
    format!("{}::dds_::{name}_", parts.join("::"))
}

/// A profile as DDS policies: what ROS 2's `rmw` layer makes of the same profile.
pub fn qos(profile: Qos) -> QosPolicies {
    let reliable = Reliability::Reliable {
        max_blocking_time: rustdds::Duration::from_millis(100),
    };
    let (reliability, durability, depth) = match profile {
        Qos::Sensor => (Reliability::BestEffort, Durability::Volatile, 5),
        Qos::Reliable => (reliable, Durability::Volatile, 10),
        Qos::Latched => (reliable, Durability::TransientLocal, 1),
    };
    QosPolicyBuilder::new()
        .reliability(reliability)
        .durability(durability)
        .history(History::KeepLast { depth })
        .build()
}

/// One message as it travels: plain CDR, its encapsulation header included.
#[derive(Debug, Clone)]
pub struct RawCdr(Vec<u8>);

impl RawCdr {
    /// A serialised message (as [`RosMessage::to_cdr`] makes it).
    pub fn new(cdr: Vec<u8>) -> Self {
        Self(cdr)
    }

    /// The message's bytes, header first.
    pub fn bytes(&self) -> &[u8] {
        &self.0
    }
}

/// RustDDS's adapter for [`RawCdr`]: the payload handed over as it came, header restored.
pub struct RawCdrAdapter;

/// Never fails: decoding is the typed reader's.
#[derive(Debug, thiserror::Error)]
#[error("unreachable")]
pub struct NoError;

const ENCODINGS: [RepresentationIdentifier; 2] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
];

impl DeserializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = NoError;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

/// Puts the encapsulation header RustDDS took off back in front of the payload.
#[derive(Clone, Copy)]
pub struct RawCdrDecoder;

impl Decode<'_, RawCdr> for RawCdrDecoder {
    type Error = NoError;

    fn decode_bytes(
        self,
        input: &[u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, NoError> {
        let mut bytes = Vec::with_capacity(input.len() + 4);
        bytes.extend_from_slice(&encoding.to_bytes());
        bytes.extend_from_slice(&[0, 0]);
        bytes.extend_from_slice(input);
        Ok(RawCdr(bytes))
    }
}

impl DefaultDecoder<RawCdr> for RawCdrAdapter {
    type Decoder = RawCdrDecoder;
    const DECODER: RawCdrDecoder = RawCdrDecoder;
}

impl SerializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = NoError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &RawCdr) -> Result<bytes::Bytes, NoError> {
        // The writer's header says little-endian, which is what output_encoding tells DDS.
        Ok(bytes::Bytes::copy_from_slice(&value.0[4..]))
    }
}

/// A DDS participant in one domain, with a publisher and a subscriber for ROS 2 topics: one ROS 2
/// node, announced to the ROS 2 graph ([`super::graph`]) with every reader and writer it makes.
pub struct Wire {
    participant: DomainParticipant,
    publisher: rustdds::Publisher,
    subscriber: rustdds::Subscriber,
    gid_bytes: usize,
    announcer: rustdds::no_key::DataWriter<RawCdr, RawCdrAdapter>,
    /// The node, with the GUIDs of its readers and writers, as announced.
    entities: std::sync::Mutex<graph::NodeEntities>,
}

impl Wire {
    /// Joins DDS domain `domain` (ROS_DOMAIN_ID) as ROS 2 node `node`.
    pub fn join(domain: u16, node: NodeName) -> Result<Self, WireError> {
        log_middleware_from_env();
        let participant =
            DomainParticipant::new(domain).map_err(|e| wire_error("joining the domain", e))?;
        let default = QosPolicyBuilder::new().build();
        let publisher = participant
            .create_publisher(&default)
            .map_err(|e| wire_error("a publisher", e))?;
        let subscriber = participant
            .create_subscriber(&default)
            .map_err(|e| wire_error("a subscriber", e))?;
        // As rmw_dds_common makes it: reliable, transient local, the last announcement only.
        let policies = qos(Qos::Latched);
        let topic = participant
            .create_topic(
                graph::TOPIC.to_string(),
                graph::TYPE.to_string(),
                &policies,
                TopicKind::NoKey,
            )
            .map_err(|e| wire_error("topic ros_discovery_info", e))?;
        let announcer = publisher
            .create_datawriter_no_key::<RawCdr, RawCdrAdapter>(&topic, Some(policies))
            .map_err(|e| wire_error("a writer of ros_discovery_info", e))?;
        let wire = Self {
            participant,
            publisher,
            subscriber,
            gid_bytes: graph::gid_bytes(std::env::var("ROS_DISTRO").ok().as_deref()),
            announcer,
            entities: std::sync::Mutex::new(graph::NodeEntities {
                node,
                readers: Vec::new(),
                writers: Vec::new(),
            }),
        };
        wire.announce()?;
        Ok(wire)
    }

    /// Publishes the node and its entities as they are now (each announcement replaces the last).
    fn announce(&self) -> Result<(), WireError> {
        let node = self
            .entities
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .clone();
        let info = graph::ParticipantEntities {
            participant: self.participant.guid().to_bytes(),
            nodes: vec![node],
        };
        self.announcer
            .write(RawCdr(info.to_cdr(self.gid_bytes)), None)
            .map_err(|e| wire_error("publishing on ros_discovery_info", e))
    }

    /// Adds an entity to the node's and announces the node again.
    fn joined(&self, guid: rustdds::GUID, writer: bool) -> Result<(), WireError> {
        {
            let mut entities = self
                .entities
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            let list = if writer {
                &mut entities.writers
            } else {
                &mut entities.readers
            };
            list.push(guid.to_bytes());
        }
        self.announce()
    }

    fn topic<M: RosMessage>(
        &self,
        name: &str,
        profile: Qos,
    ) -> Result<(rustdds::Topic, QosPolicies), WireError> {
        let policies = qos(profile);
        let topic = self
            .participant
            .create_topic(
                dds_topic(name),
                dds_type(M::TYPE),
                &policies,
                TopicKind::NoKey,
            )
            .map_err(|e| wire_error(&format!("topic {name}"), e))?;
        Ok((topic, policies))
    }

    /// A writer of `M` on ROS 2 topic `name`.
    pub fn writer<M: RosMessage>(&self, name: &str, profile: Qos) -> Result<Writer<M>, WireError> {
        let (topic, policies) = self.topic::<M>(name, profile)?;
        let inner = self
            .publisher
            .create_datawriter_no_key::<RawCdr, RawCdrAdapter>(&topic, Some(policies))
            .map_err(|e| wire_error(&format!("a writer of {name}"), e))?;
        self.joined(inner.guid(), true)?;
        Ok(Writer {
            name: name.to_string(),
            inner,
            matched: Default::default(),
            kind: PhantomData,
        })
    }

    /// A reader of `M` on ROS 2 topic `name`.
    pub fn reader<M: RosMessage>(&self, name: &str, profile: Qos) -> Result<Reader<M>, WireError> {
        let (topic, policies) = self.topic::<M>(name, profile)?;
        let inner = self
            .subscriber
            .create_datareader_no_key::<RawCdr, RawCdrAdapter>(&topic, Some(policies))
            .map_err(|e| wire_error(&format!("a reader of {name}"), e))?;
        self.joined(inner.guid(), false)?;
        Ok(Reader {
            name: name.to_string(),
            inner,
            kind: PhantomData,
        })
    }

    /// The ROS 2 topics of type `M` that discovery has seen in the domain, sorted.
    pub fn topics_of<M: RosMessage>(&self) -> Vec<String> {
        let wanted = dds_type(M::TYPE);
        let mut names: Vec<String> = self
            .participant
            .discovered_topics()
            .iter()
            .filter(|t| *t.type_name() == wanted)
            .filter_map(|t| ros_topic(t.topic_name()))
            .collect();
        names.sort();
        names.dedup();
        names
    }
}

/// Writes `M` messages on one topic.
pub struct Writer<M> {
    name: String,
    inner: rustdds::no_key::DataWriter<RawCdr, RawCdrAdapter>,
    /// Subscriptions matched, as the writer's status events last told.
    matched: std::cell::Cell<usize>,
    kind: PhantomData<M>,
}

impl<M: RosMessage> Writer<M> {
    /// Publishes `message`.
    pub fn publish(&self, message: &M) -> Result<(), WireError> {
        self.inner
            .write(RawCdr(message.to_cdr()), None)
            .map_err(|e| wire_error(&format!("publishing on {}", self.name), e))
    }
}

/// Reads `M` messages from one topic.
pub struct Reader<M> {
    name: String,
    inner: rustdds::no_key::DataReader<RawCdr, RawCdrAdapter>,
    kind: PhantomData<M>,
}

impl<M: RosMessage> Reader<M> {
    /// The ROS 2 topic read.
    pub fn topic(&self) -> &str {
        &self.name
    }

    /// Every message that has arrived since the last call, oldest first, each decoded or the
    /// reason it could not be.
    pub fn take_all(&mut self) -> Vec<Result<M, CdrError>> {
        let mut out = Vec::new();
        while let Ok(Some(sample)) = self.inner.take_next_sample() {
            out.push(M::from_cdr(&sample.value().0));
        }
        out
    }
}

/// A live session's messages published as they come ([`crate::live::bag::SessionBag`] writes
/// the same ones into a bag): one writer per topic, made when the topic is declared or on its
/// first message.
pub struct WireSink {
    wire: Wire,
    writers: std::collections::HashMap<String, Box<dyn TopicWriter>>,
}

/// A [`Writer`] of any message type.
trait TopicWriter {
    fn as_any(&self) -> &dyn std::any::Any;
    fn subscribers(&self) -> usize;
    fn wait_acknowledged(&self, limit: std::time::Duration) -> bool;
}

impl<M: RosMessage> TopicWriter for Writer<M> {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }

    fn subscribers(&self) -> usize {
        use rustdds::StatusEvented;
        while let Some(status) = self.inner.try_recv_status() {
            if let rustdds::DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count().max(0) as usize);
            }
        }
        self.matched.get()
    }

    fn wait_acknowledged(&self, limit: std::time::Duration) -> bool {
        self.inner.wait_for_acknowledgments(limit).unwrap_or(false)
    }
}

impl WireSink {
    /// Publishes in DDS domain `domain`, as ROS 2 node `node`.
    pub fn join(domain: u16, node: NodeName) -> Result<Self, WireError> {
        let wire = Wire::join(domain, node)?;
        Ok(Self {
            wire,
            writers: Default::default(),
        })
    }

    /// The participant, for readers beside the writers.
    pub fn wire(&self) -> &Wire {
        &self.wire
    }

    /// Waits, up to `limit`, until the subscribers already in the domain have found every writer:
    /// until the count of matched subscriptions has held still for `still`. Returns that count.
    pub fn settle(&self, still: std::time::Duration, limit: std::time::Duration) -> usize {
        let started = std::time::Instant::now();
        let count = || {
            self.writers
                .values()
                .map(|w| w.subscribers())
                .sum::<usize>()
        };
        let (mut last, mut since) = (count(), started);
        while started.elapsed() < limit {
            std::thread::sleep(std::time::Duration::from_millis(50));
            let now = count();
            if now != last {
                (last, since) = (now, std::time::Instant::now());
            } else if since.elapsed() >= still {
                break;
            }
        }
        last
    }

    /// Waits up to `limit` for the reliable subscribers to acknowledge what was published, so
    /// the last maps are not lost with the process; whether they all did.
    pub fn flush(&self, limit: std::time::Duration) -> bool {
        let until = std::time::Instant::now() + limit;
        self.writers.values().all(|w| {
            w.wait_acknowledged(until.saturating_duration_since(std::time::Instant::now()))
        })
    }
}

impl super::bag_writer::MessageSink for WireSink {
    fn declare<M: RosMessage>(&mut self, topic: &str, qos: Qos) -> crate::Result<()> {
        if !self.writers.contains_key(topic) {
            let writer = self.wire.writer::<M>(topic, qos)?;
            self.writers.insert(topic.to_string(), Box::new(writer));
        }
        Ok(())
    }

    fn put<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
        _log_time_ns: u64,
        message: &M,
    ) -> crate::Result<()> {
        self.declare::<M>(topic, qos)?;
        let writer = self.writers[topic]
            .as_any()
            .downcast_ref::<Writer<M>>()
            .ok_or_else(|| {
                crate::Error::Middleware(format!("topic {topic}: published with two types"))
            })?;
        Ok(writer.publish(message)?)
    }
}

/// RustDDS's own log on stderr, at the level `MRMAP_DDS_LOG` names (error … trace): what the
/// middleware sent, received and dropped, for when a peer sees nothing.
pub fn log_middleware_from_env() {
    struct Stderr(log::LevelFilter);
    impl log::Log for Stderr {
        fn enabled(&self, metadata: &log::Metadata) -> bool {
            metadata.level() <= self.0
        }
        fn log(&self, record: &log::Record) {
            if self.enabled(record.metadata()) {
                eprintln!(
                    "dds {} {}: {}",
                    record.level(),
                    record.target(),
                    record.args()
                );
            }
        }
        fn flush(&self) {}
    }
    let Some(level) = std::env::var("MRMAP_DDS_LOG")
        .ok()
        .and_then(|v| v.parse::<log::LevelFilter>().ok())
    else {
        return;
    };
    if log::set_boxed_logger(Box::new(Stderr(level))).is_ok() {
        log::set_max_level(level);
    }
}
