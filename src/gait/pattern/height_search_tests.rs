//! Tests that tell the index search (`height_search: index`, DESIGN 1.4) from the reach
//! cap: each one fails if the index, its options or its history stop mattering.

use super::straight_leg::{SearchProbe, SyntheticIndex, plan_straight_leg, plan_straight_leg_with};
use crate::gait::evaluation::metrics::{STRAIGHT_DEG, knee_bend};
use crate::gait::output::PlanOutput;
use crate::gait::robot::model::{Model, Side};
use crate::gait::spec::{HeightSearch, KneeIndex, PlanSpec, SwingPath};
use crate::request::{PlanOptions, PlanRequest};
use nalgebra::Isometry3;

/// A straight-leg plan of the default request's gait: its baseline is the
/// constant-height plan of that request, sample for sample (q, waist, ZMP).
pub(super) fn assert_baseline_is_the_constant_height_plan(m: &Model, out: &PlanOutput) {
    let mut ch = PlanRequest::default_request();
    ch.method = Some(crate::gait::spec::Method::ConstantHeight);
    let ch = ch.resolve(m).unwrap();
    let c = crate::gait::planner::plan(m, &ch, &mut |_| true).unwrap();
    let b = &out.baseline.as_ref().unwrap().trajectory;
    assert_eq!(b.samples.len(), c.trajectory.samples.len());
    for (x, y) in b.samples.iter().zip(&c.trajectory.samples) {
        assert_eq!(x.q, y.q);
        assert_eq!(x.waist, y.waist);
        assert_eq!(x.zmp, y.zmp);
    }
}

/// hoap1 and the default request (10 steps) with its options changed by `f`, resolved.
pub(super) fn hoap1_spec(f: impl FnOnce(&mut PlanOptions)) -> (Model, PlanSpec) {
    let m = crate::gait::robot::hoap1::model();
    let mut r = PlanRequest::default_request();
    let mut o = PlanOptions::default();
    f(&mut o);
    r.options = Some(o);
    let spec = r.resolve(&m).unwrap();
    (m, spec)
}

/// The plan of `f`'s options, which the index search must have made.
fn index_plan(f: impl FnOnce(&mut PlanOptions)) -> (Model, PlanOutput) {
    let (m, spec) = hoap1_spec(f);
    let out = plan_straight_leg(&m, &spec, SwingPath::Standard, &mut |_| true).unwrap();
    assert_eq!(
        out.metrics.height_search.as_deref(),
        Some("index"),
        "{:?} made the plan",
        out.metrics.height_search
    );
    (m, out)
}

fn waist_z(out: &PlanOutput) -> Vec<f64> {
    out.trajectory.samples.iter().map(|s| s.waist[2]).collect()
}

/// Largest |a - b| over the samples, m, and where.
fn largest_difference(a: &[f64], b: &[f64]) -> (f64, usize) {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(t, (x, y))| ((x - y).abs(), t))
        .fold((0.0, 0), |best, d| if d.0 > best.0 { d } else { best })
}

/// The minimum of the synthetic index: a waist height below the reach cap everywhere
/// on the default request (the reach plan's waist, at most the cap, is 0.2617 m at its
/// lowest) and above the baseline's waist (0.2551..0.2580 m), m.
const SYNTHETIC_Z: f64 = 0.260;

/// |z - Z| / L: like KSI and KTI a length over the leg length, falling by 1 per L
/// towards its minimum (a V: its slope stays above `TUNING.circle_tie_slope` down to
/// the minimum, so no tie holds the waist up short of it).
fn synthetic_bowl(waist: &Isometry3<f64>, _stance_reach: f64) -> f64 {
    let leg = crate::gait::robot::hoap1::model().leg(Side::Left).length();
    (waist.translation.vector.z - SYNTHETIC_Z).abs() / leg
}

