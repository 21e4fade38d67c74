//! Smooth upper bounds for the up-and-down waist motion (Section IV, Eq. 21; DESIGN
//! 1.4): the highest COG height the legs allow at every sample, made smooth enough to
//! plan with.
//!
//! Followed literally, the stretched-knee clamp `min over legs of the reach` has a
//! corner wherever the limiting leg changes (in double support, at lift-off and
//! touch-down). At a corner the waist's vertical acceleration is unbounded, so the
//! multi-body ZMP (Eq. 7, with `g + z''` in its denominator) spikes and the convergent
//! calculation cannot settle. [`opening`] replaces such a bound by the largest
//! function below it whose downward acceleration is bounded: a morphological opening
//! with a parabola, exact and O(n) by [`lower_parabolic_envelope`] (Felzenszwalb and
//! Huttenlocher's lower envelope of parabolas). A minimum of smooth reach curves has
//! only concave corners, which the opening rounds; its smooth dips it keeps.
//!
//! Units: m, s; "per sample^2" where a curvature is given on the sample grid.

/// Scratch space of [`lower_parabolic_envelope`].
#[derive(Clone, Debug, Default)]
pub struct EnvelopeScratch {
    vertex: Vec<usize>,
    bounds: Vec<f64>,
    keys: Vec<f64>,
}

/// `out[t] = min_s f[s] + a (t - s)^2` over all samples s, exactly, in O(n)
/// (Felzenszwalb and Huttenlocher's lower envelope of parabolas). `a > 0` per
/// sample^2. The scratch vectors are resized as needed.
pub fn lower_parabolic_envelope(
    f: &[f64],
    a: f64,
    out: &mut Vec<f64>,
    scratch: &mut EnvelopeScratch,
) {
    let n = f.len();
    out.clear();
    if n == 0 {
        return;
    }
    let EnvelopeScratch {
        vertex,
        bounds,
        keys,
    } = scratch;
    vertex.clear();
    vertex.resize(n, 0);
    bounds.clear();
    bounds.resize(n + 1, 0.0);
    // key[q] = f[q] + a q^2: the parabola of vertex q is key[q] - 2 a q t + a t^2, so
    // two parabolas cross at t = (key[q] - key[v]) / (2 a (q - v)).
    keys.clear();
    keys.extend(f.iter().enumerate().map(|(q, &fq)| fq + a * (q * q) as f64));
    let mut k = 0usize;
    vertex[0] = 0;
    bounds[0] = f64::NEG_INFINITY;
    bounds[1] = f64::INFINITY;
    for q in 1..n {
        let key_q = keys[q];
        // Pop the vertices whose parabola q's hides: those it crosses at or before
        // where they took over (`bounds[k]`), compared without the division (the
        // denominator 2 a (q - v) is positive).
        let mut den;
        loop {
            let v = vertex[k];
            den = 2.0 * a * (q - v) as f64;
            if k > 0 && key_q - keys[v] <= bounds[k] * den {
                k -= 1;
            } else {
                break;
            }
        }
        let s = (key_q - keys[vertex[k]]) / den;
        k += 1;
        vertex[k] = q;
        bounds[k] = s;
        bounds[k + 1] = f64::INFINITY;
    }
    k = 0;
    for q in 0..n {
        while bounds[k + 1] < q as f64 {
            k += 1;
        }
        let v = vertex[k];
        let d = q as f64 - v as f64;
        out.push(f[v] + a * d * d);
    }
}

/// Scratch space of [`opening`].
#[derive(Clone, Debug, Default)]
pub struct HeightScratch {
    a: Vec<f64>,
    b: Vec<f64>,
    envelope: EnvelopeScratch,
}

/// Samples per input sample at which [`opening`] works: the parabolas' vertices lie on
/// samples, which leaves a ripple of up to `2a / 8` per (fine) sample^2 on slopes;
/// working at a quarter of the sample period cuts it 16-fold (to 0.4 um at 2 m/s^2 and
/// 5 ms), so that the knee, whose angle near straight goes as the square root of the
/// height below reach, does not turn the ripple into accelerations.
pub const OPENING_UPSAMPLING: usize = 4;

/// The morphological opening of `x` by the parabola `-a s^2` (per sample^2), in
/// place: the largest function below `x` that is an upper envelope of such
/// parabolas, so its curvature is at least `-2a` wherever `x` had less. Where `x`
/// already curves less it is unchanged up to the ripple of [`OPENING_UPSAMPLING`].
/// Computed on `x` linearly interpolated at [`OPENING_UPSAMPLING`] points a sample.
pub fn opening(x: &mut [f64], a: f64, scratch: &mut HeightScratch) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let up = OPENING_UPSAMPLING;
    let fine_a = a / (up * up) as f64;
    scratch.b.clear();
    for t in 0..n - 1 {
        for k in 0..up {
            let u = k as f64 / up as f64;
            scratch.b.push(x[t] + u * (x[t + 1] - x[t]));
        }
    }
    scratch.b.push(x[n - 1]);
    // erosion: min_s x[s] + a (t-s)^2
    lower_parabolic_envelope(&scratch.b, fine_a, &mut scratch.a, &mut scratch.envelope);
    // dilation of the erosion: max_s e[s] - a (t-s)^2 = -min_s (-e[s] + a (t-s)^2)
    scratch.b.clear();
    scratch.b.extend(scratch.a.iter().map(|v| -v));
    lower_parabolic_envelope(&scratch.b, fine_a, &mut scratch.a, &mut scratch.envelope);
    for (t, v) in x.iter_mut().enumerate() {
        *v = v.min(-scratch.a[t * up]);
    }
}

