//! The entry point: [`plan`] dispatches a [`PlanSpec`] to the planning of its method.
//! Constant height ([`constant_height`]) is the paper's Section II; straight leg
//! ([`straight_leg`]) plans that first, as its baseline, and starts from it. A rolling
//! plan (DESIGN 1.4a) is planned with both swing paths and keeps the cheaper.

use super::output::{PlanError, PlanOutput, ProgressFn};
use super::pattern::footsteps::Timeline;
use super::pattern::{constant_height, straight_leg};
use super::robot::model::Model;
use super::spec::{Method, PlanSpec, SwingPath, WaistRoll};
use std::time::Instant;

/// Plans `spec` for `model`. Calls `progress` at least once per outer iteration;
/// when it returns `false` the plan stops with [`PlanError::Cancelled`].
///
/// A rolling plan (`waist_roll: unload_hip`, DESIGN 1.4a) is planned twice, with the
/// standard swing path and with the one made for the roll ([`SwingPath`]: it lifts
/// sooner and passes the stance foot closer): the roll waits for the swing foot to
/// rise, but a sooner lift also loads the swing leg, which pays on some robots and
/// not on others. The plan whose energy per cycle is lower is kept
/// (`metrics.swing_path` says which; where both paths are alike, the standard one is
/// planned only). A path whose plan fails gives way to the other, and where both
/// fail the standard path's error is returned. `iterations_run` counts the
/// iterations of both plans (of the kept one where the other failed, whose error
/// carries no count), `compute_s` the time of both.
pub fn plan(
    model: &Model,
    spec: &PlanSpec,
    progress: &mut ProgressFn,
) -> Result<PlanOutput, PlanError> {
    match spec.options.waist_roll {
        WaistRoll::Fixed => plan_swinging(model, spec, SwingPath::Standard, progress),
        WaistRoll::UnloadHip => plan_cheaper_swing(model, spec, progress),
    }
}

fn plan_swinging(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
    progress: &mut ProgressFn,
) -> Result<PlanOutput, PlanError> {
    match spec.method {
        Method::StraightLeg => straight_leg::plan_straight_leg(model, spec, swing_path, progress),
        Method::ConstantHeight => constant_height::plan(model, spec, swing_path, progress),
    }
}

fn plan_cheaper_swing(
    model: &Model,
    spec: &PlanSpec,
    progress: &mut ProgressFn,
) -> Result<PlanOutput, PlanError> {
    let started = Instant::now();
    let standard = plan_swinging(model, spec, SwingPath::Standard, progress);
    if matches!(standard, Err(PlanError::Cancelled)) || paths_alike(model, spec) {
        return standard;
    }
    let rolling = plan_swinging(model, spec, SwingPath::UnloadHip, progress);
    let (mut kept, other_run) = match (standard, rolling) {
        (_, Err(PlanError::Cancelled)) => return Err(PlanError::Cancelled),
        (Ok(a), Ok(b)) => {
            let (ea, eb) = (energy(&a), energy(&b));
            let (runs_a, runs_b) = (a.metrics.iterations_run, b.metrics.iterations_run);
            if eb < ea { (b, runs_a) } else { (a, runs_b) }
        }
        (Ok(a), Err(_)) => (a, 0),
        (Err(_), Ok(b)) => (b, 0),
        (Err(e), Err(_)) => return Err(e),
    };
    kept.metrics.iterations_run += other_run;
    kept.metrics.compute_s = started.elapsed().as_secs_f64();
    Ok(kept)
}

/// Whether both swing paths are alike (short steps keep the one-bump profile either
/// way, `footsteps::lift_share`, and feet whose soles touch at standing width swing
/// straight, `footsteps::swing_inset`), so the rolling one would plan the same again.
fn paths_alike(model: &Model, spec: &PlanSpec) -> bool {
    let phases = |path| Timeline::build(model, spec, path).map(|t| t.phases);
    matches!(
        (phases(SwingPath::Standard), phases(SwingPath::UnloadHip)),
        (Ok(a), Ok(b)) if a == b
    )
}

