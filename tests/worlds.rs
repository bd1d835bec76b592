//! The shipped world images are exactly what the designs in `src/world/designs.rs` draw, and
//! every shipped scenario loads, places its robots and runs. Set MRMAP_REDRAW_WORLDS=1 to rewrite
//! the images after changing a design.

use mrmap::scenario::{Scenario, builtin};
use mrmap::world::{World, designs, drawing::world_png};
use std::path::Path;

#[test]
fn shipped_images_match_their_designs() {
    for (name, world) in [
        ("arena1.png", designs::arena1()),
        ("classroom.png", designs::classroom()),
        ("two-rooms.png", designs::two_rooms()),
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name);
        let png = world_png(&world);
        if std::env::var_os("MRMAP_REDRAW_WORLDS").is_some() {
            std::fs::write(&path, &png).unwrap();
        }
        let loaded = World::load(&path, world.geometry().resolution(), [0.0, 0.0]).unwrap();
        assert_eq!(
            loaded.walls(),
            world.walls(),
            "{name} differs from its design"
        );
    }
}

#[test]
fn shipped_scenarios_load_from_disk_and_built_in_alike() {
    for name in builtin::names() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(format!("{name}.toml"));
        let from_disk = Scenario::load(&path).unwrap();
        let built_in = builtin::builtin(name).unwrap().unwrap();
        assert_eq!(from_disk.robots, built_in.robots, "{name}");
        let world = builtin::load_world(&from_disk).unwrap();
        from_disk.check_placement(&world).unwrap();
    }
}
