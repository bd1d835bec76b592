//! The ROS 2 messages mrmap reads and writes, their CDR layout, and their definitions in the
//! `ros2msg` schema encoding (the top-level `.msg` text, then each type it uses after a line of
//! 80 `=` and `MSG: package/Type`), which is what lets Foxglove and `ros2 bag` decode a bag
//! without a ROS workspace.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::pose::{Pose2, pose, xy_theta};

/// A message type mrmap can serialise.
pub trait RosMessage: Sized + 'static {
    /// The type's full name, `package/msg/Type`.
    const TYPE: &'static str;
    /// The `ros2msg` definition, dependencies included.
    fn definition() -> String;
    /// Reads the fields in order.
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError>;
    /// Writes the fields in order.
    fn encode(&self, w: &mut CdrWriter);

    /// Reads one serialised message.
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        Self::decode(&mut CdrReader::new(bytes)?)
    }

    /// One serialised message, little-endian.
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.encode(&mut w);
        w.finish()
    }
}

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POSE: &str = "Point position\nQuaternion orientation\n";

fn definition(top: &str, uses: &[(&str, &str)]) -> String {
    let mut text = top.to_string();
    for (name, body) in uses {
        text.push_str(&"=".repeat(80));
        text.push_str("\nMSG: ");
        text.push_str(name);
        text.push('\n');
        text.push_str(body);
    }
    text
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 10⁹.
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Seconds since the epoch.
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// Nanoseconds since the epoch (0 for times before it).
    pub fn nanos(&self) -> u64 {
        u64::try_from(self.sec).map_or(0, |s| s * 1_000_000_000 + self.nanosec as u64)
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32("stamp.sec")?,
            nanosec: r.u32("stamp.nanosec")?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        w.i32(self.sec).u32(self.nanosec);
    }
}

