//! The upload against a running service: 201 with the model, usable in a plan,
//! listed, kept across a restart; bad uploads get 422 naming the problem.

use crate::service::RobotRegistry;
use crate::service::{Config, Server, state};

fn shared(file: &str) -> String {
    crate::gait::robot::urdf::tests::shared_urdf(file)
}

async fn start(db: &std::path::Path) -> Server {
    let mut config = Config::new(db.to_path_buf());
    config.workers = 1;
    Server::start(
        config,
        RobotRegistry::with_builtins(),
        state::real_planner(),
    )
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_then_plan_list_and_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("g.db");
    let server = start(&db).await;
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let body = serde_json::json!({
        "name": "op3",
        "urdf": shared("robotis_op3.urdf"),
        "foot": {"sole_depth": 0.0305, "length": 0.12, "width": 0.066},
    });
    let r = client
        .post(format!("{base}/api/v1/robots"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    assert_eq!(r.headers()["location"], "/api/v1/robots/op3");
    let v: serde_json::Value = r.json().await.unwrap();
    assert_eq!(v["name"], "op3");
    assert_eq!(v["version"], 1);
    assert!((v["total_mass_kg"].as_f64().unwrap() - 3.147).abs() < 5e-4);
    assert_eq!(v["legs"]["left"]["joints"][3], "l_knee");
    assert_eq!(v["legs"]["left"]["analytic_ik"], true);
    assert!(
        v["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("placeholders"))
    );
    let hash = v["hash"].as_str().unwrap().to_string();

    // listed with the built-ins
    let list: serde_json::Value = client
        .get(format!("{base}/api/v1/robots"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let names: Vec<&str> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"op3") && names.contains(&"hoap1"),
        "{names:?}"
    );

    // a plan for it is accepted and records the model's hash
    let plan = serde_json::json!({"robot": "op3", "method": "constant_height",
        "gait": {"steps": 4, "step_length": 0.04, "step_width": 0.08, "swing_height": 0.01}});
    let r = client
        .post(format!("{base}/api/v1/plans"))
        .json(&plan)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    let p: serde_json::Value = r.json().await.unwrap();
    assert_eq!(p["robot_hash"], hash.as_str());

    // a second upload is version 2
    let r = client
        .post(format!("{base}/api/v1/robots"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    assert_eq!(r.json::<serde_json::Value>().await.unwrap()["version"], 2);
    server.shutdown().await.unwrap();

    // after a restart the upload is still there, the same model
    let server = start(&db).await;
    let base = format!("http://{}", server.addr);
    let got: serde_json::Value = client
        .get(format!("{base}/api/v1/robots/op3"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(got["hash"], hash.as_str());
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_uploads_get_422_naming_the_problem_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&dir.path().join("g.db")).await;
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let post = |body: serde_json::Value| {
        let client = client.clone();
        let url = format!("{base}/api/v1/robots");
        async move {
            let r = client.post(url).json(&body).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<serde_json::Value>().await.unwrap())
        }
    };
    // no foot geometry for the OP3
    let (s, v) = post(serde_json::json!({"name": "op3", "urdf": shared("robotis_op3.urdf")})).await;
    assert_eq!(s, 422);
    assert_eq!(v["errors"][0]["field"], "foot");
    assert!(
        v["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("foot.sole_depth"),
        "{v}"
    );
    // a negative mass
    let urdf = shared("talos_reduced.urdf").replacen(
        r#"<mass value="3.63668" />"#,
        r#"<mass value="-3.63668" />"#,
        1,
    );
    assert!(
        urdf != shared("talos_reduced.urdf"),
        "the TALOS fixture changed"
    );
    let (s, v) = post(
        serde_json::json!({"name": "t", "urdf": urdf, "foot": {"length": 0.2, "width": 0.13}}),
    )
    .await;
    assert_eq!(s, 422);
    assert_eq!(v["errors"][0]["field"], "urdf");
    assert!(
        v["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("leg_left_4_link"),
        "{v}"
    );
    // DESIGN 1.5: a drive given for a joint whose URDF effort limit it cannot reach
    // (OP3's placeholder 1000 N m) is a 422 naming the joint, per-joint map or not
    let op3_foot = serde_json::json!({"sole_depth": 0.0305, "length": 0.114, "width": 0.053});
    let (s, v) = post(
        serde_json::json!({"name": "op3", "urdf": shared("robotis_op3.urdf"),
        "foot": op3_foot, "motor": {"l_knee": {"gear_intermittent_torque": 6.0}}}),
    )
    .await;
    assert_eq!(
        (s, v["errors"][0]["field"].as_str()),
        (422, Some("motor")),
        "{v}"
    );
    let reason = v["errors"][0]["reason"].as_str().unwrap();
    assert!(
        reason.contains("joint 'l_knee'") && reason.contains("1000 N m"),
        "{v}"
    );
    // a bad name, a built-in name, unknown fields
    let (s, v) = post(serde_json::json!({"name": "a b", "urdf": "<robot/>"})).await;
    assert_eq!((s, v["errors"][0]["field"].as_str()), (422, Some("name")));
    let (s, _) =
        post(serde_json::json!({"name": "hoap1", "urdf": shared("talos_reduced.urdf")})).await;
    assert_eq!(s, 409);
    let (s, _) = post(serde_json::json!({"name": "x", "urdf": "<robot/>", "feet": {}})).await;
    assert!(s == 400 || s == 422, "{s}");
    // nothing was stored
    let list: serde_json::Value = client
        .get(format!("{base}/api/v1/robots"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(
        list["items"].as_array().unwrap().len(),
        crate::gait::robot::robots::builtin_names().len()
    );
    // the same URDF on its default drive imports, each 1000 N m limit clamped and reported
    let (s, v) = post(
        serde_json::json!({"name": "op3", "urdf": shared("robotis_op3.urdf"),
        "foot": op3_foot}),
    )
    .await;
    assert_eq!(s, 201, "{v}");
    let knee = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["name"] == "l_knee")
        .unwrap();
    assert_eq!(knee["effort_limit_urdf_nm"], 1000.0);
    let drive_peak = knee["drive"]["peak_torque_nm"].as_f64().unwrap();
    assert_eq!(knee["effort_limit_nm"].as_f64().unwrap(), drive_peak);
    assert!(drive_peak < 10.0, "{knee}");
    assert!(
        v["warnings"].as_array().unwrap().iter().any(|w| w
            .as_str()
            .unwrap()
            .contains("'l_knee': effort limit 1000 N m clamped")),
        "{v}"
    );
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nao_uploads_with_its_coupled_hip_locked_and_plain_json_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let server = start(&dir.path().join("g.db")).await;
    let base = format!("http://{}", server.addr);
    let body = serde_json::json!({"name": "nao", "urdf": shared("nao_v50.urdf"),
        "foot": {"length": 0.16, "width": 0.088, "center_offset_x": 0.016}});
    let r = reqwest::Client::new()
        .post(format!("{base}/api/v1/robots"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let v: serde_json::Value = r.json().await.unwrap();
    assert!((v["foot"]["sole_depth"].as_f64().unwrap() - 0.04511).abs() < 1e-12);
    let joints = v["joints"].as_array().unwrap();
    // every limit is a JSON number (continuous finger joints included)
    assert!(joints.iter().all(|j| j["lower_rad"].is_number()
        && j["upper_rad"].is_number()
        && j["effort_limit_nm"].is_number()));
    let yp = joints.iter().find(|j| j["name"] == "RHipYawPitch").unwrap();
    assert_eq!(
        (yp["lower_rad"].as_f64(), yp["upper_rad"].as_f64()),
        (Some(0.0), Some(0.0))
    );
    assert!(
        v["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("turning is not"))
    );
    server.shutdown().await.unwrap();
}
