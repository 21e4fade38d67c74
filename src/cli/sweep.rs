//! `gaitplan sweep`: how the saving of straight-legged walking depends on the baseline
//! it is compared with (issue 3). For each standing knee bend b of the constant-height
//! baseline (`options.baseline_knee_bend_deg = b`, which sets the baseline's COG
//! height) it runs the full straight-leg plan, which plans its own baseline at that
//! bend, and reports the energy of one walking cycle of both at c/2, c and 2c (c the
//! motor constant R / (K_t G)^2) with the saving `1 - straight_leg / baseline`, and the
//! saving in knee torque RMS. Then it finds by bisection the bend at which the saving
//! at c reaches zero.
//!
//! JSON on stdout, a table on stderr. Exit codes: 0 at least one bend planned, 1 none
//! did, 2 bad arguments or request.

use super::plan::{print_validation, read_request, select_model};
use super::table::render;
use crate::gait::output::{Metrics, Stage};
use crate::gait::planner;
use crate::gait::robot::model::{Model, Side};
use crate::gait::spec::Method;
use crate::request::{PlanOptions, PlanRequest};
use serde::Serialize;
use std::path::PathBuf;

/// The bisection for the zero-saving bend stops when its bracket is this narrow, deg.
pub const ZERO_SAVING_TOLERANCE_DEG: f64 = 0.5;
/// Resolution of the search for the smallest bend the request validation accepts, deg
/// (validation is cheap: no planning).
const VALID_BEND_TOLERANCE_DEG: f64 = 0.01;

#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Plan request JSON (DESIGN section 2, `PlanRequest`); the default request when
    /// absent. Its `options.baseline_knee_bend_deg` is replaced by each bend of
    /// `--bends`; it must not set `options.com_height` (that would fix the baseline's
    /// height whatever the bend).
    #[arg(long, value_name = "FILE")]
    pub request: Option<PathBuf>,
    /// Built-in robot name; overrides the request's.
    #[arg(long, value_name = "NAME")]
    pub robot: Option<String>,
    /// A robot from URDF instead of a built-in (as `gaitplan plan --robot-urdf`).
    #[arg(long, value_name = "FILE", conflicts_with = "robot")]
    pub robot_urdf: Option<PathBuf>,
    /// Standing knee bends of the baselines, deg, comma-separated.
    #[arg(long, value_name = "DEG,DEG,...", value_parser = parse_bends, default_value = "20,40,60")]
    pub bends: Bends,
    /// Sweep `options.waist_roll_limit_deg` instead (DESIGN 1.4a): each limit, deg,
    /// plans `waist_roll: unload_hip` at the request's baseline bend; 0 = the fixed
    /// attitude, the reference. Comma-separated; `--bends` is then not used.
    #[arg(long, value_name = "DEG,DEG,...", value_parser = super::sweep_roll::parse_roll_limits)]
    pub roll_limits: Option<super::sweep_roll::RollLimits>,
    /// Sweep `options.zmp_sweep` instead (DESIGN 1.1): each value, m, plans the
    /// straight-leg plan with its baseline at the request's baseline bend and reports
    /// the knees' energy saving with the rest. Comma-separated; `--bends` is then not
    /// used.
    #[arg(long, value_name = "M,M,...", value_parser = super::sweep_zmp::parse_zmp_sweeps, conflicts_with = "roll_limits")]
    pub zmp_sweeps: Option<super::sweep_zmp::ZmpSweeps>,
}

/// The baseline knee bends of a sweep, deg, ascending, distinct.
#[derive(Clone, Debug, PartialEq)]
pub struct Bends(pub Vec<f64>);

/// Parses `--bends`: comma-separated finite positive numbers of degrees, distinct; the
/// result is sorted ascending. The request validation checks the range per bend.
pub fn parse_bends(text: &str) -> Result<Bends, String> {
    parse_degree_list(text, |part, b| {
        (b.is_finite() && b > 0.0).then_some(()).ok_or_else(|| {
            format!("{part} deg: a knee bend must be a finite number of degrees above 0")
        })
    })
    .map(Bends)
}

/// A comma-separated list of degrees (`--bends`, `--roll-limits`): see
/// [`parse_number_list`].
pub fn parse_degree_list(
    text: &str,
    valid: impl Fn(&str, f64) -> Result<(), String>,
) -> Result<Vec<f64>, String> {
    parse_number_list(text, Unit::DEGREES, valid)
}

