//! Every error case: status, problem+json body naming the field, and nothing stored.

use crate::common::*;
use serde_json::json;

async fn post_raw(
    app: &TestApp,
    content_type: Option<&str>,
    body: impl Into<reqwest::Body>,
) -> reqwest::Response {
    let mut req = app.client.post(app.url("/api/v1/plans")).body(body);
    if let Some(ct) = content_type {
        req = req.header("content-type", ct);
    }
    req.send().await.unwrap()
}

#[tokio::test]
async fn malformed_json_is_400() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let body = assert_problem(
        post_raw(&app, Some("application/json"), "{\"gait\": ").await,
        400,
    )
    .await;
    assert_eq!(problem_fields(&body), ["body"]);
    let body = assert_problem(
        post_raw(&app, Some("application/json"), "{} trailing").await,
        400,
    )
    .await;
    assert_eq!(problem_fields(&body), ["body"]);
    assert_eq!(app.count_plans().await, 0);
    app.stop().await;
}

#[tokio::test]
async fn wrong_content_type_is_415() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let valid = serde_json::to_string(&default_request()).unwrap();
    let body = assert_problem(post_raw(&app, Some("text/plain"), valid.clone()).await, 415).await;
    assert_eq!(problem_fields(&body), ["Content-Type"]);
    assert!(
        body["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("text/plain")
    );
    assert_problem(post_raw(&app, None, valid).await, 415).await;
    assert_eq!(app.count_plans().await, 0);
    app.stop().await;
}

#[tokio::test]
async fn validation_errors_are_422_with_each_field_and_reason() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let cases = [
        (json!({"gait": {"step_length": 2.0}}), "gait.step_length"),
        (json!({"gait": {}, "options": {"dt": 0.5}}), "options.dt"),
        (
            json!({"gait": {}, "options": {"knee_jerk_limit": 0.0}}),
            "options.knee_jerk_limit",
        ),
        (
            json!({"gait": {}, "options": {"knee_jerk_limit": -2e4}}),
            "options.knee_jerk_limit",
        ),
        (json!({"gait": {"stpes": 4}}), "gait.stpes"),
        (json!({"gait": {"steps": "ten"}}), "gait.steps"),
        (json!({"robot": "nobody", "gait": {}}), "robot"),
        (json!({"gait": {"steps": 100000}}), "gait.steps"),
        (json!({"gait": {}, "method": "flying"}), "method"),
        (
            json!({"gait": {}, "footsteps": [
                {"x": 0.0, "y": 0.039, "side": "left"}, {"x": 0.0, "y": -0.039, "side": "right"},
                {"x": 0.05, "y": 0.039, "side": "left"}]}),
            "gait",
        ),
    ];
    for (request, field) in cases {
        let r = app.post_json("/api/v1/plans", &request).await;
        let body = assert_problem(r, 422).await;
        let fields = problem_fields(&body);
        assert!(
            fields.iter().any(|f| f == field),
            "{request}: expected field {field}, got {body}"
        );
        for e in body["errors"].as_array().unwrap() {
            assert!(!e["reason"].as_str().unwrap().is_empty(), "{body}");
        }
    }
    // Several bad fields are all reported.
    let r = app
        .post_json(
            "/api/v1/plans",
            &json!({"gait": {"step_period": -1.0, "swing_height": 5.0}}),
        )
        .await;
    let fields = problem_fields(&assert_problem(r, 422).await);
    assert!(
        fields.contains(&"gait.step_period".to_string())
            && fields.contains(&"gait.swing_height".to_string()),
        "{fields:?}"
    );
    assert_eq!(
        app.count_plans().await,
        0,
        "a rejected request stores nothing"
    );
    app.stop().await;
}

#[tokio::test]
async fn oversized_body_is_413() {
    let app = spawn_app_with(|c| {
        c.workers = 0;
        c.body_limit = 4096;
    })
    .await;
    let steps: Vec<_> = (0..400)
        .map(|i| json!({"x": i as f64 * 0.05, "y": 0.039, "side": "left"}))
        .collect();
    let big = serde_json::to_string(&json!({"footsteps": steps})).unwrap();
    assert!(big.len() > 4096);
    let body = assert_problem(post_raw(&app, Some("application/json"), big).await, 413).await;
    assert_eq!(problem_fields(&body), ["body"]);
    assert!(body["detail"].as_str().unwrap().contains("4096"), "{body}");
    assert_eq!(app.count_plans().await, 0);
    app.stop().await;
}

#[tokio::test]
async fn full_queue_is_503_with_retry_after() {
    let app = spawn_app_with(|c| {
        c.workers = 0;
        c.queue_limit = 2;
    })
    .await;
    app.submit(&default_request()).await;
    app.submit(&default_request()).await;
    let r = app.post_json("/api/v1/plans", &default_request()).await;
    let retry_after: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(retry_after > 0);
    let body = assert_problem(r, 503).await;
    assert!(
        body["detail"].as_str().unwrap().contains("2 plans"),
        "{body}"
    );
    assert_eq!(app.count_plans().await, 2);
    app.stop().await;
}

