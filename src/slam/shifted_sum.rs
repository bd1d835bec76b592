//! The inner loop of the branch-and-bound searches: the sum of a grid's values at a list of
//! cells shifted by one offset, cells outside the grid counting 0.
//!
//! In a map merger's global search about half of the shifted cells fall outside the other map's
//! field, and a branch per cell mispredicts there. The AVX2 path tests eight cells at once and
//! gathers only those inside. Both paths add in one order: four running sums, cell `i` into sum
//! `i mod 4` (the last `n mod 4` cells into a fifth, in turn), then `(s0 + s1) + (s2 + s3)` and the
//! fifth. So they give the same bits, a search does not depend on the processor it runs on, and
//! the sums are those of the scalar loop this replaced (maps and trajectories unchanged).

use crate::numeric::floor_i32;
use nalgebra::Point2;

/// Cells as two columns (column and row indices), the layout eight-wide loads want.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Cells {
    cols: Vec<i32>,
    rows: Vec<i32>,
}

impl Cells {
    /// No cells, with room for `n`.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            cols: Vec::with_capacity(n),
            rows: Vec::with_capacity(n),
        }
    }

    /// Appends cell (`col`, `row`).
    pub fn push(&mut self, col: i32, row: i32) {
        self.cols.push(col);
        self.rows.push(row);
    }

    /// How many cells.
    pub fn len(&self) -> usize {
        self.cols.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.cols.is_empty()
    }

    /// The cells as (column, row) pairs.
    pub fn iter(&self) -> impl Iterator<Item = (i32, i32)> + '_ {
        self.cols.iter().copied().zip(self.rows.iter().copied())
    }

    /// The cells holding `points`: `to_cell` gives a point's continuous cell coordinates, floored
    /// here. The same cells as collecting `floor_i32` of each, written in place so that the loop
    /// vectorises (a search places its points once per rotation: a tenth of a building log's time
    /// went into doing it a point at a time). On AVX2 the same operations run four lanes wide, so
    /// every cell is the same bits.
    pub fn of_points<F>(points: &[Point2<f64>], to_cell: F) -> Self
    where
        F: Fn(&Point2<f64>) -> (f64, f64),
    {
        let mut cells = Self {
            cols: vec![0; points.len()],
            rows: vec![0; points.len()],
        };
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2.
            unsafe { avx2::floor_into(points, &to_cell, &mut cells.cols, &mut cells.rows) };
            return cells;
        }
        floor_into(points, &to_cell, &mut cells.cols, &mut cells.rows);
        cells
    }
}

/// `floor_i32` of each point's cell coordinates, into `cols` and `rows` (as long as `points`).
#[inline(always)]
fn floor_into<F>(points: &[Point2<f64>], to_cell: &F, cols: &mut [i32], rows: &mut [i32])
where
    F: Fn(&Point2<f64>) -> (f64, f64),
{
    for ((p, col), row) in points.iter().zip(cols.iter_mut()).zip(rows.iter_mut()) {
        let (u, v) = to_cell(p);
        (*col, *row) = (floor_i32(u), floor_i32(v));
    }
}

impl FromIterator<(i32, i32)> for Cells {
    fn from_iter<I: IntoIterator<Item = (i32, i32)>>(iter: I) -> Self {
        let iter = iter.into_iter();
        let mut cells = Cells::with_capacity(iter.size_hint().0);
        for (c, r) in iter {
            cells.push(c, r);
        }
        cells
    }
}

/// A row-major grid of `width` × `height` values.
#[derive(Debug, Clone, Copy)]
pub struct Grid<'a, T = f32> {
    /// The values, row after row (for [`bound_sum`], one more after the last, which is never
    /// counted: the eight-wide path reads each value as the low half of 32 bits).
    pub values: &'a [T],
    /// Values per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

/// Σ over `cells` of `grid` at (col + dx, row + dy), 0 outside the grid.
pub fn shifted_sum(grid: Grid, cells: &Cells, dx: i32, dy: i32) -> f32 {
    debug_assert_eq!(grid.values.len(), grid.width * grid.height);
    #[cfg(target_arch = "x86_64")]
    if avx2::usable(grid.width, grid.height) {
        // SAFETY: the processor has AVX2 and the grid's indices fit i32 (`usable`).
        return unsafe { avx2::shifted_sum(grid, cells, dx, dy) };
    }
    shifted_sum_portable(grid, cells, dx, dy)
}