/// The unit of a list argument, as its messages name it.
pub struct Unit {
    /// "deg", "m".
    pub symbol: &'static str,
    /// "degrees", "metres".
    pub plural: &'static str,
    /// An example list, "20,40,60".
    pub example: &'static str,
}

impl Unit {
    pub const DEGREES: Unit = Unit {
        symbol: "deg",
        plural: "degrees",
        example: "20,40,60",
    };
}

/// A comma-separated list of numbers in `unit`: each entry a number that `valid`
/// accepts (it gets the entry's text and value and says why not), none empty, none
/// twice; sorted ascending.
pub fn parse_number_list(
    text: &str,
    unit: Unit,
    valid: impl Fn(&str, f64) -> Result<(), String>,
) -> Result<Vec<f64>, String> {
    let mut out: Vec<f64> = Vec::new();
    for part in text.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(format!(
                "empty entry in '{text}': give {} separated by commas, e.g. {}",
                unit.plural, unit.example
            ));
        }
        let v: f64 = part
            .parse()
            .map_err(|_| format!("'{part}' is not a number of {}", unit.plural))?;
        valid(part, v)?;
        if out.contains(&v) {
            return Err(format!("{part} {} is given twice", unit.symbol));
        }
        out.push(v);
    }
    out.sort_by(f64::total_cmp);
    Ok(out)
}

/// Bisection for the boundary of a predicate that is false at `lo` and true at `hi`
/// (the caller knows both): halves the bracket until it is at most `tolerance` wide
/// and returns it, `(false end, true end)`. Assumes one change of the predicate in the
/// bracket; with several it finds one of them.
pub fn bisect(
    mut lo: f64,
    mut hi: f64,
    tolerance: f64,
    mut above: impl FnMut(f64) -> bool,
) -> (f64, f64) {
    while (hi - lo).abs() > tolerance {
        let mid = 0.5 * (lo + hi);
        if above(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (lo, hi)
}

/// Baseline energy, straight-leg energy and the saving `100 (1 - straight_leg /
/// baseline)` in percent.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Saving {
    pub baseline: Option<f64>,
    pub straight_leg: Option<f64>,
    pub saving_pct: Option<f64>,
}

impl Saving {
    pub fn of(baseline: Option<f64>, straight_leg: Option<f64>) -> Self {
        Saving {
            baseline,
            straight_leg,
            saving_pct: saving_percent(baseline, straight_leg),
        }
    }
}

/// `100 (1 - straight_leg / baseline)`; `None` unless both are finite and the baseline
/// is positive.
pub fn saving_percent(baseline: Option<f64>, straight_leg: Option<f64>) -> Option<f64> {
    match (baseline, straight_leg) {
        (Some(b), Some(p)) if b > 0.0 && b.is_finite() && p.is_finite() => {
            Some(100.0 * (1.0 - p / b))
        }
        _ => None,
    }
}

/// The figures of one planned bend.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Figures {
    /// J, at c/2.
    pub energy_per_cycle_half_c_j: Saving,
    /// J, at c.
    pub energy_per_cycle_j: Saving,
    /// J, at 2c.
    pub energy_per_cycle_double_c_j: Saving,
    /// N m.
    pub knee_torque_rms_nm: Saving,
    /// Outer iterations of the straight-leg loop and of the baseline's.
    pub iterations: u32,
    pub baseline_iterations: u32,
    pub converged: bool,
}

impl Figures {
    /// The figures of a straight-leg plan's metrics (with its baseline).
    pub fn of(m: &Metrics) -> Option<Self> {
        let b = m.baseline.as_deref()?;
        Some(Figures {
            energy_per_cycle_half_c_j: Saving::of(
                b.energy_per_cycle_half_c_j,
                m.energy_per_cycle_half_c_j,
            ),
            energy_per_cycle_j: Saving::of(b.energy_per_cycle_j, m.energy_per_cycle_j),
            energy_per_cycle_double_c_j: Saving::of(
                b.energy_per_cycle_double_c_j,
                m.energy_per_cycle_double_c_j,
            ),
            knee_torque_rms_nm: Saving::of(b.knee_torque_rms_nm, m.knee_torque_rms_nm),
            iterations: m.iterations,
            baseline_iterations: b.iterations,
            converged: m.converged,
        })
    }
}

