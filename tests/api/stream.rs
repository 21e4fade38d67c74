//! `GET /api/v1/plans/{id}/stream` and the reference gateway client.
//!
//! The plans come from a synthetic planner (the wire is under test, not the
//! numerics): hoap1's joints, positions inside the joint limits with some joints
//! sitting exactly on a limit for whole spells (like a straight knee), rates and
//! accelerations by central differences, short plans so the suite stays fast.

use futures::StreamExt;
use gaitplan::gait::output::{
    BaselineOutput, FeetPoses, Metrics, PerLeg, PlanError, PlanOutput, ProgressFn, Sample,
    StopReason, Support, Trajectory,
};
use gaitplan::gait::robot::model::Model;
use gaitplan::gait::spec::PlanSpec;
use gaitplan::service::{Config, PlannerFn, RobotRegistry, Server};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the synthetic planner does, from the request: `steps` sets the length
/// (`steps * 0.1 s`), `swing_height == 0.031` makes it take 1.5 s, `0.032` makes it fail.
fn synthetic_planner() -> PlannerFn {
    Arc::new(
        |model: &Model,
         spec: &PlanSpec,
         _progress: &mut ProgressFn|
         -> Result<PlanOutput, PlanError> {
            let gait = spec.regular_gait().expect("tests use regular gaits");
            if (gait.swing_height - 0.031).abs() < 1e-12 {
                std::thread::sleep(Duration::from_millis(1500));
            }
            if (gait.swing_height - 0.032).abs() < 1e-12 {
                std::thread::sleep(Duration::from_millis(500));
                return Err(PlanError::Invalid("synthetic failure".into()));
            }
            let dt = spec.options.dt;
            let n = (gait.steps as f64 * 0.1 / dt).round() as usize + 1;
            let trajectory = synthetic_trajectory(model, n, dt, 0.0);
            let baseline = synthetic_trajectory(model, n, dt, 0.5);
            Ok(PlanOutput {
                metrics: metrics(&trajectory),
                trajectory,
                iterations: vec![],
                baseline: Some(BaselineOutput {
                    trajectory: baseline,
                    iterations: vec![],
                }),
            })
        },
    )
}

pub fn synthetic_trajectory(model: &Model, n: usize, dt: f64, phase: f64) -> Trajectory {
    let nq = model.nq();
    let position = |j: usize, t: f64| -> f64 {
        let joint = model.q_joint(j);
        let (lo, hi) = (joint.lower, joint.upper);
        let amp = 0.4_f64.min(0.4 * (hi - lo));
        let w = std::f64::consts::TAU * (0.7 + 0.1 * (j % 5) as f64);
        // Every third joint is centred on its lower limit: clamped there half the time.
        let centre = if j.is_multiple_of(3) {
            lo
        } else {
            0.5 * (lo + hi)
        };
        (centre + amp * (w * t + phase + j as f64).sin()).clamp(lo, hi)
    };
    let q: Vec<Vec<f64>> = (0..n)
        .map(|k| (0..nq).map(|j| position(j, k as f64 * dt)).collect())
        .collect();
    let diff = |v: &Vec<Vec<f64>>, k: usize, j: usize| {
        let (lo, hi) = (k.saturating_sub(1), (k + 1).min(n - 1));
        (v[hi][j] - v[lo][j]) / ((hi - lo) as f64 * dt)
    };
    let qd: Vec<Vec<f64>> = (0..n)
        .map(|k| (0..nq).map(|j| diff(&q, k, j)).collect())
        .collect();
    let qdd: Vec<Vec<f64>> = (0..n)
        .map(|k| (0..nq).map(|j| diff(&qd, k, j)).collect())
        .collect();
    let samples = (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let support = [Support::Double, Support::Left, Support::Right][(k / 40) % 3];
            let stance = |left: bool| {
                support.is_stance(if left {
                    gaitplan::gait::Side::Left
                } else {
                    gaitplan::gait::Side::Right
                })
            };
            Sample {
                i: k,
                t,
                q: q[k].clone(),
                qd: qd[k].clone(),
                qdd: qdd[k].clone(),
                waist: [0.05 * t, 0.01 * t.sin(), 0.2, 0.0, 0.0, 0.01 * t],
                cog: [0.05 * t, 0.0, 0.19],
                zmp: [0.05 * t, 0.001],
                zmp_ref: [0.05 * t, 0.0],
                support,
                feet: FeetPoses {
                    left: [0.0, 0.039, 0.0, 0.0, 0.0, 0.0],
                    right: [0.05 * t, -0.039, 0.0, 0.0, 0.0, 0.0],
                },
                ksi: PerLeg {
                    left: stance(true).then_some(0.1 + 0.01 * t),
                    right: stance(false).then_some(0.2),
                },
                kti: PerLeg {
                    left: stance(true).then_some(0.3),
                    right: stance(false).then_some(0.4 - 0.01 * t),
                },
                tau: (0..nq).map(|j| 0.01 * j as f64 * (t + 1.0)).collect(),
                power: 2.0 + t.sin(),
            }
        })
        .collect();
    Trajectory {
        robot: model.name.clone(),
        joints: model.joint_names(),
        dt,
        samples,
    }
}

