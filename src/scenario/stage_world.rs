//! A Stage worldfile as an mrmap scenario: the floorplan model becomes the world (placed as Stage
//! places it), every `position` model a robot with its laser and fiducial detector, the other
//! static models boxes; `resolution` is the raster's cell, `interval_sim` the step, `quit_time`
//! the duration. What mrmap cannot honour is listed, one warning line for the whole file.
//!
//! The result is scenario TOML, so that `mrmap convert` shows exactly what was understood and a
//! sidecar TOML (`X.toml` beside `X.world`, or `--with`) can add scripts, SLAM and exchange.

use super::Scenario;
use super::worldfile::{Entity, Property, Value, Worldfile};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use toml::{Table, Value as Toml};

/// Settings that only draw things (Stage's GUI): accepted and ignored without a word.
const DISPLAY_ONLY: [&str; 14] = [
    "gui_nose",
    "gui_grid",
    "gui_move",
    "gui_outline",
    "gui_movemask",
    "trail_length",
    "trail_interval",
    "color_rgba",
    "show_data",
    "show_clock",
    "show_clock_interval",
    "say",
    "speedup",
    "paused",
];

/// A run of a world with no `quit_time` (Stage runs it until closed), in simulated seconds.
pub const DEFAULT_DURATION_S: f64 = 600.0;

/// A worldfile understood: the scenario as TOML and what was left out.
#[derive(Debug, Clone)]
pub struct Conversion {
    /// The scenario, as a scenario file would hold it (paths relative to the worldfile).
    pub scenario: Table,
    /// Each value mrmap cannot honour, with the model it belongs to.
    pub not_honoured: Vec<String>,
    /// Choices made where the worldfile says nothing (the default duration, a robot's laser).
    pub notes: Vec<String>,
}

impl Conversion {
    /// What to tell the user about `world`: the warning line, then a line per note.
    pub fn lines(&self, world: &Path) -> Vec<String> {
        let mut lines: Vec<String> = self.warning(world).into_iter().collect();
        lines.extend(
            self.notes
                .iter()
                .map(|n| format!("note: {}: {n}", world.display())),
        );
        lines
    }

    /// The one warning line for the whole file, if anything was left out.
    pub fn warning(&self, world: &Path) -> Option<String> {
        if self.not_honoured.is_empty() {
            return None;
        }
        Some(format!(
            "warning: {}: not honoured: {}",
            world.display(),
            self.not_honoured.join("; ")
        ))
    }
}

/// Reads a worldfile and converts it.
pub fn convert(path: &Path) -> Result<Conversion> {
    let world = Worldfile::load(path)?;
    Converter::new(path).convert(&world)
}

/// Converts worldfile text; `path` names it in errors and anchors its includes and bitmaps.
pub fn convert_text(path: &Path, text: &str) -> Result<Conversion> {
    let world = Worldfile::parse(path, text)?;
    Converter::new(path).convert(&world)
}

/// The scenario of a worldfile, with `sidecar` (a partial scenario TOML) applied over it; the
/// sidecar defaults to `X.toml` beside `X.world` when that exists.
pub fn load(path: &Path, sidecar: Option<&Path>) -> Result<(Scenario, Conversion)> {
    let mut conversion = convert(path)?;
    let beside = path.with_extension("toml");
    let sidecar = match sidecar {
        Some(s) => Some(s.to_path_buf()),
        None => beside.exists().then_some(beside),
    };
    if let Some(extra) = &sidecar {
        let text = std::fs::read_to_string(extra)
            .map_err(|e| Error::bad_input(extra, format!("cannot read sidecar: {e}")))?;
        let table: Table = toml::from_str(&text)
            .map_err(|e| Error::bad_input(extra, format!("invalid sidecar TOML: {e}")))?;
        apply_sidecar(&mut conversion.scenario, table, extra)?;
    }
    let text = toml::to_string(&conversion.scenario).expect("a table serialises");
    Ok((Scenario::parse(path, &text)?, conversion))
}