/// One bend of the sweep: its figures, or why its plan failed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    pub baseline_knee_bend_deg: f64,
    #[serde(flatten)]
    pub figures: Option<Figures>,
    pub error: Option<String>,
}

impl Row {
    /// The saving at c, percent, when the plan succeeded and has a walking cycle.
    pub fn saving_at_c(&self) -> Option<f64> {
        self.figures.as_ref()?.energy_per_cycle_j.saving_pct
    }
}

/// Where the saving at c reaches zero.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ZeroSaving {
    /// The middle of the final bracket, deg; `null` when there is none, with `reason`.
    pub zero_saving_bend_deg: Option<f64>,
    /// `[saving <= 0, saving > 0]` ends of the final bracket, deg.
    pub zero_saving_bracket_deg: Option<[f64; 2]>,
    #[serde(rename = "zero_saving_reason")]
    pub reason: Option<String>,
    /// The smallest bend the request validation accepts (found by bisection on the
    /// validation itself), deg; the lower end of the search.
    pub lowest_valid_bend_deg: Option<f64>,
    /// Every bend the search planned beyond `--bends`, in order.
    pub probes: Vec<Row>,
}

/// The whole sweep, as printed on stdout.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepReport {
    pub robot: String,
    /// The model's motor constant c = R / (K_t G)^2, W / (N m)^2.
    pub motor_constant_c: f64,
    pub rows: Vec<Row>,
    #[serde(flatten)]
    pub zero: ZeroSaving,
}

/// `req` with the baseline bend `bend_deg` and the straight-leg method.
fn request_at(req: &PlanRequest, bend_deg: f64) -> PlanRequest {
    let mut r = req.clone();
    r.method = Some(Method::StraightLeg);
    let mut o: PlanOptions = r.options.take().unwrap_or_default();
    o.baseline_knee_bend_deg = Some(bend_deg);
    r.options = Some(o);
    r
}

/// The validation's complaints about `req` at `bend_deg`, one string; `None` if valid.
fn invalid_at(model: &Model, req: &PlanRequest, bend_deg: f64) -> Option<String> {
    request_at(req, bend_deg).resolve(model).err().map(|e| {
        e.0.iter()
            .map(|f| format!("{}: {}", f.field, f.reason))
            .collect::<Vec<_>>()
            .join("; ")
    })
}

/// Plans the straight-leg plan (and its baseline) at `bend_deg`.
pub fn plan_row(model: &Model, req: &PlanRequest, bend_deg: f64) -> Row {
    let result = plan_metrics(model, &request_at(req, bend_deg))
        .and_then(|m| Figures::of(&m).ok_or_else(|| "the plan has no baseline".to_string()));
    match result {
        Ok(f) => Row {
            baseline_knee_bend_deg: bend_deg,
            figures: Some(f),
            error: None,
        },
        Err(e) => Row {
            baseline_knee_bend_deg: bend_deg,
            figures: None,
            error: Some(e),
        },
    }
}

pub use crate::gait::robot::model::{HIP_ROLL, KNEE};

/// Both legs' energy per cycle at c of leg-chain joint `k` (e.g. [`KNEE`]), J; `None`
/// without a walking cycle.
pub fn legs_joint_energy(model: &Model, m: &Metrics, k: usize) -> Option<f64> {
    let per_joint = m.joint_energy_per_cycle_j.as_ref()?;
    let names = model.joint_names();
    Side::BOTH
        .iter()
        .map(|&s| per_joint.get(&names[model.leg(s).q_indices[k]]).copied())
        .sum()
}

/// Plans `req`; its metrics, or why it is invalid or failed (and in which stage).
pub fn plan_metrics(model: &Model, req: &PlanRequest) -> Result<Metrics, String> {
    req.resolve(model)
        .map_err(|e| {
            e.0.iter()
                .map(|f| format!("invalid request: {}: {}", f.field, f.reason))
                .collect::<Vec<_>>()
                .join("; ")
        })
        .and_then(|spec| {
            // The last stage the planner reported tells which plan failed: the
            // baseline's or the straight-leg one's.
            let mut stage = None;
            planner::plan(model, &spec, &mut |p| {
                stage = Some(p.stage);
                true
            })
            .map_err(|e| {
                let stage = match stage {
                    Some(Stage::Baseline) => "in the baseline stage",
                    Some(Stage::StraightLeg) => "in or after the straight_leg stage",
                    Some(Stage::Dynamics) => "in the dynamics stage",
                    None => "before the first iteration",
                };
                format!("planning failed {stage}: {e}")
            })
        })
        .map(|out| out.metrics)
}