/// An index whose minimum lies below the reach cap: the search settles the waist at
/// that minimum (within 1 mm), not at the cap. The search's own plan is checked (no
/// knee shaping): the smooth waist lowers the waist near the legs' reach crossings
/// by the blend's deficit below the lower reach (up to 2.1 mm here) wherever the
/// search is, which keeps the knees within their jerk bound (measured: taking the
/// depth below the blend instead breaks the 1e4 rad/s^3 bound on the rolling plan).
///
/// Measured: 0.63 mm at most, above the minimum but for 1 um (ties go up; a sample
/// at rest is within about (1 + `TUNING.circle_tie_slope`) / 2 of its final step of
/// it). Until session 20 the waist ended at the cap (0.2617..0.2700 m): a sample
/// whose height any envelope changed was held at its bound for good, and a held
/// sample that the opening took far below the cap stayed held.
#[test]
fn a_synthetic_index_settles_at_its_minimum_below_the_cap() {
    let (m, spec) = hoap1_spec(|o| o.height_search = Some(HeightSearch::Index));
    let f: SyntheticIndex = synthetic_bowl;
    let probe = SearchProbe {
        synthetic: Some(f),
        skip_knee_shaping: true,
    };
    let out = plan_straight_leg_with(&m, &spec, SwingPath::Standard, &mut |_| true, probe).unwrap();
    assert_eq!(out.metrics.height_search.as_deref(), Some("index"));
    assert_eq!(out.metrics.height_stationary, Some(true));
    let z = waist_z(&out);
    let off = z
        .iter()
        .map(|z| (z - SYNTHETIC_Z).abs())
        .fold(0.0, f64::max);
    let worst = (0..z.len())
        .max_by(|&a, &b| {
            (z[a] - SYNTHETIC_Z)
                .abs()
                .total_cmp(&(z[b] - SYNTHETIC_Z).abs())
        })
        .unwrap();
    let (lo, hi) = (
        z.iter().cloned().fold(f64::INFINITY, f64::min),
        z.iter().cloned().fold(0.0, f64::max),
    );
    assert!(
        off < 1e-3,
        "waist up to {off} m from the index's minimum (sample {worst} of {}, z {lo}..{hi}, straight {:?}, {} iterations)",
        z.len(),
        out.metrics.knee_straight_fraction,
        out.metrics.iterations
    );
    // and the knees stay bent: the cap never held the waist
    assert_eq!(out.metrics.knee_straight_fraction, Some(0.0));
}

/// -Delta H acts: with `zmp_error_threshold: 0.0005` the search lowers the waist where
/// the knee is straight and the ZMP error max of its plan falls, the search's own
/// (before knee shaping) and the shaped one, which the index search makes too; and at
/// 0.001 m the shaped plan's falls as well. Measured: the search's 0.37 mm falls to
/// 0.18 mm; the shaped plans' 0.37 mm to 0.25 mm (73 iterations) and 0.35 mm. Where
/// a knee is bent the free search takes another path once the lowering changed its
/// neighbours (there the 0.0005 plan is up to 39 um higher).
#[test]
fn minus_delta_h_lowers_the_straight_knee_waist_and_the_zmp_error() {
    let searched = |f: fn(&mut PlanOptions)| {
        let (m, spec) = hoap1_spec(f);
        let probe = SearchProbe {
            skip_knee_shaping: true,
            ..Default::default()
        };
        let out =
            plan_straight_leg_with(&m, &spec, SwingPath::Standard, &mut |_| true, probe).unwrap();
        assert_eq!(out.metrics.height_search.as_deref(), Some("index"));
        (m, out)
    };
    let (m, default) = searched(|_| {});
    let (_, low) = searched(|o| o.zmp_error_threshold = Some(0.0005));
    let (zd, zl) = (waist_z(&default), waist_z(&low));
    // the largest lowering where a stance knee of the default plan is straight
    let straight = |t: usize| {
        let s = &default.trajectory.samples[t];
        Side::BOTH.iter().any(|&side| {
            s.support.is_stance(side) && knee_bend(&m, side, &s.q).to_degrees() < STRAIGHT_DEG
        })
    };
    let (t, lowered) = (0..zd.len())
        .filter(|&t| straight(t))
        .map(|t| (t, zd[t] - zl[t]))
        .fold((0, 0.0), |best, d| if d.1 > best.1 { d } else { best });
    assert!(
        lowered > 5e-5,
        "lowered by {lowered} m at most where a knee is near straight (sample {t})"
    );
    // and nowhere raised where it acts (the bent-knee samples between are the free
    // search's, whose path the lowering changes)
    let raised = (0..zd.len())
        .filter(|&t| straight(t))
        .map(|t| zl[t] - zd[t])
        .fold(0.0, f64::max);
    assert!(
        raised < 1e-6,
        "raised by {raised} m where a knee is near straight"
    );
    // (`index_plan` asserts that the index search made the shaped plan)
    let shaped_default = index_plan(|_| {}).1;
    for (default, low) in [
        (&default, low),
        (
            &shaped_default,
            index_plan(|o| o.zmp_error_threshold = Some(0.0005)).1,
        ),
        (
            &shaped_default,
            index_plan(|o| o.zmp_error_threshold = Some(0.001)).1,
        ),
    ] {
        let (ed, el) = (default.metrics.zmp_error_max_m, low.metrics.zmp_error_max_m);
        assert!(el < ed, "ZMP error max {el} m, default threshold {ed} m");
    }
}