/// [`shifted_sum`] without SIMD, in the same order of additions.
pub fn shifted_sum_portable(grid: Grid, cells: &Cells, dx: i32, dy: i32) -> f32 {
    let mut sums = [0.0f32; 4];
    let whole = cells.len() / 4 * 4;
    for (k, (c, r)) in cells.iter().take(whole).enumerate() {
        sums[k % 4] += value_at(grid, c + dx, r + dy);
    }
    finish(grid, cells, whole, dx, dy, &sums)
}

/// The value at (`c`, `r`), 0 outside the grid.
#[inline]
fn value_at<T: Copy + Default>(grid: Grid<T>, c: i32, r: i32) -> T {
    // Negative coordinates wrap to large unsigned ones: one comparison per axis.
    let (i, j) = (c as u32 as usize, r as u32 as usize);
    if i < grid.width && j < grid.height {
        grid.values[j * grid.width + i]
    } else {
        T::default()
    }
}

/// The four running sums of the cells before `from`, with the last cells added in turn.
#[inline]
fn finish(grid: Grid, cells: &Cells, from: usize, dx: i32, dy: i32, sums: &[f32; 4]) -> f32 {
    let mut rest = 0.0f32;
    for (c, r) in cells.iter().skip(from) {
        rest += value_at(grid, c + dx, r + dy);
    }
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + rest
}

/// Σ over `cells` of `grid` at (col + dx, row + dy), 0 outside the grid, for the bound levels
/// of a search, held in 16-bit fixed point: the sum of integers is exact, so any order gives it.
/// `grid.values` must hold one value past the grid (read, never counted).
pub fn bound_sum(grid: Grid<i16>, cells: &Cells, dx: i32, dy: i32) -> i32 {
    assert!(
        grid.values.len() > grid.width * grid.height,
        "a bound grid holds one value past its last"
    );
    #[cfg(target_arch = "x86_64")]
    if avx2::usable(grid.width, grid.height) {
        // SAFETY: the processor has AVX2, the grid's indices fit i32 (`usable`) and a value
        // follows the last one (asserted).
        return unsafe { avx2::bound_sum(grid, cells, dx, dy) };
    }
    bound_sum_portable(grid, cells, dx, dy)
}

