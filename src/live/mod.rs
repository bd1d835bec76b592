//! A scenario stepped live: the simulation, each robot's software (SLAM fed by its own sensors)
//! and the map exchange, advanced one simulation step at a time. The headless run and the viewer
//! both drive it; it writes nothing, so each decides what to record.

pub mod bag;
pub mod control;

use crate::error::Result;
use crate::exchange::{Channel, Exchange, Published};
use crate::pose::{Pose2, position};
use crate::robot::RobotAgent;
use crate::scenario::{Scenario, builtin};
use crate::sensing::ScanReading;
use crate::sim::Simulation;
use crate::world::World;
use std::time::Instant;

/// What one step produced.
#[derive(Debug, Clone)]
pub struct Step {
    /// Every robot's true pose at the start of the step (when its scan, if any, was taken).
    pub truth_before: Vec<Pose2>,
    /// The scans taken in the step.
    pub readings: Vec<ScanReading>,
    /// The merges made public in the step.
    pub published: Vec<Published>,
}

/// See the module doc.
pub struct LiveSession {
    scenario: Scenario,
    world: World,
    sim: Simulation,
    robots: Vec<RobotAgent>,
    exchange: Exchange,
    names: Vec<String>,
    /// Wall time spent in the robots' SLAM (s).
    pub slam_seconds: f64,
    /// Wall time spent exchanging and merging maps (s).
    pub exchange_seconds: f64,
}

impl LiveSession {
    /// The scenario at time 0: its world loaded, robots placed (bad placements are errors).
    pub fn new(scenario: Scenario) -> Result<Self> {
        let world = builtin::load_world(&scenario)?;
        let sim = Simulation::new(&scenario, &world)?;
        let robots = scenario
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| RobotAgent::new(i, r))
            .collect();
        let names: Vec<String> = scenario.robots.iter().map(|r| r.name.clone()).collect();
        let exchange = Exchange::new(
            scenario.exchange,
            names.clone(),
            scenario.robots.iter().map(|r| r.slam.resolution).collect(),
        );
        Ok(Self {
            scenario,
            world,
            sim,
            robots,
            exchange,
            names,
            slam_seconds: 0.0,
            exchange_seconds: 0.0,
        })
    }

    /// One simulation step: physics and sensors, each robot's software on its own readings,
    /// then the exchange (the radio reads the true positions; the robots only what arrives).
    pub fn step(&mut self) -> Step {
        let truth_before: Vec<Pose2> = (0..self.sim.robot_count())
            .map(|i| self.sim.truth(i).pose)
            .collect();
        let readings = self.sim.step();
        let t = Instant::now();
        // Each robot's SLAM is its own: the robots think in parallel, in step with the world.
        let mut work: Vec<(&mut RobotAgent, Vec<_>)> =
            self.robots.iter_mut().map(|r| (r, Vec::new())).collect();
        for reading in &readings {
            work[reading.robot].1.push(reading);
        }
        crate::parallel::for_each_mut(&mut work, |(robot, readings)| {
            for reading in readings.iter() {
                robot.observe(reading);
            }
        });
        self.slam_seconds += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let positions: Vec<_> = (0..self.sim.robot_count())
            .map(|i| position(&self.sim.truth(i).pose))
            .collect();
        let channel = Channel {
            world: &self.world,
            positions: &positions,
        };
        let published = self.exchange.tick(self.sim.time(), &self.robots, &channel);
        self.exchange_seconds += t.elapsed().as_secs_f64();
        Step {
            truth_before,
            readings,
            published,
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The simulation (the truth).
    pub fn sim(&self) -> &Simulation {
        &self.sim
    }

    /// Drives robot `i` at (v, ω) instead of its script while `Some`.
    pub fn set_override(&mut self, i: usize, command: Option<(f64, f64)>) {
        self.sim.set_override(i, command);
    }

    /// Each robot's software.
    pub fn robots(&self) -> &[RobotAgent] {
        &self.robots
    }

    /// The exchange.
    pub fn exchange(&self) -> &Exchange {
        &self.exchange
    }

    /// Robot names, in index order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.sim.time()
    }
}
