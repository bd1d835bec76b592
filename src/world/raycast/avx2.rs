//! [`RayCaster::cast_many`] on AVX2: sixteen walks in flight as four groups of four f64 lanes.
//!
//! The scalar walker's steps are chains of dependent loads broken by a data-dependent branch
//! (jump or boundary step) that mispredicts about every fourth step, and a mispredict throws
//! away the other walks' work in flight. Here both moves are computed and blended, so nothing
//! waits on a branch; the groups step in turn, so that one group's loads are in flight while the
//! next group computes. Stopped lanes are refilled every few steps, not at each: a refill is a
//! branch of its own, and a stopped lane idles harmlessly on the spot meanwhile. The four codes
//! of a group are read by four scalar loads: on the Zen 4 this was measured on, a gather was
//! slower (55 against 47 ns per beam on the cave's scans).
//!
//! The arithmetic is the scalar walker's, operation for operation (no fused multiply-add, the same
//! order of additions), so both give bit-identical distances and the simulation does not depend
//! on the processor it runs on.

use super::{JUMP_UNIT, RayCaster, WALK, WALL, Walk, WalkSource};
use std::arch::x86_64::*;

/// Lanes per group (f64 in a 256-bit register).
const WIDTH: usize = 4;
/// Groups in flight, for the processor to overlap their loads' latency.
const GROUPS: usize = 4;
const LANES: usize = GROUPS * WIDTH;
/// Steps between two refills of stopped lanes (a stopped lane stays where it stopped).
const STEPS_PER_ROUND: usize = 4;

/// Four walks, one register per quantity, positions and cells in cell units of the padded
/// raster. Cell indices are held as f64 (exact below 2^53), converted to integers only to read
/// the codes.
#[derive(Clone, Copy)]
struct Group {
    px: __m256d,
    py: __m256d,
    dx: __m256d,
    dy: __m256d,
    inv_dx: __m256d,
    inv_dy: __m256d,
    off_x: __m256d,
    off_y: __m256d,
    t: __m256d,
    t_max: __m256d,
    cx: __m256d,
    cy: __m256d,
    step_x: __m256d,
    step_y: __m256d,
}

impl Group {
    /// Four idle lanes: each stands on the exit cell in the padded raster's corner, so every
    /// step stops it where it is (and its stop is ignored).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn parked() -> Self {
        let zero = _mm256_setzero_pd();
        Self {
            px: zero,
            py: zero,
            dx: zero,
            dy: zero,
            inv_dx: zero,
            inv_dy: zero,
            off_x: zero,
            off_y: zero,
            t: zero,
            t_max: zero,
            cx: zero,
            cy: zero,
            step_x: zero,
            step_y: zero,
        }
    }

    /// Puts walk `w` in lane `lane`, in registers (a scalar store read back by a vector load
    /// would stall the next step).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load(&mut self, lane: usize, w: &Walk) {
        let m = lane_mask(lane);
        let put = |v: __m256d, x: f64| _mm256_blendv_pd(v, _mm256_set1_pd(x), m);
        self.px = put(self.px, w.px);
        self.py = put(self.py, w.py);
        self.dx = put(self.dx, w.dx);
        self.dy = put(self.dy, w.dy);
        self.inv_dx = put(self.inv_dx, w.inv_dx);
        self.inv_dy = put(self.inv_dy, w.inv_dy);
        self.off_x = put(self.off_x, w.off_x);
        self.off_y = put(self.off_y, w.off_y);
        self.t = put(self.t, w.t);
        self.t_max = put(self.t_max, w.t_max);
        self.cx = put(self.cx, w.cx as f64);
        self.cy = put(self.cy, w.cy as f64);
        self.step_x = put(self.step_x, w.step_x as f64);
        self.step_y = put(self.step_y, w.step_y as f64);
    }

    /// Parks lane `lane` (see [`Group::parked`]).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn park(&mut self, lane: usize) {
        let m = lane_mask(lane);
        let zero = _mm256_setzero_pd();
        self.cx = _mm256_blendv_pd(self.cx, zero, m);
        self.cy = _mm256_blendv_pd(self.cy, zero, m);
    }

    /// The distance walked by lane `lane`, in cells.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn t_of(&self, lane: usize) -> f64 {
        let mut t = [0.0; WIDTH];
        // SAFETY: `t` holds four f64.
        unsafe { _mm256_storeu_pd(t.as_mut_ptr(), self.t) };
        t[lane]
    }
}

/// All ones in lane `lane` of four, zeros elsewhere.
#[inline]
#[target_feature(enable = "avx2")]
fn lane_mask(lane: usize) -> __m256d {
    let i = lane as i64;
    _mm256_castsi256_pd(_mm256_cmpeq_epi64(
        _mm256_set1_epi64x(i),
        _mm256_set_epi64x(3, 2, 1, 0),
    ))
}