fn metrics(tr: &Trajectory) -> Metrics {
    Metrics {
        iterations: 1,
        converged: true,
        stop_reason: StopReason::Converged,
        iterations_run: 1,
        height_search: None,
        height_step_max_m: None,
        height_clamp_share: None,
        height_stationary: None,
        knee_shaped: None,
        zmp_error_rms_m: 0.001,
        zmp_error_max_m: 0.002,
        zmp_margin_min_m: 0.01,
        knee_bend_min_deg: 0.0,
        waist_roll_max_deg: 0.0,
        swing_path: Default::default(),
        knee_straight_fraction: None,
        knee_straight_spells_per_cycle: None,
        waist_height_min_m: 0.2,
        waist_height_max_m: 0.2,
        ksi_mean: None,
        kti_mean: None,
        knee_torque_peak_nm: None,
        knee_torque_rms_nm: None,
        energy_per_cycle_j: None,
        joule_energy_per_cycle_j: None,
        mechanical_energy_per_cycle_j: None,
        energy_per_cycle_half_c_j: None,
        energy_per_cycle_double_c_j: None,
        torque_limit_ratio_max: None,
        friction_required: None,
        motor_peak_torque_ratio: None,
        motor_rms_torque_ratio: None,
        motor_voltage_ratio: None,
        motor_voltage_max_v: None,
        joint_drive: None,
        samples: tr.samples.len(),
        duration_s: tr.samples.last().map_or(0.0, |s| s.t),
        compute_s: 0.0,
        joint_energy_per_cycle_j: None,
        baseline_knee_bend_deg: 40.0,
        baseline: None,
    }
}

pub struct TestServer {
    pub base: String,
    pub server: Option<Server>,
    pub config: Config,
    _dir: tempfile::TempDir,
}

impl TestServer {
    pub async fn start() -> TestServer {
        let dir = tempfile::tempdir().unwrap();
        let mut config = Config::new(dir.path().join("gaitplan.db"));
        config.workers = 2;
        let server = Server::start(
            config.clone(),
            RobotRegistry::with_builtins(),
            synthetic_planner(),
        )
        .await
        .unwrap();
        config.bind = server.addr;
        TestServer {
            base: format!("http://{}", server.addr),
            server: Some(server),
            config,
            _dir: dir,
        }
    }

    /// Graceful stop, then a new process-equivalent on the same port and database.
    pub async fn restart(&mut self, downtime: Duration) {
        self.server.take().unwrap().shutdown().await.unwrap();
        tokio::time::sleep(downtime).await;
        let server = Server::start(
            self.config.clone(),
            RobotRegistry::with_builtins(),
            synthetic_planner(),
        )
        .await
        .unwrap();
        self.server = Some(server);
    }

