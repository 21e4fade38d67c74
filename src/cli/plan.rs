//! `gaitplan plan`: plans offline, prints the metrics JSON on stdout and a human
//! summary on stderr; bad input gets a clear message and a non-zero exit.
//!
//! Exit codes: 0 planned, 1 the plan failed (e.g. a joint limit), 2 bad input.

use super::{MethodArg, PlanArgs};
use crate::gait::output::{Metrics, PlanOutput, Trajectory};
use crate::gait::planner;
use crate::gait::robot::robots;
use crate::gait::spec::{HeightSearch, Method, PlanSpec};
use crate::request::{PlanRequest, ValidationError};
use std::io::Write;
use std::path::Path;

enum TrajectoryFormat {
    Csv,
    Json,
}

fn trajectory_format(path: &Path) -> Result<TrajectoryFormat, String> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("csv") => Ok(TrajectoryFormat::Csv),
        Some("json") => Ok(TrajectoryFormat::Json),
        _ => Err(format!(
            "--trajectory {}: the file name must end in .csv or .json",
            path.display()
        )),
    }
}

pub(crate) fn print_validation(e: &ValidationError) {
    eprintln!("gaitplan: invalid request:");
    for f in &e.0 {
        eprintln!("  {}: {}", f.field, f.reason);
    }
}

/// Reads `--request FILE`, or the default request without one.
pub(crate) fn read_request(path: Option<&Path>) -> Result<PlanRequest, String> {
    match path {
        None => Ok(PlanRequest::default_request()),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read the request {}: {e}", path.display()))?;
            serde_json::from_str(&text).map_err(|e| {
                format!(
                    "the request {} is not a valid PlanRequest: {e}",
                    path.display()
                )
            })
        }
    }
}

/// Reads the request, applies the command-line overrides.
fn load_request(args: &PlanArgs) -> Result<PlanRequest, String> {
    let mut req = read_request(args.request.as_deref())?;
    if let Some(m) = args.method {
        req.method = Some(match m {
            MethodArg::StraightLeg => Method::StraightLeg,
            MethodArg::ConstantHeight => Method::ConstantHeight,
        });
    }
    if let Some(r) = &args.robot {
        req.robot = Some(r.clone());
    }
    Ok(req)
}

/// The robot to plan for: `--robot-urdf FILE` (and `req.robot` set to its name) or the
/// built-in robot `req` names. On failure the message is printed on stderr and the
/// error is the exit code (2, bad input).
pub(crate) fn select_model(
    req: &mut PlanRequest,
    robot_urdf: Option<&Path>,
) -> Result<crate::gait::robot::model::Model, i32> {
    if let Some(path) = robot_urdf {
        return match load_urdf_robot(path) {
            Ok(m) => {
                req.robot = Some(m.name.clone());
                Ok(m)
            }
            Err(e) => {
                eprintln!("gaitplan: {e}");
                Err(2)
            }
        };
    }
    robots::builtin(req.robot_name()).ok_or_else(|| {
        print_validation(&ValidationError::single(
            "robot",
            format!(
                "unknown robot '{}'; built-in robots: {}",
                req.robot_name(),
                robots::builtin_names().join(", ")
            ),
        ));
        2
    })
}

/// The model of `--robot-urdf FILE`: a URDF, or a JSON upload body naming one; the
/// import's warnings and repairs go to stderr.
fn load_urdf_robot(path: &Path) -> Result<crate::gait::robot::model::Model, String> {
    use crate::gait::robot::urdf::{UrdfOptions, model_from_urdf};
    use crate::service::api::robots_upload::{RobotUpload, field_errors};
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read --robot-urdf {}: {e}", path.display()))?;
    let is_json = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let (name, urdf, opts) = if is_json {
        let up: RobotUpload = serde_json::from_str(&text).map_err(|e| {
            format!(
                "--robot-urdf {} is not a robot upload ({{\"name\", \"urdf\", \"legs\", \"foot\", \"motor\"}}): {e}",
                path.display()
            )
        })?;
        let opts = up.options();
        (up.name, up.urdf, opts)
    } else {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("urdf_robot")
            .to_string();
        (stem, text, UrdfOptions::default())
    };
    let import = model_from_urdf(&name, &urdf, &opts).map_err(|e| {
        let lines: Vec<String> = field_errors(&e)
            .iter()
            .map(|f| format!("  {}: {}", f.field, f.reason))
            .collect();
        let hint = if is_json {
            ""
        } else {
            "\n(a .urdf file carries no options: give legs, foot or motor in a .json upload body, {\"name\", \"urdf\", \"foot\": {...}})"
        };
        format!(
            "the robot in {} does not import:\n{}{hint}",
            path.display(),
            lines.join("\n")
        )
    })?;
    for w in &import.warnings {
        eprintln!("gaitplan: note: {w}");
    }
    for r in &import.repairs {
        eprintln!("gaitplan: repaired: {r}");
    }
    Ok(import.model)
}