/// The smallest bend at most `valid_bend` that the request validation accepts, to
/// `VALID_BEND_TOLERANCE_DEG` (validity is monotone in the bend: the range's lower end
/// and the legs' reach, which a deeper bend only helps).
fn lowest_valid_bend(model: &Model, req: &PlanRequest, valid_bend: f64) -> f64 {
    if invalid_at(model, req, 0.0).is_none() {
        return 0.0;
    }
    bisect(0.0, valid_bend, VALID_BEND_TOLERANCE_DEG, |b| {
        invalid_at(model, req, b).is_none()
    })
    .1
}

/// Finds the bend at which the saving at c reaches zero, given the rows of `--bends`
/// (ascending) and `evaluate`, which plans one more bend. The bracket's upper end is
/// the smallest bend of the rows with a positive saving; its lower end the largest
/// row below it with a saving <= 0, else `lowest_valid` (the smallest bend the
/// validation accepts). A bend whose plan fails counts as "not positive" in the
/// bisection; if the bracket closes on a failed plan rather than a non-positive
/// saving, the search says so instead of calling that boundary a zero.
pub fn find_zero_saving(
    rows: &[Row],
    lowest_valid: impl FnOnce(f64) -> f64,
    mut evaluate: impl FnMut(f64) -> Row,
) -> ZeroSaving {
    let mut zero = ZeroSaving {
        zero_saving_bend_deg: None,
        zero_saving_bracket_deg: None,
        reason: None,
        lowest_valid_bend_deg: None,
        probes: Vec::new(),
    };
    let Some(hi_row) = rows
        .iter()
        .find(|r| r.saving_at_c().is_some_and(|s| s > 0.0))
    else {
        zero.reason = Some(if rows.iter().all(|r| r.saving_at_c().is_none()) {
            "no bend of --bends gave a saving at c (see the rows' errors)".into()
        } else {
            "the saving at c is not positive at any bend of --bends: the zero lies above \
             the largest; give larger --bends"
                .into()
        });
        return zero;
    };
    let hi = hi_row.baseline_knee_bend_deg;
    let known_lo = rows
        .iter()
        .filter(|r| r.baseline_knee_bend_deg < hi && r.saving_at_c().is_some_and(|s| s <= 0.0))
        .map(|r| r.baseline_knee_bend_deg)
        .next_back();
    let lo = match known_lo {
        Some(b) => b,
        None => {
            let lowest = lowest_valid(hi);
            zero.lowest_valid_bend_deg = Some(lowest);
            if lowest >= hi {
                zero.reason = Some(format!(
                    "the saving at c is positive down to {hi} deg, the lowest bend the request \
                     validation accepts"
                ));
                return zero;
            }
            let row = evaluate(lowest);
            let positive = row.saving_at_c().is_some_and(|s| s > 0.0);
            let saving = row.saving_at_c();
            zero.probes.push(row);
            if positive {
                zero.reason = Some(format!(
                    "the saving at c is positive everywhere down to the lowest bend the request \
                     validation accepts, {lowest:.2} deg (saving {:.1} %)",
                    saving.unwrap_or(f64::NAN)
                ));
                return zero;
            }
            lowest
        }
    };
    let (lo, hi) = bisect(lo, hi, ZERO_SAVING_TOLERANCE_DEG, |b| {
        let row = evaluate(b);
        let positive = row.saving_at_c().is_some_and(|s| s > 0.0);
        zero.probes.push(row);
        positive
    });
    let lo_row = rows
        .iter()
        .chain(&zero.probes)
        .find(|r| r.baseline_knee_bend_deg == lo)
        .expect("the bracket's ends are rows or probes");
    match (&lo_row.error, lo_row.saving_at_c()) {
        (None, Some(_)) => {
            zero.zero_saving_bend_deg = Some(0.5 * (lo + hi));
            zero.zero_saving_bracket_deg = Some([lo, hi]);
        }
        (error, _) => {
            zero.reason = Some(format!(
                "the saving at c is positive down to {hi:.2} deg; below it the plan gives no \
                 saving to compare (at {lo:.2} deg: {})",
                error.as_deref().unwrap_or("no walking cycle")
            ));
        }
    }
    zero
}

