//! Viewer frame time (egui_kittest, release): a frame of the classroom-three window, paused,
//! without a global map (the baseline) and with a 2496 × 2496 global map on show; a frame while
//! the simulation plays; and the same frame rendered by wgpu (Mesa lavapipe here: the CPU
//! rasterises, so this is the slowest a frame gets on a machine without a GPU).

use criterion::{Criterion, criterion_group, criterion_main};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use mrmap::grid::{GridGeometry, OccupancyGrid};
use mrmap::live::LiveSession;
use mrmap::live::control::Controller;
use mrmap::merge::PlacedGrid;
use mrmap::pose::Pose2;
use mrmap::scenario::builtin;
use mrmap::view::{ViewerApp, ViewerOptions};

const SIDE: usize = 2496;

/// The classroom's ground truth resampled onto 2496 × 2496 cells.
fn big_global(truth: &OccupancyGrid) -> OccupancyGrid {
    let (w, h) = truth.geometry().extent();
    let res = w.max(h) / SIDE as f64;
    let g = GridGeometry::new(res, Pose2::identity(), SIDE, SIDE).unwrap();
    let states = PlacedGrid::unmoved(truth).states_on(&g);
    OccupancyGrid::from_states(g, &states)
}

fn harness<'a>(with_global: bool, wgpu: bool) -> Harness<'a, ViewerApp> {
    let s = builtin::builtin("classroom-three").unwrap().unwrap();
    let mut controller = Controller::new(LiveSession::new(s).unwrap());
    if with_global {
        let map = big_global(controller.truth_map());
        controller.show_global(map, "bench", 0);
    }
    let app = ViewerApp::new(
        controller,
        ViewerOptions {
            out: std::env::temp_dir().join("mrmap-viewer-bench"),
            play: false,
            speed: 1.0,
            auto_screenshot: None,
        },
    );
    let builder = Harness::builder()
        .with_size([1600.0, 1000.0])
        .with_step_dt(1.0 / 60.0);
    let builder = if wgpu { builder.wgpu() } else { builder };
    let mut h = builder.build_ui_state(|ui, app: &mut ViewerApp| app.frame(ui), app);
    // Warm up: fonts, layout, the textures' first upload.
    h.run_steps(5);
    h
}

fn frames(c: &mut Criterion) {
    let mut group = c.benchmark_group("frame");
    group.sample_size(30);
    let mut h = harness(false, false);
    group.bench_function("paused_no_global", |b| b.iter(|| h.step()));
    let mut h = harness(true, false);
    let uploads = h.state().textures().uploads();
    group.bench_function("paused_global_2496", |b| b.iter(|| h.step()));
    assert_eq!(
        h.state().textures().uploads(),
        uploads,
        "no re-upload while paused"
    );
    h.get_by_label("Play").click();
    h.run_steps(2);
    group.bench_function("playing_global_2496", |b| b.iter(|| h.step()));
    let mut h = harness(false, true);
    group.bench_function("rendered_no_global", |b| {
        b.iter(|| {
            h.step();
            h.render().unwrap()
        })
    });
    let mut h = harness(true, true);
    group.bench_function("rendered_global_2496", |b| {
        b.iter(|| {
            h.step();
            h.render().unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