/// True when this processor can run [`cast_many`].
pub(super) fn available() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// The same answers as [`RayCaster::cast`] for every ray, into `out`.
///
/// # Safety
/// The processor must support AVX2 ([`available`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn cast_many<S: WalkSource + ?Sized>(
    caster: &RayCaster,
    rays: &S,
    out: &mut [Option<f64>],
) {
    // The groups are only ever indexed by constants (see `in_group`): indexed by a variable,
    // they would live in memory, and a lane written there would be read back by the next step's
    // vector load before the write had landed.
    let mut groups = [Group::parked(); GROUPS];
    let mut owner = [usize::MAX; LANES];
    let mut next = 0;
    let mut busy = 0u32;
    for (k, o) in owner.iter_mut().enumerate() {
        if let Some((w, i)) = caster.next_walk(rays, out, &mut next) {
            in_group(&mut groups, k, |g, lane| g.load(lane, &w));
            *o = i;
            busy |= 1 << k;
        }
    }
    let stride = _mm_set1_epi32(caster.stride as i32);
    while busy != 0 {
        let mut stopped = 0u32;
        let mut hit = 0u32;
        for _ in 0..STEPS_PER_ROUND {
            for (g, group) in groups.iter_mut().enumerate() {
                let (s, h) = step(caster, group, stride);
                stopped |= s << (g * WIDTH);
                hit |= h << (g * WIDTH);
            }
        }
        let mut done = stopped & busy;
        while done != 0 {
            let k = done.trailing_zeros() as usize;
            done &= done - 1;
            let walked = in_group(&mut groups, k, |g, lane| g.t_of(lane));
            out[owner[k]] = (hit & (1 << k) != 0).then_some(walked * caster.resolution);
            match caster.next_walk(rays, out, &mut next) {
                Some((w, i)) => {
                    in_group(&mut groups, k, |g, lane| g.load(lane, &w));
                    owner[k] = i;
                }
                None => {
                    in_group(&mut groups, k, |g, lane| g.park(lane));
                    busy &= !(1 << k);
                }
            }
        }
    }
}

/// `f(group, lane)` for lane `k` of all, with the group picked by a constant index.
#[inline(always)]
fn in_group<R>(
    groups: &mut [Group; GROUPS],
    k: usize,
    f: impl FnOnce(&mut Group, usize) -> R,
) -> R {
    let lane = k % WIDTH;
    match k / WIDTH {
        0 => f(&mut groups[0], lane),
        1 => f(&mut groups[1], lane),
        2 => f(&mut groups[2], lane),
        _ => f(&mut groups[3], lane),
    }
}

/// One step of a group's four walks. Returns the lanes that stopped (a wall, the exit ring, or
/// the range reached; their state is left as it was) and, of those, the ones on a wall.
#[inline]
#[target_feature(enable = "avx2")]
fn step(caster: &RayCaster, w: &mut Group, stride: __m128i) -> (u32, u32) {
    let (cx, cy, t) = (w.cx, w.cy, w.t);
    let index = _mm_add_epi32(
        _mm_mullo_epi32(_mm256_cvttpd_epi32(cy), stride),
        _mm256_cvttpd_epi32(cx),
    );
    // Every lane's cell lies in the padded raster: a walk never leaves it, and a parked lane
    // stands on its corner. The reads are bounds-checked all the same; the check never fails and
    // costs a predicted branch.
    let codes = &caster.codes;
    let at = |i: i32| i32::from(codes[i as usize]);
    let code = _mm256_cvtepi32_pd(_mm_set_epi32(
        at(_mm_extract_epi32::<3>(index)),
        at(_mm_extract_epi32::<2>(index)),
        at(_mm_extract_epi32::<1>(index)),
        at(_mm_extract_epi32::<0>(index)),
    ));
    let walk_code = _mm256_set1_pd(f64::from(WALK));
    let zero = _mm256_setzero_pd();
    // The scalar walker's table, (code − WALK)·JUMP_UNIT above WALK and 0 below, exactly.
    let jump = _mm256_mul_pd(
        _mm256_max_pd(_mm256_sub_pd(code, walk_code), zero),
        _mm256_set1_pd(JUMP_UNIT),
    );
    let jumping = _mm256_cmp_pd::<_CMP_GT_OQ>(jump, zero);
    let tx = _mm256_mul_pd(_mm256_sub_pd(_mm256_add_pd(cx, w.off_x), w.px), w.inv_dx);
    let ty = _mm256_mul_pd(_mm256_sub_pd(_mm256_add_pd(cy, w.off_y), w.py), w.inv_dy);
    let x_first = _mm256_cmp_pd::<_CMP_LT_OQ>(tx, ty);
    let t_walk = _mm256_max_pd(t, _mm256_blendv_pd(ty, tx, x_first));
    let t_new = _mm256_blendv_pd(t_walk, _mm256_add_pd(t, jump), jumping);
    let stop = _mm256_or_pd(
        _mm256_cmp_pd::<_CMP_LT_OQ>(code, walk_code),
        _mm256_cmp_pd::<_CMP_GT_OQ>(t_new, w.t_max),
    );
    const TRUNCATE: i32 = _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC;
    let jx = _mm256_round_pd::<TRUNCATE>(_mm256_add_pd(w.px, _mm256_mul_pd(t_new, w.dx)));
    let jy = _mm256_round_pd::<TRUNCATE>(_mm256_add_pd(w.py, _mm256_mul_pd(t_new, w.dy)));
    let wx = _mm256_add_pd(cx, _mm256_and_pd(x_first, w.step_x));
    let wy = _mm256_add_pd(cy, _mm256_andnot_pd(x_first, w.step_y));
    let nx = _mm256_blendv_pd(wx, jx, jumping);
    let ny = _mm256_blendv_pd(wy, jy, jumping);
    w.cx = _mm256_blendv_pd(nx, cx, stop);
    w.cy = _mm256_blendv_pd(ny, cy, stop);
    w.t = _mm256_blendv_pd(t_new, t, stop);
    let on_wall = _mm256_cmp_pd::<_CMP_EQ_OQ>(code, _mm256_set1_pd(f64::from(WALL)));
    let stopped = _mm256_movemask_pd(stop) as u32;
    let hit = _mm256_movemask_pd(on_wall) as u32;
    (stopped, hit & stopped)
}
