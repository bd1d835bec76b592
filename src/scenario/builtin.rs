//! The scenarios compiled into the binary, so that `mrmap` runs from any directory.

use super::Scenario;
use crate::error::{Error, Result};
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
    if arg.exists() {
        return Scenario::load(arg);
    }
    match arg.to_str().and_then(builtin) {
        Some(s) => s,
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
    World::load(&w.image, w.resolution, w.origin)
}