/// The scenario file `mrmap convert` writes to `out`: the converted world (with `sidecar`
/// applied), its image path relative to `out`'s folder, headed by what was left out. It is
/// checked by reading it back as `out` would be read. Returns the conversion too, for what to
/// tell the user.
pub fn scenario_text(
    path: &Path,
    sidecar: Option<&Path>,
    out: &Path,
) -> Result<(String, Conversion)> {
    if path.extension().is_none_or(|e| e != "world") {
        return Err(Error::bad_input(
            path,
            "`convert` reads a Stage worldfile (`.world`), and this is not one",
        ));
    }
    // `load` has applied the sidecar (given or beside the world) to the table.
    let (_, mut conversion) = load(path, sidecar)?;
    let world = conversion
        .scenario
        .get_mut("world")
        .and_then(Toml::as_table_mut)
        .expect("a converted world has a world table");
    let image = world
        .get("image")
        .and_then(Toml::as_str)
        .expect("a converted world names its image");
    let from_world = path.parent().unwrap_or(Path::new(".")).join(image);
    let out_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let rewritten = relative_to(&from_world, out_dir);
    world.insert(
        "image".into(),
        Toml::String(rewritten.to_string_lossy().into_owned()),
    );
    let mut text = format!(
        "# The scenario of the Stage worldfile {}, as mrmap understood it (`mrmap convert`).\n",
        path.display()
    );
    for line in conversion.not_honoured.iter().chain(&conversion.notes) {
        text.push_str(&format!("# {line}\n"));
    }
    text.push_str(&toml::to_string(&conversion.scenario).expect("a table serialises"));
    Scenario::parse(out, &text)?;
    Ok((text, conversion))
}

/// `target` as a path relative to `base` where both resolve, else `target` made absolute (where
/// it resolves).
fn relative_to(target: &Path, base: &Path) -> PathBuf {
    let Ok(t) = target.canonicalize() else {
        return target.to_path_buf();
    };
    let Ok(b) = base.canonicalize() else {
        return t;
    };
    let (tc, bc): (Vec<_>, Vec<_>) = (t.components().collect(), b.components().collect());
    let common = tc.iter().zip(&bc).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..bc.len() {
        rel.push("..");
    }
    for c in &tc[common..] {
        rel.push(c);
    }
    rel
}

/// The sidecar's keys replace the worldfile's; a `[[robots]]` entry names a robot of the world
/// and replaces (or adds) that robot's keys, its `lidar` table key by key.
fn apply_sidecar(scenario: &mut Table, sidecar: Table, file: &Path) -> Result<()> {
    for (key, value) in sidecar {
        match (key.as_str(), value) {
            ("robots", Toml::Array(entries)) => {
                for (i, entry) in entries.into_iter().enumerate() {
                    let Toml::Table(entry) = entry else {
                        return Err(Error::bad_input(
                            file,
                            format!("robots[{i}]: must be a table"),
                        ));
                    };
                    let Some(Toml::String(name)) = entry.get("name") else {
                        return Err(Error::bad_input(
                            file,
                            format!("robots[{i}]: needs the `name` of a robot of the world"),
                        ));
                    };
                    let name = name.clone();
                    let robots = scenario
                        .get_mut("robots")
                        .and_then(Toml::as_array_mut)
                        .expect("a converted world has robots");
                    let Some(robot) = robots
                        .iter_mut()
                        .filter_map(Toml::as_table_mut)
                        .find(|r| r.get("name").and_then(Toml::as_str) == Some(name.as_str()))
                    else {
                        return Err(Error::bad_input(
                            file,
                            format!("robots[{i}].name: the world has no robot `{name}`"),
                        ));
                    };
                    for (k, v) in entry {
                        match (robot.get_mut(&k), v) {
                            (Some(Toml::Table(old)), Toml::Table(new)) if k == "lidar" => {
                                old.extend(new);
                            }
                            (_, v) => {
                                robot.insert(k, v);
                            }
                        }
                    }
                }
            }
            ("robots", _) => {
                return Err(Error::bad_input(
                    file,
                    "robots: must be an array of tables ([[robots]])",
                ));
            }
            ("world", Toml::Table(new)) => {
                let world = scenario
                    .get_mut("world")
                    .and_then(Toml::as_table_mut)
                    .expect("a converted world has a world table");
                world.extend(new);
            }
            (_, v) => {
                scenario.insert(key, v);
            }
        }
    }
    Ok(())
}

struct Converter {
    path: PathBuf,
    not_honoured: Vec<String>,
    notes: Vec<String>,
}

fn number(p: &Property, k: usize) -> Option<f64> {
    match p.values.get(k) {
        Some(Value::Number(n)) => Some(*n),
        _ => None,
    }
}

fn text(p: &Property) -> Option<&str> {
    match p.values.first() {
        Some(Value::Text(s)) | Some(Value::Word(s)) => Some(s),
        _ => None,
    }
}

fn floats(values: &[f64]) -> Toml {
    Toml::Array(values.iter().map(|&v| Toml::Float(v)).collect())
}