/// Seconds of simulated time as nanoseconds (the bag's clock).
pub fn nanos_of_seconds(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

impl Header {
    /// A header at `ns` in `frame`.
    pub fn at(ns: u64, frame: &str) -> Self {
        Self {
            stamp: Time::from_nanos(ns),
            frame_id: frame.into(),
        }
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::decode(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.string(&self.frame_id);
    }
}

/// `geometry_msgs/msg/Pose` (and a `Transform`'s translation and rotation, which have the same
/// layout).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose3 {
    /// x, y, z (m).
    pub position: [f64; 3],
    /// Quaternion x, y, z, w.
    pub orientation: [f64; 4],
}

impl Default for Pose3 {
    fn default() -> Self {
        Self {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Pose3 {
    /// A planar pose lifted to 3D (z = 0, a turn about z).
    pub fn from_planar(p: &Pose2) -> Self {
        let (x, y, theta) = xy_theta(p);
        let (s, c) = (theta / 2.0).sin_cos();
        Self {
            position: [x, y, 0.0],
            orientation: [0.0, 0.0, s, c],
        }
    }

    /// The pose projected on the plane: x, y and the yaw of the orientation.
    pub fn planar(&self) -> Pose2 {
        let [qx, qy, qz, qw] = self.orientation;
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        pose(self.position[0], self.position[1], yaw)
    }

    fn decode(r: &mut CdrReader, field: &'static str) -> Result<Self, CdrError> {
        Ok(Self {
            position: r.f64_array(field)?,
            orientation: r.f64_array(field)?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        w.f64_array(&self.position).f64_array(&self.orientation);
    }
}

/// `sensor_msgs/msg/LaserScan`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    /// Stamp of the first beam, and the laser's frame.
    pub header: Header,
    /// Bearing of the first beam (rad).
    pub angle_min: f32,
    /// Bearing of the last beam (rad).
    pub angle_max: f32,
    /// Angle between beams (rad).
    pub angle_increment: f32,
    /// Time between beams (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Readings below this are not valid (m).
    pub range_min: f32,
    /// Readings above this are not valid (m).
    pub range_max: f32,
    /// Ranges (m).
    pub ranges: Vec<f32>,
    /// Intensities (device units), often empty.
    pub intensities: Vec<f32>,
}

impl LaserScan {
    /// How many beams `angle_min`, `angle_max` and `angle_increment` describe.
    pub fn beams_described(&self) -> Option<usize> {
        let span = (self.angle_max - self.angle_min) as f64 / self.angle_increment as f64;
        (span.is_finite() && span >= -0.5).then(|| span.round() as usize + 1)
    }
}

impl RosMessage for LaserScan {
    const TYPE: &'static str = "sensor_msgs/msg/LaserScan";

    fn definition() -> String {
        definition(
            "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
             float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
             float32[] ranges\nfloat32[] intensities\n",
            &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
            ],
        )
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            angle_min: r.f32("angle_min")?,
            angle_max: r.f32("angle_max")?,
            angle_increment: r.f32("angle_increment")?,
            time_increment: r.f32("time_increment")?,
            scan_time: r.f32("scan_time")?,
            range_min: r.f32("range_min")?,
            range_max: r.f32("range_max")?,
            ranges: r.f32_sequence("ranges")?,
            intensities: r.f32_sequence("intensities")?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.f32(self.angle_min)
            .f32(self.angle_max)
            .f32(self.angle_increment)
            .f32(self.time_increment)
            .f32(self.scan_time)
            .f32(self.range_min)
            .f32(self.range_max)
            .f32_sequence(&self.ranges)
            .f32_sequence(&self.intensities);
    }
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// Stamp, and the frame of the pose (`odom`).
    pub header: Header,
    /// The frame of the twist (the robot's base).
    pub child_frame_id: String,
    /// The robot's pose.
    pub pose: Pose3,
    /// Its covariance (row-major 6 × 6: x, y, z, roll, pitch, yaw).
    pub pose_covariance: [f64; 36],
    /// Linear velocity (m/s).
    pub linear: [f64; 3],
    /// Angular velocity (rad/s).
    pub angular: [f64; 3],
    /// Their covariance.
    pub twist_covariance: [f64; 36],
}

impl Default for Odometry {
    fn default() -> Self {
        Self {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose3::default(),
            pose_covariance: [0.0; 36],
            linear: [0.0; 3],
            angular: [0.0; 3],
            twist_covariance: [0.0; 36],
        }
    }
}

impl RosMessage for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";

    fn definition() -> String {
        definition(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
             geometry_msgs/TwistWithCovariance twist\n",
            &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                (
                    "geometry_msgs/PoseWithCovariance",
                    "Pose pose\nfloat64[36] covariance\n",
                ),
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                ("geometry_msgs/Quaternion", QUATERNION),
                (
                    "geometry_msgs/TwistWithCovariance",
                    "Twist twist\nfloat64[36] covariance\n",
                ),
                ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular\n"),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
        )
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            child_frame_id: r.string("child_frame_id")?,
            pose: Pose3::decode(r, "pose.pose")?,
            pose_covariance: r.f64_array("pose.covariance")?,
            linear: r.f64_array("twist.twist.linear")?,
            angular: r.f64_array("twist.twist.angular")?,
            twist_covariance: r.f64_array("twist.covariance")?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.child_frame_id);
        self.pose.encode(w);
        w.f64_array(&self.pose_covariance)
            .f64_array(&self.linear)
            .f64_array(&self.angular)
            .f64_array(&self.twist_covariance);
    }
}

/// `geometry_msgs/msg/TransformStamped`: where `child_frame_id` is in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Stamp, and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent (translation and rotation).
    pub transform: Pose3,
}

impl TransformStamped {
    /// The planar `pose` of frame `child` in frame `parent`, stamped `ns`.
    pub fn planar(ns: u64, parent: &str, child: &str, pose: &Pose2) -> Self {
        Self {
            header: Header::at(ns, parent),
            child_frame_id: child.into(),
            transform: Pose3::from_planar(pose),
        }
    }
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";

    fn definition() -> String {
        definition(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                (
                    "geometry_msgs/TransformStamped",
                    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
                ),
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                (
                    "geometry_msgs/Transform",
                    "Vector3 translation\nQuaternion rotation\n",
                ),
                ("geometry_msgs/Vector3", VECTOR3),
                ("geometry_msgs/Quaternion", QUATERNION),
            ],
        )
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        // A transform takes at least 4 + 4 + 4 + 4 + 56 bytes: a count that the message cannot
        // hold is refused before the vector is made.
        let n = r.sequence_count("transforms", 72)?;
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            transforms.push(TransformStamped {
                header: Header::decode(r)?,
                child_frame_id: r.string("transforms.child_frame_id")?,
                transform: Pose3::decode(r, "transforms.transform")?,
            });
        }
        Ok(Self { transforms })
    }

    fn encode(&self, w: &mut CdrWriter) {
        w.u32(self.transforms.len() as u32);
        for t in &self.transforms {
            t.header.encode(w);
            w.string(&t.child_frame_id);
            t.transform.encode(w);
        }
    }
}

/// `nav_msgs/msg/OccupancyGrid`: cells row-major from the origin's corner, −1 unknown, else
/// occupancy in per cent.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGridMsg {
    /// Stamp, and the map's frame.
    pub header: Header,
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size (m).
    pub resolution: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s outer corner in the frame.
    pub origin: Pose3,
    /// The cells.
    pub data: Vec<i8>,
}

impl OccupancyGridMsg {
    /// `map` in frame `frame`, stamped `ns`: the same ternary cells as its map_server file.
    pub fn of_map(map: &OccupancyGrid, ns: u64, frame: &str) -> Self {
        let m = MapServerMap::from_occupancy(map);
        let g = m.geometry;
        Self {
            header: Header::at(ns, frame),
            map_load_time: Time::from_nanos(ns),
            resolution: g.resolution() as f32,
            width: g.width() as u32,
            height: g.height() as u32,
            origin: Pose3::from_planar(g.origin()),
            data: m.cells,
        }
    }
}

impl RosMessage for OccupancyGridMsg {
    const TYPE: &'static str = "nav_msgs/msg/OccupancyGrid";

