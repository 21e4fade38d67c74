//! Cost of one warm-started numeric leg IK solve (the planner's per-sample case) on the
//! ROBOTIS OP3 (its hip yaw axis 0.1 mm off the hip centre) and on TALOS, against the
//! analytic solver on both (on OP3 with its passes following the hip centre about the
//! yaw axis, which is what the planner runs).
//!
//! `cargo bench --bench numeric_ik`

use criterion::{Criterion, criterion_group, criterion_main};
use gaitplan::gait::robot::kinematics::{ankle_pose, leg_ik};
use gaitplan::gait::robot::numeric_ik::leg_ik_numeric;
use gaitplan::gait::robot::urdf::{FootOptions, UrdfOptions, model_from_urdf};
use gaitplan::gait::{Model, Side};
use nalgebra::{Isometry3, Vector3};
use std::hint::black_box;

fn load(file: &str, foot: FootOptions) -> Model {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("robots")
        .join(file);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{} is missing: {e}", path.display()));
    let opts = UrdfOptions {
        foot,
        ..Default::default()
    };
    model_from_urdf(file, &text, &opts).unwrap().model
}

/// 1000 samples of a slow swing: waist and foot poses 5 ms apart.
fn trajectory(model: &Model) -> Vec<(Isometry3<f64>, Isometry3<f64>)> {
    let leg = model.leg(Side::Left);
    let l = leg.length();
    (0..1000)
        .map(|i| {
            let t = i as f64 * 0.005;
            let waist = Isometry3::new(
                Vector3::new(
                    0.1 * l * t.sin(),
                    0.05 * l * (2.0 * t).sin(),
                    0.93 * l - leg.hip_in_base.z,
                ),
                Vector3::new(0.0, 0.0, 0.1 * t.sin()),
            );
            let ankle = ankle_pose(
                model,
                [0.15 * l * (0.7 * t).cos(), leg.hip_in_base.y],
                0.03 * l * t.sin().abs(),
                0.1 * t.sin(),
            );
            (waist, ankle)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let op3 = load(
        "robotis_op3.urdf",
        FootOptions {
            sole_depth: Some(0.0305),
            length: Some(0.128),
            width: Some(0.08),
            center_offset_x: None,
        },
    );
    let talos = load(
        "talos_reduced.urdf",
        FootOptions {
            length: Some(0.2),
            width: Some(0.13),
            ..Default::default()
        },
    );
    for (name, model) in [("op3", &op3), ("talos", &talos)] {
        let traj = trajectory(model);
        c.bench_function(
            &format!("numeric_leg_ik_warm_{name}_per_solve_x1000"),
            |b| {
                b.iter(|| {
                    let mut seed = [0.0; 6];
                    for (w, a) in &traj {
                        let s = leg_ik_numeric(model, Side::Left, w, a, &seed);
                        seed = s.q;
                    }
                    black_box(seed)
                })
            },
        );
    }
    for (name, model) in [("op3", &op3), ("talos", &talos)] {
        let traj = trajectory(model);
        c.bench_function(&format!("analytic_leg_ik_{name}_per_solve_x1000"), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for (w, a) in &traj {
                    acc += leg_ik(model, Side::Left, w, a).q[3];
                }
                black_box(acc)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
