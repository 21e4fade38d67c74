//! Planner speed (DESIGN 3), one core:
//! - `sample_iteration_100`: the convergent calculation with exactly 100 iterations
//!   on the default request; throughput is in sample-iterations (4,401 x 100), so
//!   criterion's time per element is the cost of one sample-iteration (aim <= 1 us);
//! - `default_constant_height_plan`: the whole default constant-height plan,
//!   converged (aim < 0.1 s);
//! - `sway_stage`: the sway compensation trajectory solved and sampled (aim < 1 ms).
//!
//! Straight-leg planning (issue 3), always through `planner::plan`:
//! - `straight_leg/plan_100_iterations/steps=10`: the default straight-leg request held
//!   at exactly 100 iterations (a tolerance it cannot meet), its baseline held at 100
//!   too. A straight-leg loop that does not converge falls back (the index search,
//!   then the reach envelopes of `tuning::TUNING`, the closer ones for at most
//!   `close_envelope_max_iterations`), so the plan runs 100 baseline iterations and
//!   `metrics.iterations_run` straight-leg ones; throughput counts all of them, so
//!   the time per element is one loop sample-iteration of either kind with the
//!   dynamics passes spread over them. The prelude prints the straight-leg
//!   sample-iteration alone (aim <= 5 us);
//! - `straight_leg/constant_height_plan_100_iterations`: the same request as a
//!   constant-height plan, so that the difference of the two is the straight-leg loop
//!   alone (the prelude prints that difference per sample-iteration, timed directly);
//! - `straight_leg/plan_100_iterations/steps=4|20`: the same at other walk lengths, so a
//!   reader sees the cost per sample-iteration stay flat: linear in samples x iterations;
//! - `straight_leg/default_plan`: the default straight-leg plan, converged, with its
//!   baseline (aim < 0.22 s);
//! - `straight_leg/unload_hip_plan`: the same with `waist_roll: unload_hip`, which
//!   plans it with both swing paths and keeps the cheaper (DESIGN 1.4a), so about
//!   twice the default plan.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use gaitplan::gait::pattern::constant_height;
use gaitplan::gait::pattern::convergence::{self, NoHooks};
use gaitplan::gait::pattern::sway;
use gaitplan::gait::planner;
use gaitplan::gait::robot::hoap1;
use gaitplan::gait::spec::Method;
use gaitplan::request::PlanRequest;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// The default request as `method`, `steps` steps, held at exactly `iterations` outer
/// iterations when given (a tolerance of 1e-300 m on sum |e_g| is never met).
fn spec_of(
    model: &gaitplan::gait::Model,
    method: Method,
    steps: u32,
    iterations: Option<u32>,
) -> gaitplan::gait::PlanSpec {
    let mut req = PlanRequest::default_request();
    req.method = Some(method);
    req.regular_gait_mut().unwrap().steps = Some(steps);
    if let Some(n) = iterations {
        req.options = Some(gaitplan::request::PlanOptions {
            max_iterations: Some(n),
            tolerance: Some(1e-300),
            ..Default::default()
        });
    }
    req.resolve(model).expect("valid request")
}

/// Plans `spec` and checks that a fixed-iteration plan ran every iteration (and its
/// baseline too).
fn plan_fixed(model: &gaitplan::gait::Model, spec: &gaitplan::gait::PlanSpec) -> usize {
    let out = planner::plan(model, spec, &mut |_| true).unwrap();
    let n = spec.options.max_iterations;
    assert_eq!(out.metrics.iterations, n, "the plan stopped early");
    if let Some(b) = &out.metrics.baseline {
        assert_eq!(b.iterations, n, "the baseline stopped early");
    }
    out.metrics.samples
}

