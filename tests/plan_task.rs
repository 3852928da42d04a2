//! Complete-task planning on the real stack (Drake collision checker, Pinocchio IK, toppra) for a
//! hand-built Cup-in-Drawer candidate: a top-down rim grasp on the cabinet top, placement on the drawer
//! bottom, withdrawal; the timed trajectory passes the independent checker.

use std::path::PathBuf;

use knowdemo::backend::planning::DrakeTaskBackend;
use knowdemo::plan::check::{check_trajectory, CheckOptions};
use knowdemo::plan::limits::JointLimits;
use knowdemo::plan::request::{PlanRequest, Step, TransportStep};
use knowdemo::plan::task::{plan_task, tcp_rotation, TaskPlanOptions, HOME};
use knowdemo::plan::trajectory::SegmentKind;
use knowdemo::scene::SceneIndex;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cup_in_drawer_request() -> PlanRequest {
    let scene =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer/scene.json");
    let index = SceneIndex::load(&scene).expect("scene loads");
    let layout = index.nominal_layout().clone();
    let cup = layout.world_from_entity["cup"];
    // Rim grasp from above on the cup's -y wall: fingers close across the wall (along y).
    let down = tcp_rotation(&Vector3::new(0.0, 0.0, -1.0), &Vector3::y()).unwrap();
    let rim = cup.translation.vector + Vector3::new(0.0, -0.033, 0.085 - 0.012);
    let world_from_tcp = Isometry3::from_parts(Translation3::from(rim), down);
    let object_from_gripper = cup.inverse() * world_from_tcp;
    let bottom = index
        .world_from_part(&layout, "cabinet", "drawer_bottom")
        .unwrap();
    let goal = Isometry3::from_parts(
        // The front of the drawer (towards the robot), clear of the cabinet body above the drawer's back.
        Translation3::from(bottom.translation.vector + Vector3::new(-0.07, 0.0, 0.001)),
        UnitQuaternion::identity(),
    );
    PlanRequest {
        task: "cup_in_drawer".into(),
        candidate: 0,
        scene,
        layout: layout.to_json(),
        start_q: HOME,
        steps: vec![Step::Transport(TransportStep {
            subtask: "cup_into_drawer".into(),
            object: "cup".into(),
            object_from_gripper,
            grasp_width_m: 0.004,
            world_from_object_start: cup,
            world_from_object_waypoints: vec![],
            world_from_object_goal: goal,
            lift_m: 0.12,
            withdraw_m: 0.12,
            support: vec!["cabinet".into()],
            upright_tolerance_rad: Some(0.5),
        })],
        labels: Default::default(),
    }
}

#[test]
fn cup_in_drawer_top_down_plan_is_complete_and_within_limits() {
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let request = cup_in_drawer_request();
    let limits = JointLimits::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let plan = match plan_task(
        &mut backend,
        &request,
        &limits,
        &TaskPlanOptions::default(),
        &mut rng,
    ) {
        Ok(p) => p,
        Err(f) => panic!("planning failed: {f}"),
    };
    let kinds: Vec<SegmentKind> = plan.segments.iter().map(|s| s.kind).collect();
    for k in [
        SegmentKind::Transit,
        SegmentKind::Grasp,
        SegmentKind::Lift,
        SegmentKind::Transfer,
        SegmentKind::Place,
        SegmentKind::Withdraw,
    ] {
        assert!(kinds.contains(&k), "missing {k:?} in {kinds:?}");
    }
    let report = check_trajectory(&plan.trajectory, &limits, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    assert!(plan.trajectory.duration_s() > 1.0);
    assert!(plan.checks > 100);
}
