//! The simulation loop: teleop commands → drive limits → physics → odometry and lidar.

use super::bodies::BodyIndex;
use super::drive::{DiffDrive, Teleop};
use super::fiducial::{Fiducial, Target};
use super::lidar::{Body, Lidar};
use super::odometry::Odometry;
use super::physics::Physics;
use super::wander::Wander;
use crate::error::Result;
use crate::pose::{Pose2, position};
use crate::scenario::{RobotSpec, Scenario};
pub use crate::sensing::ScanReading;
use crate::world::{RayCaster, World};

struct SimRobot {
    spec: RobotSpec,
    drive: DiffDrive,
    teleop: Teleop,
    override_command: Option<(f64, f64)>,
    odometry: Odometry,
    lidar: Lidar,
    fiducial: Option<Fiducial>,
    next_scan: f64,
    truth: Pose2,
    distance: f64,
    collisions: u32,
    touching: bool,
}

/// Per-robot facts of the truth, for the report and the scorer.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotTruth {
    /// Name.
    pub name: String,
    /// True pose now.
    pub pose: Pose2,
    /// Odometry pose now (in the odometry frame).
    pub odometry: Pose2,
    /// Distance travelled (m).
    pub distance: f64,
    /// Number of times the robot came into contact with a wall or another robot.
    pub collisions: u32,
}

/// Free space (m) kept beyond a robot's reach in a step before the physics may skip its
/// substeps: well above the contact engine's prediction distance (2 mm).
const CONTACT_MARGIN: f64 = 0.05;
/// Robots beyond which every step takes its substeps (see `Simulation::clear_of_contact`).
const CLEARANCE_CROWD: usize = 64;

/// Scans due at once from which they are spread over the cores. The pool's threads are started
/// once, but a sleeping one can take longer to wake than a scan takes. Handed over, two robots of
/// Stage's `simple.world` ran 0.78-1.27 times as fast as on one thread, depending on the hour
/// (the calling thread's one scan often did not cover the wait); three robots ran 1.09-1.22
/// times as fast (its two scans did).
const PARALLEL_SCANS: usize = 3;

/// A running simulation.
pub struct Simulation {
    dt: f64,
    time: f64,
    steps: u64,
    caster: RayCaster,
    physics: Physics,
    robots: Vec<SimRobot>,
}

impl Simulation {
    /// Builds the simulation of `scenario` in `world`, with the scenario's seed. The placement of
    /// robots is checked first.
    pub fn new(scenario: &Scenario, world: &World) -> Result<Self> {
        scenario.check_placement(world)?;
        let starts: Vec<(Pose2, f64)> = scenario
            .robots
            .iter()
            .map(|r| (r.start, r.radius))
            .collect();
        let robots = scenario
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| SimRobot {
                spec: r.clone(),
                drive: DiffDrive::new(r.limits),
                teleop: Teleop::new(r.script.clone(), r.limits, Wander::new(scenario.seed, i)),
                override_command: None,
                odometry: Odometry::new(r.odometry, r.start, scenario.seed, i),
                lidar: Lidar::new(r.lidar, scenario.seed, i),
                fiducial: r.fiducial.map(|f| Fiducial::new(f, scenario.seed, i)),
                next_scan: 0.0,
                truth: r.start,
                distance: 0.0,
                collisions: 0,
                touching: false,
            })
            .collect();
        Ok(Self {
            dt: scenario.dt,
            time: 0.0,
            steps: 0,
            caster: RayCaster::new(world),
            physics: Physics::new(world, scenario.dt, &starts),
            robots,
        })
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The time step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// The specification of robot `i`.
    pub fn robot_spec(&self, i: usize) -> &RobotSpec {
        &self.robots[i].spec
    }

    /// True once every robot's script has ended.
    pub fn scripts_finished(&self) -> bool {
        self.robots.iter().all(|r| r.teleop.finished())
    }

    /// Replaces robot `i`'s script command by (v, ω) until cleared with `None` (keyboard teleop).
    pub fn set_override(&mut self, i: usize, command: Option<(f64, f64)>) {
        self.robots[i].override_command = command;
    }

    /// The truth about robot `i`. Only the scorer, the report and the viewer may ask.
    pub fn truth(&self, i: usize) -> RobotTruth {
        let r = &self.robots[i];
        RobotTruth {
            name: r.spec.name.clone(),
            pose: r.truth,
            odometry: r.odometry.pose(),
            distance: r.distance,
            collisions: r.collisions,
        }
    }

