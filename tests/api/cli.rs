//! The offline commands as a user runs them: `gaitplan plan` and `gaitplan sweep` keep
//! stdout to exactly one JSON document and put the tables on stderr.

use serde_json::Value;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_gaitplan");

/// A short straight-leg walk (4 steps) as a request file.
fn short_request(dir: &tempfile::TempDir) -> std::path::PathBuf {
    let path = dir.path().join("short.json");
    std::fs::write(&path, r#"{"gait": {"steps": 4}}"#).unwrap();
    path
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{BIN} {args:?}: {e}"))
}

/// stdout is one JSON value and nothing else (trailing newline aside).
fn only_json(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not exactly one JSON document ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

#[test]
fn plan_prints_only_the_metrics_on_stdout_and_table_one_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let req = short_request(&dir);
    let out = run(&["plan", "--request", req.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let metrics = only_json(&out);
    let base = &metrics["baseline"];
    assert!(
        base.is_object(),
        "a straight-leg plan has its baseline: {metrics}"
    );
    assert!(metrics["energy_per_cycle_j"].is_f64());
    assert!(stderr.contains("Table I"), "{stderr}");
    assert!(stderr.contains("baseline (40 deg bend)"), "{stderr}");
    // the Table I row shows the same energies the JSON has
    let row = stderr
        .lines()
        .find(|l| l.starts_with("energy per cycle at c (J)"))
        .unwrap_or_else(|| panic!("no energy row in\n{stderr}"));
    let shown = format!("{:.2}", metrics["energy_per_cycle_j"].as_f64().unwrap());
    assert!(row.contains(&shown), "{row} lacks {shown}");
    assert!(
        stderr.contains("l_knee") && stderr.contains("total"),
        "{stderr}"
    );
}

#[test]
fn sweep_prints_one_json_document_and_rejects_bad_bends() {
    let dir = tempfile::tempdir().unwrap();
    let req = short_request(&dir);
    let out = run(&[
        "sweep",
        "--request",
        req.to_str().unwrap(),
        "--bends",
        "40,60",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report = only_json(&out);
    let rows = report["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 2, "{report}");
    assert_eq!(rows[0]["baseline_knee_bend_deg"], 40.0);
    assert!(
        report.get("zero_saving_bend_deg").is_some() && report.get("zero_saving_reason").is_some(),
        "{report}"
    );
    assert!(stderr.contains("saving"), "{stderr}");

    let bad = run(&["sweep", "--bends", "40,forty"]);
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("--bends") && stderr.contains("forty"),
        "{stderr}"
    );
    assert!(bad.stdout.is_empty());
}