/// The morphological closing of `x` with the parabola of curvature `a` per sample^2,
/// `-opening(-x)`: the smallest function above `x` whose upward acceleration is
/// bounded. It fills dips narrower than the parabola and keeps wide ones.
pub fn closing(x: &mut [f64], a: f64, scratch: &mut HeightScratch) {
    for v in x.iter_mut() {
        *v = -*v;
    }
    opening(x, a, scratch);
    for v in x.iter_mut() {
        *v = -*v;
    }
}

/// A smooth function never above `x`: the running minimum over +-3h samples, then
/// three running means over +-h samples (a cubic B-spline kernel, so the result is C2
/// in the continuous limit). Each mean at t averages minima over windows that all
/// contain t, so the result is <= x everywhere. Ends use the shrunk windows.
pub fn smooth_lower_envelope(x: &[f64], h: usize, out: &mut Vec<f64>, scratch: &mut Vec<f64>) {
    let n = x.len();
    out.clear();
    scratch.clear();
    if n == 0 {
        return;
    }
    let w = 3 * h;
    for t in 0..n {
        let lo = t.saturating_sub(w);
        let hi = (t + w).min(n - 1);
        out.push(x[lo..=hi].iter().cloned().fold(f64::INFINITY, f64::min));
    }
    for _ in 0..3 {
        scratch.clear();
        scratch.extend_from_slice(out);
        for (t, o) in out.iter_mut().enumerate() {
            let lo = t.saturating_sub(h);
            let hi = (t + h).min(n - 1);
            *o = scratch[lo..=hi].iter().sum::<f64>() / (hi - lo + 1) as f64;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn brute_envelope(f: &[f64], a: f64) -> Vec<f64> {
        (0..f.len())
            .map(|t| {
                (0..f.len())
                    .map(|s| f[s] + a * (t as f64 - s as f64).powi(2))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn parabolic_envelope_matches_brute_force() {
        let f: Vec<f64> = (0..200)
            .map(|i| ((i * 7919) % 101) as f64 * 1e-3 + (i as f64 * 0.05).sin())
            .collect();
        let (mut out, mut scratch) = (vec![], EnvelopeScratch::default());
        for a in [1e-4, 0.01, 1.0, 50.0] {
            lower_parabolic_envelope(&f, a, &mut out, &mut scratch);
            let brute = brute_envelope(&f, a);
            for t in 0..f.len() {
                assert_relative_eq!(out[t], brute[t], epsilon = 1e-12);
            }
        }
        lower_parabolic_envelope(&[3.0], 1.0, &mut out, &mut scratch);
        assert_eq!(out, vec![3.0]);
    }

    /// The opening stays below its input, rounds a concave corner to the curvature
    /// bound and leaves a function that already meets it alone.
    #[test]
    fn opening_rounds_concave_corners_only() {
        let dt = 0.005;
        let a = 2.0 * dt * dt / 2.0; // 2 m/s^2
        // a roof: slopes +-0.05 m/s meeting at t = 1 s
        let roof: Vec<f64> = (0..400)
            .map(|i| 0.26 - 0.05 * (i as f64 * dt - 1.0).abs())
            .collect();
        let mut x = roof.clone();
        let mut s = HeightScratch::default();
        opening(&mut x, a, &mut s);
        assert!(x.iter().zip(&roof).all(|(o, r)| o <= r));
        for t in 1..x.len() - 1 {
            let acc = (x[t + 1] - 2.0 * x[t] + x[t - 1]) / (dt * dt);
            assert!(acc >= -2.0 * (1.0 + 1e-6), "t = {t}: {acc}");
        }
        // the rounding depth at the ridge is slope^2 / (2 A) = 0.625 mm
        assert_relative_eq!(roof[200] - x[200], 0.05f64.powi(2) / 4.0, epsilon = 2e-5);
        // far from the ridge nothing changes
        assert_eq!(x[50], roof[50]);
        // a gentle parabola (0.5 m/s^2 < 2 m/s^2) is already open
        let gentle: Vec<f64> = (0..400)
            .map(|i| 0.26 - 0.25 * (i as f64 * dt - 1.0).powi(2))
            .collect();
        let mut y = gentle.clone();
        opening(&mut y, a, &mut s);
        // (exact up to A (dt / 4)^2 / 8: the parabolas' vertices lie on fine samples)
        for t in 0..y.len() {
            assert_relative_eq!(y[t], gentle[t], epsilon = 1.01 * 2.0 * dt * dt / 128.0);
        }
    }

    /// The envelope never exceeds its input, keeps a constant, and has bounded second
    /// differences even where the input has a kink and a step.
    #[test]
    fn lower_envelope_stays_below_and_is_smooth() {
        let x: Vec<f64> = (0..300)
            .map(|i| {
                let t = i as f64;
                let v = 0.27 - 1e-5 * (t - 150.0).abs();
                if (100..120).contains(&i) { v - 2e-3 } else { v }
            })
            .collect();
        let (mut e, mut s) = (vec![], vec![]);
        smooth_lower_envelope(&x, 10, &mut e, &mut s);
        assert!(e.iter().zip(&x).all(|(a, b)| a <= b));
        let max_dd = (1..299)
            .map(|t| (e[t + 1] - 2.0 * e[t] + e[t - 1]).abs())
            .fold(0.0, f64::max);
        // a 2 mm step spread by a 3-box kernel of half-width 10 has second
        // differences of about step / 21^2 (the raw input's is the step itself); the
        // shrunk end windows and the kink add a little
        assert!(max_dd <= 1.5 * 2e-3 / 441.0, "{max_dd}");
        smooth_lower_envelope(&[0.25; 40], 10, &mut e, &mut s);
        assert!(e.iter().all(|&v| (v - 0.25).abs() < 1e-15));
    }
}
