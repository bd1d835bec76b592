//! The viewer's model: a live session with play, pause, single step and speed; a selected robot
//! driven by held keys (overriding its script while they are held); "merge now"; the maps saved.
//! It holds what the window draws but draws nothing: the UI sends [`Command`]s, applied between
//! frames, and reads the state back.

use super::LiveSession;
use super::bag::SessionBag;
use crate::error::{Error, Result};
use crate::exchange::{MergerId, Published};
use crate::grid::{MapServerMap, OccupancyGrid};
use crate::io::atomic::{StagedDir, write_json};
use crate::merge::command::{finest_resolution, merge_maps};
use crate::merge::temporal::PairState;
use crate::merge::{AlignOptions, AlignStatus, Alignment, Hypothesis};
use crate::pose::{Pose2, xy_theta};
use crate::ros2::bag_writer::BagJournal;
use crate::sensing::ScanReading;
use nalgebra::Point2;
use std::path::{Path, PathBuf};

/// What the UI asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Run the simulation.
    Play,
    /// Stop the simulation's clock.
    Pause,
    /// Play if paused, pause if playing.
    TogglePlay,
    /// One simulation step (meant for when paused).
    Step,
    /// Simulated seconds per wall-clock second while playing.
    SetSpeed(f64),
    /// The robot the keys drive, if any.
    Select(Option<usize>),
    /// The keys held for the selected robot: forward and turn in [−1, 1] (turn > 0 is to the
    /// left), scaled by its speed limits; both zero hands it back to its script.
    Drive {
        /// Forward (+) or back (−).
        forward: f64,
        /// Left (+) or right (−).
        turn: f64,
    },
    /// Merge every robot's current map now, whatever the exchange policy.
    MergeNow,
    /// Save every robot's map and the global map as map_server maps into a directory, with the
    /// session so far as a rosbag2 bag (`run.mcap`).
    SaveMaps(PathBuf),
    /// Wall-clock seconds since the last frame: the simulation catches up on them while playing.
    Advance(f64),
}

/// One pair of the global map's merge.
#[derive(Debug, Clone, PartialEq)]
pub struct PairLine {
    /// First robot.
    pub a: usize,
    /// Second robot.
    pub b: usize,
    /// The aligner's verdict.
    pub status: AlignStatus,
    /// Acceptance index of the best hypothesis.
    pub acceptance: Option<f64>,
    /// Temporal validation state (merges over time only).
    pub state: Option<PairState>,
    /// The transform used (pose of b's map frame in a's), if any.
    pub transform: Option<(f64, f64, f64)>,
    /// The aligner's distinct hypotheses, best first (at most [`HYPOTHESES_SHOWN`]).
    pub hypotheses: Vec<Hypothesis>,
}

/// Hypotheses kept per pair for display.
pub const HYPOTHESES_SHOWN: usize = 3;

impl PairLine {
    /// The line of robots `a` and `b` aligned by `alignment`, with the transform in use.
    fn new(
        (a, b): (usize, usize),
        alignment: &Alignment,
        state: Option<PairState>,
        transform: Option<Pose2>,
    ) -> Self {
        Self {
            a,
            b,
            status: alignment.status,
            acceptance: alignment.hypotheses.first().map(|h| h.acceptance),
            state,
            transform: transform.map(|t| xy_theta(&t)),
            hypotheses: alignment
                .hypotheses
                .iter()
                .take(HYPOTHESES_SHOWN)
                .copied()
                .collect(),
        }
    }
}

/// The global map on show.
#[derive(Debug, Clone)]
pub struct GlobalView {
    /// The map, in the frame of `frame_of`'s map.
    pub map: OccupancyGrid,
    /// Changes whenever the map does.
    pub version: u64,
    /// Who made it: a robot, the server, or "merge now".
    pub made_by: String,
    /// The robot whose map frame it is in.
    pub frame_of: usize,
    /// When (simulated s).
    pub time: f64,
    /// Robots whose maps it holds.
    pub contributors: Vec<usize>,
    /// Its pairs.
    pub pairs: Vec<PairLine>,
}

