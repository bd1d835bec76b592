//! A live session recorded as a rosbag2 bag that rviz2, Foxglove and `ros2 bag play` open
//! (`mrmap run --bag run.mcap`, and the viewer's Save). Per robot `r`: `/r/scan`, `/r/odom` (the noisy odometry),
//! `/r/ground_truth` (the true pose, in `world`), `/r/map` (whenever the robot sends its map, and
//! at the end), and on `/tf` `r/odom → r/base_link` and `r/map → r/odom` (from its SLAM). On
//! `/tf_static`: each laser's mount and each robot's map frame in `world` (its start pose), and the
//! global map's frame `map`. Then `/map` (the global map) and `/clock`.
//!
//! The bag is an observer's record, like the run's pictures: the truth in it reaches no robot.

use super::Step;
use crate::error::Result;
use crate::exchange::{Event, Exchange};
use crate::grid::OccupancyGrid;
use crate::pose::Pose2;
use crate::robot::RobotAgent;
use crate::ros2::bag_writer::MessageSink;
use crate::ros2::msgs::nanos_of_seconds;
use crate::ros2::{
    Clock, Header, LaserScan, OccupancyGridMsg, Odometry, Pose3, Qos, TfMessage, Time,
    TransformStamped,
};
use crate::scenario::{LidarSpec, Scenario};

/// See the module doc; the messages go to `S`, a bag being written or a journal in memory.
#[derive(Debug, Clone)]
pub struct SessionBag<S> {
    writer: S,
    names: Vec<String>,
    lidars: Vec<LidarSpec>,
    /// Republished whole with the global map's frame at the end: a late subscriber to the
    /// transient-local `/tf_static` gets only its last message.
    statics: Vec<TransformStamped>,
    events_seen: usize,
}

impl<S: MessageSink> SessionBag<S> {
    /// Starts recording into `writer`, with the static transforms known before the run.
    pub fn new(mut writer: S, scenario: &Scenario, starts: &[Pose2]) -> Result<Self> {
        let names: Vec<String> = scenario.robots.iter().map(|r| r.name.clone()).collect();
        let lidars: Vec<LidarSpec> = scenario.robots.iter().map(|r| r.lidar).collect();
        for name in &names {
            writer.declare::<LaserScan>(&format!("/{name}/scan"), Qos::Sensor)?;
            writer.declare::<Odometry>(&format!("/{name}/odom"), Qos::Reliable)?;
            writer.declare::<Odometry>(&format!("/{name}/ground_truth"), Qos::Reliable)?;
            writer.declare::<OccupancyGridMsg>(&format!("/{name}/map"), Qos::Latched)?;
        }
        writer.declare::<TfMessage>("/tf", Qos::Reliable)?;
        writer.declare::<Clock>("/clock", Qos::Reliable)?;
        writer.declare::<OccupancyGridMsg>("/map", Qos::Latched)?;
        let mut statics = Vec::new();
        for (i, name) in names.iter().enumerate() {
            statics.push(TransformStamped::planar(
                0,
                &format!("{name}/base_link"),
                &format!("{name}/laser"),
                &lidars[i].mount_pose(),
            ));
            statics.push(TransformStamped::planar(
                0,
                "world",
                &format!("{name}/map"),
                &starts[i],
            ));
        }
        writer.put(
            "/tf_static",
            Qos::Latched,
            0,
            &TfMessage {
                transforms: statics.clone(),
            },
        )?;
        Ok(Self {
            writer,
            names,
            lidars,
            statics,
            events_seen: 0,
        })
    }

    /// Where the messages go.
    pub fn sink(&self) -> &S {
        &self.writer
    }

    /// Records one simulation step that ended at `time`: its scans, the odometry and truth at
    /// them, the SLAM's correction, the maps sent, the clock.
    pub fn step(
        &mut self,
        time: f64,
        done: &Step,
        robots: &[RobotAgent],
        exchange: &Exchange,
    ) -> Result<()> {
        self.sensors(done, Some(robots))?;
        let events = exchange.events();
        for e in &events[self.events_seen.min(events.len())..] {
            if let Event::Send { from, time, .. } = e
                && let Some(i) = self.names.iter().position(|n| n == from)
                && let Some(map) = robots[i].slam().map()
            {
                let ns = nanos_of_seconds(*time);
                let msg = OccupancyGridMsg::of_map(map, ns, &format!("{from}/map"));
                self.writer
                    .put(&format!("/{from}/map"), Qos::Latched, ns, &msg)?;
            }
        }
        self.events_seen = events.len();
        self.clock(time)
    }

