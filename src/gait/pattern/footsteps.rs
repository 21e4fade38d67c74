//! Footprints, the support timeline, swing-foot trajectories, the ZMP reference on
//! the paper's support lines (Eq. 2) and the support polygon (DESIGN 1.1).
//!
//! World frame, metres, seconds, radians. A footprint is the sole centre on the ground
//! and the foot's yaw; feet stay flat.
//!
//! Timeline: an initial double support of `settle_s` with the ZMP held between the
//! feet; then per step a double support (ZMP moves from where it was to the start of
//! the next stance line) and a single support (ZMP moves along the stance foot's
//! forward axis from `-zmp_sweep` to `+zmp_sweep` around its sole centre); then a final
//! double support of `settle_s` in which the ZMP returns to between the feet within
//! one step's double-support time and stays there. With the default request that is
//! 1 + 10 x 2 + 1 = 22 s. Every ZMP piece is linear or constant in time (degree <= 2),
//! continuous across pieces, and inside the support polygon (a segment between two
//! points of the hull).
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use crate::gait::output::{PlanError, Support};
use crate::gait::robot::model::{Model, Side};
use crate::gait::spec::{GaitSpec, PlanSpec, SwingPath};
use nalgebra::Isometry3;

/// A footprint: sole centre and yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub side: Side,
}

impl Footprint {
    /// The foot's forward axis on the ground.
    pub fn forward(&self) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [c, s]
    }
    /// The foot's lateral (left) axis on the ground.
    pub fn lateral(&self) -> [f64; 2] {
        let f = self.forward();
        [-f[1], f[0]]
    }
    fn along(&self, d: f64) -> [f64; 2] {
        let f = self.forward();
        [self.x + d * f[0], self.y + d * f[1]]
    }
}

/// One phase of the support timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phase {
    pub support: Support,
    /// Start time, s.
    pub t0: f64,
    /// Duration, s.
    pub duration: f64,
    /// Footprint index each foot is on at the phase start (left, right).
    pub on: [usize; 2],
    /// In single support: the footprint the swing foot lands on.
    pub swing_to: Option<usize>,
    /// In single support: the swing's lift share a of [`lift_profile`] (from
    /// [`lift_share`]); 0.5 otherwise.
    pub lift_share: f64,
    /// In single support: the swing foot's offset from the straight line between its
    /// footprints at mid-swing, world (x, y), m ([`swing_inset`]); 0 otherwise.
    pub swing_inset: [f64; 2],
}

/// A piece of the ZMP reference: per axis `p0 + p1 tau + p2 tau^2` in local time
/// tau in [0, duration].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZmpPiece {
    pub t0: f64,
    pub duration: f64,
    /// [axis][power]
    pub coef: [[f64; 3]; 2],
}

impl ZmpPiece {
    fn linear(t0: f64, duration: f64, from: [f64; 2], to: [f64; 2]) -> Self {
        let mut coef = [[0.0; 3]; 2];
        for a in 0..2 {
            coef[a][0] = from[a];
            coef[a][1] = (to[a] - from[a]) / duration;
        }
        ZmpPiece { t0, duration, coef }
    }
    /// Value at local time tau.
    pub fn eval(&self, tau: f64) -> [f64; 2] {
        let c = &self.coef;
        [
            c[0][0] + tau * (c[0][1] + tau * c[0][2]),
            c[1][0] + tau * (c[1][1] + tau * c[1][2]),
        ]
    }
}

/// Footprints, phases, ZMP reference and swing parameters of one plan.
#[derive(Clone, Debug)]
pub struct Timeline {
    pub footprints: Vec<Footprint>,
    pub phases: Vec<Phase>,
    pub zmp: Vec<ZmpPiece>,
    /// s
    pub duration: f64,
    /// Peak sole lift of a swing foot, m.
    pub swing_height: f64,
    /// The swing feet's path: how soon they rise ([`lift_share`]) and how close they
    /// pass the stance foot ([`swing_inset`]).
    pub swing_path: SwingPath,
}