/// The last scan of a robot, with the true pose it was taken from.
#[derive(Debug, Clone)]
pub struct LastScan {
    /// True pose at the scan.
    pub pose: Pose2,
    /// The scan.
    pub reading: ScanReading,
}

/// A scan's origin in the world and each beam's end with whether it hit something.
pub type Beams = (Point2<f64>, Vec<(Point2<f64>, bool)>);

/// Lines of the event log kept for display.
const LOG_LINES: usize = 200;

/// See the module doc.
pub struct Controller {
    session: LiveSession,
    truth_map: OccupancyGrid,
    playing: bool,
    speed: f64,
    selected: Option<usize>,
    owed_seconds: f64,
    /// At most this many simulation steps per frame: a slow machine falls behind the chosen
    /// speed rather than freezing the window.
    pub max_steps_per_frame: usize,
    last_scans: Vec<Option<LastScan>>,
    global: Option<GlobalView>,
    global_version: u64,
    /// The session so far, for Save's `run.mcap`.
    bag: SessionBag<BagJournal>,
    events_seen: usize,
    log: Vec<String>,
    message: String,
}

impl Controller {
    /// Paused at time 0, speed 1.
    pub fn new(session: LiveSession) -> Self {
        let n = session.names().len();
        let truth_map = session.world().to_map().to_occupancy();
        let starts: Vec<Pose2> = session.scenario().robots.iter().map(|r| r.start).collect();
        let bag = SessionBag::new(BagJournal::default(), session.scenario(), &starts)
            .expect("a journal takes every message");
        Self {
            session,
            bag,
            truth_map,
            playing: false,
            speed: 1.0,
            selected: None,
            owed_seconds: 0.0,
            max_steps_per_frame: 40,
            last_scans: vec![None; n],
            global: None,
            global_version: 0,
            events_seen: 0,
            log: Vec::new(),
            message: String::new(),
        }
    }

    /// Applies one command; an error (a bad speed, a failed merge or save) is for the UI to show.
    pub fn apply(&mut self, command: Command) -> Result<()> {
        match command {
            Command::Play => self.playing = true,
            Command::Pause => self.playing = false,
            Command::TogglePlay => self.playing = !self.playing,
            Command::Step => self.step(),
            Command::SetSpeed(s) => {
                if !(s.is_finite() && s > 0.0) {
                    return Err(Error::bad_input(
                        "speed",
                        format!("must be positive, not {s}"),
                    ));
                }
                self.speed = s;
            }
            Command::Select(i) => {
                if let Some(old) = self.selected
                    && Some(old) != i
                {
                    self.session.set_override(old, None);
                }
                self.selected = i.filter(|&i| i < self.robot_count());
            }
            Command::Drive { forward, turn } => {
                if let Some(i) = self.selected {
                    let limits = self.session.scenario().robots[i].limits;
                    let (f, t) = (forward.clamp(-1.0, 1.0), turn.clamp(-1.0, 1.0));
                    let command =
                        (f != 0.0 || t != 0.0).then_some((f * limits.v_max, t * limits.w_max));
                    self.session.set_override(i, command);
                }
            }
            Command::MergeNow => self.merge_now()?,
            Command::SaveMaps(dir) => {
                let dir = self.save_maps(&dir)?;
                self.message = format!("maps saved in {}", dir.display());
            }
            Command::Advance(wall) => self.advance(wall),
        }
        Ok(())
    }

    fn advance(&mut self, wall_seconds: f64) {
        if !(self.playing && wall_seconds.is_finite() && wall_seconds > 0.0) {
            return;
        }
        let dt = self.session.sim().dt();
        self.owed_seconds += wall_seconds * self.speed;
        let mut steps = 0;
        while self.owed_seconds >= dt - 1e-12 && steps < self.max_steps_per_frame {
            self.step();
            self.owed_seconds -= dt;
            steps += 1;
        }
        if steps == self.max_steps_per_frame {
            // Behind: what could not be simulated in time is dropped, not owed forever.
            self.owed_seconds = self.owed_seconds.min(dt);
        }
    }

