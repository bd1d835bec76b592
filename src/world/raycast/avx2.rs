//! [`RayCaster::cast_many`] on AVX2: walks in flight as groups of eight f32 lanes.
//!
//! The scalar walker's steps are chains of dependent loads broken by a data-dependent branch
//! (jump or boundary step) that mispredicts about every fourth step, and a mispredict throws
//! away the other walks' work in flight. Here both moves are computed and blended, so nothing
//! waits on a branch; the groups step in turn, so that one group's gather is in flight while the
//! next group computes.
//!
//! Refilling is branch-free too. The walks wait in a queue laid out by field; every few steps
//! each group writes out the lanes that stopped and takes the next walks from the queue into
//! them, one contiguous load and one lane permutation per field. A stopped lane idles on the
//! spot until then (its state no longer changes, so it still reads as stopped at the round's
//! end). Handing walks to lanes one at a time, with a branch per lane, took 40 % of the walker's
//! time.
//!
//! The arithmetic is the scalar walker's, operation for operation (no fused multiply-add, the same
//! order of additions), so both give bit-identical distances and the simulation does not depend
//! on the processor it runs on.

use super::{JUMP_UNIT, RayCaster, WALK, WALL, WalkSource};
use std::arch::x86_64::*;

/// Lanes per group (f32 in a 256-bit register).
const WIDTH: usize = 8;
/// Groups in flight, for the processor to overlap their gathers' latency (three variables in
/// [`cast_many`]).
const GROUPS: usize = 3;
/// Steps between two refills of stopped lanes.
const STEPS_PER_ROUND: usize = 4;

/// The queue's fields, one array each.
const PX: usize = 0;
const PY: usize = 1;
const DX: usize = 2;
const DY: usize = 3;
const INV_DX: usize = 4;
const INV_DY: usize = 5;
const T: usize = 6;
const T_MAX: usize = 7;
const CX: usize = 8;
const CY: usize = 9;
const FIELDS: usize = 10;

/// For each set of stopped lanes (a bit mask), each lane's rank among them: the lane with rank
/// r takes the r-th next walk of the queue.
const RANKS: [[u8; WIDTH]; 1 << WIDTH] = {
    let mut ranks = [[0; WIDTH]; 1 << WIDTH];
    let mut mask = 0;
    while mask < 1 << WIDTH {
        let mut lane = 0;
        while lane < WIDTH {
            ranks[mask][lane] = (mask & ((1 << lane) - 1)).count_ones() as u8;
            lane += 1;
        }
        mask += 1;
    }
    ranks
};

/// The walks that enter the raster, in order, by field, each field followed by `WIDTH` parked
/// walks (all zero: on the exit cell in the padded raster's corner, where every step stops), so
/// that eight consecutive entries can be read from any position up to `len`.
struct Queue {
    len: usize,
    /// Entries per field (the rays' count and the parked walks).
    stride: usize,
    fields: Vec<f32>,
    /// The ray each walk answers.
    owner: Vec<usize>,
}

impl Queue {
    /// The walks of `rays`; the rays that never enter the raster within range are answered in
    /// `out` on the way.
    fn new<S: WalkSource + ?Sized>(caster: &RayCaster, rays: &S, out: &mut [Option<f64>]) -> Self {
        let n = rays.count();
        let stride = n + WIDTH;
        let mut fields = vec![0.0; FIELDS * stride];
        let mut owner = Vec::with_capacity(n);
        for (i, answer) in out.iter_mut().enumerate().take(n) {
            let Some(w) = rays.walk(caster, i) else {
                *answer = None;
                continue;
            };
            let j = owner.len();
            for (field, value) in [
                (PX, w.px),
                (PY, w.py),
                (DX, w.dx),
                (DY, w.dy),
                (INV_DX, w.inv_dx),
                (INV_DY, w.inv_dy),
                (T, w.t),
                (T_MAX, w.t_max),
                (CX, w.cx as f32),
                (CY, w.cy as f32),
            ] {
                fields[field * stride + j] = value;
            }
            owner.push(i);
        }
        Self {
            len: owner.len(),
            stride,
            fields,
            owner,
        }
    }

    /// Eight consecutive entries of `field` from `start` (at most `len`).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn eight(&self, field: usize, start: usize) -> __m256 {
        let first = field * self.stride + start;
        let values = &self.fields[first..first + WIDTH];
        // SAFETY: `values` holds eight f32.
        unsafe { _mm256_loadu_ps(values.as_ptr()) }
    }
}

/// Eight walks, one register per quantity, positions and cells in cell units of the padded
/// raster, and each lane's place in the queue (`len` for a parked lane). Cell indices are held as
/// f32 (exact below 2^24), converted to integers only to read the codes.
#[derive(Clone, Copy)]
struct Group {
    px: __m256,
    py: __m256,
    dx: __m256,
    dy: __m256,
    inv_dx: __m256,
    inv_dy: __m256,
    off_x: __m256,
    off_y: __m256,
    t: __m256,
    t_max: __m256,
    cx: __m256,
    cy: __m256,
    step_x: __m256,
    step_y: __m256,
    slot: __m256i,
}