#[tokio::test]
async fn not_found_and_bad_parameters() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    for path in [
        "/api/v1/plans/0190a0a0-0000-7000-8000-000000000000",
        "/api/v1/plans/not-a-uuid",
        "/api/v1/plans/0190a0a0-0000-7000-8000-000000000000/iterations",
        "/api/v1/plans/0190a0a0-0000-7000-8000-000000000000/events",
        "/api/v1/robots/nobody",
        "/no/such/route",
    ] {
        assert_problem(app.get(path).await, 404).await;
    }
    let r = app
        .client
        .post(app.url("/api/v1/plans/0190a0a0-0000-7000-8000-000000000000/cancel"))
        .send()
        .await
        .unwrap();
    assert_problem(r, 404).await;
    let body = assert_problem(app.get("/api/v1/plans?status=done&limit=1000").await, 400).await;
    assert_eq!(problem_fields(&body), ["status", "limit"]);
    let body = assert_problem(app.get("/api/v1/plans?cursor=abc").await, 400).await;
    assert_eq!(problem_fields(&body), ["cursor"]);
    let r = app
        .client
        .post(app.url("/api/v1/plans"))
        .header("Idempotency-Key", "")
        .json(&default_request())
        .send()
        .await
        .unwrap();
    assert_eq!(
        problem_fields(&assert_problem(r, 400).await),
        ["Idempotency-Key"]
    );
    assert_eq!(app.count_plans().await, 0);
    app.stop().await;
}

#[tokio::test]
async fn an_empty_object_is_the_default_request() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let r = post_raw(&app, Some("application/json"), "{}").await;
    assert_eq!(r.status(), 202);
    let plan: serde_json::Value = r.json().await.unwrap();
    let gait = &plan["request"]["gait"];
    assert_eq!(gait["steps"], 10, "{plan}");
    assert_eq!(gait["step_length"], 0.05);
    assert_eq!(plan["request"]["robot"], "hoap1");
    app.stop().await;
}

#[tokio::test]
async fn a_footsteps_plan_resolves_the_gait_it_walks_with() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    let body = json!({"footsteps": [
        {"x": 0.0, "y": 0.039, "side": "left"}, {"x": 0.0, "y": -0.039, "side": "right"},
        {"x": 0.05, "y": 0.039, "side": "left"}]});
    let plan = app.submit(&body).await;
    let request = &plan["request"];
    assert!(request.get("gait").is_none(), "{plan}");
    // the default single support: 2 s a step, 20 % of it double support
    let duration = request["footsteps"][2]["duration"].as_f64().unwrap();
    assert!((duration - 1.6).abs() < 1e-12, "{plan}");
    assert_eq!(
        request["footstep_gait"],
        json!({"double_support_ratio": 0.2, "swing_height": 0.02}),
        "{plan}"
    );
    app.stop().await;
}

#[tokio::test]
async fn bad_bodies_name_every_field_in_plain_words() {
    let app = spawn_app_with(|c| c.workers = 0).await;
    for (body, what) in [
        ("[]", "an array"),
        ("[{\"gait\": {}}]", "an array"),
        ("\"hoap1\"", "a string"),
        ("3", "a number"),
        ("true", "a boolean"),
    ] {
        let p = assert_problem(post_raw(&app, Some("application/json"), body).await, 422).await;
        assert_eq!(problem_fields(&p), ["body"], "{body}: {p}");
        assert_eq!(
            p["errors"][0]["reason"],
            format!("must be a JSON object, got {what}"),
            "{body}"
        );
    }
    // Wrong types in several fields at once, an unknown field and a range error: every
    // one is named, in one wording.
    let body = json!({
        "robot": 7,
        "method": "flying",
        "gait": {"steps": -3, "step_length": "far", "step_period": 0.0},
        "options": {"max_iterations": 1.5, "dt": [0.005], "speed": 1},
    });
    let p = assert_problem(
        post_raw(&app, Some("application/json"), body.to_string()).await,
        422,
    )
    .await;
    let mut fields = problem_fields(&p);
    fields.sort();
    assert_eq!(
        fields,
        [
            "gait.step_length",
            "gait.step_period",
            "gait.steps",
            "method",
            "options.dt",
            "options.max_iterations",
            "options.speed",
            "robot"
        ],
        "{p}"
    );
    for e in p["errors"].as_array().unwrap() {
        let reason = e["reason"].as_str().unwrap();
        for internal in [
            "u32",
            "f64",
            "i64",
            "struct",
            "`",
            "line ",
            "column",
            "sequence",
            "invalid type",
        ] {
            assert!(!reason.contains(internal), "{}: {reason}", e["field"]);
        }
    }
    let reason = |f: &str| {
        p["errors"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["field"] == f)
            .unwrap()["reason"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(
        reason("gait.steps"),
        "must be a whole number, 0 or more, got -3"
    );
    assert_eq!(reason("robot"), "must be a string, got 7");
    assert_eq!(
        reason("method"),
        "must be one of straight_leg, constant_height, got \"flying\""
    );
    assert_eq!(reason("options.dt"), "must be a number, got an array");
    assert!(
        reason("gait.step_period").starts_with("must be"),
        "a range error beside"
    );
    assert_eq!(app.count_plans().await, 0);
    app.stop().await;
}