/// The sweep over `bends` (ascending) for `req` on `model`, with the zero search.
pub fn sweep(model: &Model, req: &PlanRequest, bends: &[f64]) -> SweepReport {
    let rows: Vec<Row> = bends.iter().map(|&b| plan_row(model, req, b)).collect();
    let zero = find_zero_saving(
        &rows,
        |valid| lowest_valid_bend(model, req, valid),
        |b| plan_row(model, req, b),
    );
    SweepReport {
        robot: model.name.clone(),
        motor_constant_c: model.motor.joule_constant(),
        rows,
        zero,
    }
}

fn fmt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => "-".into(),
    }
}

/// The human table of a sweep (stderr).
pub fn human(report: &SweepReport) -> String {
    let mut header = vec!["bend (deg)".to_string()];
    for c in ["c/2", "c", "2c"] {
        header.push(format!("base {c} (J)"));
        header.push(format!("straight {c} (J)"));
        header.push("saving".into());
    }
    header.extend(["knee RMS base (N m)", "straight (N m)", "saving"].map(String::from));
    let pct = |v: Option<f64>| v.map_or("-".into(), |s| format!("{s:.1} %"));
    let table_rows: Vec<Vec<String>> = report
        .rows
        .iter()
        .chain(&report.zero.probes)
        .map(|r| {
            let mut cells = vec![format!("{:.2}", r.baseline_knee_bend_deg)];
            let f = r.figures.as_ref();
            if let Some(s) = f.map(|f| {
                [
                    &f.energy_per_cycle_half_c_j,
                    &f.energy_per_cycle_j,
                    &f.energy_per_cycle_double_c_j,
                    &f.knee_torque_rms_nm,
                ]
            }) {
                for (k, saving) in s.iter().enumerate() {
                    let d = if k == 3 { 3 } else { 2 };
                    cells.push(fmt(saving.baseline, d));
                    cells.push(fmt(saving.straight_leg, d));
                    cells.push(pct(saving.saving_pct));
                }
            }
            cells.resize(header.len(), "-".into());
            cells
        })
        .collect();
    let mut out = format!(
        "Saving of straight-legged walking against constant-height baselines, {} \
         (c = {:.3} W/(N m)^2; saving = 1 - straight-leg / baseline; the rows after \
         the first {} are the bisection's)\n",
        report.robot,
        report.motor_constant_c,
        report.rows.len()
    );
    out.push_str(&render(&header, &table_rows));
    for r in report.rows.iter().chain(&report.zero.probes) {
        if let Some(e) = &r.error {
            out.push_str(&format!("at {:.2} deg: {e}\n", r.baseline_knee_bend_deg));
        }
    }
    match (
        report.zero.zero_saving_bend_deg,
        report.zero.zero_saving_bracket_deg,
        &report.zero.reason,
    ) {
        (Some(b), Some([lo, hi]), _) => out.push_str(&format!(
            "the saving at c reaches zero at a baseline bend of {b:.2} deg (between {lo:.2} and \
             {hi:.2} deg, bisection to {ZERO_SAVING_TOLERANCE_DEG} deg)\n"
        )),
        (_, _, Some(reason)) => out.push_str(&format!("no zero-saving bend: {reason}\n")),
        _ => {}
    }
    out
}