/// [`bound_sum`] without SIMD.
pub fn bound_sum_portable(grid: Grid<i16>, cells: &Cells, dx: i32, dy: i32) -> i32 {
    cells
        .iter()
        .map(|(c, r)| i32::from(value_at(grid, c + dx, r + dy)))
        .sum()
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Cells, Grid, finish};
    use nalgebra::Point2;
    use std::arch::x86_64::*;

    /// [`super::floor_into`] compiled for AVX2.
    ///
    /// # Safety
    /// The processor must support AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn floor_into<F>(
        points: &[Point2<f64>],
        to_cell: &F,
        cols: &mut [i32],
        rows: &mut [i32],
    ) where
        F: Fn(&Point2<f64>) -> (f64, f64),
    {
        super::floor_into(points, to_cell, cols, rows);
    }

    /// Whether [`shifted_sum`] can run: AVX2 here, and every index of the grid an i32.
    pub(super) fn usable(width: usize, height: usize) -> bool {
        std::is_x86_feature_detected!("avx2")
            && width <= i32::MAX as usize
            && width * height <= i32::MAX as usize
    }

    /// The lanes of eight cells, shifted, that lie inside the grid and are among the first
    /// `left`; and their indices.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn inside_lanes(
        cells: &Cells,
        start: usize,
        left: usize,
        shift: (__m256i, __m256i),
        size: (__m256i, __m256i),
    ) -> (__m256i, __m256i) {
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let present = _mm256_cmpgt_epi32(_mm256_set1_epi32(left.min(8) as i32), lane);
        // SAFETY: lanes past the cells' end are masked off and not read.
        let (c, r) = unsafe {
            (
                _mm256_maskload_epi32(cells.cols.as_ptr().add(start), present),
                _mm256_maskload_epi32(cells.rows.as_ptr().add(start), present),
            )
        };
        let (c, r) = (_mm256_add_epi32(c, shift.0), _mm256_add_epi32(r, shift.1));
        let minus_one = _mm256_set1_epi32(-1);
        let (width, height) = size;
        // Shifts are far below i32's range (cells of one grid, offsets of one search).
        let inside = _mm256_and_si256(
            _mm256_and_si256(
                _mm256_cmpgt_epi32(c, minus_one),
                _mm256_cmpgt_epi32(width, c),
            ),
            _mm256_and_si256(
                _mm256_cmpgt_epi32(r, minus_one),
                _mm256_cmpgt_epi32(height, r),
            ),
        );
        let index = _mm256_add_epi32(_mm256_mullo_epi32(r, width), c);
        (_mm256_and_si256(inside, present), index)
    }

    /// [`super::bound_sum`] on AVX2: eight cells tested at once, only those inside gathered (32
    /// bits from each value's address, of which the low 16 are the value).
    ///
    /// # Safety
    /// The processor must support AVX2, `width × height` must fit an i32 ([`usable`]) and
    /// `grid.values` must hold a value past the last.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn bound_sum(grid: Grid<i16>, cells: &Cells, dx: i32, dy: i32) -> i32 {
        let n = cells.len();
        let shift = (_mm256_set1_epi32(dx), _mm256_set1_epi32(dy));
        let size = (
            _mm256_set1_epi32(grid.width as i32),
            _mm256_set1_epi32(grid.height as i32),
        );
        let base = grid.values.as_ptr().cast::<i32>();
        let mut sums = _mm256_setzero_si256();
        let mut start = 0;
        while start < n {
            // SAFETY: as for `shifted_sum`.
            let (mask, index) = unsafe { inside_lanes(cells, start, n - start, shift, size) };
            // SAFETY: a lane is read only when its cell lies inside the grid; its four bytes are
            // its value and the next, which exists (the value past the last).
            let pairs = unsafe {
                _mm256_mask_i32gather_epi32::<2>(_mm256_setzero_si256(), base, index, mask)
            };
            let values = _mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(pairs));
            sums = _mm256_add_epi32(sums, values);
            start += 8;
        }
        let mut eight = [0i32; 8];
        // SAFETY: `eight` holds eight i32.
        unsafe { _mm256_storeu_si256(eight.as_mut_ptr().cast(), sums) };
        eight.iter().sum()
    }

    /// [`super::shifted_sum`] on AVX2: eight cells tested at once, only those inside gathered,
    /// each half of the eight added to the four running sums in turn (the portable order).
    ///
    /// # Safety
    /// The processor must support AVX2 and `width × height` must fit an i32 ([`usable`]).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn shifted_sum(grid: Grid, cells: &Cells, dx: i32, dy: i32) -> f32 {
        let n = cells.len();
        let shift = (_mm256_set1_epi32(dx), _mm256_set1_epi32(dy));
        let size = (
            _mm256_set1_epi32(grid.width as i32),
            _mm256_set1_epi32(grid.height as i32),
        );
        let mut sums = _mm_setzero_ps();
        let base = grid.values.as_ptr();
        let whole = n / 4 * 4;
        let mut start = 0;
        while start < whole {
            // SAFETY: lanes past the last whole four are masked off and not read.
            let (mask, index) = unsafe { inside_lanes(cells, start, whole - start, shift, size) };
            // SAFETY: a lane is read only when its cell lies inside the grid, whose indices fit
            // i32; the others keep 0.
            let values = unsafe {
                _mm256_mask_i32gather_ps::<4>(
                    _mm256_setzero_ps(),
                    base,
                    index,
                    _mm256_castsi256_ps(mask),
                )
            };
            sums = _mm_add_ps(sums, _mm256_castps256_ps128(values));
            if whole - start > 4 {
                sums = _mm_add_ps(sums, _mm256_extractf128_ps::<1>(values));
            }
            start += 8;
        }
        let mut four = [0.0f32; 4];
        // SAFETY: `four` holds four f32.
        unsafe { _mm_storeu_ps(four.as_mut_ptr(), sums) };
        finish(grid, cells, whole, dx, dy, &four)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Up to 69 cells around a grid of at most 60 × 60, many outside it, and a shift.
    fn cells_and_shift(rng: &mut impl rand::Rng) -> (Cells, i32, i32) {
        let n = rng.random_range(0..70);
        let cells = (0..n)
            .map(|_| (rng.random_range(-20..80), rng.random_range(-20..80)))
            .collect();
        (cells, rng.random_range(-40..40), rng.random_range(-40..40))
    }

    #[test]
    fn points_placed_in_place_land_in_the_cells_floored_one_at_a_time() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for case in 0..200 {
            let n = rng.random_range(0..150);
            // Whole and half cells among the rest: where a floor can go wrong.
            let points: Vec<Point2<f64>> = (0..n)
                .map(|i| {
                    let (x, y): (f64, f64) =
                        (rng.random_range(-30.0..30.0), rng.random_range(-30.0..30.0));
                    match i % 3 {
                        0 => Point2::new(x, y),
                        1 => Point2::new(x.round(), y.round()),
                        _ => Point2::new((2.0 * x).round() / 2.0, -0.0),
                    }
                })
                .collect();
            let (s, c) = rng.random_range(-3.2f64..3.2).sin_cos();
            let res = [0.05, 0.04, 0.1][case % 3];
            let to_cell = |p: &Point2<f64>| ((c * p.x - s * p.y) / res, (s * p.x + c * p.y) / res);
            let expected: Cells = points
                .iter()
                .map(|p| {
                    let (u, v) = to_cell(p);
                    (floor_i32(u), floor_i32(v))
                })
                .collect();
            let placed = Cells::of_points(&points, to_cell);
            assert_eq!(placed, expected, "case {case}");
            let mut portable = Cells {
                cols: vec![0; n],
                rows: vec![0; n],
            };
            floor_into(&points, &to_cell, &mut portable.cols, &mut portable.rows);
            assert_eq!(portable, expected, "case {case}");
        }
    }

    #[test]
    fn simd_and_portable_sums_agree_bit_for_bit_and_with_a_plain_sum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..300 {
            let (w, h) = (rng.random_range(1..60), rng.random_range(1..60));
            let values: Vec<f32> = (0..w * h).map(|_| rng.random_range(0.0..1.0)).collect();
            let grid = Grid {
                values: &values,
                width: w,
                height: h,
            };
            let (cells, dx, dy) = cells_and_shift(&mut rng);
            let fast = shifted_sum(grid, &cells, dx, dy);
            let portable = shifted_sum_portable(grid, &cells, dx, dy);
            assert_eq!(fast.to_bits(), portable.to_bits(), "case {case}");
            let plain: f64 = cells
                .iter()
                .map(|(c, r)| (c + dx, r + dy))
                .filter(|&(c, r)| c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h)
                .map(|(c, r)| f64::from(values[r as usize * w + c as usize]))
                .sum();
            assert!(
                (f64::from(fast) - plain).abs() < 1e-4 * (1.0 + plain),
                "case {case}: {fast} against {plain}"
            );
        }
    }

    #[test]
    fn fixed_point_sums_are_the_plain_integer_sums_on_either_path() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for case in 0..300 {
            let (w, h) = (rng.random_range(1..60), rng.random_range(1..60));
            // Extremes included: the eight-wide path must sign-extend what it gathers.
            let mut values: Vec<i16> = (0..w * h)
                .map(|_| match rng.random_range(0..10) {
                    0 => i16::MIN,
                    1 => i16::MAX,
                    _ => rng.random_range(-9000..17000),
                })
                .collect();
            // The value past the last: read by the gathers, never counted.
            values.push(i16::MAX);
            let grid = Grid {
                values: &values,
                width: w,
                height: h,
            };
            let (cells, dx, dy) = cells_and_shift(&mut rng);
            let plain: i32 = cells
                .iter()
                .map(|(c, r)| (c + dx, r + dy))
                .filter(|&(c, r)| c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h)
                .map(|(c, r)| i32::from(values[r as usize * w + c as usize]))
                .sum();
            assert_eq!(bound_sum(grid, &cells, dx, dy), plain, "case {case}");
            assert_eq!(
                bound_sum_portable(grid, &cells, dx, dy),
                plain,
                "case {case}"
            );
        }
    }

    #[test]
    fn cells_outside_the_grid_count_nothing() {
        let values = vec![1.0f32; 12];
        let grid = Grid {
            values: &values,
            width: 4,
            height: 3,
        };
        let cells: Cells = [(0, 0), (3, 2), (4, 0), (-1, 1), (0, 3), (2, -1)]
            .into_iter()
            .collect();
        assert_eq!(shifted_sum(grid, &cells, 0, 0), 2.0);
        assert_eq!(
            shifted_sum(grid, &cells, 1, 1),
            3.0,
            "(0, 0), (-1, 1) and (2, -1) land inside"
        );
        assert_eq!(shifted_sum(grid, &cells, -10, 0), 0.0);
    }
}
