//! `mrmap view`: a scenario in an egui window (eframe, rendered by wgpu), driven by the same
//! live session as the headless run. Only drawing and input live here; the model is
//! [`crate::live::control`].

pub mod app;
pub mod map_view;
pub mod textures;

pub use app::{AutoScreenshot, ViewerApp, ViewerOptions};

use crate::error::{Error, Result};
use crate::grid::OccupancyGrid;
use crate::live::LiveSession;
use crate::live::control::Controller;
use crate::scenario::Scenario;
use eframe::egui;

/// Whether a window can be opened at all (this build speaks X11).
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
}

/// Opens the window on `scenario` (with `global` on show as the global map, if given) and
/// returns when it is closed.
pub fn run(
    scenario: Scenario,
    options: ViewerOptions,
    global: Option<OccupancyGrid>,
) -> Result<()> {
    if !display_available() {
        return Err(Error::bad_input(
            "mrmap view",
            "no display (DISPLAY is not set): run it in a desktop session, or under xvfb-run",
        ));
    }
    let title = format!("mrmap — {}", scenario.name);
    let mut controller = Controller::new(LiveSession::new(scenario)?);
    if let Some(map) = global {
        controller.show_global(map, "--global", 0);
    }
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1600.0, 1000.0])
            .with_title(title.clone()),
        ..Default::default()
    };
    eframe::run_native(
        &title,
        native,
        Box::new(move |_| Ok(Box::new(ViewerApp::new(controller, options)))),
    )
    .map_err(|e| Error::bad_input("mrmap view", format!("cannot open a window: {e}")))
}