/// Runs the command; returns the process exit code.
pub fn run(args: &SweepArgs) -> i32 {
    let mut req = match read_request(args.request.as_deref()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("gaitplan sweep: --request: {e}");
            return 2;
        }
    };
    if let Some(r) = &args.robot {
        req.robot = Some(r.clone());
    }
    if req.options.as_ref().is_some_and(|o| o.com_height.is_some()) {
        eprintln!(
            "gaitplan sweep: --request sets options.com_height, which fixes the baseline's COG \
             height whatever options.baseline_knee_bend_deg says; the sweep varies the bend: \
             remove com_height"
        );
        return 2;
    }
    if req.method == Some(Method::ConstantHeight) {
        eprintln!(
            "gaitplan sweep: note: the request's method constant_height is replaced by \
             straight_leg (each straight-leg plan plans its constant-height baseline)"
        );
    }
    let model = match select_model(&mut req, args.robot_urdf.as_deref()) {
        Ok(m) => m,
        Err(code) => return code,
    };
    if let Some(limits) = &args.roll_limits {
        return run_roll(&model, &req, &limits.0);
    }
    if let Some(sweeps) = &args.zmp_sweeps {
        return run_zmp(&model, &req, &sweeps.0);
    }
    // The request must be valid apart from the bend, and every bend valid, before
    // anything is planned.
    let bends = &args.bends.0;
    if let Err(e) = request_at(&req, bends[0]).resolve(&model) {
        let only_bend =
            e.0.iter()
                .all(|f| f.field == "options.baseline_knee_bend_deg");
        if !only_bend {
            print_validation(&e);
            return 2;
        }
    }
    for &b in bends {
        if let Some(why) = invalid_at(&model, &req, b) {
            eprintln!("gaitplan sweep: --bends: {b} deg is not a valid baseline bend: {why}");
            return 2;
        }
    }
    let report = sweep(&model, &req, bends);
    let planned = report.rows.iter().any(|r| r.figures.is_some());
    emit(&report, &human(&report), planned)
}

/// The report as JSON on stdout and its table on stderr; exit status 1 when no row
/// planned (or the report cannot be encoded), else 0.
fn emit(report: &impl Serialize, table: &str, planned: bool) -> i32 {
    match serde_json::to_string(report) {
        Ok(s) => println!("{s}"),
        Err(e) => {
            eprintln!("gaitplan sweep: cannot encode the report: {e}");
            return 1;
        }
    }
    eprint!("{table}");
    if planned { 0 } else { 1 }
}

/// `--roll-limits`: every limit valid before anything is planned; JSON on stdout, the
/// table on stderr.
fn run_roll(model: &Model, req: &PlanRequest, limits: &[f64]) -> i32 {
    use super::sweep_roll::{human, request_with_roll, sweep_roll};
    for &l in limits {
        if let Err(e) = request_with_roll(req, l).resolve(model) {
            print_validation(&e);
            return 2;
        }
    }
    let report = sweep_roll(model, req, limits);
    let planned = report.rows.iter().any(|r| r.figures.is_some());
    emit(&report, &human(&report), planned)
}

