//! Grid SLAM end to end: the shipped classroom scenario (trajectory error and map quality against
//! the truth, over several seeds), the Intel CARMEN log with perturbed odometry (relative pose
//! error against the log's poses), and `mrmap slam`'s handling of bad logs.

mod testenv;

use mrmap::io::trajectory_csv;
use mrmap::replay::{ReplayOptions, replay};
use mrmap::run::{RunOptions, run};
use mrmap::scenario::{OdometryNoise, builtin};
use mrmap::slam::SlamOptions;
use std::path::{Path, PathBuf};
use testenv::TestEnv;

/// A whole run into `out` with `seed`, no progress bar, no bag, no middleware.
fn quiet_run(out: &Path, seed: u64) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        seed: Some(seed),
        duration: None,
        progress: false,
        bag: None,
        ros2: None,
    }
}

#[test]
fn classroom_three_robots_track_their_poses_and_map_the_walls() {
    let env = TestEnv::new();
    for seed in [3, 21] {
        let scenario = builtin::builtin("classroom-three").unwrap().unwrap();
        let out = env.path().join(format!("run-{seed}"));
        let report = run(scenario, &quiet_run(&out, seed)).unwrap();
        for r in &report.robots {
            let ate = r.slam.ate.unwrap().rmse_m;
            let odometry = r.slam.odometry_ate.unwrap().rmse_m;
            let f1 = r.map.occupied_tol1.f1;
            assert!(ate <= 0.05, "seed {seed} {}: ATE {ate:.3} m", r.name);
            assert!(
                ate <= odometry / 3.0,
                "seed {seed} {}: ATE {ate:.3} m vs odometry {odometry:.3} m",
                r.name
            );
            assert!(
                f1 >= 0.9,
                "seed {seed} {}: occupied F1 (1 cell) {f1:.3}",
                r.name
            );
            // The outputs are there and read back: the seed's 544 × 544 map at 0.04 m.
            let dir = out.join("robots").join(&r.name);
            let map = mrmap::grid::MapServerMap::load(&dir.join("map.yaml")).unwrap();
            assert_eq!((map.geometry.width(), map.geometry.height()), (544, 544));
            assert_eq!(map.geometry.resolution(), 0.04);
            let rows = trajectory_csv::read(&dir.join("trajectory.csv")).unwrap();
            assert_eq!(rows.len() as u64, r.scans);
            assert_eq!(rows[0].1, 0.0, "the map frame is the start pose");
        }
    }
}

/// Loop closure in the simulator among classroom-two's rows of desks, whose submaps alias a desk
/// away: a closure that asks the graph for a large correction waits for another submap's to agree.
/// Before, robot_0 took such an alias (0.56 m off) into its graph and ended 0.20 m off the truth
/// with a map F1 of 0.68 (seeds 1, 2 and 4).
#[test]
fn loop_closure_among_the_classrooms_desks_keeps_the_aliases_out() {
    let env = TestEnv::new();
    for seed in [1, 2, 4] {
        let mut scenario = builtin::builtin("classroom-two").unwrap().unwrap();
        for robot in &mut scenario.robots {
            robot.slam.loop_closure = true;
        }
        let out = env.path().join(format!("run-{seed}"));
        let report = run(scenario, &quiet_run(&out, seed)).unwrap();
        for r in &report.robots {
            let ate = r.slam.ate.unwrap().rmse_m;
            let f1 = r.map.occupied_tol1.f1;
            assert!(
                ate <= 0.06 && f1 >= 0.9,
                "seed {seed} {}: ATE {ate:.3} m, occupied F1 (1 cell) {f1:.3}",
                r.name
            );
        }
    }
}

/// A shared CARMEN log (`intel`, `aces`, …), when the shared data is there.
fn shared_log(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../shared/data/laser/{name}-corrected.log.gz"));
    p.exists().then_some(p)
}