/// The energy per cycle a plan is judged by, J (+inf where it has none).
fn energy(out: &PlanOutput) -> f64 {
    out.metrics.energy_per_cycle_j.unwrap_or(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::output::StopReason;
    use crate::gait::robot::hoap1;
    use crate::request::PlanRequest;

    /// The default straight-leg request on hoap1 converges within the DESIGN 1.4
    /// bounds (ZMP error RMS <= max(1.5 x baseline, 2 mm), ZMP >= 5 mm inside the
    /// support polygon), moves the waist up and down, nearly stretches the knee, and its
    /// baseline is bit-for-bit the `constant_height` plan of the same request.
    #[test]
    fn default_straight_leg_plan_converges_next_to_its_baseline() {
        let m = hoap1::model();
        let r = PlanRequest::default_request();
        let spec = r.resolve(&m).unwrap();
        assert_eq!(spec.method, Method::StraightLeg);
        let out = plan(&m, &spec, &mut |_| true).unwrap();
        let met = &out.metrics;
        let base = met.baseline.as_deref().unwrap();
        assert_eq!(met.stop_reason, StopReason::Converged);
        assert!(met.zmp_error_rms_m <= (1.5 * base.zmp_error_rms_m).max(0.002));
        assert!(met.zmp_margin_min_m >= 0.005, "{}", met.zmp_margin_min_m);
        assert!(met.waist_height_max_m - met.waist_height_min_m > 0.005);
        assert!(met.knee_bend_min_deg < 3.0, "{}", met.knee_bend_min_deg);
        assert!(met.knee_bend_min_deg < base.knee_bend_min_deg);

        let mut ch = r.clone();
        ch.method = Some(Method::ConstantHeight);
        let ch_spec = ch.resolve(&m).unwrap();
        let ch_out = plan(&m, &ch_spec, &mut |_| true).unwrap();
        assert_eq!(out.baseline.unwrap().trajectory, ch_out.trajectory);
        assert_eq!(ch_out.metrics.energy_per_cycle_j, base.energy_per_cycle_j);
        assert!(ch_out.metrics.energy_per_cycle_j.is_some());
    }

    /// README "Drives": a plan beyond its drive fails, naming the joint, the rating and
    /// the value, for either method. hoap1's hip roll asks 2.56 N m; a gearhead rated
    /// 2 N m intermittent cannot give it.
    #[test]
    fn a_plan_beyond_its_drive_fails_naming_the_joint() {
        use crate::gait::output::DriveRating;
        let mut m = hoap1::model();
        for d in &mut m.drives {
            d.gear_intermittent_torque = Some(2.0);
        }
        for method in [Method::StraightLeg, Method::ConstantHeight] {
            let mut r = PlanRequest::default_request();
            r.method = Some(method);
            let spec = r.resolve(&m).unwrap();
            match plan(&m, &spec, &mut |_| true) {
                Err(e @ PlanError::Drive { .. }) => {
                    let PlanError::Drive {
                        joint,
                        rating,
                        value,
                        limit,
                        time_s,
                    } = &e
                    else {
                        unreachable!()
                    };
                    assert!(joint.ends_with("hip_roll"), "{e}");
                    assert_eq!(*rating, DriveRating::PeakTorque);
                    assert!(*value > 2.5 && *limit == 2.0 && time_s.is_finite(), "{e}");
                    assert!(
                        e.to_string().contains("hip_roll") && e.to_string().contains("at t = ")
                    );
                }
                other => panic!("{method:?}: expected a drive failure, got {other:?}"),
            }
        }
        // the same robot on its own drive plans
        let spec = PlanRequest::default_request()
            .resolve(&hoap1::model())
            .unwrap();
        let out = plan(&hoap1::model(), &spec, &mut |_| true).unwrap();
        assert!(out.metrics.motor_peak_torque_ratio.unwrap() <= 1.0);
    }

    /// Metrics stored before the rename name the field `swing_lift` and the rolling
    /// plan's path `sooner`: they read as `swing_path: unload_hip`.
    #[test]
    fn metrics_stored_as_swing_lift_read_as_swing_path() {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.regular_gait_mut().unwrap().steps = Some(2);
        let out = plan(&m, &r.resolve(&m).unwrap(), &mut |_| true).unwrap();
        let mut stored = serde_json::to_value(&out.metrics).unwrap();
        let fields = stored.as_object_mut().unwrap();
        assert_eq!(fields.remove("swing_path"), Some("standard".into()));
        fields.insert("swing_lift".into(), "sooner".into());
        let read: crate::gait::output::Metrics = serde_json::from_value(stored).unwrap();
        assert_eq!(read.swing_path, SwingPath::UnloadHip);
    }

    /// A rolling plan whose two swing paths are alike is planned once, with the
    /// standard path: steps too short for the lifts to differ (both keep the one-bump
    /// profile) at a step width of the foot's width, where the soles touch and no path
    /// may pass the stance foot closer.
    #[test]
    fn a_rolling_plan_of_alike_swing_paths_is_planned_once() {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        let gait = r.regular_gait_mut().unwrap();
        gait.step_length = Some(0.01);
        gait.step_width = Some(m.foot.width);
        r.options = Some(crate::request::PlanOptions {
            waist_roll: Some(WaistRoll::UnloadHip),
            ..Default::default()
        });
        let spec = r.resolve(&m).unwrap();
        let once =
            straight_leg::plan_straight_leg(&m, &spec, SwingPath::Standard, &mut |_| true).unwrap();
        let mut calls = 0;
        let kept = plan(&m, &spec, &mut |_| {
            calls += 1;
            true
        })
        .unwrap();
        assert_eq!(kept.metrics.swing_path, SwingPath::Standard);
        assert_eq!(kept.trajectory, once.trajectory);
        assert_eq!(kept.metrics.iterations_run, once.metrics.iterations_run);
        assert!(kept.metrics.waist_roll_max_deg > 5.0);
        // and the default steps' paths differ, so they are planned with both
        let gait = r.regular_gait_mut().unwrap();
        gait.step_length = None;
        gait.step_width = None;
        let mut twice = 0;
        let spec = r.resolve(&m).unwrap();
        let _ = plan(&m, &spec, &mut |_| {
            twice += 1;
            true
        });
        assert!(twice > calls, "{twice} progress calls against {calls}");
    }
}
