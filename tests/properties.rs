//! Properties of the geometry everything rests on, over many random cases (proptest): a grid's
//! cell ↔ world conversions invert, a transform composed with its inverse is the identity,
//! resampling a map into its own geometry changes nothing, and fusion under the max rule is
//! commutative and idempotent.

use mrmap::grid::resample::PlacedGrid;
use mrmap::grid::{CellState, FusionRule, GridGeometry, OccupancyGrid};
use mrmap::merge::fuse::fuse;
use mrmap::pose::{Pose2, pose};
use nalgebra::Point2;
use proptest::prelude::*;

fn geometry() -> impl Strategy<Value = GridGeometry> {
    (
        0.005f64..1.0,
        -100.0f64..100.0,
        -100.0f64..100.0,
        -std::f64::consts::PI..std::f64::consts::PI,
        1usize..300,
        1usize..300,
    )
        .prop_map(|(res, x, y, yaw, w, h)| {
            GridGeometry::new(res, pose(x, y, yaw), w, h).expect("valid by construction")
        })
}

fn axis_aligned_grid() -> impl Strategy<Value = OccupancyGrid> {
    (
        0.02f64..0.2,
        -5.0f64..5.0,
        -5.0f64..5.0,
        1usize..40,
        1usize..40,
    )
        .prop_flat_map(|(res, x, y, w, h)| {
            let g = GridGeometry::new(res, pose(x, y, 0.0), w, h).expect("valid");
            proptest::collection::vec(0u8..3, w * h).prop_map(move |codes| {
                let states: Vec<CellState> = codes
                    .iter()
                    .map(|c| match c {
                        0 => CellState::Unknown,
                        1 => CellState::Free,
                        _ => CellState::Occupied,
                    })
                    .collect();
                OccupancyGrid::from_states(g, &states)
            })
        })
}

fn any_pose() -> impl Strategy<Value = Pose2> {
    (-1e3f64..1e3, -1e3f64..1e3, -10.0f64..10.0).prop_map(|(x, y, t)| pose(x, y, t))
}

proptest! {
    // A fixed seed: the same 400 cases on every run and machine (a failure reproduces as is).
    #![proptest_config(ProptestConfig {
        cases: 400,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261217),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn cell_and_world_conversions_invert(g in geometry(), u in 0.0f64..1.0, v in 0.0f64..1.0) {
        let col = ((g.width() as f64 * u) as usize).min(g.width() - 1);
        let row = ((g.height() as f64 * v) as usize).min(g.height() - 1);
        prop_assert_eq!(g.cell_of(&g.cell_center(col, row)), Some((col, row)));
        prop_assert_eq!(g.col_row(g.index(col, row)), (col, row));
        let (fc, fr) = (g.width() as f64 * u, g.height() as f64 * v);
        let p = g.from_cell_coords(fc, fr);
        let (bc, br) = g.to_cell_coords(&p);
        prop_assert!((bc - fc).abs() < 1e-7 && (br - fr).abs() < 1e-7, "{fc},{fr} -> {bc},{br}");
    }

    #[test]
    fn a_transform_composed_with_its_inverse_is_the_identity(t in any_pose(), x in -50.0f64..50.0, y in -50.0f64..50.0) {
        for e in [t * t.inverse(), t.inverse() * t] {
            prop_assert!(e.translation.vector.norm() < 1e-9, "{e}");
            prop_assert!(e.rotation.angle().abs() < 1e-12, "{e}");
        }
        let p = Point2::new(x, y);
        prop_assert!((t.inverse() * (t * p) - p).norm() < 1e-9);
    }

    #[test]
    fn resampling_a_map_into_its_own_geometry_changes_nothing(grid in axis_aligned_grid()) {
        let same = PlacedGrid::unmoved(&grid).states_on(grid.geometry());
        prop_assert_eq!(same, grid.states());
        let fused = fuse(&[PlacedGrid::unmoved(&grid)], grid.geometry().resolution(), FusionRule::Max)
            .expect("one input");
        prop_assert_eq!(fused.geometry().width(), grid.geometry().width());
        prop_assert_eq!(fused.geometry().height(), grid.geometry().height());
        prop_assert_eq!(fused.states(), grid.states());
    }

    #[test]
    fn max_fusion_is_commutative_and_idempotent(
        a in axis_aligned_grid(),
        b in axis_aligned_grid(),
        at in (-3.0f64..3.0, -3.0f64..3.0, -3.2f64..3.2),
        resolution in 0.03f64..0.15,
    ) {
        let placed_b = PlacedGrid { grid: &b, pose: pose(at.0, at.1, at.2) };
        let ab = fuse(&[PlacedGrid::unmoved(&a), placed_b], resolution, FusionRule::Max).unwrap();
        let ba = fuse(&[placed_b, PlacedGrid::unmoved(&a)], resolution, FusionRule::Max).unwrap();
        prop_assert_eq!(ab.geometry(), ba.geometry());
        prop_assert_eq!(ab.states(), ba.states());
        let once = fuse(&[placed_b], resolution, FusionRule::Max).unwrap();
        let twice = fuse(&[placed_b, placed_b], resolution, FusionRule::Max).unwrap();
        prop_assert_eq!(once.geometry(), twice.geometry());
        prop_assert_eq!(once.states(), twice.states());
        prop_assert_eq!(once.log_odds(), twice.log_odds());
    }
}