    fn definition() -> String {
        definition(
            "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
            &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                (
                    "nav_msgs/MapMetaData",
                    "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n\
                     uint32 height\ngeometry_msgs/Pose origin\n",
                ),
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                ("geometry_msgs/Quaternion", QUATERNION),
            ],
        )
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            map_load_time: Time::decode(r)?,
            resolution: r.f32("info.resolution")?,
            width: r.u32("info.width")?,
            height: r.u32("info.height")?,
            origin: Pose3::decode(r, "info.origin")?,
            data: r.byte_sequence("data")?.iter().map(|&b| b as i8).collect(),
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        self.map_load_time.encode(w);
        w.f32(self.resolution).u32(self.width).u32(self.height);
        self.origin.encode(w);
        let bytes: Vec<u8> = self.data.iter().map(|&v| v as u8).collect();
        w.byte_sequence(&bytes);
    }
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    /// The simulated time.
    pub clock: Time,
}

impl RosMessage for Clock {
    const TYPE: &'static str = "rosgraph_msgs/msg/Clock";

    fn definition() -> String {
        definition(
            "builtin_interfaces/Time clock\n",
            &[("builtin_interfaces/Time", TIME)],
        )
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            clock: Time::decode(r)?,
        })
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.clock.encode(w);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<M: RosMessage + PartialEq + std::fmt::Debug>(m: &M) {
        let bytes = m.to_cdr();
        assert_eq!(&M::from_cdr(&bytes).unwrap(), m);
        // Every prefix is refused, none panics.
        for cut in 0..bytes.len() {
            let prefix = &bytes[..cut];
            if let Ok(short) = M::from_cdr(prefix) {
                // Only a cut inside trailing alignment padding can still decode, and then to
                // the same message.
                assert_eq!(
                    &short, m,
                    "a prefix of {cut} bytes decoded to something else"
                );
            }
        }
    }

    #[test]
    fn every_message_round_trips_and_every_prefix_fails_cleanly() {
        round_trip(&LaserScan {
            header: Header::at(1_500_000_000, "r1/laser"),
            angle_min: -1.5,
            angle_max: 1.5,
            angle_increment: 1.0,
            range_max: 8.0,
            ranges: vec![1.0, 2.0, f32::INFINITY, 3.5],
            ..LaserScan::default()
        });
        round_trip(&Odometry {
            header: Header::at(7, "r1/odom"),
            child_frame_id: "r1/base_link".into(),
            pose: Pose3::from_planar(&pose(1.0, -2.0, 0.3)),
            linear: [0.2, 0.0, 0.0],
            ..Odometry::default()
        });
        round_trip(&TfMessage {
            transforms: vec![
                TransformStamped {
                    header: Header::at(3, "map"),
                    child_frame_id: "odom".into(),
                    transform: Pose3::from_planar(&pose(0.5, 0.5, -2.0)),
                };
                2
            ],
        });
        round_trip(&OccupancyGridMsg {
            header: Header::at(9, "map"),
            resolution: 0.05,
            width: 3,
            height: 2,
            origin: Pose3::from_planar(&pose(-1.0, -1.0, 0.0)),
            data: vec![-1, 0, 100, 0, 0, -1],
            ..OccupancyGridMsg::default()
        });
        round_trip(&Clock {
            clock: Time::from_nanos(12_345_000_000),
        });
    }

    #[test]
    fn a_big_endian_message_reads_the_same() {
        let m = Odometry {
            header: Header::at(5_000_000_001, "odom"),
            child_frame_id: "base_link".into(),
            pose: Pose3::from_planar(&pose(3.0, 4.0, 1.0)),
            ..Odometry::default()
        };
        let mut w = CdrWriter::with_endianness(false);
        m.encode(&mut w);
        assert_eq!(Odometry::from_cdr(&w.finish()).unwrap(), m);
    }

    #[test]
    fn planar_poses_survive_the_quaternion() {
        for k in -20..=20 {
            let p = pose(0.1 * k as f64, -0.2, 0.157 * k as f64);
            let back = Pose3::from_planar(&p).planar();
            assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
            assert!((back.rotation.angle() - p.rotation.angle()).abs() < 1e-12);
        }
    }

    #[test]
    fn definitions_name_each_dependency_once() {
        let d = Odometry::definition();
        assert!(d.starts_with("std_msgs/Header header\n"));
        for dep in [
            "std_msgs/Header",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
        ] {
            assert_eq!(d.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
        }
    }

    #[test]
    fn the_beams_a_scan_describes() {
        let scan = LaserScan {
            angle_min: -std::f32::consts::FRAC_PI_2,
            angle_max: std::f32::consts::FRAC_PI_2,
            angle_increment: std::f32::consts::PI / 180.0,
            ..LaserScan::default()
        };
        assert_eq!(scan.beams_described(), Some(181));
        let broken = LaserScan {
            angle_increment: 0.0,
            ..scan
        };
        assert_eq!(broken.beams_described(), None);
    }
}