/// The default odometry noise (α = 0.05, 0.01, 0.05, 0.01) times `share`.
fn noise_of_default(share: f64) -> OdometryNoise {
    OdometryNoise {
        alpha1: 0.05 * share,
        alpha2: 0.01 * share,
        alpha3: 0.05 * share,
        alpha4: 0.01 * share,
    }
}

/// `log` replayed by SLAM with `slam`'s options, its poses perturbed by `noise` under `seed`.
fn replay_perturbed(
    log: &Path,
    out: PathBuf,
    noise: OdometryNoise,
    seed: u64,
    slam: SlamOptions,
) -> mrmap::replay::ReplayReport {
    let opts = ReplayOptions {
        out,
        robot: None,
        odom_noise: Some(noise),
        seed,
        slam,
        max_range: None,
        limits: Default::default(),
        bag: Default::default(),
    };
    replay(log, &opts).unwrap()
}

#[test]
fn intel_log_with_perturbed_odometry_beats_gmappings_relative_error() {
    let Some(log) = shared_log("intel") else {
        eprintln!("shared data missing: skipped");
        return;
    };
    let env = TestEnv::new();
    // Odometry noise of about 7° and 0.17 m per metre on this log (its scans are ~0.5 m apart).
    let noise = noise_of_default(0.1);
    for seed in [1, 2, 3] {
        let out = env.path().join(format!("intel-{seed}"));
        let r = replay_perturbed(&log, out.clone(), noise, seed, SlamOptions::for_logs());
        let rpe = r.rpe_1m.unwrap();
        let odometry = r.odometry_rpe_1m.unwrap();
        assert!(rpe.pairs > 300);
        assert!(
            rpe.mean_translation_m <= 0.07,
            "seed {seed}: RPE {:.3} m (odometry {:.3} m)",
            rpe.mean_translation_m,
            odometry.mean_translation_m
        );
        assert!(rpe.mean_translation_m < odometry.mean_translation_m / 2.0);
        // Intel's passes lie on each other, at the SLAM's poses as at the log's.
        let passes = r.consistency.unwrap();
        let reference = passes.reference.unwrap();
        assert!(
            passes.slam.revisited_share > 0.85 && passes.slam.mean_m < 0.04,
            "seed {seed}: {passes:?}"
        );
        assert!(passes.slam.mean_m < 1.5 * reference.mean_m, "{passes:?}");
        // Each scan lies on its neighbours' within a centimetre or two, and more of them closer
        // at the SLAM's poses than at the log's.
        let neighbours = r.neighbours.unwrap();
        assert!(
            neighbours.slam.median_m < 0.02 && neighbours.slam_closer_share.unwrap() > 0.5,
            "seed {seed}: {neighbours:?}"
        );
        assert!(out.join("map.yaml").exists() && out.join("slam.json").exists());
        let json = std::fs::read_to_string(out.join("slam.json")).unwrap();
        assert!(json.contains("\"slam_closer_share\""), "{json}");
    }
}

#[test]
fn at_the_default_odometry_noise_intel_keeps_its_turns() {
    let Some(log) = shared_log("intel") else {
        eprintln!("shared data missing: skipped");
        return;
    };
    let env = TestEnv::new();
    // The default noise: turns on the spot come out 20–60° wrong and 1 m steps 0.6 m wrong, and
    // what the odometry under-reports must still be found (before the wide search's prior was
    // widened seeds 5–8 ended 10–22 m off after the rigid fit; with its rotation alone widened,
    // seed 6 ended 5.7 m off; before a match at the window's edge called the wide search, seed 4
    // ended 8.7 m off).
    let noise = noise_of_default(1.0);
    let aligned: Vec<f64> = (3..=8)
        .map(|seed| {
            let out = env.path().join(format!("default-{seed}"));
            let r = replay_perturbed(&log, out, noise, seed, SlamOptions::for_logs());
            r.ate_aligned.unwrap().rmse_m
        })
        .collect();
    assert!(
        aligned.iter().all(|&ate| ate <= 0.5),
        "aligned ATE of seeds 3-8: {aligned:?}"
    );
}