    /// Submits a plan and returns its id (not waiting).
    pub async fn submit(&self, steps: u32, swing_height: f64) -> String {
        let body = serde_json::json!({
            "robot": "hoap1",
            "method": "constant_height",
            "gait": {"steps": steps, "swing_height": swing_height},
        });
        let r = reqwest::Client::new()
            .post(format!("{}/api/v1/plans", self.base))
            .json(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
        let plan: serde_json::Value = r.json().await.unwrap();
        plan["id"].as_str().unwrap().to_string()
    }

    /// Submits a plan and waits until it has finished.
    pub async fn plan(&self, steps: u32) -> String {
        let id = self.submit(steps, 0.02).await;
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let plan: serde_json::Value = reqwest::get(format!("{}/api/v1/plans/{id}", self.base))
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            match plan["status"].as_str().unwrap() {
                "succeeded" => return id,
                "queued" | "running" => {}
                other => panic!("plan {id} is {other}: {plan}"),
            }
            assert!(Instant::now() < deadline, "plan {id} did not finish");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    pub async fn trajectory(&self, id: &str) -> Trajectory {
        reqwest::get(format!("{}/api/v1/plans/{id}/trajectory", self.base))
            .await
            .unwrap()
            .json()
            .await
            .unwrap()
    }

    pub fn stream_url(&self, id: &str, query: &str) -> String {
        format!("{}/api/v1/plans/{id}/stream?{query}", self.base)
    }
}

/// One parsed event: (name, SSE id, JSON data without `type`).
type Event = (String, Option<usize>, serde_json::Value);

/// Reads events from a streaming response; stops after `limit` samples when given
/// (the connection is then dropped by the caller).
async fn read_events(
    response: reqwest::Response,
    ndjson: bool,
    limit: Option<usize>,
) -> Vec<Event> {
    assert_eq!(response.status(), 200);
    let content_type = response.headers()["content-type"]
        .to_str()
        .unwrap()
        .to_string();
    assert_eq!(
        content_type,
        if ndjson {
            "application/x-ndjson"
        } else {
            "text/event-stream"
        }
    );
    let mut body = response.bytes_stream();
    let mut pending = Vec::<u8>::new();
    let mut events = Vec::new();
    let mut block: (Option<String>, Option<usize>, Option<serde_json::Value>) = (None, None, None);
    let mut samples = 0;
    while let Some(chunk) = body.next().await {
        pending.extend_from_slice(&chunk.unwrap());
        while let Some(pos) = pending.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = pending.drain(..=pos).collect();
            let line = std::str::from_utf8(&line[..line.len() - 1]).unwrap();
            if ndjson {
                if line.is_empty() {
                    continue;
                }
                let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
                let name = v.as_object_mut().unwrap().remove("type").unwrap();
                let id = (name == "sample").then(|| v["i"].as_u64().unwrap() as usize);
                events.push((name.as_str().unwrap().to_string(), id, v));
            } else if line.is_empty() {
                if let (Some(name), id, Some(data)) = std::mem::take(&mut block) {
                    events.push((name, id, data));
                }
            } else if let Some(v) = line.strip_prefix("event: ") {
                block.0 = Some(v.to_string());
            } else if let Some(v) = line.strip_prefix("id: ") {
                block.1 = Some(v.parse().unwrap());
            } else if let Some(v) = line.strip_prefix("data: ") {
                block.2 = Some(serde_json::from_str(v).unwrap());
            } else {
                assert!(
                    line.starts_with(':') || line.starts_with("retry: "),
                    "unexpected line {line:?}"
                );
            }
            if events.last().is_some_and(|e| e.0 == "sample") && events.len() > samples {
                samples = events.len();
                if limit.is_some_and(|l| events.iter().filter(|e| e.0 == "sample").count() >= l) {
                    return events;
                }
            }
        }
    }
    events
}

async fn get_stream(url: &str, ndjson: bool, last_event_id: Option<usize>) -> reqwest::Response {
    let mut request = reqwest::Client::new().get(url).header(
        "accept",
        if ndjson {
            "application/x-ndjson"
        } else {
            "text/event-stream"
        },
    );
    if let Some(id) = last_event_id {
        request = request.header("last-event-id", id.to_string());
    }
    request.send().await.unwrap()
}

fn samples_of(events: &[Event]) -> Vec<Sample> {
    events
        .iter()
        .filter(|e| e.0 == "sample")
        .map(|e| {
            let s: Sample = serde_json::from_value(e.2.clone()).unwrap();
            assert_eq!(e.1, Some(s.i), "SSE id is the sample index");
            s
        })
        .collect()
}

#[tokio::test]
async fn every_sample_once_in_order_and_equal_to_the_trajectory() {
    let app = TestServer::start().await;
    let id = app.plan(10).await;
    let trajectory = app.trajectory(&id).await;
    assert_eq!(trajectory.samples.len(), 201);
    for ndjson in [false, true] {
        let events = read_events(
            get_stream(&app.stream_url(&id, ""), ndjson, None).await,
            ndjson,
            None,
        )
        .await;
        let (first, last) = (&events[0], events.last().unwrap());
        assert_eq!(first.0, "meta");
        assert_eq!(first.2["joints"], serde_json::json!(trajectory.joints));
        assert_eq!(first.2["samples"], 201);
        assert_eq!(first.2["dt"], trajectory.dt);
        assert_eq!(first.2["robot"], "hoap1");
        assert_eq!(first.2["plan_id"], id.as_str());
        assert_eq!(first.2["variant"], "plan");
        assert_eq!(first.2["units"]["qd"], "rad/s");
        assert_eq!(
            (last.0.as_str(), &last.2["samples"]),
            ("end", &serde_json::json!(201))
        );
        assert_eq!(events.len(), 203);
        assert_eq!(samples_of(&events), trajectory.samples, "ndjson {ndjson}");
    }
    // The baseline variant streams the baseline (compared with the synthetic
    // planner's within the store's quantum, 1e-7 rad).
    let model = gaitplan::gait::robot::robots::builtin("hoap1").unwrap();
    let baseline = synthetic_trajectory(&model, 201, trajectory.dt, 0.5);
    let events = read_events(
        get_stream(&app.stream_url(&id, "variant=baseline"), true, None).await,
        true,
        None,
    )
    .await;
    assert_eq!(events[0].2["variant"], "baseline");
    let streamed = samples_of(&events);
    assert_eq!(streamed.len(), 201);
    for (s, b) in streamed.iter().zip(&baseline.samples) {
        assert_eq!(s.i, b.i);
        for (x, y) in s.q.iter().zip(&b.q) {
            assert!((x - y).abs() < 1e-6, "baseline sample {}: {x} vs {y}", s.i);
        }
    }
    assert_ne!(streamed, trajectory.samples);
}

#[tokio::test]
async fn resume_after_a_cut_gives_the_exact_remainder() {
    let app = TestServer::start().await;
    let id = app.plan(10).await;
    let all = app.trajectory(&id).await.samples;
    for ndjson in [false, true] {
        let mut received: Vec<Sample> = Vec::new();
        // Cut after 1, then 37 more, then 100 more, then read to the end.
        for cut in [Some(1), Some(37), Some(100), None] {
            let next = received.len();
            let response = if ndjson {
                get_stream(&app.stream_url(&id, &format!("from={next}")), true, None).await
            } else {
                get_stream(&app.stream_url(&id, ""), false, next.checked_sub(1)).await
            };
            let events = read_events(response, ndjson, cut).await;
            assert_eq!(events[0].0, "meta");
            assert_eq!(events[0].2["from"], next);
            received.extend(samples_of(&events));
            if cut.is_none() {
                assert_eq!(events.last().unwrap().0, "end");
            }
        }
        assert_eq!(received, all, "ndjson {ndjson}");
    }
    // Resuming after the last sample: meta and end only.
    let events = read_events(
        get_stream(&app.stream_url(&id, ""), false, Some(200)).await,
        false,
        None,
    )
    .await;
    let names: Vec<&str> = events.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(names, ["meta", "end"]);
    // Beyond it: a problem naming the field.
    let r = get_stream(&app.stream_url(&id, "from=202"), true, None).await;
    assert_eq!(r.status(), 400);
    let problem: serde_json::Value = r.json().await.unwrap();
    assert_eq!(problem["errors"][0]["field"], "from");
    let r = get_stream(&app.stream_url(&id, ""), false, None).await;
    drop(r);
    let r = reqwest::Client::new()
        .get(app.stream_url(&id, ""))
        .header("last-event-id", "seven")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 400);
}

