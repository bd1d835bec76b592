//! The scenario file format and its validation.

use super::checker::Checker;
use super::exchange::{ExchangeFile, ExchangeSpec, FiducialFile, FiducialSpec};
use crate::error::{Error, Result};
use crate::pose::{Pose2, pose, position};
use crate::world::World;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Where the world comes from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// The raster image (PNG or PGM), relative to the scenario file.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// World-frame position (m) of the image's bottom-left corner.
    #[serde(default)]
    pub origin: [f64; 2],
    /// Place the image as Stage places a floorplan instead (its dark pixels' bounding box scaled
    /// to a size and centred on a pose); `resolution` is then the raster's cell, not the pixel.
    #[serde(default)]
    pub stage_floorplan: Option<StageFloorplanSpec>,
    /// Static boxes (Stage's models that are not robots), drawn into the raster as walls.
    #[serde(default)]
    pub boxes: Vec<BoxSpec>,
}

/// How Stage places a floorplan bitmap: the `[world.stage_floorplan]` table.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StageFloorplanSpec {
    /// Metres the dark pixels' bounding box is scaled to, `[x, y]` (Stage's `size`).
    pub size: [f64; 2],
    /// Centre and heading of that box in the world, `[x, y, heading_deg]` (Stage's `pose`).
    #[serde(default)]
    pub pose: [f64; 3],
    /// A wall along the box's edge (Stage's `boundary 1`).
    #[serde(default)]
    pub boundary: bool,
}

/// A static box obstacle: `{ size = [x, y], pose = [x, y, heading_deg] }`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Its sides (m).
    pub size: [f64; 2],
    /// Its centre and heading (degrees).
    #[serde(default)]
    pub pose: [f64; 3],
}

/// Speed and acceleration limits of a differential-drive base.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveLimits {
    /// Largest forward or backward speed (m/s).
    pub v_max: f64,
    /// Largest turn rate (rad/s).
    pub w_max: f64,
    /// Largest linear acceleration (m/s²).
    pub a_max: f64,
    /// Largest angular acceleration (rad/s²).
    pub alpha_max: f64,
}

impl Default for DriveLimits {
    /// A Pioneer-class base: 0.5 m/s, 90 °/s.
    fn default() -> Self {
        Self {
            v_max: 0.5,
            w_max: std::f64::consts::FRAC_PI_2,
            a_max: 1.0,
            alpha_max: 3.0,
        }
    }
}

/// A planar laser range finder.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSpec {
    /// Number of beams per scan.
    pub beams: usize,
    /// Field of view (radians; `fov_deg`, in degrees, in the file), centred on the heading.
    #[serde(rename = "fov_deg", default = "sick_fov_deg")]
    pub fov: f64,
    /// Largest measurable range (m); beyond it a beam reports no return.
    pub max_range: f64,
    /// Standard deviation of the Gaussian range noise (m).
    pub noise_sigma: f64,
    /// Scans per second.
    pub rate_hz: f64,
    /// Where the laser sits on the robot, `[x, y, heading]` in the robot's frame (m, m, radians;
    /// degrees in the file). Default at the robot's centre, looking ahead.
    pub mount: [f64; 3],
}

/// The file's default field of view (degrees): the `sicklaser`'s.
fn sick_fov_deg() -> f64 {
    180.0
}

/// The laser of a robot without a `lidar` table, as the file would give it (degrees).
fn file_lidar() -> LidarSpec {
    LidarSpec {
        fov: sick_fov_deg(),
        ..LidarSpec::default()
    }
}

impl Default for LidarSpec {
    /// Stage's `sicklaser` (the laser of the seed's simulated Pioneers): 180 beams over 180°,
    /// 8 m, 10 Hz; with 1 cm range noise.
    fn default() -> Self {
        Self {
            beams: 180,
            fov: std::f64::consts::PI,
            max_range: 8.0,
            noise_sigma: 0.01,
            rate_hz: 10.0,
            mount: [0.0; 3],
        }
    }
}

impl LidarSpec {
    /// The laser's pose in the robot's frame.
    pub fn mount_pose(&self) -> Pose2 {
        pose(self.mount[0], self.mount[1], self.mount[2])
    }

