//! Exact Euclidean distance transform (Felzenszwalb & Huttenlocher, "Distance Transforms of
//! Sampled Functions", 2012): two passes of the 1-D lower-envelope-of-parabolas algorithm, O(n).

/// Squared distance, in cells between centres, from every cell to the nearest cell for which
/// `is_feature` is true. With no feature at all, every value is `f32::INFINITY`.
pub fn squared_distance_transform(width: usize, height: usize, is_feature: &[bool]) -> Vec<f32> {
    assert_eq!(is_feature.len(), width * height);
    let mut d: Vec<f32> = is_feature
        .iter()
        .map(|&f| if f { 0.0 } else { f32::INFINITY })
        .collect();
    let n = width.max(height);
    let mut scratch = Scratch::new(n);
    let mut line = vec![0f32; n];
    for col in 0..width {
        for row in 0..height {
            line[row] = d[row * width + col];
        }
        scratch.transform(&line[..height]);
        for row in 0..height {
            d[row * width + col] = scratch.out[row];
        }
    }
    for row in 0..height {
        scratch.transform(&d[row * width..(row + 1) * width]);
        d[row * width..(row + 1) * width].copy_from_slice(&scratch.out[..width]);
    }
    d
}

/// Whether each cell lies within `max_sq` (squared distance in cells between centres) of a cell
/// for which `is_feature` is true: `squared_distance_transform(..)[i] <= max_sq`, without the
/// transform. A disc is marked around each feature, which for the radius of a tolerance (a cell
/// or two) costs a fraction of the two full passes.
pub fn within_squared_distance(
    width: usize,
    height: usize,
    is_feature: &[bool],
    max_sq: f32,
) -> Vec<bool> {
    assert_eq!(is_feature.len(), width * height);
    let mut near = vec![false; width * height];
    if max_sq.is_nan() || max_sq < 0.0 {
        return near;
    }
    let reach = (max_sq.sqrt().floor() as i64).min(width.max(height) as i64);
    let disc: Vec<(i64, i64)> = (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f32) <= max_sq)
        .collect();
    let (w, h) = (width as i64, height as i64);
    for (i, _) in is_feature.iter().enumerate().filter(|(_, f)| **f) {
        let (c, r) = ((i % width) as i64, (i / width) as i64);
        for &(dx, dy) in &disc {
            let (x, y) = (c + dx, r + dy);
            if x >= 0 && y >= 0 && x < w && y < h {
                near[(y * w + x) as usize] = true;
            }
        }
    }
    near
}

struct Scratch {
    v: Vec<usize>,
    z: Vec<f32>,
    out: Vec<f32>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            v: vec![0; n],
            z: vec![0.0; n + 1],
            out: vec![0.0; n],
        }
    }

    /// 1-D squared distance transform of the sampled function `f` into `self.out`.
    fn transform(&mut self, f: &[f32]) {
        let n = f.len();
        let Some(first) = f.iter().position(|x| x.is_finite()) else {
            self.out[..n].fill(f32::INFINITY);
            return;
        };
        let (v, z) = (&mut self.v, &mut self.z);
        let mut k = 0usize;
        v[0] = first;
        z[0] = f32::NEG_INFINITY;
        z[1] = f32::INFINITY;
        for q in first + 1..n {
            if !f[q].is_finite() {
                continue;
            }
            let qf = q as f32;
            let mut s;
            loop {
                let p = v[k] as f32;
                s = ((f[q] + qf * qf) - (f[v[k]] + p * p)) / (2.0 * (qf - p));
                // z[0] is −∞, so this stops at k = 0 at the latest.
                if s > z[k] {
                    break;
                }
                k -= 1;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f32::INFINITY;
        }
        let mut k = 0usize;
        for q in 0..n {
            let qf = q as f32;
            while z[k + 1] < qf {
                k += 1;
            }
            let p = v[k] as f32;
            self.out[q] = (qf - p) * (qf - p) + f[v[k]];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn brute_force(w: usize, h: usize, feat: &[bool]) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                (0..w * h)
                    .filter(|&j| feat[j])
                    .map(|j| {
                        let (fx, fy) = ((j % w) as f32, (j / w) as f32);
                        (x - fx).powi(2) + (y - fy).powi(2)
                    })
                    .fold(f32::INFINITY, f32::min)
            })
            .collect()
    }

    /// A grid of sides under `max_side` whose features have the density `case` picks (none to
    /// half the cells).
    fn random_features(
        rng: &mut rand_chacha::ChaCha8Rng,
        case: usize,
        max_side: usize,
    ) -> (usize, usize, Vec<bool>) {
        let (w, h) = (rng.random_range(1..max_side), rng.random_range(1..max_side));
        let density = [0.0, 0.02, 0.1, 0.5][case % 4];
        let feat = (0..w * h).map(|_| rng.random::<f64>() < density).collect();
        (w, h, feat)
    }

    #[test]
    fn within_a_distance_is_the_transform_thresholded() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for case in 0..40 {
            let (w, h, feat) = random_features(&mut rng, case, 40);
            let d = squared_distance_transform(w, h, &feat);
            for max_sq in [0.0, 1.0, 2.0, 2.5, 4.0, 8.0, 30.0] {
                let expected: Vec<bool> = d.iter().map(|&x| x <= max_sq).collect();
                assert_eq!(
                    within_squared_distance(w, h, &feat, max_sq),
                    expected,
                    "case {case}, {max_sq}"
                );
            }
        }
    }

    #[test]
    fn matches_brute_force_on_random_grids() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for case in 0..40 {
            let (w, h, feat) = random_features(&mut rng, case, 25);
            assert_eq!(
                squared_distance_transform(w, h, &feat),
                brute_force(w, h, &feat),
                "case {case}"
            );
        }
    }
}
