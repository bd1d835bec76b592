//! The ROS 2 graph's view of an mrmap process: which node it is and which of its DDS readers and
//! writers belong to that node. ROS 2 does not learn nodes from DDS discovery (a DDS participant
//! has no node names); each participant publishes `rmw_dds_common/msg/ParticipantEntitiesInfo`
//! on the DDS topic `ros_discovery_info`, and `ros2 node list` and `ros2 node info` read them
//! (ROS 2 design article "Node to Participant mapping").
//!
//! An entity's GID is its DDS GUID. Humble and older carry it in 24 bytes (the GUID and 8 zero
//! bytes); Iron and later in 16. The distro comes from `ROS_DISTRO`, which every ROS 2 shell sets;
//! unset, the layout is today's (16).

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// The DDS topic of the ROS 2 graph announcements.
pub const TOPIC: &str = "ros_discovery_info";
/// Their DDS type.
pub const TYPE: &str = "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_";

/// The bytes of a GID in the ROS 2 distro `distro` (`ROS_DISTRO`'s value, or none).
pub fn gid_bytes(distro: Option<&str>) -> usize {
    match distro.map(str::trim) {
        Some(
            "ardent" | "bouncy" | "crystal" | "dashing" | "eloquent" | "foxy" | "galactic"
            | "humble",
        ) => 24,
        _ => 16,
    }
}

/// A ROS 2 node: its namespace (`/`, or `/robot_0`) and name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeName {
    /// Namespace, starting with `/`.
    pub namespace: String,
    /// Name within it.
    pub name: String,
}

impl NodeName {
    /// Node `name` in namespace `namespace` (`/` added in front when missing).
    pub fn new(namespace: &str, name: &str) -> Self {
        let namespace = format!("/{}", namespace.trim_matches('/'));
        Self {
            namespace,
            name: name.to_string(),
        }
    }

    /// The fully qualified name, as `ros2 node list` prints it.
    pub fn qualified(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }
}

/// One node of a participant and its entities' GUIDs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEntities {
    /// The node.
    pub node: NodeName,
    /// Its readers' GUIDs.
    pub readers: Vec<[u8; 16]>,
    /// Its writers' GUIDs.
    pub writers: Vec<[u8; 16]>,
}

/// What a participant announces: its GUID and its nodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParticipantEntities {
    /// The participant's GUID.
    pub participant: [u8; 16],
    /// Its nodes.
    pub nodes: Vec<NodeEntities>,
}

fn put_gid(w: &mut CdrWriter, guid: &[u8; 16], bytes: usize) {
    for &b in guid {
        w.u8(b);
    }
    for _ in 16..bytes {
        w.u8(0);
    }
}

fn take_gid(r: &mut CdrReader, bytes: usize) -> Result<[u8; 16], CdrError> {
    let mut guid = [0; 16];
    for (i, b) in (0..bytes).map(|_| r.u8("gid")).enumerate() {
        let b = b?;
        if i < 16 {
            guid[i] = b;
        }
    }
    Ok(guid)
}

impl ParticipantEntities {
    /// The announcement as CDR, GIDs of `gid_bytes` bytes.
    pub fn to_cdr(&self, gid_bytes: usize) -> Vec<u8> {
        let mut w = CdrWriter::new();
        put_gid(&mut w, &self.participant, gid_bytes);
        w.u32(self.nodes.len() as u32);
        for n in &self.nodes {
            w.string(&n.node.namespace).string(&n.node.name);
            for list in [&n.readers, &n.writers] {
                w.u32(list.len() as u32);
                for guid in list.iter() {
                    put_gid(&mut w, guid, gid_bytes);
                }
            }
        }
        w.finish()
    }

    /// An announcement read back from CDR with GIDs of `gid_bytes` bytes.
    pub fn from_cdr(bytes: &[u8], gid_bytes: usize) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let participant = take_gid(&mut r, gid_bytes)?;
        let count = r.sequence_count("node_entities_info_seq", 16)?;
        let mut nodes = Vec::with_capacity(count);
        for _ in 0..count {
            let namespace = r.string("node_namespace")?;
            let name = r.string("node_name")?;
            let mut lists = [Vec::new(), Vec::new()];
            for (list, field) in lists.iter_mut().zip(["reader_gid_seq", "writer_gid_seq"]) {
                let n = r.sequence_count(field, gid_bytes)?;
                for _ in 0..n {
                    list.push(take_gid(&mut r, gid_bytes)?);
                }
            }
            let [readers, writers] = lists;
            nodes.push(NodeEntities {
                node: NodeName { namespace, name },
                readers,
                writers,
            });
        }
        Ok(Self { participant, nodes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guid(k: u8) -> [u8; 16] {
        std::array::from_fn(|i| k.wrapping_mul(31).wrapping_add(i as u8))
    }

    #[test]
    fn an_announcement_reads_back_in_either_layout() {
        let info = ParticipantEntities {
            participant: guid(1),
            nodes: vec![
                NodeEntities {
                    node: NodeName::new("", "mrmap_merge_node"),
                    readers: vec![guid(2), guid(3)],
                    writers: vec![guid(4)],
                },
                NodeEntities {
                    node: NodeName::new("robot_0", "mrmap_robot"),
                    readers: vec![],
                    writers: vec![guid(5), guid(6), guid(7)],
                },
            ],
        };
        for bytes in [16, 24] {
            let cdr = info.to_cdr(bytes);
            assert_eq!(ParticipantEntities::from_cdr(&cdr, bytes).unwrap(), info);
        }
        // Iron and later: 4 header + 16 GID + 4 count, then the first namespace's length.
        let cdr = info.to_cdr(16);
        assert_eq!(&cdr[4..20], &guid(1));
        assert_eq!(u32::from_le_bytes(cdr[20..24].try_into().unwrap()), 2);
        assert_eq!(u32::from_le_bytes(cdr[24..28].try_into().unwrap()), 2);
        assert_eq!(&cdr[28..30], b"/\0");
        // Humble pads each GID with 8 zero bytes.
        let humble = info.to_cdr(24);
        assert_eq!(&humble[20..28], &[0; 8]);
        assert!(ParticipantEntities::from_cdr(&cdr[..cdr.len() - 3], 16).is_err());
    }

    #[test]
    fn names_and_layouts_follow_ros_2() {
        assert_eq!(NodeName::new("/", "n").qualified(), "/n");
        assert_eq!(
            NodeName::new("robot_0", "slam").qualified(),
            "/robot_0/slam"
        );
        assert_eq!(gid_bytes(Some("humble")), 24);
        assert_eq!(gid_bytes(Some("jazzy")), 16);
        assert_eq!(gid_bytes(None), 16);
    }
}