    fn step(&mut self) {
        let done = self.session.step();
        self.bag
            .step(
                self.session.sim().time(),
                &done,
                self.session.robots(),
                self.session.exchange(),
            )
            .expect("a journal takes every message");
        for reading in done.readings {
            let (i, pose) = (reading.robot, done.truth_before[reading.robot]);
            self.last_scans[i] = Some(LastScan { pose, reading });
        }
        self.take_published(&done.published);
        let events = self.session.exchange().events();
        for e in &events[self.events_seen..] {
            self.log.push(e.summary());
        }
        self.events_seen = events.len();
        if self.log.len() > LOG_LINES {
            self.log.drain(..self.log.len() - LOG_LINES);
        }
    }

    /// The exchange's newest map with the most robots in it becomes the global map.
    fn take_published(&mut self, published: &[Published]) {
        for p in published {
            let holds = p.view.contributors.len();
            let current = self.global.as_ref().map_or(0, |g| g.contributors.len());
            if holds < current.max(1) {
                continue;
            }
            let frame_of = match p.by {
                MergerId::Robot(i) => i,
                MergerId::Server => p.view.owners.first().copied().unwrap_or(0),
            };
            let pairs = p
                .round
                .pairs
                .iter()
                .map(|pair| {
                    PairLine::new(
                        (pair.a, pair.b),
                        &pair.alignment,
                        Some(pair.state),
                        pair.transform,
                    )
                })
                .collect();
            self.global_version += 1;
            self.global = Some(GlobalView {
                map: p.view.fused.clone(),
                version: self.global_version,
                made_by: self.session.exchange().merger_name(p.by),
                frame_of,
                time: p.time,
                contributors: p.view.contributors.clone(),
                pairs,
            });
        }
    }

