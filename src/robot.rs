//! One robot's onboard software: its SLAM, fed only by its own sensors, the teammates its
//! detector saw (with its own pose estimate at that moment), and the beams it leaves out of its
//! map because they hit a teammate (mutual detection).

use crate::pose::Pose2;
use crate::scenario::RobotSpec;
use crate::sensing::{Detection, ScanReading};
use crate::slam::{BeamLayout, GridSlam, SlamOptions, TrajectoryPoint};

/// A teammate seen: when, who, where relative to the robot, and where the robot thought it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// Scan time (s).
    pub time: f64,
    /// Index of the robot seen.
    pub teammate: usize,
    /// The teammate's pose in the robot's frame, as the detector measured it.
    pub relative: Pose2,
    /// The robot's SLAM pose in its own map frame at that time.
    pub own_pose: Pose2,
}

/// Beams ending this close to a detected teammate's outline are taken to have hit it (m): the
/// detector's range noise and the robot's motion between beams stay well inside.
const TEAMMATE_MARGIN_M: f64 = 0.1;

/// One robot.
#[derive(Debug, Clone)]
pub struct RobotAgent {
    /// Its index in the scenario.
    pub index: usize,
    /// Its name.
    pub name: String,
    slam: GridSlam,
    layout: BeamLayout,
    mutual_detection: bool,
    sightings: Vec<Sighting>,
    masked_beams: u64,
    scans: u64,
    mask: Vec<bool>,
}

impl RobotAgent {
    /// The software of robot `index` of the scenario.
    pub fn new(index: usize, spec: &RobotSpec) -> Self {
        let layout = BeamLayout::of_lidar(&spec.lidar);
        Self {
            index,
            name: spec.name.clone(),
            slam: GridSlam::new(
                SlamOptions::from_spec(&spec.slam).with_declared_odometry(&spec.odometry),
                layout,
            ),
            layout,
            mutual_detection: spec.fiducial.is_some(),
            sightings: Vec::new(),
            masked_beams: 0,
            scans: 0,
            mask: Vec::new(),
        }
    }

    /// Takes one reading of its own sensors.
    pub fn observe(&mut self, reading: &ScanReading) {
        self.scans += 1;
        let mask = if self.mutual_detection && !reading.detections.is_empty() {
            let hit = teammate_beams(
                &self.layout,
                &reading.ranges,
                &reading.detections,
                &mut self.mask,
            );
            self.masked_beams += hit as u64;
            (hit > 0).then_some(self.mask.as_slice())
        } else {
            None
        };
        let pose = self
            .slam
            .process(reading.time, &reading.odometry, &reading.ranges, mask);
        self.sightings
            .extend(reading.detections.iter().map(|d| Sighting {
                time: reading.time,
                teammate: d.teammate,
                relative: d.relative_pose(),
                own_pose: pose,
            }));
    }

    /// Its SLAM.
    pub fn slam(&self) -> &GridSlam {
        &self.slam
    }

    /// Its SLAM trajectory.
    pub fn trajectory(&self) -> &[TrajectoryPoint] {
        self.slam.trajectory()
    }

    /// Every teammate it has seen, in time order.
    pub fn sightings(&self) -> &[Sighting] {
        &self.sightings
    }

    /// Scans taken so far: the version of its map.
    pub fn scans(&self) -> u64 {
        self.scans
    }

    /// Beams left out of its map because they hit a detected teammate.
    pub fn masked_beams(&self) -> u64 {
        self.masked_beams
    }

    /// Whether it leaves detected teammates out of its map.
    pub fn mutual_detection(&self) -> bool {
        self.mutual_detection
    }
}

/// Marks in `mask` the beams whose return lies on a detected teammate's body; returns how many.
pub fn teammate_beams(
    layout: &BeamLayout,
    ranges: &[f32],
    detections: &[Detection],
    mask: &mut Vec<bool>,
) -> usize {
    mask.clear();
    mask.resize(ranges.len(), false);
    let bodies: Vec<(f64, f64, f64)> = detections
        .iter()
        .map(|d| {
            let (s, c) = d.bearing.sin_cos();
            (d.range * c, d.range * s, d.radius + TEAMMATE_MARGIN_M)
        })
        .collect();
    let mut count = 0;
    for (i, &r) in ranges.iter().enumerate() {
        if !r.is_finite() {
            continue;
        }
        let a = layout.first_bearing + i as f64 * layout.increment;
        let (s, c) = a.sin_cos();
        let end = layout.mount * nalgebra::Point2::new(f64::from(r) * c, f64::from(r) * s);
        let (x, y) = (end.x, end.y);
        if bodies
            .iter()
            .any(|&(bx, by, reach)| (x - bx).hypot(y - by) <= reach)
        {
            mask[i] = true;
            count += 1;
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_beams_ending_on_the_teammate_are_masked() {
        // Eight beams, 45° apart, starting straight ahead.
        let layout = BeamLayout::centred(0.0, std::f64::consts::FRAC_PI_4, 10.0);
        // A teammate 2 m ahead (radius 0.2): beam 0 ends on its near side; beam 4 (behind) ends
        // on a wall 2 m away; beam 1 passes it by.
        let mut ranges = vec![3.0f32; 8];
        ranges[0] = 1.8;
        ranges[4] = 2.0;
        ranges[2] = f32::INFINITY;
        let seen = [Detection {
            teammate: 1,
            range: 2.02,
            bearing: 0.01,
            heading: 0.0,
            radius: 0.2,
        }];
        let mut mask = Vec::new();
        assert_eq!(teammate_beams(&layout, &ranges, &seen, &mut mask), 1);
        assert_eq!(
            mask,
            [true, false, false, false, false, false, false, false]
        );
        assert_eq!(teammate_beams(&layout, &ranges, &[], &mut mask), 0);
        assert!(mask.iter().all(|m| !m));
    }
}
