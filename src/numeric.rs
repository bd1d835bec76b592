//! Rounding for the hot loops. On x86-64's baseline (no SSE4.1) `f64::floor` and `f64::round`
//! are calls into the runtime library; a truncating conversion is one instruction. Both helpers
//! give the standard functions' results exactly, within the range of the integer type.

/// `x.floor() as i32`, for |x| < 2³¹.
#[inline]
pub fn floor_i32(x: f64) -> i32 {
    let t = x as i32;
    if f64::from(t) > x { t - 1 } else { t }
}

/// `x.round() as i64` (halves away from zero), for |x| < 2⁵².
#[inline]
pub fn round_i64(x: f64) -> i64 {
    let t = x as i64;
    // Exact: x and its integer part share their leading bits.
    let fraction = x - t as f64;
    t + i64::from(fraction >= 0.5) - i64::from(fraction <= -0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn agree_with_the_standard_functions_on_halves_integers_and_random_values() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut values: Vec<f64> = (-40..=40).map(|k| f64::from(k) * 0.25).collect();
        values.extend([
            0.5 - f64::EPSILON / 4.0,
            -0.5 + f64::EPSILON / 4.0,
            -0.0,
            1e9 + 0.5,
        ]);
        values.extend((0..100_000).map(|_| rng.random_range(-5000.0..5000.0)));
        for x in values {
            assert_eq!(floor_i32(x), x.floor() as i32, "floor of {x}");
            assert_eq!(round_i64(x), x.round() as i64, "round of {x}");
        }
    }
}