#[test]
fn with_a_back_end_the_front_end_follows_the_odometry_less_along_corridors() {
    let (Some(aces), Some(seattle)) = (shared_log("aces"), shared_log("seattle")) else {
        eprintln!("shared data missing: skipped");
        return;
    };
    let env = TestEnv::new();
    // At the default noise a 1 m step's odometry errs by decimetres, and along a corridor the
    // walls leave the step to the motion prior: at its full weight the SLAM kept half of the
    // odometry's along-track error on ACES. Each run's RPE over 1 m, with the back end's weaker
    // prior and with the front end's own.
    let noise = noise_of_default(1.0);
    let mut pairs = Vec::new();
    for (name, log) in [("aces", &aces), ("seattle", &seattle)] {
        for seed in [3, 4] {
            let rpe = |weight: Option<f64>, tag: &str| {
                let mut slam = SlamOptions::for_logs();
                if let Some(back_end) = &mut slam.loop_closure {
                    back_end.front_end_prior_weight = weight;
                }
                let out = env.path().join(format!("{name}-{seed}-{tag}"));
                let r = replay_perturbed(log, out, noise, seed, slam);
                r.rpe_1m.unwrap().mean_translation_m
            };
            let weaker = rpe(
                SlamOptions::for_logs()
                    .loop_closure
                    .unwrap()
                    .front_end_prior_weight,
                "weaker",
            );
            let own = rpe(None, "own");
            assert!(
                weaker < own,
                "{name} seed {seed}: RPE {weaker:.4} m against {own:.4} m"
            );
            pairs.push((weaker, own));
        }
    }
    let (weaker, own): (f64, f64) = pairs.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0, s.1 + p.1));
    assert!(
        weaker <= 0.93 * own,
        "mean RPE {weaker:.4} against {own:.4} (sums)"
    );
}

#[test]
fn loop_closure_bounds_the_drift_on_aces_where_the_front_end_alone_breaks() {
    let Some(log) = shared_log("aces") else {
        eprintln!("shared data missing: skipped");
        return;
    };
    let env = TestEnv::new();
    // A quarter of the default odometry noise, on seeds where the front end alone loses itself
    // in ACES's corridors (ATE 24.2 and 7.2 m). (On Intel it used to as well, until the wide
    // search stopped taking the odometry's word for a turn it under-reports.)
    let noise = noise_of_default(0.25);
    let mut figures = Vec::new();
    for seed in [4, 6] {
        let run = |slam: SlamOptions, name: &str| {
            replay_perturbed(
                &log,
                env.path().join(format!("{name}-{seed}")),
                noise,
                seed,
                slam,
            )
        };
        let closing = run(SlamOptions::for_logs(), "closing");
        let open = run(
            SlamOptions {
                loop_closure: None,
                ..SlamOptions::for_logs()
            },
            "open",
        );
        let (with, without) = (
            closing.ate_aligned.unwrap().rmse_m,
            open.ate_aligned.unwrap().rmse_m,
        );
        let stats = closing.loop_closure.unwrap();
        assert!(
            with <= 0.25,
            "seed {seed}: aligned ATE {with:.3} m with loop closure ({stats:?})"
        );
        assert!(stats.closures_accepted >= 50 && closing.closures.len() == stats.closures_accepted);
        assert!(open.loop_closure.is_none() && open.closures.is_empty());
        figures.push((with, without));
    }
    let mean =
        |f: fn(&(f64, f64)) -> f64| figures.iter().map(f).sum::<f64>() / figures.len() as f64;
    let (with, without) = (mean(|p| p.0), mean(|p| p.1));
    assert!(
        with < without / 3.0,
        "mean aligned ATE {with:.3} m with, {without:.3} m without"
    );
    let picture = image::open(env.path().join("closing-4/slam.png")).unwrap();
    assert!(picture.width() > 300 && picture.height() > 300);
}