    /// Bearing of the first beam and the angle between beams (radians). A full circle has no
    /// duplicate beam at +π; a partial fan has beams at both of its edges.
    pub fn beam_angles(&self) -> (f64, f64) {
        let full = (self.fov - std::f64::consts::TAU).abs() < 1e-9;
        let increment = if full || self.beams == 1 {
            self.fov / self.beams as f64
        } else {
            self.fov / (self.beams - 1) as f64
        };
        let first = if self.beams == 1 {
            0.0
        } else {
            -self.fov / 2.0
        };
        (first, increment)
    }
}

/// The four α of the odometry motion model (Thrun, Burgard & Fox, *Probabilistic Robotics*,
/// table 5.6): the variance of each noisy motion component is a sum of squared motions times α.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Rotation noise from rotation.
    pub alpha1: f64,
    /// Rotation noise from translation.
    pub alpha2: f64,
    /// Translation noise from translation.
    pub alpha3: f64,
    /// Translation noise from rotation.
    pub alpha4: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        Self {
            alpha1: 0.02,
            alpha2: 0.005,
            alpha3: 0.02,
            alpha4: 0.005,
        }
    }
}

/// How a robot maps (its grid SLAM): the `[robots.slam]` table.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSpec {
    /// Cell size of the robot's map (m). Default 0.04 (the seed's classroom maps).
    pub resolution: f64,
    /// A preallocated map of `[width, height]` cells centred on the start pose (the seed's 1248 or
    /// 544); absent, the map grows as needed.
    pub size_cells: Option<[usize; 2]>,
    /// Half-width of the scan matcher's translation window (m). Default 0.3.
    pub search_window_m: f64,
    /// Half-width of the scan matcher's rotation window (degrees). Default 15.
    pub search_window_deg: f64,
    /// Beams with no return clear free space up to this range (m). Default 4.
    pub no_return_clear_range: f64,
    /// Width of the scan matcher's likelihood kernel (cells). Default 1: simulated walls are exact
    /// lines (real logs want 1.5, the default of `mrmap slam`).
    pub field_sigma_cells: f64,
    /// Close loops (a pose graph over the scans, closures against submaps, the published map
    /// rebuilt from the optimised poses), as `mrmap slam` does unless `--no-loop-closure`; a
    /// closure far from the estimate waits for another submap's to agree
    /// (`LoopClosureOptions::for_simulator`). Default false: the front end alone, matching the
    /// whole map, still maps a room best (classroom-two, seeds 1–6: robot_0's ATE 0.021–0.031 m
    /// against 0.030–0.045 m with loop closure, the global F1 0.88–0.96 against 0.85–0.92).
    pub loop_closure: bool,
}

impl Default for SlamSpec {
    fn default() -> Self {
        Self {
            resolution: 0.04,
            size_cells: None,
            search_window_m: 0.3,
            search_window_deg: 15.0,
            no_return_clear_range: 4.0,
            field_sigma_cells: 1.0,
            loop_closure: false,
        }
    }
}

/// One step of a teleop script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScriptStep {
    /// Drive at (v, ω) for a duration, as a person holding keys.
    Velocity {
        /// Forward speed (m/s).
        v: f64,
        /// Turn rate (rad/s).
        w: f64,
        /// Seconds.
        duration: f64,
    },
    /// Drive to a world point with the waypoint controller.
    Goto {
        /// Target x (m).
        x: f64,
        /// Target y (m).
        y: f64,
        /// Arrival distance (m).
        tolerance: f64,
        /// Give up after this many seconds (an unreachable point must not stall the run).
        timeout: f64,
    },
    /// Wander as Stage's example controller does (`examples/ctrl/wander.cc`): cruise, and turn
    /// away from what the laser sees ahead, for a duration (to the end of the run if infinite).
    Wander {
        /// Seconds.
        duration: f64,
    },
}

