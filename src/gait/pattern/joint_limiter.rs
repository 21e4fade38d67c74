//! The knee limiter of straight-leg planning (DESIGN 1.4): a joint series raised to
//! the nearest series we find that bounds both its acceleration (second differences)
//! and its jerk (third differences).
//!
//! Why one-sided (raise only). The knee bend b of a leg whose ankle is fixed is set by
//! the hip-ankle distance l, l = sqrt(L1^2 + L2^2 + 2 L1 L2 cos b) (Eq. 20), which is
//! flat at straight (dl/db = 0 at b = 0). So a smooth waist or foot path that brings l
//! to L1 + L2 (the Eq. 21 clamp) gives b ~ sqrt(L1 + L2 - l): the knee hits straight
//! at a finite rate and stops within a sample, which no path shaping removes. The
//! knee itself must be shaped: the limited bend y keeps y >= b everywhere (more bent,
//! never less), so every leg still reaches its foot, by a lower waist (the caller's
//! part: `straight_leg`'s knee-shaping stage). Where y comes down to a straight spell it arrives with its acceleration
//! ramped at the jerk bound and its rate at most one step of that, i.e. rate and
//! acceleration going to 0 (DESIGN 1.4's first choice; see [`raise_to_bounds`]).
//!
//! Method: cyclic projections (POCS) onto the convex sets {y_t >= b_t},
//! {|Delta^2 y_t| <= a dt^2} and {|Delta^3 y_t| <= j dt^3}, each a half-space or a
//! slab with a closed-form projection. A constant series at max b lies in all of them,
//! so the intersection is not empty and the projections converge; each slab
//! projection aims [`SLAB_TARGET`] of the way in, so a finite number of sweeps puts
//! every constraint within its bound. Only constraints next to samples the last sweep
//! changed are visited again.
//!
//! Units: the series' (rad), s, rad/s^2, rad/s^3.

/// The slab projections move a violating difference to this share of its bound (not
/// onto it), so the sweeps end after finitely many steps. Closer to 1 the sweeps
/// multiply (at 0.999 they ran out on hoap1's default plan). The result is not
/// continuous in the input (a constraint that just becomes violated moves by 20 % of
/// its bound), which is why the limiter runs in its own stage after the height search
/// has converged, not inside it.
pub const SLAB_TARGET: f64 = 0.8;
/// Sweeps before the limiter gives up (it reports whether the bounds hold).
pub const MAX_SWEEPS: usize = 20_000;

/// The bounds of one joint series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeriesBounds {
    /// Largest |second derivative|, rad/s^2 (compared as |Delta^2 y| <= accel dt^2).
    pub accel: f64,
    /// Largest |third derivative|, rad/s^3 (|Delta^3 y| <= jerk dt^3).
    pub jerk: f64,
    /// Sample period, s.
    pub dt: f64,
}

impl SeriesBounds {
    /// The bound on one second difference, rad.
    pub fn second(&self) -> f64 {
        self.accel * self.dt * self.dt
    }
    /// The bound on one third difference, rad.
    pub fn third(&self) -> f64 {
        self.jerk * self.dt * self.dt * self.dt
    }
}

/// What one limiter call did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LimiterReport {
    /// Samples that differ from the input.
    pub changed: usize,
    /// Sweeps run.
    pub sweeps: usize,
    /// Whether every bound holds on return (false only when `MAX_SWEEPS` ran out).
    pub satisfied: bool,
}

/// Writes into `y` a series with `y[t] >= lower[t]` for every t, every second
/// difference within `bounds.second()` and every third difference within
/// `bounds.third()`, found by cyclic projections starting from `lower` (so `y` equals
/// `lower` wherever `lower` already meets the bounds around it). Samples marked in
/// `fixed` keep their value (the projections move only the free samples of each
/// stencil); where a stencil has only fixed samples its bound is not enforced, and
/// where the fixed samples make the bounds infeasible the sweeps run out and the
/// report says so.
pub fn raise_to_bounds(
    lower: &[f64],
    fixed: &[bool],
    bounds: SeriesBounds,
    y: &mut Vec<f64>,
) -> LimiterReport {
    limit_series(lower, lower, fixed, bounds, y)
}