impl Group {
    /// Eight parked lanes (see [`Queue`]).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn parked(len: usize) -> Self {
        let zero = _mm256_setzero_ps();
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
            slot: _mm256_set1_epi32(len as i32),
        }
    }

    /// Writes the distance (cells) of each lane in `stopped` that is on a wall to its slot of
    /// `walked`, NaN for the others; lanes not in `stopped` write NaN to the spare slot.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn emit(&self, walked: &mut [f32], stopped: __m256, on_wall: __m256) {
        let spare = (walked.len() - 1) as i32;
        let t = _mm256_blendv_ps(_mm256_set1_ps(f32::NAN), self.t, on_wall);
        let slot = _mm256_castps_si256(_mm256_blendv_ps(
            _mm256_castsi256_ps(_mm256_set1_epi32(spare)),
            _mm256_castsi256_ps(self.slot),
            stopped,
        ));
        let (mut ts, mut slots) = ([0.0f32; WIDTH], [0i32; WIDTH]);
        // SAFETY: each array holds eight 32-bit values.
        unsafe {
            _mm256_storeu_ps(ts.as_mut_ptr(), t);
            _mm256_storeu_si256(slots.as_mut_ptr().cast(), slot);
        }
        for (s, t) in slots.iter().zip(ts) {
            walked[*s as usize] = t;
        }
    }

    /// Gives the lanes in `stopped` the next walks of `queue` from `*next` on, in lane order
    /// (parked walks once the queue is empty), and moves `*next` past them.
    ///
    /// # Safety
    /// The processor must support AVX2. (Not a `target_feature` function: those cannot be
    /// inlined by force, and the compiler would leave this one out of the loop.)
    #[inline(always)]
    unsafe fn refill(&mut self, queue: &Queue, next: &mut usize, stopped: __m256) {
        // SAFETY: the processor has AVX2 (this function's contract).
        unsafe {
            let mask = _mm256_movemask_ps(stopped) as usize;
            // SAFETY: a row of RANKS holds eight bytes.
            let rank = _mm256_cvtepu8_epi32(_mm_loadl_epi64(RANKS[mask].as_ptr().cast()));
            let start = *next;
            let take = |v: __m256, field: usize| {
                _mm256_blendv_ps(
                    v,
                    _mm256_permutevar8x32_ps(queue.eight(field, start), rank),
                    stopped,
                )
            };
            self.px = take(self.px, PX);
            self.py = take(self.py, PY);
            self.dx = take(self.dx, DX);
            self.dy = take(self.dy, DY);
            self.inv_dx = take(self.inv_dx, INV_DX);
            self.inv_dy = take(self.inv_dy, INV_DY);
            self.t = take(self.t, T);
            self.t_max = take(self.t_max, T_MAX);
            self.cx = take(self.cx, CX);
            self.cy = take(self.cy, CY);
            // As `Walk::along`: the boundary ahead is at cell + 1 moving up (+0 counts as up), at
            // cell + 0 moving down.
            let zero = _mm256_setzero_ps();
            let one = _mm256_set1_ps(1.0);
            let up_x = _mm256_cmp_ps::<_CMP_GE_OQ>(self.dx, zero);
            let up_y = _mm256_cmp_ps::<_CMP_GE_OQ>(self.dy, zero);
            self.off_x = _mm256_and_ps(up_x, one);
            self.off_y = _mm256_and_ps(up_y, one);
            self.step_x = _mm256_blendv_ps(_mm256_set1_ps(-1.0), one, up_x);
            self.step_y = _mm256_blendv_ps(_mm256_set1_ps(-1.0), one, up_y);
            let len = _mm256_set1_epi32(queue.len as i32);
            let slot =
                _mm256_min_epi32(_mm256_add_epi32(_mm256_set1_epi32(start as i32), rank), len);
            self.slot = _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(self.slot),
                _mm256_castsi256_ps(slot),
                stopped,
            ));
            *next = (start + mask.count_ones() as usize).min(queue.len);
        }
    }

    /// True when some lane holds a walk (not parked).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn live(&self, len: usize) -> bool {
        let walking = _mm256_cmpgt_epi32(_mm256_set1_epi32(len as i32), self.slot);
        _mm256_movemask_epi8(walking) != 0
    }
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
    let queue = Queue::new(caster, rays, out);
    // Each walk's distance in cells, NaN for a miss; one spare slot for lanes with nothing to say.
    let mut walked = vec![f32::NAN; queue.len + 1];
    let all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    let zero = _mm256_setzero_ps();
    let stride = _mm256_set1_epi32(caster.stride as i32);
    let mut next = 0;
    // Three groups as three variables, not an array: through an array's memory, the compiler
    // turns each blend of a refill into a masked store, and the next step's loads wait for it.
    let [mut g0, mut g1, mut g2] = [Group::parked(queue.len); GROUPS];
    // Every lane starts parked: stopped, and off any wall.
    let [mut last0, mut last1, mut last2] = [(all, zero); GROUPS];
    macro_rules! each_group {
        (|$g:ident, $last:ident| $body:block) => {{
            let ($g, $last) = (&mut g0, &mut last0);
            $body
        }
        {
            let ($g, $last) = (&mut g1, &mut last1);
            $body
        }
        {
            let ($g, $last) = (&mut g2, &mut last2);
            $body
        }};
    }
    loop {
        let mut live = false;
        each_group!(|g, last| {
            let (stopped, on_wall) = *last;
            g.emit(&mut walked, stopped, on_wall);
            // SAFETY: the processor has AVX2 (this function's contract).
            unsafe { g.refill(&queue, &mut next, stopped) };
            live |= g.live(queue.len);
        });
        if !live {
            break;
        }
        for _ in 0..STEPS_PER_ROUND {
            each_group!(|g, last| {
                *last = step(caster, g, stride);
            });
        }
    }
    for (&ray, &cells) in queue.owner.iter().zip(&walked) {
        out[ray] = (!cells.is_nan()).then(|| f64::from(cells) * caster.resolution);
    }
}