    /// Takes the scans due now, then advances the world by one step. The scans are returned in
    /// robot order.
    pub fn step(&mut self) -> Vec<ScanReading> {
        let readings = self.sense();
        let mut next = readings.iter().peekable();
        let mut speeds = Vec::with_capacity(self.robots.len());
        for (i, r) in self.robots.iter_mut().enumerate() {
            let scan = next
                .next_if(|reading| reading.robot == i)
                .map(|reading| reading.ranges.as_slice());
            let (cv, cw) = match r.override_command {
                Some(c) => c,
                None => r.teleop.command(&r.truth, self.dt, scan),
            };
            let (v, w) = r.drive.update(cv, cw, self.dt);
            self.physics.set_velocity(i, v, w);
            speeds.push(v);
        }
        let clear = self.clear_of_contact(&speeds);
        self.physics.step(clear);
        self.steps += 1;
        // Rounded to the nanosecond: 0.1 s steps otherwise print as 90.10000000000001 s.
        self.time = (self.steps as f64 * self.dt * 1e9).round() / 1e9;
        for (i, r) in self.robots.iter_mut().enumerate() {
            let new_pose = self.physics.pose(i);
            r.distance += (position(&new_pose) - position(&r.truth)).norm();
            r.truth = new_pose;
            r.odometry.update(&new_pose);
            let touching = self.physics.touching(i);
            if touching && !r.touching {
                r.collisions += 1;
            }
            r.touching = touching;
        }
        readings
    }

    /// True when no robot, moving at `speeds` (m/s) for one step, can come within
    /// [`CONTACT_MARGIN`] of a wall or of another robot: the physics may then take the step
    /// whole. Walls are judged by the ray caster's distance field (a lower bound on the
    /// distance). Crowds larger than [`CLEARANCE_CROWD`] always take substeps: in a crowd some
    /// pair is nearly always close, and the pairwise test would grow with its square.
    fn clear_of_contact(&self, speeds: &[f64]) -> bool {
        if self.robots.len() > CLEARANCE_CROWD {
            return false;
        }
        let reach =
            |i: usize| self.robots[i].spec.radius + speeds[i].abs() * self.dt + CONTACT_MARGIN;
        let walls_clear = self.robots.iter().enumerate().all(|(i, r)| {
            let p = position(&r.truth);
            self.caster.clearance(p.x, p.y) > reach(i)
        });
        walls_clear
            && (0..self.robots.len()).all(|i| {
                (i + 1..self.robots.len()).all(|j| {
                    let apart =
                        (position(&self.robots[i].truth) - position(&self.robots[j].truth)).norm();
                    apart > reach(i) + reach(j) - CONTACT_MARGIN
                })
            })
    }

    fn sense(&mut self) -> Vec<ScanReading> {
        // Half a step of slack keeps the scan schedule exact despite rounding of the clock.
        let now = self.time + 0.5 * self.dt;
        if self.robots.iter().all(|r| r.next_scan > now) {
            return Vec::new();
        }
        let bodies: Vec<Body> = self
            .robots
            .iter()
            .map(|r| Body {
                center: position(&r.truth),
                radius: r.spec.radius,
            })
            .collect();
        let reach = self
            .robots
            .iter()
            .map(|r| r.spec.lidar.max_range)
            .fold(0.0, f64::max);
        let widest = bodies.iter().map(|b| b.radius).fold(0.0, f64::max);
        let index = BodyIndex::new(&bodies, reach + widest);
        let targets: Vec<Target> = self
            .robots
            .iter()
            .map(|r| Target {
                pose: r.truth,
                radius: r.spec.radius,
            })
            .collect();
        let time = self.time;
        let caster = &self.caster;
        let mut due: Vec<(usize, &mut SimRobot, Option<ScanReading>)> = self
            .robots
            .iter_mut()
            .enumerate()
            .filter(|(_, r)| r.next_scan <= now)
            .map(|(i, r)| (i, r, None))
            .collect();
        let scan = |(i, r, out): &mut (usize, &mut SimRobot, Option<ScanReading>)| {
            let i = *i;
            r.next_scan += 1.0 / r.spec.lidar.rate_hz;
            let mut near = Vec::new();
            index.near(&bodies, i, r.spec.lidar.max_range, &mut near);
            let others: Vec<Body> = near.iter().map(|&j| bodies[j]).collect();
            let sensor = r.truth * r.spec.lidar.mount_pose();
            let ranges = r.lidar.scan(caster, &sensor, &others);
            let detections = match &mut r.fiducial {
                Some(f) => f.detect(caster, &r.truth, i, &targets),
                None => Vec::new(),
            };
            *out = Some(ScanReading {
                robot: i,
                time,
                odometry: r.odometry.pose(),
                ranges,
                detections,
            });
        };
        // Each robot's scan draws only from its own streams, so scans may run on any thread.
        if due.len() >= PARALLEL_SCANS {
            crate::parallel::for_each_mut(&mut due, scan);
        } else {
            due.iter_mut().for_each(scan);
        }
        due.into_iter().filter_map(|(_, _, r)| r).collect()
    }
}