/// [`raise_to_bounds`] starting from `start` (raised to `lower` first) instead of
/// from `lower`: where `lower` is below `start` the series may also come down, e.g. a
/// stance knee that may straighten as far as its lower bound lets it. `changed`
/// counts the samples that differ from `start`.
pub fn limit_series(
    start: &[f64],
    lower: &[f64],
    fixed: &[bool],
    bounds: SeriesBounds,
    y: &mut Vec<f64>,
) -> LimiterReport {
    let n = lower.len();
    y.clear();
    y.extend(start.iter().zip(lower).map(|(s, l)| s.max(*l)));
    let mut report = LimiterReport {
        satisfied: true,
        ..Default::default()
    };
    if n < 3 {
        return report;
    }
    let (c2, c3) = (bounds.second(), bounds.third());
    // Samples changed by the last sweep (all of them before the first).
    let mut touched: Vec<usize> = (0..n).collect();
    let mut next: Vec<usize> = Vec::new();
    let mut stencils: Vec<usize> = Vec::new();
    while !touched.is_empty() {
        if report.sweeps == MAX_SWEEPS {
            report.satisfied = false;
            break;
        }
        report.sweeps += 1;
        next.clear();
        // Second differences centred at t (samples t-1, t, t+1): a = (1, -2, 1).
        stencil_starts(&touched, 1, 1, n - 2, &mut stencils);
        for &t in &stencils {
            let d = y[t + 1] - 2.0 * y[t] + y[t - 1];
            if d.abs() > c2 {
                project(
                    y,
                    fixed,
                    t - 1,
                    &[1.0, -2.0, 1.0],
                    d - SLAB_TARGET * c2 * d.signum(),
                    &mut next,
                );
            }
        }
        // Third differences on samples t-1 .. t+2: a = (-1, 3, -3, 1).
        if n >= 4 {
            stencil_starts(&touched, 1, 2, n - 3, &mut stencils);
            for &t in &stencils {
                let d = y[t + 2] - 3.0 * y[t + 1] + 3.0 * y[t] - y[t - 1];
                if d.abs() > c3 {
                    let excess = d - SLAB_TARGET * c3 * d.signum();
                    project(y, fixed, t - 1, &[-1.0, 3.0, -3.0, 1.0], excess, &mut next);
                }
            }
        }
        // The half-spaces y_t >= lower_t, at the samples moved in this sweep.
        for &t in &next {
            if y[t] < lower[t] {
                y[t] = lower[t];
            }
        }
        next.sort_unstable();
        next.dedup();
        std::mem::swap(&mut touched, &mut next);
    }
    report.changed = y.iter().zip(start).filter(|(a, b)| a != b).count();
    report
}

/// Projects `y` onto the hyperplane `sum a_i y[first + i] = current - excess` moving
/// only the free samples (the least-norm change), and records the moved ones.
fn project(
    y: &mut [f64],
    fixed: &[bool],
    first: usize,
    a: &[f64],
    excess: f64,
    moved: &mut Vec<usize>,
) {
    let norm2: f64 = a
        .iter()
        .enumerate()
        .filter(|(i, _)| !fixed[first + i])
        .map(|(_, c)| c * c)
        .sum();
    if norm2 == 0.0 {
        return;
    }
    let e = excess / norm2;
    for (i, c) in a.iter().enumerate() {
        if !fixed[first + i] {
            y[first + i] -= c * e;
            moved.push(first + i);
        }
    }
}

/// The first samples of the difference stencils that contain a sample of `touched`
/// (sorted): a stencil starting at s (its centre for the second difference, one past
/// its first sample for the third) covers s - `before` ..= s + `after`; only starts
/// in `1..=last` exist.
fn stencil_starts(
    touched: &[usize],
    before: usize,
    after: usize,
    last: usize,
    out: &mut Vec<usize>,
) {
    out.clear();
    for &i in touched {
        let lo = i.saturating_sub(after).max(1);
        let hi = (i + before).min(last);
        if out.last().is_some_and(|&l| l >= lo) {
            let from = out.last().copied().unwrap_or(0) + 1;
            out.extend(from..=hi);
        } else {
            out.extend(lo..=hi);
        }
    }
}