/// Doubling the circle radius changes the course of the search (its iteration count)
/// and the waist trajectory by at least 0.1 mm somewhere (issue 14). The radius is
/// each sample's first step: hoap1's default request at r = 2 mm and 4 mm takes 30
/// and 25 iterations and the waists differ by 357 um at most. (48 um until session
/// 20, when most samples were held at the cap for good.)
#[test]
fn the_circle_radius_moves_the_waist() {
    let (_, default) = index_plan(|_| {});
    let r = default_circle_radius();
    let (_, doubled) = index_plan(|o| o.circle_radius = Some(2.0 * r));
    let (d, t) = largest_difference(&waist_z(&default), &waist_z(&doubled));
    assert!(d >= 1e-4, "{d} m at most (sample {t})");
    assert_ne!(default.metrics.iterations, doubled.metrics.iterations);
}

fn default_circle_radius() -> f64 {
    hoap1_spec(|_| {}).1.options.circle_radius.unwrap()
}

/// `index: kti` gives a different plan from `ksi` (KTI quasi-statically): a different
/// waist trajectory and joints. hoap1 default: 233 um of waist at most (38 um until
/// session 20); most stance samples are held at the reach cap, where no index is
/// evaluated, and on the others both indexes ask for a straighter knee, but they
/// tie at different points.
#[test]
fn kti_gives_a_different_plan_from_ksi() {
    let (_, ksi) = index_plan(|o| o.index = Some(KneeIndex::Ksi));
    let (_, kti) = index_plan(|o| o.index = Some(KneeIndex::Kti));
    let (d, t) = largest_difference(&waist_z(&ksi), &waist_z(&kti));
    assert!(d > 1e-5, "{d} m at most (sample {t})");
    let q_differs = ksi
        .trajectory
        .samples
        .iter()
        .zip(&kti.trajectory.samples)
        .any(|(a, b)| a.q != b.q);
    assert!(q_differs);
}