/// A robot of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// Unique name.
    pub name: String,
    /// Start pose in the world frame.
    pub start: Pose2,
    /// Radius of the disc body (m).
    pub radius: f64,
    /// Drive limits.
    pub limits: DriveLimits,
    /// The laser.
    pub lidar: LidarSpec,
    /// Odometry noise.
    pub odometry: OdometryNoise,
    /// The robot's SLAM.
    pub slam: SlamSpec,
    /// Its teammate detector; absent, mutual detection is off for this robot.
    pub fiducial: Option<FiducialSpec>,
    /// The teleop script; empty means the robot stays where it is.
    pub script: Vec<ScriptStep>,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file it was read from.
    pub path: PathBuf,
    /// Scenario name (the `name` key, or the file's stem).
    pub name: String,
    /// The world.
    pub world: WorldSpec,
    /// Simulation time step (s).
    pub dt: f64,
    /// Simulated seconds; `None` runs until every script has ended.
    pub duration: Option<f64>,
    /// Seed of every random source.
    pub seed: u64,
    /// The robots.
    pub robots: Vec<RobotSpec>,
    /// True for a scenario compiled into the binary (its world is drawn in code).
    pub builtin: bool,
    /// Cell size of the global (merged) map (m); the `global_resolution` key, default 0.01 as in
    /// the seed.
    pub global_resolution: f64,
    /// How the robots share their maps.
    pub exchange: ExchangeSpec,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    world: WorldSpec,
    #[serde(default = "default_dt")]
    dt: f64,
    duration: Option<f64>,
    #[serde(default)]
    seed: u64,
    global_resolution: Option<f64>,
    exchange: Option<ExchangeFile>,
    #[serde(default)]
    robots: Vec<RobotFile>,
}