#[tokio::test]
async fn resampled_streams_have_the_right_count_and_stay_inside_joint_limits() {
    let app = TestServer::start().await;
    let id = app.plan(10).await; // 1 s at 5 ms
    let model = gaitplan::gait::robot::robots::builtin("hoap1").unwrap();
    let planned = app.trajectory(&id).await;
    for period in [0.001_f64, 0.0025, 0.003] {
        let events = read_events(
            get_stream(
                &app.stream_url(&id, &format!("period={period}")),
                true,
                None,
            )
            .await,
            true,
            None,
        )
        .await;
        let samples = samples_of(&events);
        let expected = (1.0 / period + 1e-9).floor() as usize + 1;
        assert_eq!(events[0].2["samples"], expected);
        assert_eq!(events[0].2["dt"], period);
        assert_eq!(samples.len(), expected, "period {period}");
        let mut on_limit = 0;
        for (k, s) in samples.iter().enumerate() {
            assert_eq!(s.i, k);
            assert!((s.t - k as f64 * period).abs() < 1e-9);
            for (j, (&q, &qd)) in s.q.iter().zip(&s.qd).enumerate() {
                let joint = model.q_joint(j);
                assert!(
                    q >= joint.lower && q <= joint.upper,
                    "{} at {}: {q}",
                    joint.name,
                    s.t
                );
                assert!(
                    qd.abs() <= joint.velocity_limit,
                    "{} at {}: {qd}",
                    joint.name,
                    s.t
                );
                on_limit += (q == joint.lower) as usize;
            }
        }
        assert!(
            on_limit > 100,
            "the test plan sits on its limits ({on_limit})"
        );
        // Coincident times reproduce the planned positions (those the store rounded
        // a hair outside a limit come back on the limit).
        let step = (0.005 / period).round() as usize;
        if ((0.005 / period) - step as f64).abs() < 1e-9 {
            for (k, p) in planned.samples.iter().enumerate() {
                let inside: Vec<f64> =
                    p.q.iter()
                        .enumerate()
                        .map(|(j, q)| q.clamp(model.q_joint(j).lower, model.q_joint(j).upper))
                        .collect();
                assert_eq!(samples[k * step].q, inside);
            }
        }
    }
    for bad in ["0", "-0.001", "abc", "0.00001", "5"] {
        let r = get_stream(&app.stream_url(&id, &format!("period={bad}")), true, None).await;
        assert_eq!(r.status(), 400, "period={bad}");
    }
}

