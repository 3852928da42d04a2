//! Benchmark of the simulation validation: plans the Cup-in-Drawer candidate of tests/plan_task.rs once,
//! then simulates it in Drake (SAP, 2 ms step, joint PD) without images and with 224x224 RGB images at
//! 10 Hz (hydroelastic with point fallback, the default), and without images with point contact, and prints the real-time factor (simulated / wall seconds), rollouts per minute and, for images,
//! the JSON transfer overhead (the call's wall time minus the simulation's own). Asserts nothing about speed.
//!
//! Run: `scripts/bench-validate [rollouts=2]` (or `cargo run --release --example bench_validate -- [n]`).

use std::path::PathBuf;
use std::time::Instant;

use knowdemo::backend::planning::DrakeTaskBackend;
use knowdemo::backend::simulation::simulate;
use knowdemo::plan::limits::JointLimits;
use knowdemo::plan::request::PlanRequest;
use knowdemo::plan::task::{plan_task, TaskPlanOptions};
use knowdemo::scene::SceneIndex;
use knowdemo::validate::{
    conditions_from_request, evaluate, square_camera, ContactModel, MonitorOptions,
    SimulationRequest,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cup_in_drawer_request() -> PlanRequest {
    let scene =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer/scene.json");
    knowdemo::plan::reference::cup_in_drawer_rim_request(&scene).expect("the reference candidate")
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2)
        .max(1);
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let request = cup_in_drawer_request();
    let index = SceneIndex::load(&request.scene).expect("scene loads");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let plan = plan_task(
        &mut backend,
        &request,
        &JointLimits::panda(),
        &TaskPlanOptions::default(),
        &mut rng,
    )
    .expect("the cup-in-drawer candidate plans");
    let conditions = conditions_from_request(&request);
    println!(
        "trajectory {:.2} s + 1.0 s settling, {n} rollout(s) per setting, 2 ms SAP step, 10 Hz recording",
        plan.trajectory.duration_s()
    );
    for (render, contact_model) in [
        (false, ContactModel::HydroelasticWithFallback),
        (true, ContactModel::HydroelasticWithFallback),
        (false, ContactModel::Point),
    ] {
        let mut sim = SimulationRequest::new(
            request.scene.clone(),
            request.layout.clone(),
            plan.trajectory.clone(),
        );
        sim.render = render;
        sim.options.contact_model = contact_model;
        sim.camera = render.then(|| square_camera(&index.camera, 224));
        // warm-up: builds (and caches) the plant for this setting
        let warm = Instant::now();
        let _ = simulate(&sim).expect("simulation runs");
        let warm_s = warm.elapsed().as_secs_f64();
        let (mut sim_s, mut wall_s, mut python_s, mut accepted) = (0.0, 0.0, 0.0, 0);
        for _ in 0..n {
            let t = Instant::now();
            let rollout = simulate(&sim).expect("simulation runs");
            wall_s += t.elapsed().as_secs_f64();
            sim_s += rollout.sim_time_s;
            python_s += rollout.wall_time_s;
            if evaluate(&index, &rollout, &conditions, &MonitorOptions::default()).accepted {
                accepted += 1;
            }
        }
        println!(
            "{:<12} {:<22} real-time factor {:.2}, {:.2} rollouts/min, {:.2} s per rollout (first call {:.2} s), \
             JSON transfer {:.3} s per rollout, {accepted}/{n} accepted",
            contact_model.as_str().split('_').next().unwrap_or("contact"),
            if render { "render 224x224 10 Hz:" } else { "no rendering:" },
            sim_s / wall_s,
            60.0 * n as f64 / wall_s,
            wall_s / n as f64,
            warm_s,
            (wall_s - python_s) / n as f64,
        );
    }
}
