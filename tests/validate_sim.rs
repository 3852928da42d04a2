//! Simulation validation on the real stack: the Cup-in-Drawer candidate of tests/plan_task.rs is planned,
//! simulated in Drake (SAP contact, joint PD), and the monitors accept it (cup held, placed in the drawer,
//! released, gripper withdrawn); crafted failures (the gripper never closing, a trajectory cut before the
//! release) are rejected with the right subtask and predicate; the rollout becomes a dataset episode.
//! One test function: the simulations share one plan and run one at a time.

use std::path::PathBuf;

use knowdemo::backend::planning::DrakeTaskBackend;
use knowdemo::backend::simulation::simulate;
use knowdemo::dataset::{CameraCalibration, ExecutionLabels, SubtaskLabel};
use knowdemo::plan::limits::JointLimits;
use knowdemo::plan::request::PlanRequest;
use knowdemo::plan::task::{plan_task, TaskPlanOptions};
use knowdemo::plan::trajectory::GripperCommand;
use knowdemo::scene::SceneIndex;
use knowdemo::validate::{
    conditions_from_request, episode_from_rollout, evaluate, goal_conditions, verify_labels,
    EpisodeContext, Goal, MonitorOptions, SimStatus, SimulationRequest, Verdict,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cup_in_drawer_request() -> PlanRequest {
    let scene =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer/scene.json");
    knowdemo::plan::reference::cup_in_drawer_rim_request(&scene).expect("the reference candidate")
}

fn failures_of(verdict: &Verdict) -> Vec<(String, String)> {
    verdict
        .failures
        .iter()
        .map(|f| (f.subtask.clone(), f.predicate.key().to_string()))
        .collect()
}

#[test]
fn cup_in_drawer_rollout_is_accepted_and_crafted_failures_are_rejected() {
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let request = cup_in_drawer_request();
    let index = SceneIndex::load(&request.scene).expect("scene loads");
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
    let mut conditions = conditions_from_request(&request);
    conditions.extend(goal_conditions(&[
        Goal::Contained {
            object: "cup".into(),
            entity: "cabinet".into(),
            volume_part: "interior".into(),
        },
        Goal::Released {
            object: "cup".into(),
        },
        Goal::GripperClear {
            entity: "cabinet".into(),
            part: "interior".into(),
            distance_m: 0.03,
        },
    ]));
    let options = MonitorOptions::default();

    // the plan as planned
    let sim = SimulationRequest::new(
        request.scene.clone(),
        request.layout.clone(),
        plan.trajectory.clone(),
    );
    let rollout = simulate(&sim).expect("simulation runs");
    assert_eq!(rollout.status, SimStatus::Completed);
    assert!(rollout.sim_time_s > plan.trajectory.duration_s() + 0.9);
    // 10 Hz frames over trajectory + 1 s settling
    let expected = ((plan.trajectory.duration_s() + 1.0) * 10.0).floor() as usize;
    assert!(
        rollout.frames.len().abs_diff(expected + 1) <= 1,
        "{} frames, expected about {}",
        rollout.frames.len(),
        expected + 1
    );
    let verdict = evaluate(&index, &rollout, &conditions, &options);
    assert!(verdict.accepted, "{:#?}", verdict.failures);
    // the fingers touched the cup while it was held, and the cup left the cabinet top
    assert!(rollout.frames.iter().any(|f| f
        .contacts
        .iter()
        .any(|c| c.a.is_robot() && c.a.link.contains("finger") && c.b.model == "cup")));
    let cup0 = rollout.frames[0].world_from_entity["cup"]
        .translation
        .vector;
    let cup1 = rollout.last().unwrap().world_from_entity["cup"]
        .translation
        .vector;
    assert!((cup1 - cup0).norm() > 0.1, "the cup did not move");
    println!(
        "rollout: {:.2} s simulated in {:.2} s wall (real-time factor {:.2})",
        rollout.sim_time_s,
        rollout.wall_time_s,
        rollout.real_time_factor()
    );

    // execution labels: a rim grasp of the cup is verified; a handle label is not (never touched)
    let rim_label = ExecutionLabels {
        subtasks: vec![SubtaskLabel {
            subtask: "cup_into_drawer".into(),
            target_entities: vec!["cup".into(), "cabinet".into()],
            contact_part: "rim".into(),
            interaction_mode: "grasp_transport".into(),
            grasp_strategy: Some("rim".into()),
        }],
    };
    let label_failures = verify_labels(&index, &rim_label, &rollout);
    assert!(label_failures.is_empty(), "{label_failures:#?}");
    let handle_label = ExecutionLabels {
        subtasks: vec![SubtaskLabel {
            subtask: "open".into(),
            target_entities: vec!["cabinet".into()],
            contact_part: "handle".into(),
            interaction_mode: "grasped_articulation".into(),
            grasp_strategy: Some("handle".into()),
        }],
    };
    let label_failures = verify_labels(&index, &handle_label, &rollout);
    assert_eq!(label_failures.len(), 1, "{label_failures:#?}");
    assert!(
        ["label_target", "label_contact_part"].contains(&label_failures[0].predicate.key()),
        "{label_failures:#?}"
    );

    // the episode: one frame per rollout frame, actions from consecutive TCP poses, gripper command
    let camera = CameraCalibration::from_scene_camera(&index.camera);
    let episode = episode_from_rollout(
        &rollout,
        EpisodeContext {
            task: "Put the cup into the drawer.".into(),
            labels: rim_label,
            knowledge: serde_json::Value::Null,
            bindings: serde_json::Value::Null,
            camera,
            wrist_camera: None,
        },
        &index,
    );
    assert_eq!(episode.frames.len(), rollout.frames.len());
    assert!(episode.frames.iter().any(|f| f.action.gripper_close));
    let mut movable: Vec<&str> = index
        .entities()
        .iter()
        .filter(|e| !e.fixed && rollout.frames[0].world_from_entity.contains_key(&e.id))
        .map(|e| e.id.as_str())
        .collect();
    movable.sort_unstable();
    assert!(movable.contains(&"cup"), "{movable:?}");
    assert!(episode.frames.iter().all(|f| f
        .world_from_objects
        .keys()
        .map(String::as_str)
        .eq(movable.iter().copied())));
    let f0 = &episode.frames[0];
    let f1 = &episode.frames[1];
    assert!(
        (f0.action.translation_m
            - (f1.world_from_tcp.translation.vector - f0.world_from_tcp.translation.vector))
            .norm()
            < 1e-12
    );

    // crafted failure 1: the gripper never closes (stays open throughout); no grasp happens, the cup stays
    // on the cabinet top
    let mut open = plan.trajectory.clone();
    open.set_gripper(GripperCommand::Open);
    let rollout_open = simulate(&SimulationRequest::new(
        request.scene.clone(),
        request.layout.clone(),
        open,
    ))
    .expect("simulation runs");
    let verdict = evaluate(&index, &rollout_open, &conditions, &options);
    assert!(!verdict.accepted);
    let failed = failures_of(&verdict);
    assert!(
        failed.contains(&("cup_into_drawer".into(), "grasp_held".into())),
        "{failed:?}"
    );
    assert!(
        failed.contains(&("final_goal".into(), "contained".into())),
        "{failed:?}"
    );

    // crafted failure 2: the trajectory cut before the release: the cup is in the drawer, still grasped
    let closed_at = plan
        .trajectory
        .samples
        .iter()
        .position(|s| matches!(s.gripper, GripperCommand::Close))
        .expect("the plan closes the gripper");
    let release = closed_at
        + plan.trajectory.samples[closed_at..]
            .iter()
            .position(|s| matches!(s.gripper, GripperCommand::Open))
            .expect("the plan opens the gripper after the grasp");
    let mut cut = plan.trajectory.clone();
    cut.samples.truncate(release);
    let rollout_cut = simulate(&SimulationRequest::new(
        request.scene.clone(),
        request.layout.clone(),
        cut,
    ))
    .expect("simulation runs");
    let verdict = evaluate(&index, &rollout_cut, &conditions, &options);
    assert!(!verdict.accepted);
    let failed = failures_of(&verdict);
    assert!(
        failed.contains(&("cup_into_drawer".into(), "released".into())),
        "{failed:?}"
    );
    assert!(
        failed.contains(&("final_goal".into(), "released".into())),
        "{failed:?}"
    );
    assert!(
        !failed.contains(&("cup_into_drawer".into(), "grasp_held".into())),
        "{failed:?}"
    );
}