fn default_dt() -> f64 {
    0.1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StartFile {
    x: f64,
    y: f64,
    #[serde(default)]
    theta_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    name: String,
    start: StartFile,
    #[serde(default = "default_radius")]
    radius: f64,
    #[serde(default)]
    limits: DriveLimits,
    #[serde(default = "file_lidar")]
    lidar: LidarSpec,
    #[serde(default)]
    odometry: OdometryNoise,
    #[serde(default)]
    slam: SlamSpec,
    fiducial: Option<FiducialFile>,
    #[serde(default)]
    script: Vec<StepFile>,
}

fn default_radius() -> f64 {
    0.18
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StepFile {
    v: Option<f64>,
    w: Option<f64>,
    duration: Option<f64>,
    goto: Option<[f64; 2]>,
    tolerance: Option<f64>,
    timeout: Option<f64>,
    wander: Option<bool>,
}

/// Largest allowed simulated duration, so that a typo cannot start a run of years.
const MAX_DURATION: f64 = 24.0 * 3600.0;

impl Scenario {
    /// Reads and validates a scenario file (the world image is not opened here).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::bad_input(path, format!("cannot read scenario: {e}")))?;
        Self::parse(path, &text)
    }

    /// Parses and validates scenario text; `path` names the file in errors and anchors relative paths.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let file: ScenarioFile = toml::from_str(text)
            .map_err(|e| Error::bad_input(path, format!("invalid scenario: {e}")))?;
        let c = Checker::new(path);
        c.positive("world.resolution", file.world.resolution)?;
        c.finite("world.origin[0]", file.world.origin[0])?;
        c.finite("world.origin[1]", file.world.origin[1])?;
        let dt = c.positive("dt", file.dt)?;
        if dt > 1.0 {
            return Err(c.fail("dt", format!("must be at most 1 s, found {dt}")));
        }
        let duration = match file.duration {
            Some(d) => {
                c.positive("duration", d)?;
                if d > MAX_DURATION {
                    return Err(c.fail(
                        "duration",
                        format!("must be at most {MAX_DURATION} s, found {d}"),
                    ));
                }
                Some(d)
            }
            None => None,
        };
        let base = path.parent().unwrap_or(Path::new("."));
        let mut world = file.world;
        world.image = base.join(&world.image);
        if let Some(fp) = &world.stage_floorplan {
            if world.origin != [0.0, 0.0] {
                return Err(c.fail(
                    "world.origin",
                    "a Stage floorplan is placed by `stage_floorplan.pose`, not by `origin`",
                ));
            }
            c.positive("world.stage_floorplan.size[0]", fp.size[0])?;
            c.positive("world.stage_floorplan.size[1]", fp.size[1])?;
            for (k, v) in fp.pose.iter().enumerate() {
                c.finite(&format!("world.stage_floorplan.pose[{k}]"), *v)?;
            }
        }
        for (i, b) in world.boxes.iter().enumerate() {
            c.positive(&format!("world.boxes[{i}].size[0]"), b.size[0])?;
            c.positive(&format!("world.boxes[{i}].size[1]"), b.size[1])?;
            for (k, v) in b.pose.iter().enumerate() {
                c.finite(&format!("world.boxes[{i}].pose[{k}]"), *v)?;
            }
        }
        let mut robots = Vec::with_capacity(file.robots.len());
        for (i, r) in file.robots.into_iter().enumerate() {
            let robot = Self::robot(&c, i, r)?;
            if robot.lidar.rate_hz * dt > 1.0 + 1e-9 {
                return Err(c.fail(
                    &format!("robots[{i}].lidar.rate_hz"),
                    format!(
                        "{} Hz is faster than the simulation step (dt = {dt} s)",
                        robot.lidar.rate_hz
                    ),
                ));
            }
            robots.push(robot);
        }
        if robots.is_empty() {
            return Err(c.fail("robots", "a scenario needs at least one robot ([[robots]])"));
        }
        if duration.is_none()
            && let Some(i) = robots.iter().position(|r| {
                r.script
                    .iter()
                    .any(|s| matches!(s, ScriptStep::Wander { duration } if duration.is_infinite()))
            })
        {
            return Err(c.fail(
                &format!("robots[{i}].script"),
                "a wander step without a duration needs the scenario's `duration`",
            ));
        }
        for (i, r) in robots.iter().enumerate() {
            if let Some(j) = robots[..i].iter().position(|o| o.name == r.name) {
                return Err(c.fail(
                    &format!("robots[{i}].name"),
                    format!("`{}` is already the name of robots[{j}]", r.name),
                ));
            }
        }
        let name = file.name.unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        Ok(Self {
            path: path.to_path_buf(),
            name,
            world,
            dt,
            duration,
            seed: file.seed,
            robots,
            builtin: false,
            global_resolution: {
                let r = c.positive("global_resolution", file.global_resolution.unwrap_or(0.01))?;
                if r < 0.001 {
                    return Err(c.fail(
                        "global_resolution",
                        format!("{r} m is finer than a millimetre"),
                    ));
                }
                r
            },
            exchange: match file.exchange {
                Some(e) => e.check(&c)?,
                None => ExchangeSpec::default(),
            },
        })
    }

    fn robot(c: &Checker, i: usize, r: RobotFile) -> Result<RobotSpec> {
        let f = |field: &str| format!("robots[{i}].{field}");
        if r.name.trim().is_empty() || r.name.contains(['/', '\\']) || r.name.starts_with('.') {
            return Err(c.fail(
                &f("name"),
                format!(
                    "`{}` cannot name a robot (it names its output folder)",
                    r.name
                ),
            ));
        }
        let x = c.finite(&f("start.x"), r.start.x)?;
        let y = c.finite(&f("start.y"), r.start.y)?;
        let theta = c
            .finite(&f("start.theta_deg"), r.start.theta_deg)?
            .to_radians();
        let radius = c.positive(&f("radius"), r.radius)?;
        let l = r.limits;
        c.positive(&f("limits.v_max"), l.v_max)?;
        c.positive(&f("limits.w_max"), l.w_max)?;
        c.positive(&f("limits.a_max"), l.a_max)?;
        c.positive(&f("limits.alpha_max"), l.alpha_max)?;
        let mut lidar = r.lidar;
        if lidar.beams == 0 || lidar.beams > 100_000 {
            return Err(c.fail(
                &f("lidar.beams"),
                format!("must be between 1 and 100000, found {}", lidar.beams),
            ));
        }
        c.positive(&f("lidar.fov_deg"), lidar.fov)?;
        if lidar.fov > 360.0 {
            return Err(c.fail(
                &f("lidar.fov_deg"),
                format!("must be at most 360, found {}", lidar.fov),
            ));
        }
        lidar.fov = lidar.fov.to_radians();
        c.positive(&f("lidar.max_range"), lidar.max_range)?;
        c.non_negative(&f("lidar.noise_sigma"), lidar.noise_sigma)?;
        c.positive(&f("lidar.rate_hz"), lidar.rate_hz)?;
        for (k, v) in lidar.mount.iter().enumerate() {
            c.finite(&f(&format!("lidar.mount[{k}]")), *v)?;
        }
        lidar.mount[2] = lidar.mount[2].to_radians();
        let o = r.odometry;
        for (name, a) in [
            ("alpha1", o.alpha1),
            ("alpha2", o.alpha2),
            ("alpha3", o.alpha3),
            ("alpha4", o.alpha4),
        ] {
            c.non_negative(&f(&format!("odometry.{name}")), a)?;
        }
        let m = r.slam;
        c.positive(&f("slam.resolution"), m.resolution)?;
        if m.resolution < 0.001 {
            return Err(c.fail(
                &f("slam.resolution"),
                format!("{} m is finer than a millimetre", m.resolution),
            ));
        }
        if let Some([w, h]) = m.size_cells
            && (w == 0 || h == 0 || w.saturating_mul(h) > 100_000_000)
        {
            return Err(c.fail(
                &f("slam.size_cells"),
                format!("[{w}, {h}] must be positive and at most 10^8 cells"),
            ));
        }
        c.positive(&f("slam.search_window_m"), m.search_window_m)?;
        c.positive(&f("slam.search_window_deg"), m.search_window_deg)?;
        c.non_negative(&f("slam.no_return_clear_range"), m.no_return_clear_range)?;
        c.positive(&f("slam.field_sigma_cells"), m.field_sigma_cells)?;
        let fiducial = match r.fiducial {
            Some(fs) => Some(fs.check(c, &f("fiducial"))?),
            None => None,
        };
        let mut script = Vec::with_capacity(r.script.len());
        for (k, s) in r.script.into_iter().enumerate() {
            let sf = |field: &str| f(&format!("script[{k}].{field}"));
            let step = match (s.goto, s.v, s.w, s.duration) {
                _ if s.wander == Some(true) => {
                    if s.goto.is_some()
                        || s.v.is_some()
                        || s.w.is_some()
                        || s.tolerance.is_some()
                        || s.timeout.is_some()
                    {
                        return Err(c.fail(
                            &f(&format!("script[{k}]")),
                            "a wander step is {wander = true, duration} (duration optional: to the end of the run)",
                        ));
                    }
                    ScriptStep::Wander {
                        duration: match s.duration {
                            Some(d) => c.positive(&sf("duration"), d)?,
                            None => f64::INFINITY,
                        },
                    }
                }
                (Some([gx, gy]), None, None, None) if s.wander.is_none() => {
                    let tolerance = c.positive(&sf("tolerance"), s.tolerance.unwrap_or(0.05))?;
                    let timeout = c.positive(&sf("timeout"), s.timeout.unwrap_or(120.0))?;
                    ScriptStep::Goto {
                        x: c.finite(&sf("goto[0]"), gx)?,
                        y: c.finite(&sf("goto[1]"), gy)?,
                        tolerance,
                        timeout,
                    }
                }
                (None, v, w, Some(d))
                    if s.tolerance.is_none() && s.timeout.is_none() && s.wander.is_none() =>
                {
                    ScriptStep::Velocity {
                        v: c.finite(&sf("v"), v.unwrap_or(0.0))?,
                        w: c.finite(&sf("w"), w.unwrap_or(0.0))?,
                        duration: c.positive(&sf("duration"), d)?,
                    }
                }
                _ => {
                    return Err(c.fail(
                        &f(&format!("script[{k}]")),
                        "a step is {v, w, duration}, {goto = [x, y], tolerance, timeout} or {wander = true, duration}",
                    ));
                }
            };
            script.push(step);
        }
        Ok(RobotSpec {
            name: r.name,
            start: pose(x, y, theta),
            radius,
            limits: l,
            lidar,
            odometry: o,
            slam: m,
            fiducial,
            script,
        })
    }

    /// Checks that every robot starts inside the world, clear of walls and of every other robot.
    pub fn check_placement(&self, world: &World) -> Result<()> {
        for (i, r) in self.robots.iter().enumerate() {
            let p = position(&r.start);
            let field = format!("robots[{i}].start");
            if !world.contains_disc(&p, r.radius) {
                return Err(Error::bad_input(
                    &self.path,
                    format!(
                        "{field}: robot `{}` at ({}, {}) is outside the world",
                        r.name, p.x, p.y
                    ),
                ));
            }
            if world.disc_hits_wall(&p, r.radius) {
                return Err(Error::bad_input(
                    &self.path,
                    format!(
                        "{field}: robot `{}` at ({}, {}) with radius {} m overlaps a wall",
                        r.name, p.x, p.y, r.radius
                    ),
                ));
            }
            for (j, o) in self.robots[..i].iter().enumerate() {
                if (position(&o.start) - p).norm() < o.radius + r.radius {
                    return Err(Error::bad_input(
                        &self.path,
                        format!(
                            "{field}: robot `{}` overlaps robots[{j}] (`{}`)",
                            r.name, o.name
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Simulated seconds of the run: `duration` if given, else the end of the longest script
    /// (waypoint steps count with their timeout, the controller ends them earlier when it arrives).
    pub fn script_end(&self) -> f64 {
        self.robots
            .iter()
            .map(|r| {
                r.script
                    .iter()
                    .map(|s| match s {
                        ScriptStep::Velocity { duration, .. } => *duration,
                        ScriptStep::Goto { timeout, .. } => *timeout,
                        ScriptStep::Wander { duration } => *duration,
                    })
                    .sum::<f64>()
            })
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
world = { image = "w.png", resolution = 0.05 }
[[robots]]
name = "a"
start = { x = 1.0, y = 1.0, theta_deg = 90 }
script = [ { v = 0.5, duration = 2.0 }, { goto = [2.0, 2.0] } ]
"#;

    #[test]
    fn minimal_scenario_gets_defaults() {
        let s = Scenario::parse(Path::new("dir/s.toml"), MINIMAL).unwrap();
        assert_eq!(s.name, "s");
        assert_eq!(s.dt, 0.1);
        assert_eq!(s.world.image, Path::new("dir/w.png"));
        let r = &s.robots[0];
        assert!((r.start.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // A robot made in code with the defaults has the laser a file without a `lidar` table
        // gets (the file gives degrees, the loaded spec radians).
        assert_eq!(r.lidar, LidarSpec::default());
        assert_eq!(r.lidar.beams, 180);
        assert!((r.lidar.fov - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(r.script.len(), 2);
        assert!(matches!(r.script[1], ScriptStep::Goto { tolerance, .. } if tolerance == 0.05));
    }

    #[test]
    fn bad_values_name_their_field() {
        let cases = [
            ("dt = nan\n", "dt"),
            ("dt = -0.1\n", "dt"),
            ("duration = inf\n", "duration"),
            ("bogus = 1\n", "bogus"),
            ("global_resolution = 0.0001\n", "global_resolution"),
            ("global_resolution = nan\n", "global_resolution"),
        ];
        let fine = MINIMAL.replace("start = ", "slam = { resolution = 1e-6 }\nstart = ");
        let err = Scenario::parse(Path::new("s.toml"), &fine)
            .unwrap_err()
            .to_string();
        assert!(err.contains("robots[0].slam.resolution"), "{err}");
        for (prefix, field) in cases {
            let text = format!("{prefix}{MINIMAL}");
            let err = Scenario::parse(Path::new("s.toml"), &text)
                .unwrap_err()
                .to_string();
            assert!(err.contains(field) && err.starts_with("s.toml"), "{err}");
        }
        let replace = [
            ("x = 1.0", "x = nan", "robots[0].start.x"),
            (
                "duration = 2.0",
                "duration = 0.0",
                "robots[0].script[0].duration",
            ),
            (
                "{ goto = [2.0, 2.0] }",
                "{ goto = [2.0, 2.0], v = 1.0 }",
                "robots[0].script[1]",
            ),
            ("resolution = 0.05", "resolution = 0", "world.resolution"),
            ("theta_deg = 90", "theta_deg = 90, z = 3", "z"),
        ];
        for (from, to, field) in replace {
            let text = MINIMAL.replace(from, to);
            let err = Scenario::parse(Path::new("s.toml"), &text)
                .unwrap_err()
                .to_string();
            assert!(err.contains(field), "{to}: {err}");
        }
        let twice = format!("{MINIMAL}[[robots]]\nname = \"a\"\nstart = {{ x = 3.0, y = 1.0 }}\n");
        let err = Scenario::parse(Path::new("s.toml"), &twice)
            .unwrap_err()
            .to_string();
        assert!(err.contains("robots[1].name"), "{err}");
        let lidar = MINIMAL.replace("script", "lidar = { rate_hz = 0 }\nscript");
        let err = Scenario::parse(Path::new("s.toml"), &lidar)
            .unwrap_err()
            .to_string();
        assert!(err.contains("robots[0].lidar.rate_hz"), "{err}");
    }

    #[test]
    fn beam_angles_cover_the_field_of_view() {
        let full = LidarSpec {
            beams: 4,
            fov: std::f64::consts::TAU,
            ..LidarSpec::default()
        };
        let (a0, inc) = full.beam_angles();
        assert!(
            (a0 + std::f64::consts::PI).abs() < 1e-12
                && (inc - std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
        let fan = LidarSpec {
            beams: 181,
            fov: std::f64::consts::PI,
            ..LidarSpec::default()
        };
        let (a0, inc) = fan.beam_angles();
        assert!((a0 + 180.0 * inc - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