    /// Merges every robot's current SLAM map at the finest robot cell size, in robot 0's frame
    /// (or the first robot that has a map).
    fn merge_now(&mut self) -> Result<()> {
        let held: Vec<(usize, OccupancyGrid)> = self
            .session
            .robots()
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.slam().map().map(|m| (i, m.cropped(2))))
            .collect();
        if held.len() < 2 {
            self.message = "merge now: fewer than two robots have a map yet".into();
            return Ok(());
        }
        let maps: Vec<OccupancyGrid> = held.iter().map(|(_, m)| m.clone()).collect();
        let outcome = merge_maps(
            &maps,
            &AlignOptions::default(),
            finest_resolution(&maps),
            self.session.exchange().fusion(),
            &[],
        )?;
        let contributors: Vec<usize> = held
            .iter()
            .zip(&outcome.joined.poses)
            .filter(|(_, p)| p.is_some())
            .map(|((i, _), _)| *i)
            .collect();
        let pairs = outcome
            .alignments
            .iter()
            .map(|((a, b), al, _)| {
                PairLine::new((held[*a].0, held[*b].0), al, None, al.transform())
            })
            .collect();
        self.message = format!(
            "merge now at {:.1} s: {} of {} maps joined",
            self.time(),
            contributors.len(),
            held.len()
        );
        self.global_version += 1;
        self.global = Some(GlobalView {
            map: outcome.fused,
            version: self.global_version,
            made_by: "merge now".into(),
            frame_of: held[0].0,
            time: self.time(),
            contributors,
            pairs,
        });
        Ok(())
    }

    /// Shows `map` (in robot `frame_of`'s map frame) as the global map, e.g. one merged offline,
    /// until the next merge replaces it.
    pub fn show_global(&mut self, map: OccupancyGrid, made_by: &str, frame_of: usize) {
        self.global_version += 1;
        self.global = Some(GlobalView {
            map,
            version: self.global_version,
            made_by: made_by.into(),
            frame_of: frame_of.min(self.robot_count().saturating_sub(1)),
            time: self.time(),
            contributors: Vec::new(),
            pairs: Vec::new(),
        });
    }

    /// Writes `robots/<name>/map.yaml` for every robot with a map and `global.yaml` (if there is
    /// a global map) into `dir`, all at once (staged, then renamed), with `view.json` saying when.
    pub fn save_maps(&self, dir: &Path) -> Result<PathBuf> {
        let staged = StagedDir::new(dir, "view.json")?;
        for (r, name) in self.session.robots().iter().zip(self.session.names()) {
            if let Some(map) = r.slam().map() {
                let sub = staged.path(format!("robots/{name}"))?;
                std::fs::create_dir_all(&sub).map_err(|e| Error::output(&sub, e))?;
                MapServerMap::from_occupancy(&map.cropped(2)).save(&sub.join("map.yaml"), None)?;
            }
        }
        if let Some(g) = &self.global {
            MapServerMap::from_occupancy(&g.map).save(&staged.path("global.yaml")?, None)?;
        }
        let maps: Vec<Option<&OccupancyGrid>> = self
            .session
            .robots()
            .iter()
            .map(|r| r.slam().map())
            .collect();
        self.bag
            .clone()
            .close(
                self.time(),
                &maps,
                self.global.as_ref().map(|g| (&g.map, g.frame_of)),
            )?
            .write_bag(&staged.path("run.mcap")?)?;
        write_json(
            &staged.path("view.json")?,
            &serde_json::json!({
                "scenario": self.session.scenario().name,
                "seed": self.session.scenario().seed,
                "sim_seconds": self.time(),
                "global": self.global.as_ref().map(|g| serde_json::json!({
                    "made_by": g.made_by,
                    "frame": self.session.names()[g.frame_of],
                    "maps": g.contributors.iter().map(|&i| &self.session.names()[i]).collect::<Vec<_>>(),
                })),
            }),
        )?;
        staged.commit()
    }

    /// The session (read only: changes go through [`Self::apply`]).
    pub fn session(&self) -> &LiveSession {
        &self.session
    }

    /// The world as a map (for display).
    pub fn truth_map(&self) -> &OccupancyGrid {
        &self.truth_map
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.session.time()
    }

    /// Whether the clock runs.
    pub fn playing(&self) -> bool {
        self.playing
    }

    /// Simulated seconds per wall second.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The robot the keys drive.
    pub fn selected(&self) -> Option<usize> {
        self.selected
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.session.names().len()
    }

    /// Robot `i`'s true pose.
    pub fn true_pose(&self, i: usize) -> Pose2 {
        self.session.sim().truth(i).pose
    }

    /// Robot `i`'s SLAM pose placed in the world by its true start pose (for display: the robot
    /// itself only knows its map frame).
    pub fn estimated_pose(&self, i: usize) -> Pose2 {
        self.session.scenario().robots[i].start * self.session.robots()[i].slam().pose()
    }

    /// Robot `i`'s body radius (m).
    pub fn radius(&self, i: usize) -> f64 {
        self.session.scenario().robots[i].radius
    }

    /// Robot `i`'s map and its version (changes whenever the map does).
    pub fn robot_map(&self, i: usize) -> Option<(&OccupancyGrid, u64)> {
        let r = &self.session.robots()[i];
        r.slam().map().map(|m| (m, r.scans()))
    }

    /// The end points of robot `i`'s last scan's beams in the world, each with whether it hit
    /// something (max-range beams end at the range limit).
    pub fn beams(&self, i: usize) -> Option<Beams> {
        let last = self.last_scans[i].as_ref()?;
        let spec = &self.session.scenario().robots[i].lidar;
        let (first, increment) = spec.beam_angles();
        let origin = last.pose * Point2::origin();
        let (_, _, heading) = xy_theta(&last.pose);
        let ends = last
            .reading
            .ranges
            .iter()
            .enumerate()
            .map(|(k, &r)| {
                let hit = r.is_finite();
                let range = if hit { r as f64 } else { spec.max_range };
                let a = heading + first + k as f64 * increment;
                (
                    origin + nalgebra::Vector2::new(a.cos(), a.sin()) * range,
                    hit,
                )
            })
            .collect();
        Some((origin, ends))
    }

    /// The global map, once there is one.
    pub fn global(&self) -> Option<&GlobalView> {
        self.global.as_ref()
    }

    /// The exchange's events so far, oldest first (the last [`LOG_LINES`]).
    pub fn log(&self) -> &[String] {
        &self.log
    }

    /// What the last "merge now" or "save" did (empty before either).
    pub fn message(&self) -> &str {
        &self.message
    }
}
