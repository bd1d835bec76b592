//! ROS 2 interop without a ROS installation: CDR, the messages mrmap reads and writes, and
//! rosbag2 bags in (MCAP and SQLite3) and out (MCAP); with the `ros2` feature, topics live over
//! DDS and the map-merge node.

pub mod bag;
pub mod bag_maps;
pub mod bag_scans;
pub mod bag_writer;
pub mod cdr;
pub mod graph;
#[cfg(feature = "ros2")]
pub mod merge_node;
pub mod msgs;
#[cfg(feature = "ros2")]
pub mod robot_node;
#[cfg(feature = "ros2")]
pub mod wire;

pub use bag::{Bag, Topic, is_bag};

/// The error of a ROS 2 live command (`what`) in a build without the `ros2` feature.
pub fn without_ros2(what: &str) -> crate::Error {
    crate::Error::bad_input(
        what,
        "this mrmap was built without ROS 2 live: cargo build --release --features ros2",
    )
}
pub use bag_scans::{BagScans, BagTopics, OdometrySource, read_scans};
pub use bag_writer::{BagWriter, Qos};
pub use msgs::{
    Clock, Header, LaserScan, OccupancyGridMsg, Odometry, Pose3, RosMessage, TfMessage, Time,
    TransformStamped,
};
