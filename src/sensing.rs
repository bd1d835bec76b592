//! What a robot's sensors report: the only values that cross from the simulator, which holds the
//! truth, to a robot, and what a scan log records. Below both, so that neither the robot nor the
//! log reaches into the simulator for them.

use crate::pose::Pose2;

/// What a robot's sensors report at a scan time: all a robot ever learns about the world.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanReading {
    /// Index of the robot.
    pub robot: usize,
    /// Simulated time (s).
    pub time: f64,
    /// Odometry pose, in the robot's odometry frame.
    pub odometry: Pose2,
    /// Ranges (m), one per beam; `f32::INFINITY` where there was no return.
    pub ranges: Vec<f32>,
    /// Teammates the fiducial detector saw at the scan time (empty without one).
    pub detections: Vec<Detection>,
}

/// One teammate seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Index of the teammate (its fiducial id).
    pub teammate: usize,
    /// Distance to its centre (m).
    pub range: f64,
    /// Bearing of its centre from the detector's heading (rad).
    pub bearing: f64,
    /// Its heading relative to the detector's heading (rad).
    pub heading: f64,
    /// Its body radius (m), as a fiducial reports the size of what it sees.
    pub radius: f64,
}

impl Detection {
    /// The teammate's pose in the detector's frame.
    pub fn relative_pose(&self) -> Pose2 {
        let (s, c) = self.bearing.sin_cos();
        crate::pose::pose(self.range * c, self.range * s, self.heading)
    }
}