/// A pose property as (x, y, heading in degrees): Stage 4 writes `[x y z a]`, Stage 3 `[x y a]`.
fn pose_of(e: &Entity, key: &str) -> [f64; 3] {
    match e.get(key) {
        Some(p) if p.values.len() >= 4 => [
            number(p, 0).unwrap_or(0.0),
            number(p, 1).unwrap_or(0.0),
            number(p, 3).unwrap_or(0.0),
        ],
        Some(p) => [
            number(p, 0).unwrap_or(0.0),
            number(p, 1).unwrap_or(0.0),
            number(p, 2).unwrap_or(0.0),
        ],
        None => [0.0; 3],
    }
}

/// Composes two (x, y, heading°) poses: `b` given in the frame of `a`.
fn compose(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (s, c) = a[2].to_radians().sin_cos();
    [
        a[0] + c * b[0] - s * b[1],
        a[1] + s * b[0] + c * b[1],
        a[2] + b[2],
    ]
}

/// A laser found on a robot: samples, field of view (degrees), range, mount.
struct Laser {
    samples: f64,
    fov_deg: f64,
    range: [f64; 2],
    mount: [f64; 3],
    interval_ms: Option<f64>,
    label: String,
}

impl Converter {
    fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            not_honoured: Vec::new(),
            notes: Vec::new(),
        }
    }

    fn name_of(e: &Entity) -> String {
        match e.get("name").and_then(text) {
            Some(n) => n.to_string(),
            None => format!("{} at line {}", e.lineage[0], e.at.line),
        }
    }

    fn fail(&self, e: &Entity, message: impl std::fmt::Display) -> Error {
        Error::bad_input(&e.at.file, format!("line {}: {message}", e.at.line))
    }

    fn skip(&mut self, who: &str, what: impl std::fmt::Display) {
        self.not_honoured.push(format!("{who}: {what}"));
    }

    /// Names the properties of `e` that are not in `used` (nor display-only).
    fn leftovers(&mut self, who: &str, e: &Entity, used: &[&str]) {
        let left: Vec<String> = e
            .properties
            .iter()
            .map(|(n, _)| n.as_str())
            .filter(|n| !used.contains(n) && !DISPLAY_ONLY.contains(n))
            .map(|n| format!("`{n}`"))
            .collect();
        if !left.is_empty() {
            self.skip(who, left.join(", "));
        }
    }

    fn convert(mut self, world: &Worldfile) -> Result<Conversion> {
        let root = &world.root;
        let mut scenario = Table::new();
        let stem = self
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "world".into());
        scenario.insert("name".into(), Toml::String(stem));
        let resolution = root
            .get("resolution")
            .and_then(|p| number(p, 0))
            .unwrap_or(0.02);
        let interval_ms = root.get("interval_sim").and_then(|p| number(p, 0));
        if let Some(ms) = interval_ms {
            scenario.insert("dt".into(), Toml::Float(ms / 1000.0));
        }
        match root.get("quit_time").and_then(|p| number(p, 0)) {
            Some(t) if t > 0.0 => {
                scenario.insert("duration".into(), Toml::Float(t));
            }
            _ => {
                self.notes.push(format!(
                    "no quit_time: the run lasts {DEFAULT_DURATION_S} s (a sidecar's `duration` or --duration changes it)"
                ));
                scenario.insert("duration".into(), Toml::Float(DEFAULT_DURATION_S));
            }
        }
        let dt = interval_ms.map_or(0.1, |ms| ms / 1000.0);
        // `threads` and `window` tune Stage's own running and drawing.
        self.leftovers(
            "world",
            root,
            &[
                "resolution",
                "interval_sim",
                "quit_time",
                "threads",
                "interval_real",
            ],
        );
        let mut floorplan: Option<Table> = None;
        let mut boxes = Vec::new();
        let mut robots = Vec::new();
        for e in &root.children {
            match e.kind.as_str() {
                "window" => {}
                _ if e.get("bitmap").is_some() => {
                    if floorplan.is_some() {
                        let who = Self::name_of(e);
                        self.skip(&who, "a second floorplan (mrmap simulates the first)");
                        continue;
                    }
                    floorplan = Some(self.floorplan(e, resolution)?);
                }
                "position" => robots.push(self.robot(e, robots.len(), dt)?),
                "model" => self.obstacle(e, [0.0; 3], &mut boxes),
                _ => {
                    let who = Self::name_of(e);
                    let kind = e.kind.clone();
                    self.skip(&who, format!("a {kind} not on a robot is not simulated"));
                }
            }
        }
        let Some(mut world_table) = floorplan else {
            return Err(Error::bad_input(
                &self.path,
                "the worldfile has no floorplan (a model with a `bitmap`), so there are no walls to simulate",
            ));
        };
        if robots.is_empty() {
            return Err(Error::bad_input(
                &self.path,
                "the worldfile has no robot (a `position` model)",
            ));
        }
        if !boxes.is_empty() {
            world_table.insert("boxes".into(), Toml::Array(boxes));
        }
        scenario.insert("world".into(), Toml::Table(world_table));
        scenario.insert("robots".into(), Toml::Array(robots));
        Ok(Conversion {
            scenario,
            not_honoured: self.not_honoured,
            notes: self.notes,
        })
    }

    fn floorplan(&mut self, e: &Entity, resolution: f64) -> Result<Table> {
        let who = Self::name_of(e);
        let bitmap = e
            .get("bitmap")
            .and_then(text)
            .ok_or_else(|| self.fail(e, "`bitmap` must be a file name"))?;
        let dir = e.at.file.parent().unwrap_or(Path::new("."));
        let image = dir.join(bitmap);
        if !image.exists() {
            let at = e.get("bitmap").map_or(e.at.line, |p| p.at.line);
            return Err(Error::bad_input(
                &e.at.file,
                format!(
                    "line {at}: the floorplan's bitmap {} does not exist",
                    image.display()
                ),
            ));
        }
        let size = e
            .get("size")
            .ok_or_else(|| self.fail(e, "the floorplan needs a `size [x y z]`"))?;
        let (sx, sy) = (number(size, 0), number(size, 1));
        let (Some(sx), Some(sy)) = (sx, sy) else {
            return Err(self.fail(e, "the floorplan's `size` needs two numbers"));
        };
        let pose = pose_of(e, "pose");
        let boundary = e.get("boundary").and_then(|p| number(p, 0)).unwrap_or(0.0) != 0.0;
        if pose_of(e, "origin") != [0.0; 3] {
            self.skip(&who, "`origin` (the floorplan is centred on its pose)");
        }
        if e.get("obstacle_return").and_then(|p| number(p, 0)) == Some(0.0) {
            self.skip(
                &who,
                "`obstacle_return 0` (robots collide with mrmap's walls)",
            );
        }
        for key in ["ranger_return", "laser_return"] {
            if let Some(v) = e.get(key).and_then(|p| number(p, 0))
                && v <= 0.0
            {
                self.skip(&who, format!("`{key} {v}` (lasers see mrmap's walls)"));
            }
        }
        self.leftovers(
            &who,
            e,
            &[
                "name",
                "bitmap",
                "size",
                "pose",
                "boundary",
                "origin",
                "obstacle_return",
                "ranger_return",
                "laser_return",
                "color",
                "fiducial_return",
                "gripper_return",
                "blob_return",
            ],
        );
        let mut fp = Table::new();
        fp.insert("size".into(), floats(&[sx, sy]));
        fp.insert("pose".into(), floats(&pose));
        fp.insert("boundary".into(), Toml::Boolean(boundary));
        let mut world = Table::new();
        // The scenario's paths are relative to the worldfile named by the user; a floorplan
        // written in an include elsewhere keeps its bitmap found through the include's folder
        // (an absolute bitmap path stays as it is either way).
        let top = self.path.parent().unwrap_or(Path::new("."));
        let image_key = if dir == top {
            Path::new(bitmap)
        } else {
            &image
        };
        world.insert(
            "image".into(),
            Toml::String(image_key.to_string_lossy().into_owned()),
        );
        world.insert("resolution".into(), Toml::Float(resolution));
        world.insert("stage_floorplan".into(), Toml::Table(fp));
        Ok(world)
    }

    /// A static model (and its parts) as boxes, where it blocks robots.
    fn obstacle(&mut self, e: &Entity, parent: [f64; 3], boxes: &mut Vec<Toml>) {
        let at = compose(parent, pose_of(e, "pose"));
        let blocks = e.get("obstacle_return").and_then(|p| number(p, 0)) != Some(0.0);
        let size = e.get("size").map_or([0.1, 0.1], |p| {
            [number(p, 0).unwrap_or(0.1), number(p, 1).unwrap_or(0.1)]
        });
        if blocks && size[0] > 0.0 && size[1] > 0.0 {
            let mut t = Table::new();
            t.insert("size".into(), floats(&size));
            t.insert("pose".into(), floats(&at));
            boxes.push(Toml::Table(t));
        }
        let who = Self::name_of(e);
        for child in &e.children {
            match child.kind.as_str() {
                "model" => self.obstacle(child, at, boxes),
                // A model's own blocks are its shape; mrmap draws it as its bounding box.
                "block" => {}
                kind => {
                    let kind = kind.to_string();
                    self.skip(&who, format!("its {kind} is not simulated"));
                }
            }
        }
        if e.get("fiducial_return")
            .and_then(|p| number(p, 0))
            .is_some_and(|v| v != 0.0)
        {
            self.skip(
                &who,
                "`fiducial_return` (mrmap's detectors see robots only)",
            );
        }
        self.leftovers(
            &who,
            e,
            &[
                "name",
                "pose",
                "size",
                "obstacle_return",
                "color",
                "fiducial_return",
                "ranger_return",
                "laser_return",
                "blob_return",
                "gripper_return",
                "origin",
            ],
        );
    }

    fn robot(&mut self, e: &Entity, index: usize, dt: f64) -> Result<Toml> {
        let name = match e.get("name").and_then(text) {
            Some(n) => n.to_string(),
            None => format!("{}_{index}", e.lineage[0]),
        };
        let mut r = Table::new();
        r.insert("name".into(), Toml::String(name.clone()));
        let [x, y, a] = pose_of(e, "pose");
        let mut start = Table::new();
        start.insert("x".into(), Toml::Float(x));
        start.insert("y".into(), Toml::Float(y));
        start.insert("theta_deg".into(), Toml::Float(a));
        r.insert("start".into(), Toml::Table(start));
        match e.get("size") {
            Some(p) => {
                let (sx, sy) = (number(p, 0).unwrap_or(0.0), number(p, 1).unwrap_or(0.0));
                if sx <= 0.0 || sy <= 0.0 {
                    return Err(self.fail(e, format!("robot `{name}`: `size` must be positive")));
                }
                // The disc that holds the box: the robot never slips through a gap its body could
                // not pass in some heading.
                r.insert("radius".into(), Toml::Float(sx.hypot(sy) / 2.0));
            }
            None => self.notes.push(format!(
                "{name}: no `size`, so mrmap's default body (a 0.18 m disc)"
            )),
        }
        if pose_of(e, "origin") != [0.0; 3] {
            self.skip(&name, "`origin` (the body is centred on the pose)");
        }
        if let Some(d) = e.get("drive").and_then(text)
            && d != "diff"
        {
            self.skip(
                &name,
                format!("`drive \"{d}\"` (mrmap's robots drive differentially)"),
            );
        }
        // Stage's bounds are [xmin xmax ymin ymax zmin zmax amin amax] (angles in degrees); the
        // limit is the larger magnitude of a pair. Its defaults: ±1 m/s (m/s²) and ±90 °/s (°/s²).
        let largest = |key: &str, k: usize, default: f64| {
            let at = |k: usize, d: f64| e.get(key).and_then(|p| number(p, k)).unwrap_or(d);
            at(k, -default).abs().max(at(k + 1, default).abs())
        };
        let mut limits = Table::new();
        for (name, key, k, default, degrees) in [
            ("v_max", "velocity_bounds", 0, 1.0, false),
            ("w_max", "velocity_bounds", 6, 90.0, true),
            ("a_max", "acceleration_bounds", 0, 1.0, false),
            ("alpha_max", "acceleration_bounds", 6, 90.0, true),
        ] {
            let v = largest(key, k, default);
            let v = if degrees { v.to_radians() } else { v };
            limits.insert(name.into(), Toml::Float(v));
        }
        r.insert("limits".into(), Toml::Table(limits));
        match e.get("ctrl").and_then(text) {
            None | Some("wander") => {}
            Some(other) => self.skip(&name, format!("`ctrl \"{other}\"` (it wanders instead)")),
        }
        // Stage's robots report a perfect pose by default ("gps"); "odom" integrates with an
        // error of up to ±E/2 of each velocity, drawn once at startup. mrmap's odometry draws
        // its error per step: the same spread (a uniform's σ, E/√12) as the motion model's α.
        let localization = e.get("localization").and_then(text).unwrap_or("gps");
        let (ex, ea) = match localization {
            "odom" => {
                let p = e.get("odom_error");
                let at = |k: usize, d: f64| p.and_then(|p| number(p, k)).unwrap_or(d);
                self.notes.push(format!(
                    "{name}: localization \"odom\": odom_error drawn afresh each step (Stage draws one bias at startup)"
                ));
                (at(0, 0.03), at(3, 0.05))
            }
            "gps" => (0.0, 0.0),
            other => {
                self.skip(&name, format!("`localization \"{other}\"` (Stage's choices are \"gps\" and \"odom\"; it has gps)"));
                (0.0, 0.0)
            }
        };
        let mut odometry = Table::new();
        let variance = |e: f64| (e / 12f64.sqrt()).powi(2);
        odometry.insert("alpha1".into(), Toml::Float(variance(ea)));
        odometry.insert("alpha2".into(), Toml::Float(0.0));
        odometry.insert("alpha3".into(), Toml::Float(variance(ex)));
        odometry.insert("alpha4".into(), Toml::Float(0.0));
        r.insert("odometry".into(), Toml::Table(odometry));
        let mut step = Table::new();
        step.insert("wander".into(), Toml::Boolean(true));
        r.insert("script".into(), Toml::Array(vec![Toml::Table(step)]));
        let mut lasers = Vec::new();
        let mut fiducial = None;
        for child in &e.children {
            self.robot_part(&name, child, [0.0; 3], &mut lasers, &mut fiducial);
        }
        lasers.sort_by(|a, b| b.samples.total_cmp(&a.samples));
        let mut lasers = lasers.into_iter();
        match lasers.next() {
            Some(l) => {
                let mut lidar = Table::new();
                lidar.insert(
                    "beams".into(),
                    Toml::Integer(l.samples.round().max(1.0) as i64),
                );
                lidar.insert("fov_deg".into(), Toml::Float(l.fov_deg));
                lidar.insert("max_range".into(), Toml::Float(l.range[1]));
                let rate = 1000.0 / l.interval_ms.unwrap_or(dt * 1000.0);
                lidar.insert("rate_hz".into(), Toml::Float(rate.min(1.0 / dt)));
                if l.mount != [0.0; 3] {
                    lidar.insert("mount".into(), floats(&l.mount));
                }
                if l.range[0] > 0.0 {
                    self.skip(
                        &name,
                        format!("{}: minimum range {} m", l.label, l.range[0]),
                    );
                }
                r.insert("lidar".into(), Toml::Table(lidar));
            }
            None => self.notes.push(format!(
                "{name}: no laser, so mrmap's default (Stage's sicklaser: 180 beams over 180°, 8 m)"
            )),
        }
        for other in lasers {
            self.skip(
                &name,
                format!("{} (mrmap simulates one laser per robot)", other.label),
            );
        }
        if let Some(f) = fiducial {
            r.insert("fiducial".into(), Toml::Table(f));
        }
        self.leftovers(
            &name,
            e,
            &[
                "name",
                "pose",
                "size",
                "origin",
                "drive",
                "velocity_bounds",
                "acceleration_bounds",
                "ctrl",
                "localization",
                "odom_error",
                "obstacle_return",
                "ranger_return",
                "laser_return",
                "fiducial_return",
                "blob_return",
                "gripper_return",
                "mass",
            ],
        );
        Ok(Toml::Table(r))
    }

    /// A part of robot `who` at `parent` (its pose on the robot): lasers and fiducial finders are
    /// collected, body parts accepted, the rest named.
    fn robot_part(
        &mut self,
        who: &str,
        e: &Entity,
        parent: [f64; 3],
        lasers: &mut Vec<Laser>,
        fiducial: &mut Option<Table>,
    ) {
        let at = compose(parent, pose_of(e, "pose"));
        let file = e.at.file.file_name().unwrap_or_default().to_string_lossy();
        let label = format!("{} ({file}:{})", e.lineage[0], e.at.line);
        match e.kind.as_str() {
            "ranger" => {
                let sensors: Vec<&Entity> =
                    e.children.iter().filter(|c| c.kind == "sensor").collect();
                let samples =
                    |s: &Entity| s.get("samples").and_then(|p| number(p, 0)).unwrap_or(1.0);
                match sensors.as_slice() {
                    [s] if samples(s) > 1.0 => {
                        let range = match (s.get("range"), s.get("view")) {
                            (Some(p), _) => {
                                [number(p, 0).unwrap_or(0.0), number(p, 1).unwrap_or(8.0)]
                            }
                            (None, Some(p)) => {
                                [number(p, 0).unwrap_or(0.0), number(p, 1).unwrap_or(8.0)]
                            }
                            _ => [
                                s.get("range_min").and_then(|p| number(p, 0)).unwrap_or(0.0),
                                s.get("range_max").and_then(|p| number(p, 0)).unwrap_or(8.0),
                            ],
                        };
                        let fov = s
                            .get("fov")
                            .and_then(|p| number(p, 0))
                            .or_else(|| s.get("view").and_then(|p| number(p, 2)))
                            .unwrap_or(180.0);
                        lasers.push(Laser {
                            samples: samples(s),
                            fov_deg: fov,
                            range,
                            mount: compose(at, pose_of(s, "pose")),
                            interval_ms: e.get("update_interval").and_then(|p| number(p, 0)),
                            label,
                        });
                    }
                    [] => self.skip(who, format!("{label}: a ranger with no sensor")),
                    many => self.skip(
                        who,
                        format!(
                            "{label}: {} sonar-like sensors (mrmap simulates one laser)",
                            many.len()
                        ),
                    ),
                }
            }
            "laser" => {
                let get = |k: &str| e.get(k).and_then(|p| number(p, 0));
                let range = match e.get("range") {
                    Some(p) => [number(p, 0).unwrap_or(0.0), number(p, 1).unwrap_or(8.0)],
                    None => [
                        get("range_min").unwrap_or(0.0),
                        get("range_max").unwrap_or(8.0),
                    ],
                };
                lasers.push(Laser {
                    samples: get("samples").unwrap_or(361.0),
                    fov_deg: get("fov").unwrap_or(180.0),
                    range,
                    mount: at,
                    interval_ms: get("update_interval"),
                    label,
                });
            }
            "fiducial" => {
                let mut f = Table::new();
                let range = e
                    .get("range_max")
                    .or_else(|| e.get("range"))
                    .and_then(|p| number(p, if p.values.len() > 1 { 1 } else { 0 }))
                    .unwrap_or(8.0);
                f.insert("range".into(), Toml::Float(range));
                f.insert(
                    "fov_deg".into(),
                    Toml::Float(
                        e.get("fov")
                            .and_then(|p| number(p, 0))
                            .unwrap_or(180.0)
                            .min(360.0),
                    ),
                );
                if pose_of(e, "pose") != [0.0; 3] {
                    self.skip(
                        who,
                        format!("{label}: its `pose` (fiducials are read from the robot's centre)"),
                    );
                }
                if fiducial.is_some() {
                    self.skip(who, format!("{label}: a second fiducial finder"));
                } else {
                    *fiducial = Some(f);
                }
            }
            // The body's shape and its decorations: the body is a disc.
            "block" | "model" => {
                for child in &e.children {
                    self.robot_part(who, child, at, lasers, fiducial);
                }
            }
            kind => {
                let kind = kind.to_string();
                self.skip(who, format!("{label}: a {kind} is not simulated"));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world_dir(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let mut img = image::GrayImage::from_pixel(100, 80, image::Luma([255]));
        for i in 0..100 {
            img.put_pixel(i, 0, image::Luma([0]));
            img.put_pixel(i, 79, image::Luma([0]));
        }
        for j in 0..80 {
            img.put_pixel(0, j, image::Luma([0]));
            img.put_pixel(99, j, image::Luma([0]));
        }
        img.save(dir.path().join("room.png")).unwrap();
        let path = dir.path().join("w.world");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    const WORLD: &str = r#"
resolution 0.05
interval_sim 100
quit_time 60
define scanner ranger ( sensor( range [0 6] fov 240 samples 241 ) )
define bot position
(
  size [0.4 0.3 0.2]
  velocity_bounds [-0.5 0.5 0 0 0 0 -60 60]
  scanner( pose [0.1 0 0 0] )
  fiducial( range_max 4 fov 90 )
  watts 10
)
floorplan_model( bitmap "room.png" size [10 8 1] pose [1 2 0 90] boundary 1 )
bot( name "a" pose [1 2 0 30] )
bot( name "b" pose [0 0 0 -90] ctrl "fancy" )
model( pose [2 2 0 0] size [0.5 0.5 0.5] )
"#;

    #[test]
    fn a_world_becomes_a_scenario_with_its_poses_lasers_and_leftovers() {
        let text = WORLD.replace("floorplan_model", "model");
        let (_dir, path) = world_dir(&text);
        let (scenario, conversion) = load(&path, None).unwrap();
        assert_eq!(scenario.dt, 0.1);
        assert_eq!(scenario.duration, Some(60.0));
        let fp = scenario.world.stage_floorplan.unwrap();
        assert_eq!(
            (fp.size, fp.pose, fp.boundary),
            ([10.0, 8.0], [1.0, 2.0, 90.0], true)
        );
        assert_eq!(scenario.world.boxes.len(), 1);
        let a = &scenario.robots[0];
        assert_eq!(a.name, "a");
        let p = a.start.translation.vector;
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12);
        assert!((a.start.rotation.angle() - 30f64.to_radians()).abs() < 1e-12);
        assert!((a.radius - 0.25).abs() < 1e-12);
        assert_eq!(a.lidar.beams, 241);
        assert!((a.lidar.fov - 240f64.to_radians()).abs() < 1e-12);
        assert_eq!(a.lidar.max_range, 6.0);
        assert_eq!(a.lidar.mount, [0.1, 0.0, 0.0]);
        assert!((a.limits.w_max - 60f64.to_radians()).abs() < 1e-12 && a.limits.v_max == 0.5);
        assert_eq!(a.fiducial.unwrap().range, 4.0);
        assert!(matches!(
            a.script[..],
            [crate::scenario::ScriptStep::Wander { .. }]
        ));
        let warning = conversion.warning(&path).unwrap();
        assert!(
            warning.contains("a: `watts`") && warning.contains("ctrl \"fancy\""),
            "{warning}"
        );
    }

    #[test]
    fn stage_3_worlds_read_too() {
        let text = r#"
define map model ( color "black" boundary 1 )
define pioneer position ( size [0.4 0.4] laser( range_max 5 fov 270 samples 271 pose [0.1 0 0] ) )
map( bitmap "room.png" size [10 8] )
pioneer( name "p" pose [1 1 45] localization "odom" odom_error [0.03 0.03 0.0 0.06] )
"#;
        let (_dir, path) = world_dir(text);
        let (scenario, conversion) = load(&path, None).unwrap();
        let p = &scenario.robots[0];
        assert!((p.start.rotation.angle() - 45f64.to_radians()).abs() < 1e-12);
        assert_eq!((p.lidar.beams, p.lidar.max_range), (271, 5.0));
        assert!((p.lidar.fov - 270f64.to_radians()).abs() < 1e-12);
        assert_eq!(p.lidar.mount, [0.1, 0.0, 0.0]);
        // Odometry noise of the spread Stage's `odom_error` draws from (σ of ±E/2 uniform).
        assert!((p.odometry.alpha1 - 0.06f64.powi(2) / 12.0).abs() < 1e-15);
        assert!((p.odometry.alpha3 - 0.03f64.powi(2) / 12.0).abs() < 1e-15);
        assert_eq!(scenario.duration, Some(DEFAULT_DURATION_S));
        assert!(conversion.notes.iter().any(|n| n.contains("quit_time")));
        assert!(
            conversion.warning(&path).is_none(),
            "{:?}",
            conversion.not_honoured
        );
    }

    #[test]
    fn a_sidecar_adds_scripts_and_settings() {
        let text = WORLD.replace("floorplan_model", "model");
        let (dir, path) = world_dir(&text);
        let extra = dir.path().join("extra.toml");
        std::fs::write(
            &extra,
            "seed = 7\n[[robots]]\nname = \"b\"\nscript = [ { v = 0.2, duration = 3.0 } ]\nlidar = { noise_sigma = 0.0 }\n",
        )
        .unwrap();
        let (scenario, _) = load(&path, Some(&extra)).unwrap();
        assert_eq!(scenario.seed, 7);
        let b = &scenario.robots[1];
        assert!(matches!(
            b.script[..],
            [crate::scenario::ScriptStep::Velocity { .. }]
        ));
        assert_eq!((b.lidar.noise_sigma, b.lidar.beams), (0.0, 241));
        std::fs::write(&extra, "[[robots]]\nname = \"zed\"\n").unwrap();
        let err = load(&path, Some(&extra)).unwrap_err().to_string();
        assert!(
            err.contains("extra.toml") && err.contains("no robot `zed`"),
            "{err}"
        );
    }

    #[test]
    fn unknown_types_and_missing_bitmaps_name_the_line() {
        let (_dir, path) = world_dir(WORLD);
        let err = load(&path, None).unwrap_err().to_string();
        assert!(
            err.contains("w.world") && err.contains("line 14") && err.contains("floorplan_model"),
            "{err}"
        );
        let (_dir, path) = world_dir(
            &WORLD
                .replace("floorplan_model", "model")
                .replace("room.png", "gone.png"),
        );
        let err = load(&path, None).unwrap_err().to_string();
        assert!(err.contains("line 14") && err.contains("gone.png"), "{err}");
    }
}