/// The history shows the search (Fig. 10): the mean waist height rises over the
/// iterations and the index means fall; at the last iteration the plan is stationary
/// (DESIGN 1.4). The baseline is the constant-height plan bit for bit.
#[test]
fn the_history_shows_the_search_and_the_baseline_is_constant_height() {
    let (m, out) = index_plan(|_| {});
    let h = &out.iterations;
    let (first, last) = (h.first().unwrap(), h.last().unwrap());
    assert!(
        last.waist_height_mean_m > first.waist_height_mean_m + 1e-3,
        "mean waist {} -> {} m",
        first.waist_height_mean_m,
        last.waist_height_mean_m
    );
    // rises: no iteration's mean falls by more than a tenth of the total rise
    let rise = last.waist_height_mean_m - first.waist_height_mean_m;
    for w in h.windows(2) {
        assert!(
            w[1].waist_height_mean_m > w[0].waist_height_mean_m - 0.1 * rise,
            "iteration {}: {} -> {} m",
            w[1].iteration,
            w[0].waist_height_mean_m,
            w[1].waist_height_mean_m
        );
    }
    let means = |f: fn(&crate::gait::output::IterationRecord) -> Option<f64>| {
        let v: Vec<f64> = h.iter().filter_map(f).collect();
        (v[0], v[v.len() - 1])
    };
    let (ksi0, ksi1) = means(|r| r.ksi_mean);
    let (kti0, kti1) = means(|r| r.kti_mean);
    assert!(ksi1 < ksi0, "KSI mean {ksi0} -> {ksi1}");
    assert!(kti1 < kti0, "KTI mean {kti0} -> {kti1}");
    let mt = &out.metrics;
    assert_eq!(mt.height_stationary, Some(true));
    assert_eq!(mt.height_step_max_m, Some(0.0));
    assert_baseline_is_the_constant_height_plan(&m, &out);
}

/// A tight loop tolerance converges by the index search: 4 steps (2,001 samples) at
/// `tolerance: 2e-5` m. The waist solve's COG accuracy is the tolerance's share per
/// sample (`convergence::cog_tolerance`); at a fixed 1e-7 m its residuals left a floor
/// near 5e-5 m in sum |e_g|, the search never converged and the plan fell back to the
/// reach ladder after 197 iterations.
#[test]
fn a_tight_tolerance_converges_by_the_index_search() {
    let m = crate::gait::robot::hoap1::model();
    let mut r = PlanRequest::default_request();
    r.gait = crate::request::GaitRequest::Regular(crate::request::RegularGait {
        steps: Some(4),
        ..Default::default()
    });
    r.options = Some(PlanOptions {
        tolerance: Some(2e-5),
        ..Default::default()
    });
    let spec = r.resolve(&m).unwrap();
    let out = plan_straight_leg(&m, &spec, SwingPath::Standard, &mut |_| true).unwrap();
    let mt = &out.metrics;
    assert_eq!(mt.height_search.as_deref(), Some("index"));
    assert!(mt.converged, "{:?}", mt.stop_reason);
    // No failed attempt: the iterations run are the plan's (and the first pass).
    assert_eq!(
        mt.iterations_run,
        mt.iterations + 1,
        "{} made the plan",
        mt.iterations
    );
    let last = out.iterations.last().unwrap();
    assert!(last.correction_sum_m < 2e-5, "{}", last.correction_sum_m);
}

/// A ZMP sweep wider than half the step (0.028 m on the default gait) converges by the
/// index search, with no failed attempt. Free samples before touch-down push down
/// against the closing there; while their Rprop steps grew though the closing undid
/// each descent, the search cycled with a period of about 6 iterations and the reach
/// ladder made the plan after 100.
#[test]
fn a_wide_zmp_sweep_converges_by_the_index_search() {
    let (_, out) = index_plan(|o| o.zmp_sweep = Some(0.028));
    let mt = &out.metrics;
    assert!(mt.converged, "{:?}", mt.stop_reason);
    assert_eq!(mt.iterations_run, mt.iterations + 1, "a failed attempt ran");
    assert!(mt.iterations <= 60, "{} iterations", mt.iterations);
}

