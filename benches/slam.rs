//! SLAM speed: time per scan (matching + insertion) on scans recorded from the classroom-three
//! scenario, against 360- and 180-beam lasers and 0.04 / 0.02 m maps of growing size (the baseline
//! of each group is the default case: 360 beams, 0.04 m, the seed's 544 × 544 map); and each
//! shared CARMEN log mapped whole, with loop closure, in scans per second (`slam_log`; its
//! baseline Seattle by the front end alone).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mrmap::scenario::{LidarSpec, builtin};
use mrmap::sim::Simulation;
use mrmap::slam::{BeamLayout, GridSlam, MapSize, SlamOptions};
use std::hint::black_box;

struct Recording {
    layout: BeamLayout,
    scans: Vec<(f64, mrmap::pose::Pose2, Vec<f32>)>,
}

/// The first `seconds` of robot_0 in classroom-three with a `beams`-beam, 360° laser.
fn record(beams: usize, seconds: f64) -> Recording {
    let mut scenario = builtin::builtin("classroom-three").unwrap().unwrap();
    scenario.robots.truncate(1);
    scenario.robots[0].lidar = LidarSpec {
        beams,
        fov: std::f64::consts::TAU,
        ..LidarSpec::default()
    };
    let world = builtin::load_world(&scenario).unwrap();
    let mut sim = Simulation::new(&scenario, &world).unwrap();
    let mut scans = Vec::new();
    while sim.time() < seconds {
        for r in sim.step() {
            scans.push((r.time, r.odometry, r.ranges));
        }
    }
    Recording {
        layout: BeamLayout::of_lidar(&scenario.robots[0].lidar),
        scans,
    }
}

fn replay(rec: &Recording, options: SlamOptions) -> GridSlam {
    let mut slam = GridSlam::new(options, rec.layout);
    for (t, odo, ranges) in &rec.scans {
        slam.process(*t, odo, ranges, None);
    }
    slam
}

fn per_scan(c: &mut Criterion) {
    as_mrmap_does();
    let seconds = 30.0;
    let mut group = c.benchmark_group("slam_30s_replay");
    group.sample_size(10);
    for beams in [360, 180] {
        let rec = record(beams, seconds);
        for (res, cells) in [(0.04, 544), (0.04, 1088), (0.02, 1088), (0.02, 2176)] {
            let options = SlamOptions {
                resolution: res,
                size: MapSize::Fixed {
                    width: cells,
                    height: cells,
                },
                ..SlamOptions::default()
            };
            let id = format!("{beams}beams_{res}m_{cells}cells_{}scans", rec.scans.len());
            group.bench_function(BenchmarkId::from_parameter(id), |b| {
                b.iter(|| black_box(replay(&rec, options)))
            });
        }
        // Every scan through the correlative search (what `mrmap slam` does on sparse logs).
        let always = SlamOptions {
            local_accept_score: f64::INFINITY,
            size: MapSize::Fixed {
                width: 544,
                height: 544,
            },
            ..SlamOptions::default()
        };
        let id = format!(
            "{beams}beams_0.04m_544cells_always_search_{}scans",
            rec.scans.len()
        );
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| black_box(replay(&rec, always)))
        });
        let id = format!("{beams}beams_0.04m_growing_{}scans", rec.scans.len());
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| black_box(replay(&rec, SlamOptions::default())))
        });
    }
    group.finish();
}

/// Sets the heap's tunables as `mrmap` does at start ([`mrmap::memory::keep_freed_memory`]), so
/// that the logs are timed as `mrmap slam` maps them.
fn as_mrmap_does() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: first called from the first benchmark function, on the main thread, before the
    // library's thread pool or criterion's analysis has started a thread.
    ONCE.call_once(|| unsafe { mrmap::memory::keep_freed_memory() });
}

/// Each shared CARMEN log, whole, at a quarter of the default odometry noise (seed 3), as `mrmap
/// slam` maps it (with loop closure), its throughput in scans; Seattle also by the front end
/// alone, the baseline. Skipped without `../shared/data`.
fn whole_log(c: &mut Criterion) {
    as_mrmap_does();
    let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/laser");
    if !folder.exists() {
        eprintln!("shared data missing: whole_log skipped");
        return;
    }
    let noise = mrmap::scenario::OdometryNoise {
        alpha1: 0.0125,
        alpha2: 0.0025,
        alpha3: 0.0125,
        alpha4: 0.0025,
    };
    let mut group = c.benchmark_group("slam_log");
    group.sample_size(10);
    let closing = SlamOptions::for_logs();
    let open = SlamOptions {
        loop_closure: None,
        ..closing
    };
    for name in [
        "seattle",
        "intel",
        "aces",
        "fhw",
        "belgioioso",
        "edmonton",
        "acapulco",
    ] {
        let log = folder.join(format!("{name}-corrected.log.gz"));
        let recording = mrmap::replay::read_recording(
            &log,
            None,
            None,
            Default::default(),
            &Default::default(),
        )
        .unwrap();
        let poses: Vec<_> = recording.scans.iter().map(|s| s.1).collect();
        let rec = Recording {
            layout: recording.layout,
            scans: recording
                .scans
                .iter()
                .zip(mrmap::replay::perturb(&poses, &noise, 3))
                .map(|((t, _, ranges), odometry)| (*t, odometry, ranges.clone()))
                .collect(),
        };
        group.throughput(Throughput::Elements(rec.scans.len() as u64));
        let runs: &[(&str, SlamOptions)] = if name == "seattle" {
            &[("front_end_alone", open), ("loop_closure", closing)]
        } else {
            &[("loop_closure", closing)]
        };
        for &(how, options) in runs {
            let id = format!("{name}_{how}_{}scans", rec.scans.len());
            group.bench_function(BenchmarkId::from_parameter(id), |b| {
                b.iter(|| {
                    let mut slam = replay(&rec, options);
                    slam.finish();
                    black_box(slam)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, per_scan, whole_log);
criterion_main!(benches);
