//! Writing a rosbag2 MCAP file (the `ros2` profile): one schema per message type in the
//! `ros2msg` encoding, one channel per topic with `cdr` messages and the `offered_qos_profiles`
//! that `ros2 bag play` republishes them with. The file is written beside its destination and
//! renamed over it by [`BagWriter::finish`]: a failed run leaves no half-written bag.

use super::msgs::RosMessage;
use crate::error::{Error, Result};
use crate::io::atomic::StagedFile;
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::Path;

/// How a topic is offered (what a late subscriber can expect).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qos {
    /// Sensor data: best effort, volatile.
    Sensor,
    /// Reliable, volatile (odometry, `/tf`, `/clock`).
    Reliable,
    /// Reliable and transient-local, as `map_server` and `/tf_static` offer: a late subscriber
    /// gets the last message.
    Latched,
}

impl Qos {
    /// The profile as rosbag2 (Humble and later) writes it in a channel's metadata.
    fn profile_yaml(self) -> String {
        let (reliability, durability, depth) = match self {
            Qos::Sensor => (2, 2, 5),
            Qos::Reliable => (1, 2, 10),
            Qos::Latched => (1, 1, 1),
        };
        let forever = "\n    sec: 2147483647\n    nsec: 4294967295";
        format!(
            "- history: 1\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n  \
             deadline:{forever}\n  lifespan:{forever}\n  liveliness: 1\n  liveliness_lease_duration:{forever}\n  \
             avoid_ros_namespace_conventions: false"
        )
    }
}

/// A message type as a bag declares it.
#[derive(Debug, Clone, Copy)]
pub struct MessageKind {
    /// `package/msg/Type`.
    pub type_name: &'static str,
    /// Its `ros2msg` definition.
    pub definition: fn() -> String,
}

impl MessageKind {
    /// The kind of `M`.
    pub fn of<M: RosMessage>() -> Self {
        Self {
            type_name: M::TYPE,
            definition: M::definition,
        }
    }
}

/// Where recorded messages go: a bag being written, or a journal kept in memory.
pub trait MessageSink {
    /// Announces that `M` messages will come on `topic`, before the first does: a live sink
    /// makes its writer then, so subscribers have found it by the time messages flow.
    fn declare<M: RosMessage>(&mut self, _topic: &str, _qos: Qos) -> Result<()> {
        Ok(())
    }

    /// Takes `message` on `topic` at `log_time_ns`.
    fn put<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
        log_time_ns: u64,
        message: &M,
    ) -> Result<()>;
}

impl MessageSink for BagWriter {
    fn put<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
        log_time_ns: u64,
        message: &M,
    ) -> Result<()> {
        self.write(topic, qos, log_time_ns, message)
    }
}

/// Messages kept in memory, written as a bag on request (the viewer's Save: a bag of the whole
/// session so far, however often it is saved). It costs what the bag would on disk.
#[derive(Debug, Clone, Default)]
pub struct BagJournal {
    entries: Vec<(String, MessageKind, Qos, u64, Vec<u8>)>,
}

impl MessageSink for BagJournal {
    fn put<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
        log_time_ns: u64,
        message: &M,
    ) -> Result<()> {
        self.entries.push((
            topic.to_string(),
            MessageKind::of::<M>(),
            qos,
            log_time_ns,
            message.to_cdr(),
        ));
        Ok(())
    }
}

impl BagJournal {
    /// Writes every message kept as an MCAP bag at `path`.
    pub fn write_bag(&self, path: &Path) -> Result<()> {
        let mut bag = BagWriter::create(path)?;
        for (topic, kind, qos, ns, cdr) in &self.entries {
            bag.write_serialised(topic, *kind, *qos, *ns, cdr)?;
        }
        bag.finish()
    }
}

/// An MCAP bag being written.
pub struct BagWriter {
    writer: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    staged: StagedFile,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

fn mcap_error(path: &Path, e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(io) => Error::output(path, io),
        other => Error::output(path, std::io::Error::other(other.to_string())),
    }
}

impl BagWriter {
    /// Starts a bag at `path` (`.mcap`).
    pub fn create(path: &Path) -> Result<Self> {
        if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
            return Err(Error::bad_input(
                path,
                "a bag is written as MCAP: give it the .mcap extension",
            ));
        }
        let (staged, file) = StagedFile::create(path)?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("mrmap ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| mcap_error(path, e))?;
        Ok(Self {
            writer: Some(writer),
            staged,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    fn channel(&mut self, topic: &str, kind: MessageKind, qos: Qos) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let path = self.staged.target().to_path_buf();
        let writer = self.writer.as_mut().expect("open until finished");
        let schema = match self.schemas.get(kind.type_name) {
            Some(&id) => id,
            None => {
                let id = writer
                    .add_schema(kind.type_name, "ros2msg", (kind.definition)().as_bytes())
                    .map_err(|e| mcap_error(&path, e))?;
                self.schemas.insert(kind.type_name, id);
                id
            }
        };
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos.profile_yaml())]);
        let id = writer
            .add_channel(schema, topic, "cdr", &metadata)
            .map_err(|e| mcap_error(&path, e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes `message` on `topic` at `log_time_ns`; the topic is declared with `qos` the first
    /// time.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
        log_time_ns: u64,
        message: &M,
    ) -> Result<()> {
        self.write_serialised(
            topic,
            MessageKind::of::<M>(),
            qos,
            log_time_ns,
            &message.to_cdr(),
        )
    }

    /// Writes an already serialised message of `kind`.
    pub fn write_serialised(
        &mut self,
        topic: &str,
        kind: MessageKind,
        qos: Qos,
        log_time_ns: u64,
        cdr: &[u8],
    ) -> Result<()> {
        let channel_id = self.channel(topic, kind, qos)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        let path = self.staged.target().to_path_buf();
        self.writer
            .as_mut()
            .expect("open until finished")
            .write_to_known_channel(&header, cdr)
            .map_err(|e| mcap_error(&path, e))
    }

    /// Writes the summary and the footer, and puts the bag in place.
    pub fn finish(mut self) -> Result<()> {
        let path = self.staged.target().to_path_buf();
        let mut writer = self.writer.take().expect("finished once");
        writer.finish().map_err(|e| mcap_error(&path, e))?;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| Error::output(&path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::output(&path, e))?;
        drop(file);
        self.staged.commit()
    }
}