/// Runs the command; returns the process exit code.
pub fn run(args: &PlanArgs) -> i32 {
    let format = match args
        .trajectory
        .as_deref()
        .map(trajectory_format)
        .transpose()
    {
        Ok(f) => f,
        Err(e) => {
            eprintln!("gaitplan: {e}");
            return 2;
        }
    };
    let req = match load_request(args) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("gaitplan: {e}");
            return 2;
        }
    };
    let mut req = req;
    let model = match select_model(&mut req, args.robot_urdf.as_deref()) {
        Ok(m) => m,
        Err(code) => return code,
    };
    let spec = match req.resolve(&model) {
        Ok(s) => s,
        Err(e) => {
            print_validation(&e);
            return 2;
        }
    };
    let out = match planner::plan(&model, &spec, &mut |_| true) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("gaitplan: planning failed: {e}");
            return 1;
        }
    };
    if let (Some(path), Some(fmt)) = (&args.trajectory, format)
        && let Err(e) = write_trajectory(path, fmt, &out.trajectory)
    {
        eprintln!(
            "gaitplan: cannot write the trajectory {}: {e}",
            path.display()
        );
        return 1;
    }
    match serde_json::to_string(&out.metrics) {
        Ok(s) => println!("{s}"),
        Err(e) => {
            eprintln!("gaitplan: cannot encode the metrics: {e}");
            return 1;
        }
    }
    eprint!("{}", summary(&spec, &out));
    if let Some(tables) = super::table::straight_leg_report(&model, &out) {
        eprint!("\n{tables}");
    }
    0
}

fn summary(spec: &PlanSpec, out: &PlanOutput) -> String {
    let (robot, method) = (&spec.robot, spec.method);
    let m = &out.metrics;
    let first = out
        .iterations
        .first()
        .map_or(f64::NAN, |r| r.zmp_error_rms_m);
    // DESIGN 1.4a: which swing path a rolling plan kept (both were planned).
    let roll = if m.waist_roll_max_deg > 0.0 {
        format!(
            "  waist roll up to {:.2} deg, swing path {} (the cheaper of two)\n",
            m.waist_roll_max_deg,
            m.swing_path.name()
        )
    } else {
        String::new()
    };
    format!(
        "{robot}, {method:?}: {} samples, {:.2} s of walking, planned in {:.3} s\n  \
         {} iterations ({:?}); ZMP error RMS {:.3} mm (iteration 0: {:.3} mm), max {:.3} mm; \
         ZMP at least {:.1} mm inside the support polygon\n  \
         waist height {:.4}..{:.4} m; smallest stance-knee bend {:.1} deg\n{}{roll}",
        m.samples,
        m.duration_s,
        m.compute_s,
        m.iterations,
        m.stop_reason,
        m.zmp_error_rms_m * 1e3,
        first * 1e3,
        m.zmp_error_max_m * 1e3,
        m.zmp_margin_min_m * 1e3,
        m.waist_height_min_m,
        m.waist_height_max_m,
        m.knee_bend_min_deg,
        height_search_line(spec.options.height_search, m),
    )
}

/// What made a straight-leg plan's waist height (DESIGN 1.4), and, where `index` was
/// asked for but the reach ladder made the plan, that it did: the JSON says so only
/// in `metrics.height_search`.
fn height_search_line(requested: Option<HeightSearch>, m: &Metrics) -> String {
    let Some(made_by) = &m.height_search else {
        return String::new();
    };
    let shaped = match m.knee_shaped {
        Some(true) => "; knees shaped",
        Some(false) => "; knees not shaped (the search's plan)",
        None => "",
    };
    let fallback = if requested == Some(HeightSearch::Index) && made_by != "index" {
        " (a fallback: the index search failed, did not converge within \
         options.max_iterations or left a joint outside its limits)"
    } else {
        ""
    };
    format!(
        "  height search {made_by}{fallback}{shaped}; {} iterations run over all attempts\n",
        m.iterations_run
    )
}