/// A loose knee acceleration limit keeps the index search: the opening's downward
/// acceleration is capped at `TUNING.opening_accel_max_g` x g. Uncapped, hoap1's
/// default request at 5000 rad/s^2 (an opening of 0.33 g) made the search's ZMP error
/// grow each iteration until a foot was out of reach, and the plan fell back to
/// `reach:running_min_2` with a third of the knee saving. The limit stays live above
/// the cap: the knee limits still take it, so the plan differs from 2000 rad/s^2's.
#[test]
fn a_loose_knee_acceleration_limit_keeps_the_index_search() {
    let (_, loose) = index_plan(|o| o.knee_accel_limit = Some(5000.0));
    let mt = &loose.metrics;
    assert!(mt.converged, "{:?}", mt.stop_reason);
    assert_eq!(mt.iterations_run, mt.iterations + 1, "a failed attempt ran");
    let (_, looser_than_default) = index_plan(|o| o.knee_accel_limit = Some(2000.0));
    let (d, at) = largest_difference(&waist_z(&loose), &waist_z(&looser_than_default));
    assert!(
        d > 1e-7,
        "5000 and 2000 rad/s^2 give the same waist (sample {at})"
    );
}

/// `metrics.height_clamp_share` is what its doc says: the share of samples whose waist
/// is within twice the height margin of the stance legs' Eq. 21 reach at the last
/// iteration, recomputed here from the search's plan (waist and ankles of each
/// sample; the last iteration moved them by less than the loop's tolerance, so only
/// samples that close to the threshold may count differently). Not every sample: the
/// opening rounds the double-support peak and the waist comes down before each
/// touch-down, so about a quarter of the samples sit below the clamp (0.756 on this
/// request).
#[test]
fn the_clamp_share_counts_the_samples_at_the_eq21_clamp() {
    use crate::gait::robot::kinematics::max_waist_z;
    use crate::gait::robot::model::pose_xyz_rpy;
    use crate::gait::tuning::TUNING;
    let (m, spec) = hoap1_spec(|_| {});
    let probe = SearchProbe {
        skip_knee_shaping: true,
        ..Default::default()
    };
    let out = plan_straight_leg_with(&m, &spec, SwingPath::Standard, &mut |_| true, probe).unwrap();
    assert_eq!(out.metrics.height_search.as_deref(), Some("index"));
    let reported = out.metrics.height_clamp_share.unwrap();
    let samples = &out.trajectory.samples;
    let at_clamp = samples
        .iter()
        .filter(|s| {
            let rotation = pose_xyz_rpy(&s.waist).rotation;
            let reach = Side::BOTH
                .iter()
                .filter(|&&side| s.support.is_stance(side))
                .filter_map(|&side| {
                    let ankle = match side {
                        Side::Left => pose_xyz_rpy(&s.feet.left),
                        Side::Right => pose_xyz_rpy(&s.feet.right),
                    };
                    max_waist_z(&m, side, [s.waist[0], s.waist[1]], &rotation, &ankle)
                })
                .fold(f64::INFINITY, f64::min);
            s.waist[2] >= reach - 2.0 * TUNING.height_margin
        })
        .count();
    let share = at_clamp as f64 / samples.len() as f64;
    assert!(
        (share - reported).abs() < 2e-3,
        "reported {reported}, recomputed {share}"
    );
    assert!(reported > 0.5 && reported < 0.95, "{reported}");
}

/// `delta_h` and `height_smoothing_k` change the index plan they apply to (the other
/// three options have their own tests above). hoap1 default request: doubling Delta
/// H moves the waist by 122 um at most (-Delta H acts where the knee is straight and
/// the transient ZMP error is above e_th), doubling k by 43 um.
#[test]
fn delta_h_and_the_smoothing_k_move_the_waist() {
    let (_, defaults) = hoap1_spec(|_| {});
    let (delta_h, k) = (
        defaults.options.delta_h.unwrap(),
        defaults.options.height_smoothing_k.unwrap(),
    );
    let (_, default) = index_plan(|_| {});
    for (name, plan) in [
        ("delta_h", index_plan(|o| o.delta_h = Some(2.0 * delta_h)).1),
        (
            "height_smoothing_k",
            index_plan(|o| o.height_smoothing_k = Some(2.0 * k)).1,
        ),
    ] {
        let (d, t) = largest_difference(&waist_z(&default), &waist_z(&plan));
        assert!(d > 1e-5, "{name} doubled: {d} m at most (sample {t})");
    }
}