/// `--zmp-sweeps`: every value valid before anything is planned; JSON on stdout, the
/// table on stderr.
fn run_zmp(model: &Model, req: &PlanRequest, sweeps: &[f64]) -> i32 {
    use super::sweep_zmp::{human, request_with_sweep, sweep_zmp};
    for &s in sweeps {
        if let Err(e) = request_with_sweep(req, s).resolve(model) {
            print_validation(&e);
            return 2;
        }
    }
    let report = sweep_zmp(model, req, sweeps);
    let planned = report.rows.iter().any(|r| r.figures.is_some());
    emit(&report, &human(&report), planned)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::robot::hoap1;

    #[test]
    fn bends_parse_sorted_and_bad_ones_are_named() {
        assert_eq!(
            parse_bends("20,40,60").unwrap(),
            Bends(vec![20.0, 40.0, 60.0])
        );
        assert_eq!(parse_bends(" 60, 12.5 ").unwrap(), Bends(vec![12.5, 60.0]));
        let err = |s: &str| parse_bends(s).unwrap_err();
        assert!(
            err("20,abc").contains("'abc' is not a number"),
            "{}",
            err("20,abc")
        );
        assert!(err("20,,40").contains("empty entry"));
        assert!(err("").contains("empty entry"));
        assert!(err("-5").contains("above 0"));
        assert!(err("0").contains("above 0"));
        assert!(err("inf").contains("finite"));
        assert!(err("NaN").contains("finite"));
        assert!(err("20,20").contains("twice"));
    }

    #[test]
    fn bad_bends_exit_2_naming_the_argument() {
        use clap::Parser;
        let e =
            crate::cli::Cli::try_parse_from(["gaitplan", "sweep", "--bends", "20,x"]).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let text = e.to_string();
        assert!(text.contains("--bends") && text.contains("'x'"), "{text}");
        // a number the request validation rejects: exit 2 before any planning
        let args = SweepArgs {
            request: None,
            robot: None,
            robot_urdf: None,
            bends: parse_bends("20,500").unwrap(),
            roll_limits: None,
            zmp_sweeps: None,
        };
        assert_eq!(run(&args), 2);
        // the same for `--zmp-sweeps`: a sweep beyond half the sole, and a word
        let args = SweepArgs {
            zmp_sweeps: Some(crate::cli::sweep_zmp::parse_zmp_sweeps("0.01,0.06").unwrap()),
            bends: parse_bends("40").unwrap(),
            ..args
        };
        assert_eq!(run(&args), 2);
        let e = crate::cli::Cli::try_parse_from(["gaitplan", "sweep", "--zmp-sweeps", "0.01,x"])
            .unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("--zmp-sweeps"), "{e}");
    }

    /// Bisection on a monotone synthetic saving, 30 (b - 12.3) / b percent: zero at
    /// 12.3 deg.
    #[test]
    fn bisection_brackets_the_zero_of_a_monotone_function() {
        let saving = |b: f64| 30.0 * (b - 12.3) / b;
        let mut calls = 0;
        let (lo, hi) = bisect(1.0, 40.0, 0.5, |b| {
            calls += 1;
            saving(b) > 0.0
        });
        assert!(lo <= 12.3 && 12.3 <= hi, "{lo}..{hi}");
        assert!(hi - lo <= 0.5 && hi - lo > 0.25);
        // 39 deg halved to 0.5 deg: 7 halvings
        assert_eq!(calls, 7);
        assert!(saving(lo) <= 0.0 && saving(hi) > 0.0);
    }

    fn synthetic(bend: f64, saving: impl Fn(f64) -> Option<f64>) -> Row {
        let figures = saving(bend).map(|s| Figures {
            energy_per_cycle_half_c_j: Saving::of(Some(1.0), Some(1.0)),
            energy_per_cycle_j: Saving::of(Some(100.0), Some(100.0 - s)),
            energy_per_cycle_double_c_j: Saving::of(Some(1.0), Some(1.0)),
            knee_torque_rms_nm: Saving::of(Some(1.0), Some(1.0)),
            iterations: 1,
            baseline_iterations: 1,
            converged: true,
        });
        Row {
            baseline_knee_bend_deg: bend,
            error: figures
                .is_none()
                .then(|| "planning failed: synthetic".to_string()),
            figures,
        }
    }

    #[test]
    fn zero_search_uses_the_rows_then_the_lowest_valid_bend() {
        let s = |b: f64| Some(b - 12.3);
        let rows: Vec<Row> = [20.0, 40.0].map(|b| synthetic(b, s)).into();
        let z = find_zero_saving(&rows, |_| 1.0, |b| synthetic(b, s));
        let b = z.zero_saving_bend_deg.expect("a zero");
        let [lo, hi] = z.zero_saving_bracket_deg.unwrap();
        assert!(lo <= 12.3 && 12.3 <= hi && hi - lo <= 0.5, "{z:?}");
        assert_eq!(b, 0.5 * (lo + hi));
        assert_eq!(z.lowest_valid_bend_deg, Some(1.0));
        assert_eq!(z.probes[0].baseline_knee_bend_deg, 1.0);
        // a row with a non-positive saving below the first positive one is the lower end
        let rows: Vec<Row> = [10.0, 20.0].map(|b| synthetic(b, s)).into();
        let z = find_zero_saving(&rows, |_| panic!("not needed"), |b| synthetic(b, s));
        assert!(
            z.probes
                .iter()
                .all(|p| (10.0..20.0).contains(&p.baseline_knee_bend_deg))
        );
        assert!(z.zero_saving_bend_deg.is_some());
        // positive down to the lowest valid bend: no number
        let pos = |b: f64| Some(b + 1.0);
        let rows: Vec<Row> = [20.0].map(|b| synthetic(b, pos)).into();
        let z = find_zero_saving(&rows, |_| 1.0, |b| synthetic(b, pos));
        assert_eq!(z.zero_saving_bend_deg, None);
        assert!(z.reason.unwrap().contains("positive everywhere down to"));
        // never positive: the zero is above the bends
        let neg = |_: f64| Some(-1.0);
        let rows: Vec<Row> = [20.0].map(|b| synthetic(b, neg)).into();
        let z = find_zero_saving(&rows, |_| 1.0, |b| synthetic(b, neg));
        assert!(z.reason.unwrap().contains("not positive at any bend"));
        // plans fail below 8 deg and the saving is positive above: the boundary is a
        // failure, not a zero
        let fails = |b: f64| (b >= 8.0).then_some(5.0);
        let rows: Vec<Row> = [20.0].map(|b| synthetic(b, fails)).into();
        let z = find_zero_saving(&rows, |_| 1.0, |b| synthetic(b, fails));
        assert_eq!(z.zero_saving_bend_deg, None);
        assert!(z.reason.unwrap().contains("synthetic"));
    }

    /// The sweep code path on hoap1 with a short walk: every row equals the plan of its
    /// bend planned on its own, the saving is 1 - plan / baseline of that plan's
    /// metrics, and the zero search is consistent with its probes.
    #[test]
    fn sweep_rows_match_individual_plans_on_hoap1() {
        let model = hoap1::model();
        let mut req = PlanRequest::default_request();
        req.regular_gait_mut().unwrap().steps = Some(4);
        let report = sweep(&model, &req, &[20.0, 60.0]);
        assert_eq!(report.rows.len(), 2);
        for row in &report.rows {
            let b = row.baseline_knee_bend_deg;
            let spec = request_at(&req, b).resolve(&model).unwrap();
            assert_eq!(spec.options.baseline_knee_bend_deg, b);
            match planner::plan(&model, &spec, &mut |_| true) {
                Ok(out) => {
                    let m = &out.metrics;
                    let base = m.baseline.as_deref().unwrap();
                    assert_eq!(base.baseline_knee_bend_deg, b);
                    let f = row
                        .figures
                        .as_ref()
                        .expect("planned alone, planned in the sweep");
                    let e = &f.energy_per_cycle_j;
                    assert_eq!(e.baseline, base.energy_per_cycle_j);
                    assert_eq!(e.straight_leg, m.energy_per_cycle_j);
                    let expect = 100.0
                        * (1.0 - m.energy_per_cycle_j.unwrap() / base.energy_per_cycle_j.unwrap());
                    assert_eq!(e.saving_pct, Some(expect));
                    let h = &f.energy_per_cycle_half_c_j;
                    assert_eq!(h.baseline, base.energy_per_cycle_half_c_j);
                    assert_eq!(h.straight_leg, m.energy_per_cycle_half_c_j);
                    let d = &f.energy_per_cycle_double_c_j;
                    assert_eq!(d.straight_leg, m.energy_per_cycle_double_c_j);
                    let k = &f.knee_torque_rms_nm;
                    assert_eq!(
                        k.saving_pct,
                        Some(
                            100.0
                                * (1.0
                                    - m.knee_torque_rms_nm.unwrap()
                                        / base.knee_torque_rms_nm.unwrap())
                        )
                    );
                }
                Err(e) => {
                    let err = row
                        .error
                        .as_deref()
                        .expect("failed alone, failed in the sweep");
                    assert!(
                        err.starts_with("planning failed") && err.ends_with(&e.to_string()),
                        "{err}"
                    );
                }
            }
        }
        // The zero search: a bracket of a non-positive and a positive saving, or a reason.
        let z = &report.zero;
        let all: Vec<&Row> = report.rows.iter().chain(&z.probes).collect();
        let at = |b: f64| {
            all.iter()
                .find(|r| r.baseline_knee_bend_deg == b)
                .and_then(|r| r.saving_at_c())
        };
        match (z.zero_saving_bend_deg, z.zero_saving_bracket_deg) {
            (Some(b), Some([lo, hi])) => {
                assert!(hi - lo <= ZERO_SAVING_TOLERANCE_DEG && lo < b && b < hi);
                assert!(at(lo).unwrap() <= 0.0 && at(hi).unwrap() > 0.0, "{z:?}");
            }
            _ => assert!(z.reason.as_deref().is_some_and(|r| !r.is_empty()), "{z:?}"),
        }
        // The JSON document: rows and the zero-saving fields.
        let json: serde_json::Value = serde_json::to_value(&report).unwrap();
        assert_eq!(json["rows"].as_array().unwrap().len(), 2);
        assert!(
            json["rows"][0]["energy_per_cycle_j"]
                .get("saving_pct")
                .is_some()
                || !json["rows"][0]["error"].is_null()
        );
        assert!(
            json.get("zero_saving_bend_deg").is_some() && json.get("zero_saving_reason").is_some()
        );
        eprint!("{}", human(&report));
    }
}