/// One step of a group's eight walks. Returns the lanes that are stopped (a wall, the exit ring,
/// or the range reached; their state is left as it was, so they stay stopped) and those on a wall.
#[inline]
#[target_feature(enable = "avx2")]
fn step(caster: &RayCaster, w: &mut Group, stride: __m256i) -> (__m256, __m256) {
    let (cx, cy, t) = (w.cx, w.cy, w.t);
    let index = _mm256_add_epi32(
        _mm256_mullo_epi32(_mm256_cvttps_epi32(cy), stride),
        _mm256_cvttps_epi32(cx),
    );
    let code = read_codes(caster, index);
    let walk_code = _mm256_set1_epi32(i32::from(WALK));
    // The scalar walker's table, (code − WALK)·JUMP_UNIT above WALK and 0 below, exactly; the
    // code's tests on the integers as read.
    let jump = _mm256_mul_ps(
        _mm256_cvtepi32_ps(_mm256_max_epi32(
            _mm256_sub_epi32(code, walk_code),
            _mm256_setzero_si256(),
        )),
        _mm256_set1_ps(JUMP_UNIT),
    );
    let jumping = _mm256_castsi256_ps(_mm256_cmpgt_epi32(code, walk_code));
    let ended = _mm256_castsi256_ps(_mm256_cmpgt_epi32(walk_code, code));
    let on_wall = _mm256_castsi256_ps(_mm256_cmpeq_epi32(code, _mm256_set1_epi32(i32::from(WALL))));
    let tx = _mm256_mul_ps(_mm256_sub_ps(_mm256_add_ps(cx, w.off_x), w.px), w.inv_dx);
    let ty = _mm256_mul_ps(_mm256_sub_ps(_mm256_add_ps(cy, w.off_y), w.py), w.inv_dy);
    let x_first = _mm256_cmp_ps::<_CMP_LT_OQ>(tx, ty);
    let t_walk = _mm256_max_ps(t, _mm256_blendv_ps(ty, tx, x_first));
    let t_new = _mm256_blendv_ps(t_walk, _mm256_add_ps(t, jump), jumping);
    let stop = _mm256_or_ps(ended, _mm256_cmp_ps::<_CMP_GT_OQ>(t_new, w.t_max));
    const TRUNCATE: i32 = _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC;
    let jx = _mm256_round_ps::<TRUNCATE>(_mm256_add_ps(w.px, _mm256_mul_ps(t_new, w.dx)));
    let jy = _mm256_round_ps::<TRUNCATE>(_mm256_add_ps(w.py, _mm256_mul_ps(t_new, w.dy)));
    let wx = _mm256_add_ps(cx, _mm256_and_ps(x_first, w.step_x));
    let wy = _mm256_add_ps(cy, _mm256_andnot_ps(x_first, w.step_y));
    let nx = _mm256_blendv_ps(wx, jx, jumping);
    let ny = _mm256_blendv_ps(wy, jy, jumping);
    w.cx = _mm256_blendv_ps(nx, cx, stop);
    w.cy = _mm256_blendv_ps(ny, cy, stop);
    w.t = _mm256_blendv_ps(t_new, t, stop);
    (stop, on_wall)
}

/// The codes of the eight cells at `index` (padded raster), as i32.
#[inline]
#[target_feature(enable = "avx2")]
fn read_codes(caster: &RayCaster, index: __m256i) -> __m256i {
    // SAFETY: every lane's cell lies in the padded raster (a walk never leaves it, and a parked
    // lane stands on its corner), and the four bytes read from a cell's code on end at most
    // GATHER_SLACK bytes past the last cell's, which the codes hold.
    let words = unsafe { _mm256_i32gather_epi32::<1>(caster.codes.as_ptr().cast::<i32>(), index) };
    _mm256_and_si256(words, _mm256_set1_epi32(0xFF))
}
