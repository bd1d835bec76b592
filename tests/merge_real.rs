//! The merge engine on real partial maps: pieces of two shared CARMEN logs, each piece mapped by
//! this project's SLAM from its own start with its own odometry noise, the truth from the logs'
//! corrected poses (`mrmap::evaluate::log_pieces`). Skipped where the shared data is absent.

mod testenv;

use mrmap::evaluate::log_pieces::{
    DEFAULT_NOISE, LogBenchmarkOptions, PieceMap, RealCase, RealCaseResult, build, run_case,
};
use mrmap::merge::AlignOptions;
use mrmap::merge::evaluation::{NEAR_MISS_CELLS, NEAR_MISS_DEG, Outcome};
use std::path::PathBuf;
use std::sync::OnceLock;

fn laser(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/laser")
        .join(format!("{name}-corrected.log.gz"));
    p.exists().then_some(p)
}

/// One seed of the benchmark: its pieces, its cases and how each came out.
type Run = (Vec<PieceMap>, Vec<RealCase>, Vec<RealCaseResult>);

/// Two buildings (a castle, a convention centre) whose pieces this project's SLAM maps without
/// breaking (in others, loops the SLAM does not close yet break a third of the pieces: issue 17),
/// two seeds of cuts and noise: every piece, every case, every result. Made once for all the
/// tests of this file.
fn benchmark() -> Option<&'static [Run]> {
    static RUNS: OnceLock<Option<Vec<Run>>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let logs = vec![laser("belgioioso")?, laser("edmonton")?];
        let runs = (1..=2)
            .map(|seed| {
                let options = LogBenchmarkOptions {
                    seed,
                    odom_noise: DEFAULT_NOISE,
                    different_per_log: 3,
                    align: AlignOptions::default(),
                };
                let (pieces, cases) = build(&logs, &options).expect("the shared logs read");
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

fn results() -> Vec<&'static RealCaseResult> {
    benchmark()
        .map(|runs| runs.iter().flat_map(|(_, _, r)| r).collect())
        .unwrap_or_default()
}

#[test]
fn piece_maps_of_one_real_log_merge_within_the_tolerance() {
    let all = results();
    if all.is_empty() {
        return;
    }
    let overlapping: Vec<_> = all
        .iter()
        .filter(|r| r.truth.is_some() && !r.broken && r.overlap >= 0.3)
        .collect();
    assert!(overlapping.len() >= 6, "{} cases", overlapping.len());
    let merged = overlapping
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    // The engine before the drift tolerance merged about 4 in 10 of such pairs.
    assert!(
        merged * 4 >= overlapping.len() * 3,
        "{merged} of {} pairs overlapping by 30 % or more merged: {:#?}",
        overlapping.len(),
        overlapping
            .iter()
            .filter(|r| r.outcome != Outcome::Success)
            .map(|r| (&r.a, &r.b, &r.reason))
            .collect::<Vec<_>>()
    );
    // A merge may miss the tolerance where the truth itself is uncertain, never by an alias.
    for r in all.iter().filter(|r| r.truth.is_some() && !r.broken) {
        if r.outcome == Outcome::WrongMerge {
            let (rot, cells) = (
                r.rotation_error_deg.unwrap(),
                r.translation_error_cells.unwrap(),
            );
            assert!(
                rot <= NEAR_MISS_DEG && cells <= NEAR_MISS_CELLS,
                "{} + {}: {rot:.2}°, {cells:.1} cells",
                r.a,
                r.b
            );
        }
    }
}

#[test]
fn piece_maps_of_different_buildings_are_refused() {
    let all = results();
    let different: Vec<_> = all.iter().filter(|r| r.truth.is_none()).collect();
    if all.is_empty() {
        return;
    }
    assert!(different.len() >= 8, "{} cases", different.len());
    for r in different {
        assert_eq!(
            r.outcome,
            Outcome::Refused,
            "{} + {}: {}",
            r.a,
            r.b,
            r.reason
        );
    }
}

#[test]
fn most_piece_maps_fit_the_corrected_poses_and_few_cases_are_set_apart() {
    let Some(runs) = benchmark() else {
        return;
    };
    let mut residuals: Vec<f64> = runs
        .iter()
        .flat_map(|(pieces, _, _)| pieces.iter().map(|p| p.fit_residual_m))
        .collect();
    residuals.sort_by(f64::total_cmp);
    let median = residuals[residuals.len() / 2];
    assert!(
        median < 0.2,
        "median fit residual {median:.3} m: {residuals:?}"
    );
    let same: Vec<&RealCase> = runs
        .iter()
        .flat_map(|(_, cases, _)| cases.iter().filter(|c| c.truth.is_some()))
        .collect();
    let broken = same.iter().filter(|c| c.broken).count();
    assert!(
        broken * 3 <= same.len(),
        "{broken} of {} cases broken",
        same.len()
    );
}

#[test]
fn the_real_benchmark_names_a_bad_folder_or_log_and_exits_2() {
    let env = testenv::TestEnv::new();
    let r = env.run(&["evaluate-merge", "--logs", "no/such/folder"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no/such/folder"), "{}", r.stderr);
    std::fs::create_dir(env.path().join("logs")).unwrap();
    let r = env.run(&["evaluate-merge", "--logs", "logs"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no CARMEN log"), "{}", r.stderr);
    env.write("logs/broken.log", "FLASER 3 1 2\n");
    let r = env.run(&["evaluate-merge", "--logs", "logs"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("broken.log: line 1"), "{}", r.stderr);
    let r = env.run(&["evaluate-merge", "--logs", "logs", "--data", "maps"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("--data: not with --logs"), "{}", r.stderr);
    let r = env.run(&["evaluate-merge", "--save-cases", "out"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("only with --logs"), "{}", r.stderr);
    assert!(!env.path().join("out").exists());
}

/// fhw's pieces 0 and 3 of seed 8 overlap by more than 60 %. Two of the engine's starts refine
/// into one basin a degree apart: one where the walls agree (157 m of net wall, 0.03° from the
/// truth refined on the walls) and one that the finest field fits best (39 m). The second used
/// to stand for the basin, 0.9° and 3 cells off the truth; the walls' pose must. Since the logs'
/// beam geometry is read in single precision, piece 3's trajectory fits the corrected poses
/// near the shared area to 0.27 m only, so the harness counts the case as broken (apart from
/// its figures); it is judged here against the truth refined on the two maps' walls all the same.
#[test]
fn a_drifted_pair_is_placed_where_its_walls_agree_not_where_the_field_fits_best() {
    let Some(fhw) = laser("fhw") else {
        return;
    };
    let options = LogBenchmarkOptions {
        seed: 8,
        odom_noise: DEFAULT_NOISE,
        different_per_log: 0,
        align: AlignOptions::default(),
    };
    let (pieces, cases) = build(&[fhw], &options).expect("the shared log reads");
    let case = cases
        .iter()
        .find(|c| (pieces[c.a].index, pieces[c.b].index) == (0, 3))
        .expect("pieces 0 and 3 of fhw make a case");
    let r = run_case(case, &pieces, &options.align);
    assert!(r.overlap >= 0.6 && r.truth_refinement.is_some(), "{r:?}");
    assert_eq!(
        r.outcome,
        Outcome::Success,
        "{:.2}°, {:.1} cells: {}",
        r.rotation_error_deg.unwrap_or(f64::NAN),
        r.translation_error_cells.unwrap_or(f64::NAN),
        r.reason
    );
}
