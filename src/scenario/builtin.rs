//! The scenarios compiled into the binary, so that `mrmap` runs from any directory.

use super::Scenario;
use crate::error::{Error, Result};
use crate::grid::map_server::DEFAULT_MAX_CELLS;
use crate::pose::pose;
use crate::world::floorplan::{BitmapPlacement, BoxObstacle};
use crate::world::{World, designs};
use std::path::{Path, PathBuf};

/// The default scenario of `mrmap` with no arguments.
pub const DEFAULT: &str = "classroom-three";

const BUILTIN: [(&str, &str); 4] = [
    ("arena1-two", include_str!("../../worlds/arena1-two.toml")),
    (
        "classroom-two",
        include_str!("../../worlds/classroom-two.toml"),
    ),
    (
        "classroom-three",
        include_str!("../../worlds/classroom-three.toml"),
    ),
    ("two-rooms", include_str!("../../worlds/two-rooms.toml")),
];

/// Names of the built-in scenarios.
pub fn names() -> impl Iterator<Item = &'static str> {
    BUILTIN.iter().map(|(n, _)| *n)
}

/// The built-in scenario called `name` (also accepted: `name.toml`, `worlds/name.toml`).
pub fn builtin(name: &str) -> Option<Result<Scenario>> {
    let stem = Path::new(name).file_stem()?.to_str()?;
    let (n, text) = BUILTIN.iter().find(|(n, _)| *n == stem)?;
    let path = PathBuf::from(format!("worlds/{n}.toml"));
    Some(Scenario::parse(&path, text).map(|mut s| {
        s.builtin = true;
        s
    }))
}

/// The scenario named on the command line: a file if one exists there, else a built-in scenario.
pub fn resolve(arg: &Path) -> Result<Scenario> {
    resolve_with(arg, None).map(|(s, _)| s)
}

/// [`resolve`], also reading Stage worldfiles (`.world`, with `sidecar` or the `.toml` beside
/// it); returns the lines to tell the user (what a worldfile holds that mrmap cannot honour, and
/// the defaults chosen where it says nothing).
pub fn resolve_with(arg: &Path, sidecar: Option<&Path>) -> Result<(Scenario, Vec<String>)> {
    let is_world = arg.extension().is_some_and(|e| e == "world");
    if is_world {
        let (scenario, conversion) = super::stage_world::load(arg, sidecar)?;
        return Ok((scenario, conversion.lines(arg)));
    }
    if let Some(extra) = sidecar {
        return Err(Error::bad_input(
            extra,
            "a sidecar (--with) completes a Stage worldfile (.world); a scenario file holds everything itself",
        ));
    }
    if arg.exists() {
        return Scenario::load(arg).map(|s| (s, Vec::new()));
    }
    match arg.to_str().and_then(builtin) {
        Some(s) => s.map(|s| (s, Vec::new())),
        None => Err(Error::bad_input(
            arg,
            format!(
                "no such scenario file (built-in scenarios: {})",
                names().collect::<Vec<_>>().join(", ")
            ),
        )),
    }
}

/// The world of a scenario: drawn in code for built-in scenarios, read from its image otherwise.
pub fn load_world(scenario: &Scenario) -> Result<World> {
    let w = &scenario.world;
    if scenario.builtin {
        let name = w
            .image
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        return designs::by_image_name(name).ok_or_else(|| {
            Error::bad_input(
                &scenario.path,
                format!("built-in world `{name}` does not exist"),
            )
        });
    }
    let deg = |p: [f64; 3]| pose(p[0], p[1], p[2].to_radians());
    let boxes: Vec<BoxObstacle> = w
        .boxes
        .iter()
        .map(|b| BoxObstacle {
            size: b.size,
            pose: deg(b.pose),
        })
        .collect();
    match &w.stage_floorplan {
        Some(fp) => World::from_stage_floorplan(
            &w.image,
            w.resolution,
            &BitmapPlacement {
                size: fp.size,
                pose: deg(fp.pose),
                boundary: fp.boundary,
            },
            &boxes,
            DEFAULT_MAX_CELLS,
        ),
        None => Ok(World::load(&w.image, w.resolution, w.origin)?.with_boxes(&boxes)),
    }
}