#[tokio::test]
async fn realtime_takes_about_the_plans_duration() {
    let app = TestServer::start().await;
    let id = app.plan(5).await; // 0.5 s
    let started = Instant::now();
    let events = read_events(
        get_stream(
            &app.stream_url(&id, "pace=realtime&period=0.001"),
            false,
            None,
        )
        .await,
        false,
        None,
    )
    .await;
    let elapsed = started.elapsed().as_secs_f64();
    assert_eq!(samples_of(&events).len(), 501);
    // Loose: never faster than the walk, and not stalled.
    assert!((0.5..3.0).contains(&elapsed), "{elapsed} s");
    let started = Instant::now();
    read_events(
        get_stream(&app.stream_url(&id, "pace=max"), false, None).await,
        false,
        None,
    )
    .await;
    assert!(started.elapsed().as_secs_f64() < 0.5);
}

#[tokio::test]
async fn a_plan_not_succeeded_is_409_unless_wait() {
    let app = TestServer::start().await;
    let slow = app.submit(5, 0.031).await;
    let r = get_stream(&app.stream_url(&slow, ""), false, None).await;
    assert_eq!(r.status(), 409);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let problem: serde_json::Value = r.json().await.unwrap();
    let detail = problem["detail"].as_str().unwrap();
    assert!(
        detail.contains("queued") || detail.contains("running"),
        "{detail}"
    );
    // wait=true holds the connection until the plan succeeds, then streams it.
    let slow2 = app.submit(5, 0.031).await;
    let started = Instant::now();
    let events = read_events(
        get_stream(&app.stream_url(&slow2, "wait=true"), true, None).await,
        true,
        None,
    )
    .await;
    assert!(started.elapsed() > Duration::from_millis(500));
    assert_eq!(events[0].0, "meta");
    assert_eq!(samples_of(&events).len(), 101);
    assert_eq!(events.last().unwrap().0, "end");
    // A failing plan ends a waiting stream with an error event.
    let failing = app.submit(5, 0.032).await;
    let events = read_events(
        get_stream(&app.stream_url(&failing, "wait=true"), false, None).await,
        false,
        None,
    )
    .await;
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(events[0].0, "error");
    assert_eq!(events[0].2["status"], "failed");
    assert!(
        events[0].2["error"]
            .as_str()
            .unwrap()
            .contains("synthetic failure")
    );
    // ... and a failed plan answers 409 with its status even with wait=true.
    let r = get_stream(&app.stream_url(&failing, "wait=true"), false, None).await;
    assert_eq!(r.status(), 409);
    let problem: serde_json::Value = r.json().await.unwrap();
    assert!(problem["detail"].as_str().unwrap().contains("failed"));
    // Unknown plans are 404.
    let r = get_stream(
        &app.stream_url("00000000-0000-0000-0000-000000000000", ""),
        false,
        None,
    )
    .await;
    assert_eq!(r.status(), 404);
}

