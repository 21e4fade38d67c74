//! The sway compensation trajectory (Eqs. 1-6, DESIGN 1.2): the single-mass COG
//! trajectory whose ZMP x - A xddot (Eq. 1, A = z_c / g) equals the piecewise
//! polynomial ZMP reference exactly.
//!
//! Per ZMP piece k, in local time tau in [0, T_k] (global time would overflow the
//! exponentials), per axis:
//! `x = C1 e^((tau - T_k)/T_c) + C2 e^(-tau/T_c) + p_k(tau) + 2 A p_k2`, T_c = sqrt(A).
//! Position and velocity continuity at the P - 1 inner boundaries, C2 = 0 in the first
//! piece and C1 = 0 in the last (the bounded solution) give 2P equations in 2P
//! unknowns. Their sum and difference at each boundary decouple into
//! `C1_k = C1_{k+1} E_{k+1} + (Q0 + T_c Q1) / 2` (solved backwards from the end) and
//! `C2_{k+1} = C2_k E_k - (Q0 - T_c Q1) / 2` (forwards from the start), with
//! E_k = e^(-T_k/T_c) <= 1 and Q0, Q1 the jumps of the particular solution and its
//! rate: the banded system solved in O(P) with no growth of rounding errors.
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use super::footsteps::ZmpPiece;
use crate::gait::robot::model::GRAVITY;

/// The solved sway trajectory.
#[derive(Clone, Debug)]
pub struct SwayTrajectory {
    pub pieces: Vec<ZmpPiece>,
    /// A = z_c / g, s^2.
    pub a: f64,
    /// T_c = sqrt(A), s.
    pub tc: f64,
    /// Per piece, per axis: (C1, C2), m.
    pub c: Vec<[[f64; 2]; 2]>,
}

/// How far the bounded solution is from rest at the ends (DESIGN 1.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndResiduals {
    /// |x - p| at t = 0 and at the end, m.
    pub start_offset_m: f64,
    pub end_offset_m: f64,
    /// |xdot| at t = 0 and at the end, m/s.
    pub start_speed_mps: f64,
    pub end_speed_mps: f64,
}

/// Position, velocity and acceleration per axis (x, y).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SwayState {
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub acc: [f64; 2],
}

/// Solves the sway compensation trajectory for `pieces` at COG height `com_height` m.
pub fn solve(pieces: &[ZmpPiece], com_height: f64) -> SwayTrajectory {
    let a = com_height / GRAVITY;
    let tc = a.sqrt();
    let p = pieces.len();
    let mut c = vec![[[0.0; 2]; 2]; p];
    let e: Vec<f64> = pieces.iter().map(|pc| (-pc.duration / tc).exp()).collect();
    // Jumps of the particular solution P(tau) = p(tau) + 2 A p2 and of P'(tau) at
    // the boundary between piece k and k + 1.
    let jumps = |k: usize, axis: usize| -> (f64, f64) {
        let (l, r) = (&pieces[k].coef[axis], &pieces[k + 1].coef[axis]);
        let t = pieces[k].duration;
        let end_pos = l[0] + t * (l[1] + t * l[2]) + 2.0 * a * l[2];
        let end_vel = l[1] + 2.0 * l[2] * t;
        (r[0] + 2.0 * a * r[2] - end_pos, r[1] - end_vel)
    };
    for axis in 0..2 {
        // Forward: C2_0 = 0.
        for k in 0..p.saturating_sub(1) {
            let (q0, q1) = jumps(k, axis);
            c[k + 1][axis][1] = c[k][axis][1] * e[k] - (q0 - tc * q1) / 2.0;
        }
        // Backward: C1_{P-1} = 0.
        for k in (0..p.saturating_sub(1)).rev() {
            let (q0, q1) = jumps(k, axis);
            c[k][axis][0] = c[k + 1][axis][0] * e[k + 1] + (q0 + tc * q1) / 2.0;
        }
    }
    SwayTrajectory {
        pieces: pieces.to_vec(),
        a,
        tc,
        c,
    }
}

impl SwayTrajectory {
    /// State at global time t; `hint` is a piece index to start from (monotone use is O(1)).
    pub fn eval(&self, t: f64, hint: &mut usize) -> SwayState {
        let mut i = (*hint).min(self.pieces.len() - 1);
        while i > 0 && t < self.pieces[i].t0 {
            i -= 1;
        }
        while i + 1 < self.pieces.len() && t >= self.pieces[i + 1].t0 {
            i += 1;
        }
        *hint = i;
        self.eval_local(i, t - self.pieces[i].t0)
    }