fn write_trajectory(path: &Path, fmt: TrajectoryFormat, traj: &Trajectory) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    match fmt {
        TrajectoryFormat::Json => {
            serde_json::to_writer(&mut w, traj).map_err(std::io::Error::other)?
        }
        TrajectoryFormat::Csv => write_csv(traj, &mut w)?,
    }
    w.flush()
}

/// Trajectory CSV: the same columns as the API's `/trajectory.csv` (units in the
/// column names, every value a float; see [`crate::wire::csv_header`]).
pub fn write_csv(traj: &Trajectory, w: &mut impl Write) -> std::io::Result<()> {
    w.write_all(crate::wire::trajectory_csv(traj).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::robot::hoap1;
    use crate::request::{GaitRequest, PlanOptions, RegularGait};

    fn fields(req: &PlanRequest) -> Vec<String> {
        let m = hoap1::model();
        match req.resolve(&m) {
            Ok(_) => vec![],
            Err(e) => e.0.into_iter().map(|f| f.field).collect(),
        }
    }

    fn gait(g: RegularGait) -> PlanRequest {
        PlanRequest {
            gait: GaitRequest::Regular(g),
            ..Default::default()
        }
    }

    #[test]
    fn invalid_requests_name_the_field() {
        assert_eq!(
            fields(&PlanRequest::default_request()),
            Vec::<String>::new()
        );
        let nan = gait(RegularGait {
            step_length: Some(f64::NAN),
            ..Default::default()
        });
        assert_eq!(fields(&nan), ["gait.step_length"]);
        let ds = gait(RegularGait {
            double_support_ratio: Some(1.0),
            ..Default::default()
        });
        assert_eq!(fields(&ds), ["gait.double_support_ratio"]);
        let period = gait(RegularGait {
            step_period: Some(-1.0),
            ..Default::default()
        });
        assert_eq!(fields(&period), ["gait.step_period"]);
        let reach = gait(RegularGait {
            step_length: Some(0.19),
            ..Default::default()
        });
        assert_eq!(fields(&reach), ["gait.step_length"]);
        let many = gait(RegularGait {
            steps: Some(1000),
            ..Default::default()
        });
        assert_eq!(fields(&many), ["gait.steps"]);
        let mut inf = PlanRequest::default_request();
        inf.options = Some(PlanOptions {
            dt: Some(f64::INFINITY),
            ..Default::default()
        });
        assert_eq!(fields(&inf), ["options.dt"]);
        // Neither gait nor footsteps (`{}`) is the default gait (DESIGN 2).
        let neither: PlanRequest = serde_json::from_str("{}").unwrap();
        assert_eq!(
            neither.resolve(&hoap1::model()).unwrap(),
            PlanRequest::default_request()
                .resolve(&hoap1::model())
                .unwrap()
        );
        // Both is an error on `gait`.
        let both = serde_json::from_str::<PlanRequest>(r#"{"gait": {}, "footsteps": []}"#);
        let message = both.unwrap_err().to_string();
        assert!(
            message.starts_with("gait: give either gait or footsteps, not both"),
            "{message}"
        );
    }

    fn args(
        request: Option<std::path::PathBuf>,
        robot: Option<&str>,
        trajectory: Option<&str>,
    ) -> PlanArgs {
        PlanArgs {
            request,
            method: Some(MethodArg::ConstantHeight),
            robot: robot.map(String::from),
            robot_urdf: None,
            trajectory: trajectory.map(std::path::PathBuf::from),
        }
    }

    #[test]
    fn robot_urdf_plans_a_json_upload_and_explains_a_bare_urdf() {
        let dir = tempfile::tempdir().unwrap();
        let urdf_path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robots/robotis_op3.urdf");
        let urdf = std::fs::read_to_string(&urdf_path)
            .unwrap_or_else(|e| panic!("{} is missing: {e}", urdf_path.display()));
        let upload = dir.path().join("op3.json");
        let body = serde_json::json!({"name": "op3", "urdf": urdf,
            "foot": {"sole_depth": 0.0305, "length": 0.12, "width": 0.066}});
        std::fs::write(&upload, body.to_string()).unwrap();
        let request = dir.path().join("req.json");
        std::fs::write(
            &request,
            r#"{"method": "constant_height", "gait": {"steps": 4, "step_length": 0.04, "step_width": 0.08, "swing_height": 0.01}}"#,
        )
        .unwrap();
        let mut a = args(Some(request), None, None);
        a.robot_urdf = Some(upload);
        assert_eq!(run(&a), 0);
        // the bare URDF lacks the foot geometry: bad input
        a.robot_urdf = Some(urdf_path);
        assert_eq!(run(&a), 2);
    }

    #[test]
    fn bad_input_exits_non_zero() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, r#"{"gait": {"step_lenght": 0.05}}"#).unwrap();
        assert_eq!(run(&args(Some(bad), None, None)), 2);
        let invalid = dir.path().join("invalid.json");
        std::fs::write(&invalid, r#"{"gait": {"double_support_ratio": 0}}"#).unwrap();
        assert_eq!(run(&args(Some(invalid), None, None)), 2);
        assert_eq!(run(&args(None, Some("asimo"), None)), 2);
        assert_eq!(run(&args(None, None, Some("out.txt"))), 2);
        assert_eq!(
            run(&args(Some(dir.path().join("missing.json")), None, None)),
            2
        );
    }

    /// The default request as a constant-height plan of 2 steps (a short plan).
    fn two_step_constant_height() -> PlanRequest {
        let mut req = PlanRequest::default_request();
        req.method = Some(Method::ConstantHeight);
        req.regular_gait_mut().unwrap().steps = Some(2);
        req
    }

    #[test]
    fn csv_has_a_column_per_joint_and_a_row_per_sample() {
        let m = hoap1::model();
        let spec = two_step_constant_height().resolve(&m).unwrap();
        let out = planner::plan(&m, &spec, &mut |_| true).unwrap();
        let mut buf = Vec::new();
        write_csv(&out.trajectory, &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        // i, t, q qd qdd tau per joint, waist, cog, zmp, zmp_ref, support, feet,
        // ksi, kti, power: the API's columns.
        assert_eq!(header.len(), 2 + 4 * 20 + 6 + 3 + 2 + 2 + 1 + 12 + 4 + 1);
        assert_eq!(header[5], "q.l_knee[rad]");
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), out.trajectory.samples.len());
        assert!(rows.iter().all(|r| r.split(',').count() == header.len()));
    }

    /// The summary names a rolling plan's largest roll and the swing path it kept, and
    /// says nothing of either at fixed attitude.
    #[test]
    fn summary_names_a_rolling_plans_swing_path() {
        let m = hoap1::model();
        let mut req = two_step_constant_height();
        let fixed = req.resolve(&m).unwrap();
        req.options = Some(crate::request::PlanOptions {
            waist_roll: Some(crate::gait::spec::WaistRoll::UnloadHip),
            ..Default::default()
        });
        let rolling = req.resolve(&m).unwrap();
        let text = |spec: &crate::gait::spec::PlanSpec| {
            let out = planner::plan(&m, spec, &mut |_| true).unwrap();
            (summary(spec, &out), out.metrics.swing_path)
        };
        let (f, _) = text(&fixed);
        assert!(!f.contains("swing path"), "{f}");
        let (r, path) = text(&rolling);
        assert!(
            r.contains(&format!("swing path {}", path.name())) && r.contains("waist roll up to"),
            "{r}"
        );
    }

    /// The summary names what made a straight-leg plan's waist height, and says where
    /// the reach ladder stood in for an index search that did not converge.
    #[test]
    fn summary_names_the_height_search_and_a_fallback() {
        let m = hoap1::model();
        let mut req = PlanRequest::default_request();
        req.regular_gait_mut().unwrap().steps = Some(2);
        let text = |req: &PlanRequest| {
            let spec = req.resolve(&m).unwrap();
            let out = planner::plan(&m, &spec, &mut |_| true).unwrap();
            (summary(&spec, &out), out.metrics.height_search)
        };
        let (index, made_by) = text(&req);
        assert_eq!(made_by.as_deref(), Some("index"));
        assert!(
            index.contains("height search index; knees") && !index.contains("fallback"),
            "{index}"
        );
        // Eight iterations are too few for the index search (2 steps: 24) and for the
        // reach ladder, whose widest envelope's unconverged plan stands.
        req.options = Some(PlanOptions {
            max_iterations: Some(8),
            ..Default::default()
        });
        let (fallback, made_by) = text(&req);
        let made_by = made_by.unwrap();
        assert!(made_by.starts_with("reach:"), "{made_by}");
        assert!(
            fallback.contains(&format!("height search {made_by} (a fallback")),
            "{fallback}"
        );
        let (constant, _) = text(&two_step_constant_height());
        assert!(!constant.contains("height search"), "{constant}");
    }
}