/// Smooth 0 -> 1 with zero velocity and acceleration at both ends (quintic).
#[inline]
pub fn smoothstep5(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// One bump over u in [0, 1]: 64 u^3 (1 - u)^3, 0 with zero rate and acceleration at
/// both ends, 1 at u = 1/2. The short swing's lift ([`lift_profile`]) and the rolling
/// swing's inward offset ([`swing_inset`]).
#[inline]
pub fn bump_profile(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let v = u * (1.0 - u);
    64.0 * v * v * v
}

/// Lift profile of a swing, u in [0, 1] its share of the single support, share a in
/// (0, 0.5] (see [`lift_share`]); 0 at both ends with zero velocity and acceleration,
/// peak 1. At a >= 0.5: [`bump_profile`] (peak at u = 1/2). Below:
/// min(smoothstep5(u / a), smoothstep5((1 - u) / a)), a quintic rise over the first
/// share a of the swing, a plateau at 1, a quintic fall over the last share a (the
/// foot is higher soon after lift-off and until shortly before touch-down, nearer the
/// hip, so the Eq. 21 cap of the swing leg, trailing then reaching, holds the waist
/// down less). The two forms differ at a = 0.5 (the ramps' form there is fuller than
/// the bump), so a share just below 0.5 lifts more than 0.5 itself; the share is
/// fixed per swing, so this is no jump in time.
#[inline]
pub fn lift_profile(u: f64, share: f64) -> f64 {
    if share >= 0.5 {
        bump_profile(u)
    } else {
        let u = u.clamp(0.0, 1.0);
        smoothstep5(u / share).min(smoothstep5((1.0 - u) / share))
    }
}

/// The w in [0, 1] with smoothstep5(w) = s, s clamped to [0, 1] (bisection to 1e-12).
fn smoothstep5_inverse(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while hi - lo > 1e-12 {
        let mid = 0.5 * (lo + hi);
        if smoothstep5(mid) < s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The lift share a of a swing of horizontal travel `travel`, m, by a leg of length
/// `leg_length` L = L1 + L2, m, lifting `swing_height` h, m. At lift-off the trailing
/// ankle is about d = travel / 2 behind the stance ankle; a straight leg spanning d
/// horizontally stands delta = L - sqrt(L^2 - d^2) below full reach (Eq. 21's cap on
/// the waist). The share is the one whose rise lifts the foot by delta within the
/// share u* = `lift_by` of the swing (`SwingPath::deficit_share`: the sooner lift of
/// a rolling plan has a smaller u*): smoothstep5(u* / a) = delta / h, so a = u* /
/// smoothstep5^-1(min(delta / h, 1)), at most 0.5 (the one-bump profile, also where
/// h <= 0 or d >= L). A short step (delta small against h) keeps the bump; a long
/// step rises sooner.
pub fn lift_share(leg_length: f64, travel: f64, swing_height: f64, lift_by: f64) -> f64 {
    let d = travel / 2.0;
    if swing_height <= 0.0 || d >= leg_length || d <= 0.0 {
        return 0.5;
    }
    let deficit = leg_length - (leg_length * leg_length - d * d).sqrt();
    let w = smoothstep5_inverse(deficit / swing_height);
    if w * 0.5 <= lift_by { 0.5 } else { lift_by / w }
}

/// The offset at mid-swing, world (x, y), m, by which a swing from `from` to `to`
/// passes the stance foot `stance` closer than the straight line between its
/// footprints: `gap_share` of the gap between the two soles there, towards the stance
/// foot along its lateral axis; none where the soles overlap or touch. The gap is the
/// straight path's lateral distance from the stance sole centre, in the stance foot's
/// frame, less half the stance sole's width and the swing sole's half-extent across
/// that axis at its mid-swing yaw (a turning swing's sole stands askew, its corners
/// nearer: (l |sin dyaw| + w |cos dyaw|) / 2). The swing's offset at u is this times
/// [`bump_profile`]. A shorter lateral lever of the swing leg's weight about the
/// stance hip roll axis, and a swing hip that reaches its foot with more roll (DESIGN
/// 1.4a).
pub fn swing_inset(
    model: &Model,
    stance: &Footprint,
    from: &Footprint,
    to: &Footprint,
    gap_share: f64,
) -> [f64; 2] {
    let middle = midpoint(from, to);
    let lateral = stance.lateral();
    let offset = (middle[0] - stance.x) * lateral[0] + (middle[1] - stance.y) * lateral[1];
    let askew = from.yaw + (to.yaw - from.yaw) / 2.0 - stance.yaw;
    let (w, l) = (model.foot.width, model.foot.length);
    let half_extent = (l * askew.sin().abs() + w * askew.cos().abs()) / 2.0;
    let gap = offset.abs() - w / 2.0 - half_extent;
    if gap <= 0.0 || gap_share <= 0.0 {
        return [0.0; 2];
    }
    let towards = -offset.signum() * gap_share * gap;
    [towards * lateral[0], towards * lateral[1]]
}

fn midpoint(a: &Footprint, b: &Footprint) -> [f64; 2] {
    [(a.x + b.x) / 2.0, (a.y + b.y) / 2.0]
}

/// Footprints of a regular gait: the initial pair side by side at the origin facing
/// +x, then `steps` footprints, the right foot first. Centre-line points advance by
/// step_length per step along the mean heading of the two steps, the heading turning by
/// turn_per_step per step; the first step travels one step length (half a stride), the
/// middle ones two, and the last brings the foot beside the other with the same yaw.
fn regular_footprints(g: &crate::gait::spec::RegularGaitSpec) -> Vec<Footprint> {
    let n = g.steps as usize;
    let half_w = g.step_width / 2.0;
    let place = |c: [f64; 2], yaw: f64, side: Side| {
        let (s, co) = yaw.sin_cos();
        Footprint {
            x: c[0] - side.sign() * half_w * s,
            y: c[1] + side.sign() * half_w * co,
            yaw,
            side,
        }
    };
    let mut fp = vec![
        place([0.0, 0.0], 0.0, Side::Left),
        place([0.0, 0.0], 0.0, Side::Right),
    ];
    let mut c = [0.0, 0.0];
    let mut yaw = 0.0;
    for k in 1..=n {
        let side = if k % 2 == 1 { Side::Right } else { Side::Left };
        if k < n {
            let new_yaw = k as f64 * g.turn_per_step;
            let heading = (yaw + new_yaw) / 2.0;
            c = [
                c[0] + g.step_length * heading.cos(),
                c[1] + g.step_length * heading.sin(),
            ];
            yaw = new_yaw;
        }
        fp.push(place(c, yaw, side));
    }
    fp
}

impl Timeline {
    /// Builds the timeline of `spec` for `model`, its swings on `swing_path`.
    pub fn build(
        model: &Model,
        spec: &PlanSpec,
        swing_path: SwingPath,
    ) -> Result<Timeline, PlanError> {
        let o = &spec.options;
        // (footprints, per step: single-support and double-support durations)
        let (footprints, durations, swing_height) = match &spec.gait {
            GaitSpec::Regular(g) => {
                let ds = g.step_period * g.double_support_ratio;
                let ss = g.step_period - ds;
                let fp = regular_footprints(g);
                let n = fp.len() - 2;
                (fp, vec![(ss, ds); n], g.swing_height)
            }
            GaitSpec::Footsteps(f) => {
                // Explicit steps: the double support before each step is its single
                // support scaled by r / (1 - r), so that it is the share r of the step
                // (the same rule the request's sample cap uses).
                let r = f.gait.double_support_ratio;
                let fp: Vec<Footprint> = f
                    .footsteps
                    .iter()
                    .map(|f| Footprint {
                        x: f.x,
                        y: f.y,
                        yaw: f.yaw,
                        side: f.side,
                    })
                    .collect();
                let mut d = Vec::with_capacity(f.footsteps.len().saturating_sub(2));
                for (i, step) in f.footsteps.iter().enumerate().skip(2) {
                    let ss = step.duration.ok_or_else(|| {
                        PlanError::Invalid(format!("footsteps[{i}] has no duration"))
                    })?;
                    d.push((ss, ss * r / (1.0 - r)));
                }
                (fp, d, f.gait.swing_height)
            }
        };
        if footprints.len() < 3 || footprints[0].side == footprints[1].side {
            return Err(PlanError::Invalid(
                "footsteps: the first two entries must be one left and one right foot".into(),
            ));
        }
        let mut on = [0usize; 2];
        on[footprints[0].side.index()] = 0;
        on[footprints[1].side.index()] = 1;
        let sweep = o.zmp_sweep;
        let lift_by = swing_path.deficit_share();
        let mut phases = Vec::new();
        let mut zmp = Vec::new();
        let mut t = 0.0;
        let mut point = midpoint(&footprints[0], &footprints[1]);
        // Initial settle: ZMP held between the feet.
        phases.push(Phase {
            support: Support::Double,
            t0: t,
            duration: o.settle_s,
            on,
            swing_to: None,
            lift_share: 0.5,
            swing_inset: [0.0; 2],
        });
        zmp.push(ZmpPiece::linear(t, o.settle_s, point, point));
        t += o.settle_s;
        let mut last_ds = 0.0;
        for (i, &(ss, ds)) in durations.iter().enumerate() {
            let fi = i + 2;
            let swing = footprints[fi].side;
            let stance = &footprints[on[swing.other().index()]];
            let start = stance.along(-sweep);
            let end = stance.along(sweep);
            phases.push(Phase {
                support: Support::Double,
                t0: t,
                duration: ds,
                on,
                swing_to: None,
                lift_share: 0.5,
                swing_inset: [0.0; 2],
            });
            zmp.push(ZmpPiece::linear(t, ds, point, start));
            t += ds;
            let from = &footprints[on[swing.index()]];
            let to = &footprints[fi];
            let travel = (to.x - from.x).hypot(to.y - from.y);
            phases.push(Phase {
                support: match swing.other() {
                    Side::Left => Support::Left,
                    Side::Right => Support::Right,
                },
                t0: t,
                duration: ss,
                on,
                swing_to: Some(fi),
                lift_share: lift_share(model.leg(swing).length(), travel, swing_height, lift_by),
                swing_inset: swing_inset(model, stance, from, to, swing_path.gap_share()),
            });
            zmp.push(ZmpPiece::linear(t, ss, start, end));
            t += ss;
            on[swing.index()] = fi;
            point = end;
            last_ds = ds;
        }
        // Final settle: back between the feet within one double-support time (at most
        // half the settle), then held.
        let shift = last_ds.min(o.settle_s / 2.0);
        let mid = midpoint(&footprints[on[0]], &footprints[on[1]]);
        phases.push(Phase {
            support: Support::Double,
            t0: t,
            duration: o.settle_s,
            on,
            swing_to: None,
            lift_share: 0.5,
            swing_inset: [0.0; 2],
        });
        zmp.push(ZmpPiece::linear(t, shift, point, mid));
        zmp.push(ZmpPiece::linear(t + shift, o.settle_s - shift, mid, mid));
        t += o.settle_s;
        Ok(Timeline {
            footprints,
            phases,
            zmp,
            duration: t,
            swing_height,
            swing_path,
        })
    }

    /// Index of the phase containing time t (the last phase for t past the end).
    pub fn phase_at(&self, t: f64, hint: usize) -> usize {
        let mut i = hint.min(self.phases.len() - 1);
        while i > 0 && t < self.phases[i].t0 {
            i -= 1;
        }
        while i + 1 < self.phases.len() && t >= self.phases[i + 1].t0 {
            i += 1;
        }
        i
    }

    /// ZMP reference at time t; `hint` is a piece index to start the search from.
    pub fn zmp_ref(&self, t: f64, hint: &mut usize) -> [f64; 2] {
        let mut i = (*hint).min(self.zmp.len() - 1);
        while i > 0 && t < self.zmp[i].t0 {
            i -= 1;
        }
        while i + 1 < self.zmp.len() && t >= self.zmp[i + 1].t0 {
            i += 1;
        }
        *hint = i;
        let p = &self.zmp[i];
        p.eval((t - p.t0).clamp(0.0, p.duration))
    }

    /// Ankle (foot link) world poses (left, right) and the support at time t.
    pub fn feet_at(
        &self,
        model: &Model,
        t: f64,
        hint: &mut usize,
    ) -> ([Isometry3<f64>; 2], Support) {
        let pi = self.phase_at(t, *hint);
        *hint = pi;
        let ph = &self.phases[pi];
        let mut out = [Isometry3::identity(); 2];
        for side in Side::BOTH {
            let from = &self.footprints[ph.on[side.index()]];
            out[side.index()] = match ph.swing_to {
                Some(to) if self.footprints[to].side == side => {
                    let to = &self.footprints[to];
                    let u = ((t - ph.t0) / ph.duration).clamp(0.0, 1.0);
                    let s = smoothstep5(u);
                    let inset = bump_profile(u);
                    crate::gait::robot::kinematics::ankle_pose(
                        model,
                        [
                            from.x + (to.x - from.x) * s + ph.swing_inset[0] * inset,
                            from.y + (to.y - from.y) * s + ph.swing_inset[1] * inset,
                        ],
                        self.swing_height * lift_profile(u, ph.lift_share),
                        from.yaw + (to.yaw - from.yaw) * s,
                    )
                }
                _ => crate::gait::robot::kinematics::ankle_pose(
                    model,
                    [from.x, from.y],
                    0.0,
                    from.yaw,
                ),
            };
        }
        (out, ph.support)
    }

    /// Footprints each foot stands on at time t (for the support polygon).
    pub fn stance_footprints(&self, t: f64, hint: usize) -> (Support, [Footprint; 2]) {
        let ph = &self.phases[self.phase_at(t, hint)];
        (
            ph.support,
            [self.footprints[ph.on[0]], self.footprints[ph.on[1]]],
        )
    }
}

/// A convex support polygon, counter-clockwise, at most 8 vertices (no allocation).
#[derive(Clone, Copy, Debug)]
pub struct SupportPolygon {
    pub pts: [[f64; 2]; 8],
    pub n: usize,
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

impl SupportPolygon {
    /// Convex hull of the stance soles.
    pub fn new(model: &Model, support: Support, feet: &[Footprint; 2]) -> Self {
        let mut pts = [[0.0; 2]; 8];
        let mut n = 0;
        let (hl, hw) = (model.foot.length / 2.0, model.foot.width / 2.0);
        for side in Side::BOTH {
            if !support.is_stance(side) {
                continue;
            }
            let f = &feet[side.index()];
            let (s, c) = f.yaw.sin_cos();
            for (a, b) in [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)] {
                pts[n] = [f.x + c * a - s * b, f.y + s * a + c * b];
                n += 1;
            }
        }
        // Andrew's monotone chain.
        let p = &mut pts[..n];
        p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        let mut hull = [[0.0; 2]; 16];
        let mut k = 0;
        for &q in p.iter() {
            while k >= 2 && cross(hull[k - 2], hull[k - 1], q) <= 1e-15 {
                k -= 1;
            }
            hull[k] = q;
            k += 1;
        }
        let lower = k + 1;
        for &q in p.iter().rev().skip(1) {
            while k >= lower && cross(hull[k - 2], hull[k - 1], q) <= 1e-15 {
                k -= 1;
            }
            hull[k] = q;
            k += 1;
        }
        let m = k - 1;
        let mut out = [[0.0; 2]; 8];
        out[..m].copy_from_slice(&hull[..m]);
        SupportPolygon { pts: out, n: m }
    }

    /// Signed distance from p to the polygon's edge: positive inside, negative outside, m.
    pub fn signed_distance(&self, p: [f64; 2]) -> f64 {
        let mut inside_min = f64::INFINITY;
        let mut outside = false;
        let mut seg_min = f64::INFINITY;
        for i in 0..self.n {
            let a = self.pts[i];
            let b = self.pts[(i + 1) % self.n];
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = e[0].hypot(e[1]);
            let d = cross(a, b, p) / len; // > 0 left of the CCW edge = inside
            if d < 0.0 {
                outside = true;
            }
            inside_min = inside_min.min(d);
            let u = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / (len * len)).clamp(0.0, 1.0);
            let q = [a[0] + u * e[0] - p[0], a[1] + u * e[1] - p[1]];
            seg_min = seg_min.min(q[0].hypot(q[1]));
        }
        if outside { -seg_min } else { inside_min }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::robot::hoap1;
    use crate::request::PlanRequest;

    fn spec(turn: f64) -> (Model, PlanSpec) {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.regular_gait_mut().unwrap().turn_per_step = Some(turn);
        let s = r.resolve(&m).unwrap();
        (m, s)
    }

    #[test]
    fn default_timeline_is_22_s_and_feet_end_side_by_side() {
        let (m, s) = spec(0.0);
        let tl = Timeline::build(&m, &s, SwingPath::Standard).unwrap();
        assert!((tl.duration - 22.0).abs() < 1e-12);
        assert_eq!(tl.footprints.len(), 12);
        let (a, b) = (tl.footprints[10], tl.footprints[11]);
        assert!((a.x - b.x).abs() < 1e-12);
        assert!((a.x - 0.45).abs() < 1e-12);
        // First step half a stride (0.05 from 0), middle ones a full stride (0.1).
        assert!((tl.footprints[2].x - 0.05).abs() < 1e-12);
        assert!((tl.footprints[4].x - tl.footprints[2].x - 0.1).abs() < 1e-12);
    }

    #[test]
    fn zmp_reference_is_continuous_and_inside_support() {
        for turn in [0.0, 0.2] {
            let (m, s) = spec(turn);
            let tl = Timeline::build(&m, &s, SwingPath::Standard).unwrap();
            for w in tl.zmp.windows(2) {
                let end = w[0].eval(w[0].duration);
                let start = w[1].eval(0.0);
                assert!((end[0] - start[0]).abs() < 1e-12 && (end[1] - start[1]).abs() < 1e-12);
                assert!((w[0].t0 + w[0].duration - w[1].t0).abs() < 1e-9);
            }
            let (mut h, mut hp) = (0, 0);
            let mut t = 0.0;
            while t <= tl.duration {
                let p = tl.zmp_ref(t, &mut h);
                let (sup, fp) = tl.stance_footprints(t, hp);
                hp = tl.phase_at(t, hp);
                let poly = SupportPolygon::new(&m, sup, &fp);
                assert!(poly.signed_distance(p) > 0.0, "t = {t}");
                t += 0.005;
            }
        }
    }

    #[test]
    fn swing_foot_is_smooth_and_flat() {
        let (m, s) = spec(0.1);
        let tl = Timeline::build(&m, &s, SwingPath::Standard).unwrap();
        let ph = tl.phases.iter().find(|p| p.swing_to.is_some()).unwrap();
        let mut h = 0;
        let dt = 1e-4;
        let pos = |t: f64, h: &mut usize| tl.feet_at(&m, t, h).0[1].translation.vector;
        // Zero velocity at lift-off and touch-down, peak swing height at mid-swing.
        for t in [ph.t0, ph.t0 + ph.duration] {
            let v = (pos(t + dt, &mut h) - pos(t - dt, &mut h)) / (2.0 * dt);
            assert!(v.norm() < 1e-6, "{v}");
        }
        let mid = pos(ph.t0 + ph.duration / 2.0, &mut h);
        assert!((mid.z - m.foot.sole_depth - 0.02).abs() < 1e-12);
        let (feet, _) = tl.feet_at(&m, ph.t0 + 0.3, &mut h);
        let (r, p, _) = feet[1].rotation.euler_angles();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12);
    }

    /// The rolling swing path passes the stance foot closer by its share of the gap
    /// between the soles, by hand: on hoap1's default gait the feet stand the hip
    /// spacing apart, so the gap is that less the foot width (turning, less the askew
    /// swing sole's half-extent across the stance foot), and at mid-swing the swing foot
    /// is `gap_share` x gap nearer the stance foot, along the stance foot's lateral axis;
    /// with zero rate and acceleration at lift-off and touch-down, and nothing along
    /// the stance foot's forward axis. The standard path is the straight line.
    #[test]
    fn the_rolling_swing_passes_the_stance_foot_closer_by_its_share_of_the_gap() {
        for turn in [0.0, 0.2] {
            let (m, s) = spec(turn);
            let standard = Timeline::build(&m, &s, SwingPath::Standard).unwrap();
            let rolling = Timeline::build(&m, &s, SwingPath::UnloadHip).unwrap();
            let share = crate::gait::tuning::TUNING.roll_swing_gap_share;
            assert!(share > 0.0);
            let width = s.regular_gait().unwrap().step_width;
            assert!(width - m.foot.width > 0.01);
            // A middle step (full stride, straight on the stance foot's axis).
            let pi = (0..rolling.phases.len())
                .filter(|&i| rolling.phases[i].swing_to.is_some())
                .nth(4)
                .unwrap();
            let ph = &rolling.phases[pi];
            let swing = rolling.footprints[ph.swing_to.unwrap()].side;
            let stance = rolling.footprints[ph.on[swing.other().index()]];
            let (sin, cos) = stance.yaw.sin_cos();
            let (forward, lateral) = ([cos, sin], [-sin, cos]);
            let foot = |tl: &Timeline, t: f64| {
                let mut h = pi;
                tl.feet_at(&m, t, &mut h).0[swing.index()]
                    .translation
                    .vector
            };
            let mid = ph.t0 + ph.duration / 2.0;
            let (a, b) = (foot(&standard, mid), foot(&rolling, mid));
            let along = |v: [f64; 2]| {
                [
                    v[0] * forward[0] + v[1] * forward[1],
                    v[0] * lateral[0] + v[1] * lateral[1],
                ]
            };
            // towards the stance foot: the swing foot's lateral offset from it shrinks
            let off = |p: nalgebra::Vector3<f64>| along([p.x - stance.x, p.y - stance.y])[1].abs();
            // (turning, the straight path's middle stands off the stance foot by other
            // than the step width)
            if turn == 0.0 {
                assert!((off(a) - width).abs() < 1e-12, "{} m", off(a));
            }
            let askew = {
                let (f, t) = (
                    rolling.footprints[ph.on[swing.index()]],
                    rolling.footprints[ph.swing_to.unwrap()],
                );
                (f.yaw + t.yaw) / 2.0 - stance.yaw
            };
            if turn == 0.0 {
                assert_eq!(askew, 0.0);
            }
            let (w, l) = (m.foot.width, m.foot.length);
            let gap = off(a) - w / 2.0 - (l * askew.sin().abs() + w * askew.cos().abs()) / 2.0;
            assert!(gap > 0.0, "turn {turn}: {gap} m");
            assert!(
                (off(a) - off(b) - share * gap).abs() < 1e-9,
                "turn {turn}: {} m closer, {} m asked",
                off(a) - off(b),
                share * gap
            );
            let moved = along([b.x - a.x, b.y - a.y]);
            assert!(moved[0].abs() < 1e-12, "{moved:?}");
            assert!((a.z - b.z).abs() < 1e-12);
            // the offset's rate and acceleration are 0 at both ends (the rolling path
            // also lifts sooner: z is not compared)
            let dt = 1e-4;
            for t in [ph.t0, ph.t0 + ph.duration] {
                let d = |k: f64| (foot(&rolling, t + k * dt) - foot(&standard, t + k * dt)).xy();
                let v = (d(1.0) - d(-1.0)) / (2.0 * dt);
                let acc = (d(1.0) - 2.0 * d(0.0) + d(-1.0)) / (dt * dt);
                assert!(v.norm() < 1e-9 && acc.norm() < 1e-4, "{v} {acc}");
            }
            // the standard path is the straight line
            assert!(standard.phases.iter().all(|p| p.swing_inset == [0.0; 2]));
        }
    }

    /// The lift share by hand: a straight leg of length L spanning d = travel / 2
    /// stands delta = L - sqrt(L^2 - d^2) below full reach, and the share's rise
    /// lifts the foot by delta at u* of the swing. Short steps keep the bump.
    #[test]
    fn lift_share_lifts_the_reach_deficit_at_its_share_of_the_swing() {
        let (l, travel, h) = (0.2, 0.16, 0.02);
        let u_star = crate::gait::tuning::TUNING.lift_deficit_share;
        let a = lift_share(l, travel, h, u_star);
        let deficit = l - (l * l - 0.08_f64 * 0.08).sqrt();
        assert!(a < 0.5, "{a}");
        assert!((h * lift_profile(u_star, a) - deficit).abs() < 1e-9);
        assert_eq!(lift_share(l, 0.02, h, u_star), 0.5);
        assert_eq!(lift_share(l, travel, 0.0, u_star), 0.5);
        // Zero at both ends, 1 on the plateau, and no jump in the acceleration where
        // each ramp meets the plateau: its second difference either side is near 0.
        assert_eq!(lift_profile(0.0, a), 0.0);
        assert_eq!(lift_profile(1.0, a), 0.0);
        assert_eq!(lift_profile(0.5, a), 1.0);
        let du = 1e-4;
        let acc = |u: f64| {
            (lift_profile(u + du, a) - 2.0 * lift_profile(u, a) + lift_profile(u - du, a))
                / (du * du)
        };
        for u in [a, 1.0 - a] {
            assert!(acc(u - 2.0 * du).abs() < 1.0 && acc(u + 2.0 * du).abs() < 1.0);
        }
    }

    #[test]
    fn signed_distance_of_a_square() {
        let m = hoap1::model();
        let f = Footprint {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            side: Side::Left,
        };
        let poly = SupportPolygon::new(&m, Support::Left, &[f, f]);
        assert_eq!(poly.n, 4);
        assert!((poly.signed_distance([0.0, 0.0]) - 0.031).abs() < 1e-12);
        assert!((poly.signed_distance([0.047 + 0.01, 0.0]) + 0.01).abs() < 1e-12);
        assert!((poly.signed_distance([0.057, 0.041]) + 0.01f64.hypot(0.01)).abs() < 1e-12);
    }
}