    /// State in piece `k` at local time tau.
    pub fn eval_local(&self, k: usize, tau: f64) -> SwayState {
        let pc = &self.pieces[k];
        let e1 = ((tau - pc.duration) / self.tc).exp();
        let e2 = (-tau / self.tc).exp();
        let mut s = SwayState::default();
        for axis in 0..2 {
            let [c1, c2] = self.c[k][axis];
            let p = &pc.coef[axis];
            s.pos[axis] =
                c1 * e1 + c2 * e2 + p[0] + tau * (p[1] + tau * p[2]) + 2.0 * self.a * p[2];
            s.vel[axis] = (c1 * e1 - c2 * e2) / self.tc + p[1] + 2.0 * p[2] * tau;
            s.acc[axis] = (c1 * e1 + c2 * e2) / self.a + 2.0 * p[2];
        }
        s
    }

    /// Samples the COG (x, y) at t = i dt, i in 0..n, into `out` (2 values a sample).
    pub fn sample_into(&self, dt: f64, n: usize, out: &mut Vec<[f64; 2]>) {
        out.clear();
        let mut hint = 0;
        for i in 0..n {
            out.push(self.eval(i as f64 * dt, &mut hint).pos);
        }
    }

    /// Distance from rest at both ends.
    pub fn end_residuals(&self) -> EndResiduals {
        let last = self.pieces.len() - 1;
        let s0 = self.eval_local(0, 0.0);
        let s1 = self.eval_local(last, self.pieces[last].duration);
        let p0 = self.pieces[0].eval(0.0);
        let p1 = self.pieces[last].eval(self.pieces[last].duration);
        let n = |v: [f64; 2]| v[0].hypot(v[1]);
        EndResiduals {
            start_offset_m: n([s0.pos[0] - p0[0], s0.pos[1] - p0[1]]),
            end_offset_m: n([s1.pos[0] - p1[0], s1.pos[1] - p1[1]]),
            start_speed_mps: n(s0.vel),
            end_speed_mps: n(s1.vel),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::footsteps::Timeline;
    use crate::gait::robot::hoap1;
    use crate::request::PlanRequest;

    fn sway(turn: f64) -> (Timeline, SwayTrajectory) {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.regular_gait_mut().unwrap().turn_per_step = Some(turn);
        let s = r.resolve(&m).unwrap();
        let tl = Timeline::build(&m, &s, crate::gait::spec::SwingPath::Standard).unwrap();
        let sw = solve(&tl.zmp, s.options.com_height);
        (tl, sw)
    }

    #[test]
    fn single_mass_zmp_is_on_the_support_lines() {
        let (tl, sw) = sway(0.0);
        let (mut h, mut hz) = (0, 0);
        let mut t = 0.0;
        while t <= tl.duration {
            let s = sw.eval(t, &mut h);
            let r = tl.zmp_ref(t, &mut hz);
            for a in 0..2 {
                let zmp = s.pos[a] - sw.a * s.acc[a];
                assert!((zmp - r[a]).abs() < 1e-9, "t = {t}: {zmp} vs {}", r[a]);
            }
            t += 0.005;
        }
    }

    #[test]
    fn position_and_velocity_continuous_at_phase_boundaries() {
        let (_, sw) = sway(0.15);
        for k in 0..sw.pieces.len() - 1 {
            let l = sw.eval_local(k, sw.pieces[k].duration);
            let r = sw.eval_local(k + 1, 0.0);
            for a in 0..2 {
                assert!((l.pos[a] - r.pos[a]).abs() < 1e-12, "piece {k}");
                assert!((l.vel[a] - r.vel[a]).abs() < 1e-12, "piece {k}");
            }
        }
    }

    #[test]
    fn ends_are_nearly_at_rest() {
        let (_, sw) = sway(0.0);
        let r = sw.end_residuals();
        assert!(r.start_offset_m < 1e-4 && r.end_offset_m < 1e-3, "{r:?}");
        assert!(r.start_speed_mps < 1e-3 && r.end_speed_mps < 1e-2, "{r:?}");
    }

    #[test]
    fn turning_single_mass_zmp_stays_on_the_rotated_lines() {
        let (tl, sw) = sway(0.2);
        let mut h = 0;
        for ph in tl.phases.iter().filter(|p| p.swing_to.is_some()) {
            let stance_side = match ph.support {
                crate::gait::output::Support::Left => 0,
                _ => 1,
            };
            let f = tl.footprints[ph.on[stance_side]];
            for i in 0..=20 {
                let t = ph.t0 + ph.duration * i as f64 / 20.0;
                let s = sw.eval(t, &mut h);
                let z = [s.pos[0] - sw.a * s.acc[0], s.pos[1] - sw.a * s.acc[1]];
                // Lateral offset from the stance foot's forward line.
                let fw = f.forward();
                let lateral = -(z[0] - f.x) * fw[1] + (z[1] - f.y) * fw[0];
                assert!(lateral.abs() < 1e-9, "t = {t}: {lateral}");
            }
        }
    }
}
