//! The Hough spectrum of a map's walls and the rotations it suggests (S. Carpin, "Fast and accurate
//! map merging for multi-robot systems", Autonomous Robots 25(3), 2008). The spectrum
//! S(θ) = Σ_ρ H(θ, ρ)² of the Hough transform H measures how much wall runs at each direction; it
//! does not move when the map is translated, and a rotation by φ shifts it circularly by φ. The
//! peaks of the circular cross-correlation of two maps' spectra are therefore the rotations
//! (modulo π) worth a translation search.

use crate::numeric::round_i64;
use nalgebra::Point2;

/// The Hough spectrum of `points` over `bins` directions in [0, π), with ρ bins of `rho_step` m,
/// normalised to a maximum of 1 (all zeros for no points).
pub fn spectrum(points: &[Point2<f64>], bins: usize, rho_step: f64) -> Vec<f64> {
    let mut out = vec![0.0; bins];
    if points.is_empty() {
        return out;
    }
    let reach = points
        .iter()
        .map(|p| p.coords.norm())
        .fold(0.0f64, f64::max);
    let offset = (reach / rho_step).ceil() as i64 + 1;
    let mut histogram = vec![0u32; 2 * offset as usize + 1];
    for (k, value) in out.iter_mut().enumerate() {
        let (s, c) = (std::f64::consts::PI * k as f64 / bins as f64).sin_cos();
        histogram.fill(0);
        for p in points {
            let rho = round_i64((p.x * c + p.y * s) / rho_step) + offset;
            histogram[rho as usize] += 1;
        }
        *value = histogram.iter().map(|&h| (h as f64) * (h as f64)).sum();
    }
    let max = out.iter().copied().fold(0.0, f64::max);
    if max > 0.0 {
        out.iter_mut().for_each(|v| *v /= max);
    }
    out
}

/// Rotations φ ∈ [0, π) that map the directions of spectrum `b` onto those of `a` (a point p of b's
/// frame goes to R(φ)·p), the `n` strongest local maxima of the circular cross-correlation at
/// least `separation` bins from a stronger one, best first, as (φ, strength relative to the best).
pub fn rotation_candidates(a: &[f64], b: &[f64], n: usize, separation: usize) -> Vec<(f64, f64)> {
    let bins = a.len();
    assert_eq!(bins, b.len(), "spectra of equal length");
    // Centred spectra: a flat spectrum (curved walls) then correlates to nothing rather than to
    // everything equally.
    let centre = |s: &[f64]| -> Vec<f64> {
        let mean = s.iter().sum::<f64>() / s.len().max(1) as f64;
        s.iter().map(|v| v - mean).collect()
    };
    let (a, b) = (centre(a), centre(b));
    let cc: Vec<f64> = (0..bins)
        .map(|k| (0..bins).map(|t| a[(t + k) % bins] * b[t]).sum())
        .collect();
    let mut peaks: Vec<(usize, f64)> = (0..bins)
        .filter(|&k| {
            let (prev, next) = (cc[(k + bins - 1) % bins], cc[(k + 1) % bins]);
            cc[k] >= prev && cc[k] > next
        })
        .map(|k| (k, cc[k]))
        .collect();
    peaks.sort_by(|x, y| y.1.total_cmp(&x.1));
    let best = peaks.first().map_or(1.0, |p| p.1.abs().max(1e-12));
    // A broad peak has shoulders that are local maxima too: they would take the places of
    // distinct rotations.
    let mut kept: Vec<(usize, f64)> = Vec::new();
    for (k, v) in peaks {
        if kept.len() == n {
            break;
        }
        let apart = |j: usize| {
            let d = k.abs_diff(j);
            d.min(bins - d) >= separation
        };
        if kept.iter().all(|&(j, _)| apart(j)) {
            kept.push((k, v));
        }
    }
    kept.into_iter()
        .map(|(k, v)| (std::f64::consts::PI * k as f64 / bins as f64, v / best))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{angle_distance, pose};
    use rand::{RngExt, SeedableRng};

    /// Walls of an L-shaped room with a slanted wall, as points.
    fn room(rng: &mut impl rand::Rng) -> Vec<Point2<f64>> {
        let mut pts = Vec::new();
        let mut wall = |x0: f64, y0: f64, x1: f64, y1: f64| {
            let n = ((x1 - x0).hypot(y1 - y0) / 0.05) as usize;
            for i in 0..n {
                let t = i as f64 / n as f64;
                pts.push(Point2::new(x0 + t * (x1 - x0), y0 + t * (y1 - y0)));
            }
        };
        wall(0.0, 0.0, 6.0, 0.0);
        wall(6.0, 0.0, 6.0, 3.0);
        wall(6.0, 3.0, 3.0, 3.0);
        wall(3.0, 3.0, 3.0, 5.0);
        wall(3.0, 5.0, 0.0, 5.0);
        wall(0.0, 5.0, 0.0, 0.0);
        wall(1.0, 1.0, 2.5, 2.2);
        pts.iter()
            .map(|p| Point2::new(p.x + rng.random_range(-0.01..0.01), p.y))
            .collect()
    }

    #[test]
    fn the_true_rotation_is_among_the_first_candidates() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        for _ in 0..20 {
            let a = room(&mut rng);
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            // b sees the room rotated by −φ (so that R(φ) brings b onto a), and shifted.
            let to_b = pose(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                phi,
            )
            .inverse();
            let b: Vec<Point2<f64>> = a.iter().map(|p| to_b * p).collect();
            let (sa, sb) = (spectrum(&a, 180, 0.05), spectrum(&b, 180, 0.05));
            let c = rotation_candidates(&sa, &sb, 3, 5);
            let modulo_pi = |x: f64| angle_distance(2.0 * x, 2.0 * phi) / 2.0;
            assert!(
                modulo_pi(c[0].0) < 1.5f64.to_radians(),
                "φ = {phi}, candidates {c:?}"
            );
        }
    }

    #[test]
    fn a_peak_with_a_notch_is_one_candidate_and_the_next_distinct_peak_follows() {
        // Against a single direction, the correlation is the other spectrum itself: a broad peak
        // at 30° with a notch at 31° (two local maxima), and a weaker one at 100°.
        let mut a = vec![0.0; 180];
        for (k, v) in a.iter_mut().enumerate() {
            let bump = |c: f64, w: f64| (-0.5 * ((k as f64 - c) / w).powi(2)).exp();
            *v = bump(31.0, 3.0) + 0.5 * bump(100.0, 3.0);
        }
        a[31] -= 0.1;
        let mut b = vec![0.0; 180];
        b[0] = 1.0;
        let degrees = |c: Vec<(f64, f64)>| -> Vec<usize> {
            c.iter()
                .map(|(phi, _)| phi.to_degrees().round() as usize)
                .collect()
        };
        assert_eq!(degrees(rotation_candidates(&a, &b, 2, 1)), vec![30, 32]);
        assert_eq!(degrees(rotation_candidates(&a, &b, 2, 5)), vec![30, 100]);
    }

    #[test]
    fn spectrum_ignores_translation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let a = room(&mut rng);
        let shifted: Vec<Point2<f64>> = a
            .iter()
            .map(|p| Point2::new(p.x + 2.0, p.y - 7.0))
            .collect();
        let (sa, sb) = (spectrum(&a, 90, 0.1), spectrum(&shifted, 90, 0.1));
        let diff = sa
            .iter()
            .zip(&sb)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(diff < 0.15, "{diff}");
    }
}