/// The largest |second difference| / dt^2 and |third difference| / dt^3 of `y`.
pub fn peak_derivatives(y: &[f64], dt: f64) -> (f64, f64) {
    let n = y.len();
    let mut acc: f64 = 0.0;
    let mut jerk: f64 = 0.0;
    for t in 1..n.saturating_sub(1) {
        acc = acc.max((y[t + 1] - 2.0 * y[t] + y[t - 1]).abs());
    }
    for t in 1..n.saturating_sub(2) {
        jerk = jerk.max((y[t + 2] - 3.0 * y[t + 1] + 3.0 * y[t] - y[t - 1]).abs());
    }
    (acc / (dt * dt), jerk / (dt * dt * dt))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;
    const BOUNDS: SeriesBounds = SeriesBounds {
        accel: 500.0,
        jerk: 1e4,
        dt: DT,
    };

    /// A knee that straightens at 3 rad/s, stays straight 0.3 s and bends again, as
    /// the Eq. 21 clamp makes it: b = max(0, 3 |t - t0| - 0.45).
    fn snapping_knee() -> Vec<f64> {
        (0..400)
            .map(|i| (3.0 * (i as f64 * DT - 1.0).abs() - 0.45).max(0.0))
            .collect()
    }

    #[test]
    fn a_snapping_knee_is_raised_within_both_bounds() {
        let b = snapping_knee();
        let (a0, j0) = peak_derivatives(&b, DT);
        assert!(a0 > 500.0 && j0 > 1e5, "{a0} {j0}");
        let mut y = Vec::new();
        let r = raise_to_bounds(&b, &vec![false; b.len()], BOUNDS, &mut y);
        assert!(r.satisfied && r.changed > 0, "{r:?}");
        let (a, j) = peak_derivatives(&y, DT);
        assert!(a <= 500.0 * (1.0 + 1e-9), "{a} rad/s^2");
        assert!(j <= 1e4 * (1.0 + 1e-9), "{j} rad/s^3");
        assert!(y.iter().zip(&b).all(|(y, b)| y >= b));
        // the straight spell survives in the middle, reached with rate and
        // acceleration going to 0
        let mid = 200;
        assert_eq!(y[mid], 0.0);
        let straight: Vec<usize> = (0..400).filter(|&t| y[t] == 0.0).collect();
        let first = straight[0];
        let rate = (y[first - 1] - y[first]) / DT;
        let acc = (y[first - 2] - 2.0 * y[first - 1] + y[first]) / (DT * DT);
        assert!(rate.abs() <= 1e4 * DT * DT, "{rate} rad/s at arrival");
        // (the second differences at the last bent samples are at most one and two
        // third-difference bounds: the spell's are 0)
        assert!(acc.abs() <= 2.0 * 1e4 * DT, "{acc} rad/s^2 at arrival");
        assert!(straight.len() > 20, "{} straight samples", straight.len());
        // far from the kinks the series is untouched
        assert_eq!(y[10], b[10]);
        assert_eq!(y[390], b[390]);
    }

    /// Fixed samples keep their values; the free ones between them take the bounds.
    #[test]
    fn fixed_samples_stay_and_the_free_ones_meet_the_bounds() {
        let b = snapping_knee();
        let fixed: Vec<bool> = (0..b.len()).map(|t| !(150..250).contains(&t)).collect();
        let mut y = Vec::new();
        let r = raise_to_bounds(&b, &fixed, BOUNDS, &mut y);
        assert!(r.satisfied, "{r:?}");
        for t in 0..b.len() {
            if fixed[t] {
                assert_eq!(y[t], b[t]);
            }
        }
        let (a, j) = peak_derivatives(&y[150..250], DT);
        assert!(
            a <= 500.0 * (1.0 + 1e-9) && j <= 1e4 * (1.0 + 1e-9),
            "{a} {j}"
        );
    }

    #[test]
    fn a_series_within_the_bounds_is_left_alone() {
        let x: Vec<f64> = (0..300)
            .map(|i| 0.3 + 0.05 * (i as f64 * DT * 2.0).sin())
            .collect();
        let mut y = Vec::new();
        let r = raise_to_bounds(&x, &vec![false; x.len()], BOUNDS, &mut y);
        assert_eq!(r.changed, 0);
        assert_eq!(y, x);
    }

    /// A one-sample jump (a numeric IK branch switch) becomes a ramp within the
    /// bounds; a tighter jerk bound changes the result.
    #[test]
    fn a_one_sample_jump_is_smoothed_and_the_jerk_bound_matters() {
        let x: Vec<f64> = (0..300)
            .map(|i| 0.2 + if i == 150 { 0.004 } else { 0.0 })
            .collect();
        let mut loose = Vec::new();
        let mut tight = Vec::new();
        raise_to_bounds(&x, &vec![false; x.len()], BOUNDS, &mut loose);
        let r = raise_to_bounds(
            &x,
            &vec![false; x.len()],
            SeriesBounds {
                jerk: 2e3,
                ..BOUNDS
            },
            &mut tight,
        );
        assert!(r.satisfied);
        for (y, j) in [(&loose, 1e4), (&tight, 2e3)] {
            let (a, jj) = peak_derivatives(y, DT);
            assert!(
                a <= 500.0 * (1.0 + 1e-9) && jj <= j * (1.0 + 1e-9),
                "{a} {jj}"
            );
        }
        assert_ne!(loose, tight);
    }
}