/// Least wall time of `runs` calls, s.
fn least_time(runs: usize, mut f: impl FnMut()) -> f64 {
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Straight-leg loop iterations a plan of `spec` runs, failed attempts included
/// (`metrics.iterations_run`).
fn straight_leg_iterations(model: &gaitplan::gait::Model, spec: &gaitplan::gait::PlanSpec) -> u64 {
    let out = planner::plan(model, spec, &mut |_| true).unwrap();
    u64::from(out.metrics.iterations_run)
}

fn straight_leg_benches(c: &mut Criterion) {
    let model = hoap1::model();
    let sl100 = spec_of(&model, Method::StraightLeg, 10, Some(100));
    let ch100 = spec_of(&model, Method::ConstantHeight, 10, Some(100));
    let samples = plan_fixed(&model, &sl100) as u64;
    {
        let t_sl = least_time(3, || {
            plan_fixed(&model, &sl100);
        });
        let t_ch = least_time(3, || {
            plan_fixed(&model, &ch100);
        });
        let per = |t: f64, iterations: f64| t / (samples as f64 * iterations) * 1e6;
        let sl_run = straight_leg_iterations(&model, &sl100);
        let sl_iterations = (100 + sl_run) as f64;
        eprintln!(
            "straight-leg plan at 100 iterations (baseline at 100, the straight-leg loops at {} \
             over all attempts): {t_sl:.3} s = {:.3} us per sample-iteration; \
             constant-height plan at 100: {t_ch:.3} s = {:.3} us; the straight-leg loop alone: \
             {:.3} us per sample-iteration ({samples} samples; least of 3)",
            sl_run,
            per(t_sl, sl_iterations),
            per(t_ch, 100.0),
            per(t_sl - t_ch, sl_run as f64)
        );
        let default = spec_of(&model, Method::StraightLeg, 10, None);
        let out = planner::plan(&model, &default, &mut |_| true).unwrap();
        eprintln!(
            "default straight-leg plan: {} iterations (baseline {}), converged {}",
            out.metrics.iterations,
            out.metrics.baseline.as_ref().map_or(0, |b| b.iterations),
            out.metrics.converged
        );
    }

    let mut g = c.benchmark_group("straight_leg");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    for steps in [4u32, 10, 20] {
        let spec = spec_of(&model, Method::StraightLeg, steps, Some(100));
        let n = plan_fixed(&model, &spec) as u64;
        g.throughput(Throughput::Elements(
            n * (100 + straight_leg_iterations(&model, &spec)),
        ));
        g.bench_function(format!("plan_100_iterations/steps={steps}"), |b| {
            b.iter(|| black_box(plan_fixed(&model, &spec)))
        });
    }
    g.throughput(Throughput::Elements(samples * 100));
    g.bench_function("constant_height_plan_100_iterations", |b| {
        b.iter(|| black_box(plan_fixed(&model, &ch100)))
    });
    g.finish();

    let mut g = c.benchmark_group("straight_leg");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    let default = spec_of(&model, Method::StraightLeg, 10, None);
    g.bench_function("default_plan", |b| {
        b.iter(|| {
            let out = planner::plan(&model, &default, &mut |_| true).unwrap();
            assert!(out.metrics.baseline.is_some());
            black_box(out.metrics.iterations)
        })
    });
    let mut rolling = default.clone();
    rolling.options.waist_roll = gaitplan::gait::spec::WaistRoll::UnloadHip;
    g.bench_function("unload_hip_plan", |b| {
        b.iter(|| {
            let out = planner::plan(&model, &rolling, &mut |_| true).unwrap();
            assert!(out.metrics.waist_roll_max_deg > 5.0);
            black_box(out.metrics.iterations)
        })
    });
    g.finish();
}

fn default_spec() -> (gaitplan::gait::Model, gaitplan::gait::PlanSpec) {
    let model = hoap1::model();
    let mut req = PlanRequest::default_request();
    req.method = Some(Method::ConstantHeight);
    let spec = req.resolve(&model).expect("default request is valid");
    (model, spec)
}

fn benches(c: &mut Criterion) {
    let (model, spec) = default_spec();
    let prep =
        constant_height::prepare(&model, &spec, gaitplan::gait::SwingPath::Standard).unwrap();
    let samples = prep.inputs.len() as u64;

    {
        // Where the time goes: posture evaluations (IK + leg FK) per sample-iteration.
        let mut cfg =
            constant_height::constant_height_config(&spec, gaitplan::gait::Stage::Baseline);
        cfg.max_iterations = 100;
        cfg.tolerance = 0.0;
        let mut state = constant_height::sway_state(&prep, spec.options.com_height);
        let out = convergence::run(
            &model,
            &prep.bodies,
            &prep.inputs,
            &mut state,
            &cfg,
            &mut NoHooks,
            &mut |_| true,
        )
        .unwrap();
        eprintln!(
            "posture evaluations per sample-iteration: {:.3} ({} over {} samples x {} evaluated iterations)",
            out.newton_evaluations as f64 / (samples as f64 * 101.0),
            out.newton_evaluations,
            samples,
            101
        );
        let plan = planner::plan(&model, &spec, &mut |_| true).unwrap();
        eprintln!(
            "default plan: {} iterations, ZMP error RMS {:.3e} m (iteration 0: {:.3e} m)",
            plan.metrics.iterations,
            plan.metrics.zmp_error_rms_m,
            plan.iterations[0].zmp_error_rms_m
        );
    }

    let mut g = c.benchmark_group("planner");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(samples * 100));
    g.bench_function("sample_iteration_100", |b| {
        let mut cfg =
            constant_height::constant_height_config(&spec, gaitplan::gait::Stage::Baseline);
        cfg.max_iterations = 100;
        cfg.tolerance = 0.0; // never converges: exactly 100 corrections
        b.iter(|| {
            let mut state = constant_height::sway_state(&prep, spec.options.com_height);
            let out = convergence::run(
                &model,
                &prep.bodies,
                &prep.inputs,
                &mut state,
                &cfg,
                &mut NoHooks,
                &mut |_| true,
            )
            .unwrap();
            assert_eq!(out.iterations, 100);
            black_box(state.zmp[samples as usize / 2])
        })
    });
    g.finish();

    let mut g = c.benchmark_group("planner");
    g.sample_size(20).measurement_time(Duration::from_secs(5));
    g.bench_function("default_constant_height_plan", |b| {
        b.iter(|| {
            let out = planner::plan(&model, &spec, &mut |_| true).unwrap();
            assert!(out.metrics.converged && out.metrics.zmp_error_rms_m < 2e-3);
            black_box(out.metrics.iterations)
        })
    });
    g.bench_function("sway_stage", |b| {
        let mut cog = Vec::with_capacity(samples as usize);
        b.iter(|| {
            let s = sway::solve(&prep.timeline.zmp, spec.options.com_height);
            s.sample_into(spec.options.dt, samples as usize, &mut cog);
            black_box(cog[cog.len() / 2])
        })
    });
    g.finish();
}

criterion_group!(planner_benches, benches, straight_leg_benches);
criterion_main!(planner_benches);