    /// Records one step of a simulation whose robots think elsewhere (`mrmap robot`): only what
    /// their sensors and the truth give, and the clock.
    pub fn sensor_step(&mut self, time: f64, done: &Step) -> Result<()> {
        self.sensors(done, None)?;
        self.clock(time)
    }

    fn clock(&mut self, time: f64) -> Result<()> {
        let ns = nanos_of_seconds(time);
        self.writer.put(
            "/clock",
            Qos::Reliable,
            ns,
            &Clock {
                clock: Time::from_nanos(ns),
            },
        )
    }

    /// The step's scans with the odometry and truth at them; with the robots' software, each
    /// one's SLAM correction on `/tf`.
    fn sensors(&mut self, done: &Step, robots: Option<&[RobotAgent]>) -> Result<()> {
        for reading in &done.readings {
            let i = reading.robot;
            let name = &self.names[i];
            let ns = nanos_of_seconds(reading.time);
            let lidar = &self.lidars[i];
            let (first, increment) = lidar.beam_angles();
            let beams = reading.ranges.len();
            self.writer.put(
                &format!("/{name}/scan"),
                Qos::Sensor,
                ns,
                &LaserScan {
                    header: Header::at(ns, &format!("{name}/laser")),
                    angle_min: first as f32,
                    angle_max: (first + beams.saturating_sub(1) as f64 * increment) as f32,
                    angle_increment: increment as f32,
                    time_increment: 0.0,
                    scan_time: (1.0 / lidar.rate_hz) as f32,
                    range_min: 0.0,
                    range_max: lidar.max_range as f32,
                    ranges: reading.ranges.clone(),
                    intensities: Vec::new(),
                },
            )?;
            let base = format!("{name}/base_link");
            let odom_frame = format!("{name}/odom");
            self.writer.put(
                &format!("/{name}/odom"),
                Qos::Reliable,
                ns,
                &Odometry {
                    header: Header::at(ns, &odom_frame),
                    child_frame_id: base.clone(),
                    pose: Pose3::from_planar(&reading.odometry),
                    ..Odometry::default()
                },
            )?;
            self.writer.put(
                &format!("/{name}/ground_truth"),
                Qos::Reliable,
                ns,
                &Odometry {
                    header: Header::at(ns, "world"),
                    child_frame_id: base.clone(),
                    pose: Pose3::from_planar(&done.truth_before[i]),
                    ..Odometry::default()
                },
            )?;
            let mut transforms = vec![TransformStamped::planar(
                ns,
                &odom_frame,
                &base,
                &reading.odometry,
            )];
            if let Some(estimate) = robots.and_then(|r| r[i].trajectory().last())
                && estimate.time == reading.time
            {
                let map_to_odom = estimate.pose * reading.odometry.inverse();
                transforms.push(TransformStamped::planar(
                    ns,
                    &format!("{name}/map"),
                    &odom_frame,
                    &map_to_odom,
                ));
            }
            self.writer
                .put("/tf", Qos::Reliable, ns, &TfMessage { transforms })?;
        }
        Ok(())
    }

    /// Adds each robot's final map and the global map (in the frame of robot `global.1`, whose
    /// start pose places it in `world`), and hands the messages' sink back.
    pub fn close(
        mut self,
        time: f64,
        robot_maps: &[Option<&OccupancyGrid>],
        global: Option<(&OccupancyGrid, usize)>,
    ) -> Result<S> {
        let ns = nanos_of_seconds(time);
        for (name, map) in self.names.iter().zip(robot_maps) {
            if let Some(map) = map {
                let msg = OccupancyGridMsg::of_map(map, ns, &format!("{name}/map"));
                self.writer
                    .put(&format!("/{name}/map"), Qos::Latched, ns, &msg)?;
            }
        }
        if let Some((map, frame_of)) = global {
            let frame = format!("{}/map", self.names[frame_of]);
            let mut transforms = std::mem::take(&mut self.statics);
            transforms.push(TransformStamped::planar(
                ns,
                &frame,
                "map",
                &Pose2::identity(),
            ));
            self.writer
                .put("/tf_static", Qos::Latched, ns, &TfMessage { transforms })?;
            self.writer.put(
                "/map",
                Qos::Latched,
                ns,
                &OccupancyGridMsg::of_map(map, ns, "map"),
            )?;
        }
        Ok(self.writer)
    }
}
