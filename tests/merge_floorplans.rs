//! The merge engine on partial maps made inside the simulator: robots on different tours of
//! Stage's floorplans, each mapping with its own SLAM and odometry noise
//! (`mrmap::evaluate::floorplan_tours`). Skipped where the shared data is absent.

mod testenv;

use mrmap::evaluate::floorplan_tours::{FloorplanBenchmarkOptions, build, floorplans_in};
use mrmap::evaluate::log_pieces::{PieceMap, RealCase, RealCaseResult, run_case};
use mrmap::merge::AlignOptions;
use mrmap::merge::evaluation::Outcome;
use mrmap::pose::{angle_distance, xy_theta};
use std::path::PathBuf;
use std::sync::OnceLock;

type Run = (Vec<PieceMap>, Vec<RealCase>, Vec<RealCaseResult>);

/// The cave and the autolab (the two small floorplans), three robots each, two seeds.
fn benchmark() -> Option<&'static [Run]> {
    static RUNS: OnceLock<Option<Vec<Run>>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps");
        let plans: Vec<_> = floorplans_in(&data)
            .ok()?
            .into_iter()
            .filter(|p| p.name == "cave" || p.name == "autolab")
            .collect();
        (plans.len() == 2).then_some(())?;
        let runs = (1..=2)
            .map(|seed| {
                let options = FloorplanBenchmarkOptions {
                    seed,
                    robots: 3,
                    odom_noise: Default::default(),
                    different_per_plan: 3,
                    align: AlignOptions::default(),
                };
                let (pieces, cases) = build(&plans, &options).expect("the floorplans read");
                let results = cases
                    .iter()
                    .map(|c| run_case(c, &pieces, &options.align))
                    .collect();
                (pieces, cases, results)
            })
            .collect();
        Some(runs)
    })
    .as_deref()
}

#[test]
fn each_robot_maps_its_tour_in_its_own_frame_and_the_fit_finds_its_start_within_the_drift() {
    let Some(runs) = benchmark() else {
        return;
    };
    let mut turns = Vec::new();
    for (pieces, _, _) in runs {
        assert_eq!(pieces.len(), 6);
        for p in pieces {
            // A tour is a drive, not a stay: tens of metres.
            let travelled: f64 = p
                .reference
                .windows(2)
                .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
                .sum();
            assert!(travelled > 15.0, "{}: {travelled:.1} m", p.name());
            // The map's frame is the robot's start pose (odometry starts at zero there); the
            // fit over the whole tour is off from it by the SLAM's drift only. (A frame taken in
            // the world's axes would be off by the random start heading.)
            let (sx, sy, st) = xy_theta(&p.reference[0]);
            let (wx, wy, wt) = xy_theta(&p.frame_in_log);
            let turned = angle_distance(wt, st).to_degrees();
            assert!(
                (wx - sx).hypot(wy - sy) < 0.3 && turned < 2.0,
                "{}: whole-tour fit ({wx:.2}, {wy:.2}, {wt:.3}) vs start ({sx:.2}, {sy:.2}, {st:.3})",
                p.name()
            );
            turns.push(turned);
            assert!(p.fit_residual_m < 0.2, "{}: {}", p.name(), p.fit_residual_m);
        }
    }
    turns.sort_by(f64::total_cmp);
    assert!(turns[turns.len() / 2] < 0.5, "{turns:?}");
}

#[test]
fn maps_of_different_tours_of_one_floorplan_merge_and_of_different_floorplans_do_not() {
    let Some(runs) = benchmark() else {
        return;
    };
    let all: Vec<&RealCaseResult> = runs.iter().flat_map(|(_, _, r)| r).collect();
    let overlapping: Vec<_> = all
        .iter()
        .filter(|r| r.truth.is_some() && !r.broken && r.overlap >= 0.3)
        .collect();
    assert!(overlapping.len() >= 5, "{} cases", overlapping.len());
    let merged = overlapping
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    assert!(
        merged * 5 >= overlapping.len() * 4,
        "{merged} of {} merged: {:#?}",
        overlapping.len(),
        overlapping
            .iter()
            .filter(|r| r.outcome != Outcome::Success)
            .map(|r| (&r.a, &r.b, r.overlap, &r.reason))
            .collect::<Vec<_>>()
    );
    for r in &all {
        assert_ne!(
            r.outcome,
            Outcome::WrongMerge,
            "{} + {}: {}",
            r.a,
            r.b,
            r.reason
        );
    }
    let different: Vec<_> = all.iter().filter(|r| r.truth.is_none()).collect();
    assert!(different.len() >= 6, "{} cases", different.len());
}

#[test]
fn the_floorplan_benchmark_names_a_folder_without_floorplans_and_exits_2() {
    let env = testenv::TestEnv::new();
    std::fs::create_dir(env.path().join("empty")).unwrap();
    let r = env.run(&["evaluate-merge", "--floorplans", "empty"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("empty") && r.stderr.contains("cave.png"),
        "{}",
        r.stderr
    );
    let r = env.run(&["evaluate-merge", "--floorplans", "empty", "--robots", "1"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("--robots"), "{}", r.stderr);
    let r = env.run(&["evaluate-merge", "--floorplans", "empty", "--logs", "empty"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
}
