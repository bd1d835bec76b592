//! The run whose robots think in other processes (`mrmap run --ros2 --robot-process`): the
//! simulation alone, its sensors published live for `mrmap robot` processes to map and a merge
//! node to merge. It writes what the simulation knows (truth map, trajectories, scan log, a
//! report); the maps are the robots' and the merge node's to write.

use super::{LiveTopics, RunOptions, log_lidars, pace_to, progress_bar, run_length};
use super::{wire_session, write_truth_rows};
use crate::error::{Error, Result};
use crate::io::atomic::{StagedDir, write_json};
use crate::io::scan_log;
use crate::live::Step;
use crate::pose::{JsonPose, Pose2};
use crate::scenario::{Scenario, builtin};
use crate::sim::Simulation;
use std::io::{BufWriter, Write};
use std::time::Instant;

/// `report.json` of such a run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SensorRunReport {
    /// Scenario name.
    pub scenario: String,
    /// Its file.
    pub scenario_file: String,
    /// Seed.
    pub seed: u64,
    /// Step (s).
    pub dt: f64,
    /// Steps simulated.
    pub steps: u64,
    /// Simulated time (s).
    pub sim_seconds: f64,
    /// Wall time (s).
    pub wall_seconds: f64,
    /// Always true: the robots' software ran elsewhere.
    pub robots_elsewhere: bool,
    /// Each robot: its name, its scans published, and where its map frame lies in the world.
    pub robots: Vec<PublishedRobot>,
}

/// One robot of a [`SensorRunReport`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct PublishedRobot {
    /// Its name: its topics are `/<name>/…`.
    pub name: String,
    /// Scans published on `/<name>/scan`.
    pub scans: u64,
    /// Its start pose: its odometry's, and so its map's, frame in the world.
    pub start: JsonPose,
}

/// Runs `scenario`'s simulation to its end, publishing it live on `live`'s domain.
pub fn run(mut scenario: Scenario, opts: &RunOptions, live: LiveTopics) -> Result<SensorRunReport> {
    if opts.bag.is_some() {
        return Err(Error::bad_input(
            "--bag",
            "with --robot-process the robots' SLAM is not in this process: record the run with \
             `ros2 bag record`, or run without --robot-process",
        ));
    }
    let (total_steps, stop_when_scripts_end) = run_length(&mut scenario, opts)?;
    let world = builtin::load_world(&scenario)?;
    let mut sim = Simulation::new(&scenario, &world)?;
    let staged = StagedDir::new(&opts.out, "report.json")?;
    let create = |name: &str| -> Result<(std::path::PathBuf, BufWriter<std::fs::File>)> {
        let p = staged.path(name)?;
        let f = std::fs::File::create(&p).map_err(|e| Error::output(&p, e))?;
        Ok((p, BufWriter::with_capacity(1 << 20, f)))
    };
    let (traj_path, mut traj) = create("trajectories.csv")?;
    let (scan_path, mut scans) = create("scans.log")?;
    let traj_err = |e| Error::output(&traj_path, e);
    let scan_err = |e| Error::output(&scan_path, e);
    writeln!(
        traj,
        "time,robot,true_x,true_y,true_theta,odom_x,odom_y,odom_theta"
    )
    .map_err(traj_err)?;
    let names: Vec<String> = scenario.robots.iter().map(|r| r.name.clone()).collect();
    scan_log::write_header(&mut scans, &log_lidars(&scenario)).map_err(scan_err)?;
    let starts: Vec<Pose2> = scenario.robots.iter().map(|r| r.start).collect();
    let mut session = wire_session(live, &scenario, &starts)?;
    let mut published = vec![0u64; names.len()];
    let bar = progress_bar(opts.progress, total_steps);
    let started = Instant::now();
    write_truth_rows(&mut traj, &sim).map_err(traj_err)?;
    for step in 0..total_steps {
        let truth_before: Vec<Pose2> = (0..sim.robot_count()).map(|i| sim.truth(i).pose).collect();
        let readings = sim.step();
        for reading in &readings {
            scan_log::write_scan(&mut scans, &names, reading).map_err(scan_err)?;
            published[reading.robot] += 1;
        }
        write_truth_rows(&mut traj, &sim).map_err(traj_err)?;
        let done = Step {
            truth_before,
            readings,
            published: Vec::new(),
        };
        session.sensor_step(sim.time(), &done)?;
        pace_to(live.pace, sim.time(), started);
        if step % 64 == 0 {
            bar.set_position(step);
        }
        if stop_when_scripts_end && sim.scripts_finished() {
            break;
        }
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    traj.flush().map_err(traj_err)?;
    scans.flush().map_err(scan_err)?;
    world.to_map().save(&staged.path("truth.yaml")?, None)?;
    let report = SensorRunReport {
        scenario: scenario.name.clone(),
        scenario_file: scenario.path.display().to_string(),
        seed: scenario.seed,
        dt: scenario.dt,
        steps: (sim.time() / scenario.dt).round() as u64,
        sim_seconds: sim.time(),
        wall_seconds,
        robots_elsewhere: true,
        robots: names
            .iter()
            .zip(&published)
            .zip(&starts)
            .map(|((name, &scans), start)| PublishedRobot {
                name: name.clone(),
                scans,
                start: start.into(),
            })
            .collect(),
    };
    write_json(&staged.path("report.json")?, &report)?;
    super::finish_live(session.close(sim.time(), &[], None)?);
    staged.commit()?;
    Ok(report)
}
