//! The worlds that ship with mrmap, drawn after the arenas of the seed experiments.

use super::World;
use super::drawing::Canvas;

/// Arena #1 of the seed: a small enclosed room (4 × 4 m, ISR Coimbra) with a few obstacles,
/// at 0.01 m per pixel.
pub fn arena1() -> World {
    let mut c = Canvas::new(4.0, 4.0, 0.01);
    c.border(0.05)
        .rect(2.6, 2.7, 3.3, 3.2) // a box
        .disc(1.0, 2.9, 0.2) // a round bin
        .segment(2.6, 1.5, 3.3, 1.85, 0.06) // a slanted panel
        .rect(0.4, 3.45, 0.6, 3.65) // a small crate
        .rect(1.9, 3.8, 2.6, 3.95); // a shelf against the wall
    c.into_world()
}

/// Arena #2 of the seed: a classroom (13 × 9 m, DEEC Coimbra) with rows of desks, a teacher's
/// desk, cabinets, a shelf, pillars and a slanted lectern, at 0.02 m per pixel.
pub fn classroom() -> World {
    let mut c = Canvas::new(13.0, 9.0, 0.02);
    c.border(0.1);
    // Twelve student desks: four columns of three, 0.6 m deep, 1.4 m wide.
    for x in [3.6, 5.6, 7.6, 9.6] {
        for y in [1.3, 3.8, 6.3] {
            c.rect(x, y, x + 0.6, y + 1.4);
        }
    }
    c.rect(1.0, 3.5, 1.8, 5.5) // teacher's desk
        .rect(12.3, 2.0, 12.9, 4.0) // cabinets on the right wall
        .rect(4.0, 8.5, 6.0, 8.9) // a shelf on the back wall
        .rect(6.8, 0.1, 7.1, 0.4) // pillar on the front wall
        .rect(6.8, 8.6, 7.1, 8.9) // pillar on the back wall
        .disc(11.6, 7.9, 0.25) // a bin
        .segment(1.2, 7.3, 1.9, 8.0, 0.4) // a lectern, turned 45°
        .rect(0.1, 0.8, 0.35, 1.6); // radiator
    c.into_world()
}

/// Two rooms of 6 × 5 m with no door between them and different furniture, at 0.02 m per
/// pixel: a robot in each never sees the other's room, so no merge of their maps may be accepted.
pub fn two_rooms() -> World {
    let mut c = Canvas::new(12.4, 5.0, 0.02);
    c.border(0.1).rect(6.1, 0.0, 6.3, 5.0); // the dividing wall
    // West room: an L of cabinets, a table, a bin.
    c.rect(0.1, 3.9, 1.7, 4.9)
        .rect(0.1, 2.6, 0.7, 3.9)
        .rect(2.6, 1.6, 4.0, 2.4)
        .disc(4.9, 3.9, 0.3)
        .segment(1.2, 0.6, 2.0, 1.2, 0.15);
    // East room: pillars in a row, a long bench, a slanted panel.
    for x in [7.4, 8.6, 9.8] {
        c.rect(x, 2.3, x + 0.3, 2.6);
    }
    c.rect(10.6, 0.1, 12.3, 0.6)
        .segment(11.0, 3.2, 11.8, 4.4, 0.12)
        .disc(7.2, 4.3, 0.2);
    c.into_world()
}

/// The shipped world drawn for an image file name (`arena1.png`, `classroom.png`).
pub fn by_image_name(name: &str) -> Option<World> {
    match name {
        "arena1.png" => Some(arena1()),
        "classroom.png" => Some(classroom()),
        "two-rooms.png" => Some(two_rooms()),
        _ => None,
    }
}
