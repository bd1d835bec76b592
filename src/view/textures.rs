//! Occupancy grids as textures, uploaded only when they change: a 2496 × 2496 global map is six
//! million texels, too many to send every frame.

use crate::grid::{CellState, OccupancyGrid};
use eframe::egui::{self, Color32, ColorImage, TextureHandle, TextureOptions};
use std::collections::HashMap;

/// Unknown, free and occupied cells, as in the pictures the run writes.
pub const UNKNOWN: Color32 = Color32::from_rgb(160, 160, 160);
/// Free cells.
pub const FREE: Color32 = Color32::from_rgb(250, 250, 250);
/// Occupied cells.
pub const OCCUPIED: Color32 = Color32::from_rgb(20, 20, 20);

/// The grid as an image, top row first (grids are stored bottom row first).
pub fn grid_image(grid: &OccupancyGrid) -> ColorImage {
    let g = grid.geometry();
    let (w, h) = (g.width(), g.height());
    let states = grid.states();
    let mut pixels = Vec::with_capacity(w * h);
    for row in (0..h).rev() {
        pixels.extend(states[row * w..(row + 1) * w].iter().map(|s| match s {
            CellState::Unknown => UNKNOWN,
            CellState::Free => FREE,
            CellState::Occupied => OCCUPIED,
        }));
    }
    ColorImage::new([w, h], pixels)
}

/// Textures by name, each with the version of what it shows.
#[derive(Default)]
pub struct TextureCache {
    entries: HashMap<String, (u64, TextureHandle)>,
    uploads: u64,
}

impl TextureCache {
    /// The texture `name` showing `grid` at `version`: uploaded only if the name is new or the
    /// version moved.
    pub fn grid(
        &mut self,
        ctx: &egui::Context,
        name: &str,
        version: u64,
        grid: &OccupancyGrid,
    ) -> &TextureHandle {
        let fresh = !matches!(self.entries.get(name), Some((v, _)) if *v == version);
        if fresh {
            self.uploads += 1;
            let image = grid_image(grid);
            match self.entries.get_mut(name) {
                Some((v, handle)) => {
                    handle.set(image, TextureOptions::NEAREST);
                    *v = version;
                }
                None => {
                    let handle = ctx.load_texture(name, image, TextureOptions::NEAREST);
                    self.entries.insert(name.to_string(), (version, handle));
                }
            }
        }
        &self.entries[name].1
    }

    /// Textures uploaded so far (a new name or a new version each).
    pub fn uploads(&self) -> u64 {
        self.uploads
    }
}