#[test]
fn slam_replays_the_scan_log_that_run_wrote() {
    let env = TestEnv::new();
    let r = env.run(&[
        "run",
        "arena1-two",
        "--out",
        "sim",
        "-q",
        "--duration",
        "20",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let r = env.run(&[
        "slam",
        "sim/scans.log",
        "--out",
        "replayed",
        "--robot",
        "robot_0",
        "--resolution",
        "0.02",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.contains("mrmap log"), "{}", r.stdout);
    let rows = trajectory_csv::read(&env.path().join("replayed/trajectory.csv")).unwrap();
    assert_eq!(rows.len(), 200, "20 s of a 10 Hz laser");
    // Timestamps come from the log.
    assert!((rows[10].0 - 1.0).abs() < 1e-9);
    let map = mrmap::grid::MapServerMap::load(&env.path().join("replayed/map.yaml")).unwrap();
    assert_eq!(map.geometry.resolution(), 0.02);
}

#[test]
fn bad_logs_get_a_clear_error_and_exit_code_2() {
    let env = TestEnv::new();
    let good = "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 h 1.0\n";
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "no-laser.log",
            "ODOM 0 0 0 0 0 0 1 h 1\n".into(),
            "no laser lines",
        ),
        (
            "bad-line.log",
            format!("{good}FLASER 3 1 2 x 0 0 0 0 0 0 2 h 2\n"),
            "line 2",
        ),
        (
            "backwards.log",
            format!("{good}FLASER 3 1 2 3 0 0 0 0 0 0 -5 h -5\n"),
            "goes back",
        ),
        (
            "mismatch.log",
            format!("{good}FLASER 4 1 2 3 4 0 0 0 0 0 0 2 h 2\n"),
            "line 2: 4 beams",
        ),
        ("binary.log", "\u{0}\u{1}\u{2}garbage".into(), "binary.log"),
        (
            "mrmap.log",
            "# mrmap scan log 1\nLIDAR a 3 -1 1 8\nSCAN a 0 0 0 0 1 2\n".into(),
            "line 3",
        ),
    ];
    for (name, text, expected) in &cases {
        env.write(name, text);
        let r = env.run(&["slam", name, "--out", "o"]);
        assert_eq!(r.code, 2, "{name}: {}", r.stderr);
        assert!(
            r.stderr.contains(expected) && r.stderr.contains(name),
            "{name}: {}",
            r.stderr
        );
        assert!(!env.path().join("o").exists(), "{name}: output written");
    }
    let r = env.run(&["slam", "missing.log"]);
    assert_eq!(r.code, 2);
    assert!(r.stderr.contains("missing.log"));
    // What a log may cost: a gzip file of 30 kB that unpacks to 32 MB of laser lines, and a line
    // without end, are refused at their limits, with the file and line named.
    let mut packed = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    for k in 0..1_000_000 {
        use std::io::Write;
        writeln!(packed, "FLASER 3 1 2 3 0 0 0 0 0 0 {k} h {k}").unwrap();
    }
    std::fs::write(env.path().join("bomb.log.gz"), packed.finish().unwrap()).unwrap();
    let r = env.run(&[
        "slam",
        "bomb.log.gz",
        "--out",
        "o",
        "--max-log-bytes",
        "1000000",
    ]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("bomb.log.gz") && r.stderr.contains("more than 1000000 bytes"),
        "{}",
        r.stderr
    );
    env.write(
        "long.log",
        format!("{good}FLASER 3 {}\n", "1 ".repeat(5000)),
    );
    let r = env.run(&["slam", "long.log", "--out", "o", "--max-line-bytes", "4096"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr
            .contains("long.log: line 2: longer than the limit of 4096 bytes"),
        "{}",
        r.stderr
    );
    assert!(!env.path().join("o").exists(), "output written");
    env.write("ok.log", good);
    for flag in [
        ["--odom-noise", "1,2"],
        ["--odom-noise", "1,2,x,4"],
        ["--resolution", "0"],
    ] {
        let r = env.run(&["slam", "ok.log", flag[0], flag[1]]);
        assert_eq!(r.code, 2, "{flag:?}: {}", r.stderr);
        assert!(r.stderr.contains(flag[0]), "{}", r.stderr);
    }
}