fn gateway_args(base: &str, id: &str) -> gaitplan::gateway::GatewayArgs {
    use gaitplan::gateway::*;
    GatewayArgs {
        url: base.to_string(),
        plan: id.to_string(),
        period: Some(0.001),
        pace: PaceArg::Max,
        format: OutputFormat::None,
        variant: VariantArg::Plan,
        transport: Transport::Sse,
        wait: false,
        retry_for: 10.0,
        idle_timeout: 10.0,
        connections: 1,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_concurrent_gateways_all_complete() {
    let app = TestServer::start().await;
    let id = app.plan(10).await;
    let client = reqwest::Client::new();
    let tasks: Vec<_> = (0..50)
        .map(|k| {
            let (client, mut args) = (client.clone(), gateway_args(&app.base, &id));
            if k % 2 == 1 {
                args.transport = gaitplan::gateway::Transport::Ndjson;
            }
            tokio::spawn(async move {
                let mut sink = std::io::sink();
                gaitplan::gateway::pull(&client, &args, args.format, &mut sink).await
            })
        })
        .collect();
    for task in tasks {
        let report = task.await.unwrap().unwrap();
        assert_eq!(report.samples, 1001);
        assert_eq!(report.reconnects, 0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_reference_client_recovers_from_a_server_restart() {
    let mut app = TestServer::start().await;
    let id = app.plan(30).await; // 3 s
    let planned = app.trajectory(&id).await;
    for transport in ["sse", "ndjson"] {
        let child = tokio::process::Command::new(env!("CARGO_BIN_EXE_gaitplan"))
            .args([
                "gateway", "--url", &app.base, "--plan", &id, "--pace", "realtime",
            ])
            .args([
                "--format",
                "ndjson",
                "--transport",
                transport,
                "--retry-for",
                "20",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap();
        // Restart in the middle of the stream.
        tokio::time::sleep(Duration::from_millis(1000)).await;
        app.restart(Duration::from_millis(300)).await;
        let output = tokio::time::timeout(Duration::from_secs(30), child.wait_with_output())
            .await
            .expect("the gateway finishes")
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "{transport}: {stderr}");
        let report: serde_json::Value =
            serde_json::from_str(stderr.lines().rev().find(|l| l.starts_with('{')).unwrap())
                .unwrap();
        assert!(
            report["reconnects"].as_u64().unwrap() >= 1,
            "{transport}: {stderr}"
        );
        assert_eq!(report["samples"], 601);
        let samples: Vec<Sample> = String::from_utf8(output.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(samples, planned.samples, "{transport}");
    }
}

#[tokio::test]
async fn the_stream_is_in_the_openapi_document() {
    let app = TestServer::start().await;
    let spec: serde_json::Value = reqwest::get(format!("{}/api-docs/openapi.json", app.base))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let op = &spec["paths"]["/api/v1/plans/{id}/stream"]["get"];
    let content = &op["responses"]["200"]["content"];
    assert!(content.get("text/event-stream").is_some(), "{op}");
    assert!(content.get("application/x-ndjson").is_some(), "{op}");
    for status in ["400", "404", "409"] {
        assert!(op["responses"].get(status).is_some(), "{status}");
    }
    let params: Vec<&str> = op["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for p in [
        "id",
        "Last-Event-ID",
        "from",
        "period",
        "pace",
        "variant",
        "wait",
        "joints",
    ] {
        assert!(params.contains(&p), "{p} in {params:?}");
    }
    // The events: named schemas with `type` as the discriminator.
    let ndjson = &content["application/x-ndjson"]["schema"]["$ref"];
    assert_eq!(ndjson, "#/components/schemas/StreamEvent");
    let event = &spec["components"]["schemas"]["StreamEvent"];
    assert_eq!(event["discriminator"]["propertyName"], "type");
    for (tag, name) in [
        ("meta", "MetaEvent"),
        ("sample", "SampleEvent"),
        ("end", "EndEvent"),
        ("error", "ErrorEvent"),
    ] {
        let reference = format!("#/components/schemas/{name}");
        assert_eq!(event["discriminator"]["mapping"][tag], reference.as_str());
        assert!(
            event["oneOf"]
                .as_array()
                .unwrap()
                .iter()
                .any(|v| v["$ref"] == reference.as_str())
        );
        let schema = &spec["components"]["schemas"][name];
        assert_eq!(
            schema["properties"]["type"]["enum"],
            serde_json::json!([tag]),
            "{name}"
        );
        assert!(
            schema["required"]
                .as_array()
                .is_some_and(|r| r.iter().any(|f| f == "type")),
            "{name}: `type` is required"
        );
    }
    assert!(spec["components"]["schemas"]["SampleEvent"]["properties"]["q"].is_object());
}

/// The whole body of a stream, as text.
async fn body_text(url: &str, ndjson: bool) -> (u16, String) {
    let r = get_stream(url, ndjson, None).await;
    (r.status().as_u16(), r.text().await.unwrap())
}

#[tokio::test]
async fn sse_sends_retry_once_in_the_first_event_with_or_without_wait() {
    let app = TestServer::start().await;
    let done = app.plan(2).await;
    let slow = app.submit(2, 0.031).await;
    for url in [
        app.stream_url(&done, ""),
        app.stream_url(&done, "wait=true"),
        app.stream_url(&slow, "wait=true"),
    ] {
        let (status, body) = body_text(&url, false).await;
        assert_eq!(status, 200, "{body}");
        assert_eq!(body.matches("retry:").count(), 1, "{url}");
        // No block is `retry:` alone: it is in the block of `meta`, the first event.
        let first_event = body
            .split("\n\n")
            .find(|b| b.lines().any(|l| !l.starts_with(':')))
            .unwrap();
        assert!(
            first_event.starts_with("retry: 1000\nevent: meta\n"),
            "{url}: {first_event}"
        );
        let last = body.trim_end().rsplit("\n\n").next().unwrap();
        assert!(
            last.starts_with("event: end\ndata: {\"samples\":"),
            "{url}: {last}"
        );
    }
}

#[tokio::test]
async fn joints_selects_joints_checked_against_the_model() {
    let app = TestServer::start().await;
    let id = app.plan(3).await;
    let trajectory = app.trajectory(&id).await;
    let (a, b) = (trajectory.joints[9].clone(), trajectory.joints[3].clone());
    for ndjson in [false, true] {
        for query in [
            format!("joints={a},{b}"),
            format!("joints={a},{b}&period=0.001&from=5"),
        ] {
            let url = app.stream_url(&id, &query);
            let events = read_events(get_stream(&url, ndjson, None).await, ndjson, None).await;
            assert_eq!(events[0].2["joints"], serde_json::json!([a, b]), "{query}");
            let samples = samples_of(&events);
            assert!(!samples.is_empty());
            if !query.contains("period") {
                assert_eq!(samples.len(), trajectory.samples.len());
                for (s, full) in samples.iter().zip(&trajectory.samples) {
                    for (got, all) in [
                        (&s.q, &full.q),
                        (&s.qd, &full.qd),
                        (&s.qdd, &full.qdd),
                        (&s.tau, &full.tau),
                    ] {
                        assert_eq!(got, &vec![all[9], all[3]]);
                    }
                    assert_eq!(s.waist, full.waist);
                }
            } else {
                assert!(samples.iter().all(|s| s.q.len() == 2 && s.tau.len() == 2));
                assert_eq!(samples[0].i, 5);
            }
        }
    }
    // A name the model does not have: 400 naming it, before any waiting.
    for query in ["joints=l_knee_nope", "joints=l_knee_nope&wait=true"] {
        let slow = app.submit(2, 0.031).await;
        for plan in [&id, &slow] {
            if plan == &slow && !query.contains("wait") {
                continue;
            }
            let (status, body) = body_text(&app.stream_url(plan, query), true).await;
            assert_eq!(status, 400, "{query}: {body}");
            assert!(body.contains("\\\"l_knee_nope\\\""), "{body}");
            assert!(body.contains("joints"), "{body}");
        }
    }
    let (status, body) = body_text(&app.stream_url(&id, &format!("joints={a},{a}")), true).await;
    assert_eq!(status, 400, "{body}");
}

#[tokio::test]
async fn connections_share_one_encoding_within_the_budget() {
    let app = TestServer::start().await;
    let id = app.plan(4).await;
    let state = &app.server.as_ref().unwrap().state;
    let url = app.stream_url(&id, "period=0.001");
    // Two readers at once, one encoding; a third after them, still one.
    let (r1, r2) = tokio::join!(get_stream(&url, true, None), get_stream(&url, true, None));
    let (e1, e2) = tokio::join!(read_events(r1, true, None), read_events(r2, true, None));
    assert_eq!(samples_of(&e1), samples_of(&e2));
    assert_eq!(samples_of(&e1).len(), 401);
    assert_eq!(state.stream_cache.entries(), 1);
    let e3 = read_events(get_stream(&url, true, None).await, true, None).await;
    assert_eq!(samples_of(&e3), samples_of(&e1));
    assert_eq!(state.stream_cache.entries(), 1);
    let held = state.stream_cache.live_bytes();
    assert!(held > 401 * 100, "{held}");
    // Another format is another encoding.
    read_events(get_stream(&url, false, None).await, false, None).await;
    assert_eq!(state.stream_cache.entries(), 2);

    // A budget too small for any encoding: every connection encodes its own samples,
    // and gets the same stream.
    let dir = tempfile::tempdir().unwrap();
    let mut config = Config::new(dir.path().join("gaitplan.db"));
    config.workers = 1;
    config.stream_cache_bytes = 1000;
    let small = Server::start(config, RobotRegistry::with_builtins(), synthetic_planner())
        .await
        .unwrap();
    let base = format!("http://{}", small.addr);
    let submitted: serde_json::Value = reqwest::Client::new()
        .post(format!("{base}/api/v1/plans"))
        .json(&serde_json::json!({"robot": "hoap1", "method": "constant_height", "gait": {"steps": 4, "swing_height": 0.02}}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let small_id = submitted["id"].as_str().unwrap();
    let url = format!("{base}/api/v1/plans/{small_id}/stream?period=0.001&wait=true");
    let events = read_events(get_stream(&url, true, None).await, true, None).await;
    assert_eq!(
        samples_of(&events),
        samples_of(&e1).into_iter().collect::<Vec<_>>()
    );
    assert_eq!(small.state.stream_cache.entries(), 0);
    assert_eq!(small.state.stream_cache.live_bytes(), 0);
    small.shutdown().await.unwrap();
}
