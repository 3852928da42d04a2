//! Complete-task planning on the real stack (Drake collision checker, Pinocchio IK, toppra) for a
//! hand-built Cup-in-Drawer candidate: a top-down rim grasp on the cabinet top, placement on the drawer
//! bottom, withdrawal; the timed trajectory passes the independent checker.

use std::path::PathBuf;

use knowdemo::backend::planning::DrakeTaskBackend;
use knowdemo::plan::check::{check_trajectory, CheckOptions};
use knowdemo::plan::limits::JointLimits;
use knowdemo::plan::request::PlanRequest;
use knowdemo::plan::task::{plan_task, TaskPlanOptions};
use knowdemo::plan::trajectory::SegmentKind;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn cup_in_drawer_request() -> PlanRequest {
    let scene =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer/scene.json");
    knowdemo::plan::reference::cup_in_drawer_rim_request(&scene).expect("the reference candidate")
}

#[test]
fn cup_in_drawer_top_down_plan_is_complete_and_within_limits() {
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let request = cup_in_drawer_request();
    let limits = JointLimits::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let t = std::time::Instant::now();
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
    // The stages partition the planning time: none is counted inside another.
    let wall = t.elapsed().as_secs_f64();
    let stages: f64 = plan.time_s.values().sum();
    assert!(
        stages <= wall,
        "stages sum to {stages:.4} s in {wall:.4} s: {:?}",
        plan.time_s
    );
    for stage in ["world", "collision", "ik", "free_space", "timing"] {
        assert!(plan.time_s.get(stage).is_some_and(|s| *s > 0.0), "{stage}");
    }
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

/// Plans the first candidates (run seed 1) of a bundled task until one plans completely; returns that
/// plan, or every failure when none did.
fn first_complete_plan(task: &str, budget: usize) -> knowdemo::plan::task::TaskPlan {
    use knowdemo::attempt::{generate_candidates, CandidateConfig, Outcome};
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("models/tasks")
        .join(task);
    let knowledge = knowdemo::knowledge::Knowledge::load(&dir.join("knowledge.json")).unwrap();
    let index = knowdemo::scene::SceneIndex::load(&dir.join("scene.json")).unwrap();
    let config = CandidateConfig {
        first: 0,
        budget,
        seed: 1,
        guidance: true,
        reference_only: false,
    };
    let run = generate_candidates(&knowledge, &index, &config).unwrap();
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let limits = JointLimits::panda();
    let mut failures = Vec::new();
    for attempt in &run.attempts {
        let Outcome::Candidate(c) = &attempt.outcome else {
            continue;
        };
        let planned = knowdemo::plan::run::plan_one(
            &mut backend,
            &c.request,
            &limits,
            &TaskPlanOptions::default(),
            1,
        );
        match planned.result {
            Ok(plan) => {
                // The independent checker has the last word (plan_one ran it too).
                let report = check_trajectory(&plan.trajectory, &limits, &CheckOptions::default());
                assert!(report.is_ok(), "{task}: {report}");
                return plan;
            }
            Err(f) => failures.push(format!("{}: {:?}", f.key(), f.detail)),
        }
    }
    panic!("{task}: no complete plan in {budget} candidates: {failures:?}");
}

#[test]
fn drawer_storage_plans_completely_with_the_drawer_opened_and_closed() {
    // Four candidates: the planner completes about 5-7 of 8 Drawer Storage candidates (more with the
    // panel push, whose contact varies), so two were too few once the candidates changed.
    let plan = first_complete_plan("drawer_storage", 4);
    let moving: Vec<&str> = plan
        .segments
        .iter()
        .filter_map(|s| s.moving_joint.as_ref().map(|_| s.subtask.as_str()))
        .collect();
    assert_eq!(moving, ["open_drawer", "close_drawer"], "{moving:?}");
    assert!(plan
        .segments
        .iter()
        .any(|s| s.kind == SegmentKind::Place && s.subtask == "insert_banana"));
}

#[test]
fn close_microwave_plans_a_complete_door_push() {
    let plan = first_complete_plan("close_microwave", 2);
    let push = plan
        .segments
        .iter()
        .find(|s| s.kind == SegmentKind::Push)
        .expect("a push segment");
    let (joint, values) = push.moving_joint.as_ref().unwrap();
    assert_eq!(joint, "microwave/door_joint");
    assert!(values.first().unwrap() >= &1.2 && values.last().unwrap().abs() < 1e-9);
    assert_eq!(plan.segments.last().unwrap().kind, SegmentKind::Withdraw);
}

#[test]
fn two_fruit_placement_plans_both_transports_within_limits() {
    let plan = first_complete_plan("two_fruit_placement", 2);
    let placed: Vec<&str> = plan
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Place)
        .map(|s| s.subtask.as_str())
        .collect();
    assert_eq!(placed.len(), 2, "{placed:?}");
    assert_ne!(placed[0], placed[1]);
}

/// Cup-to-Cabinet, run seed 0, candidate 0 (a side grasp under the drawer): its Cartesian transfer
/// routes fail (IK along them, from the grasp's arm configuration) and an unconstrained RRT-Connect path
/// tilted the cup past its upright tolerance (`transfer:orientation`). Planned on the upright manifold it
/// plans completely, and the cup stays upright within the tolerance at every configuration checked along
/// the transfer's edges and at every sample of the timed transfer.
#[test]
fn cup_to_cabinet_transfer_keeps_the_cup_upright() {
    use knowdemo::attempt::{generate_candidates, CandidateConfig, Outcome};
    use knowdemo::plan::freespace::interpolate;
    use knowdemo::plan::task::TaskBackend;
    use knowdemo::robot::HAND_TO_TCP_M;
    use nalgebra::{Isometry3, Vector3};
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_to_cabinet");
    let knowledge = knowdemo::knowledge::Knowledge::load(&dir.join("knowledge.json")).unwrap();
    let index = knowdemo::scene::SceneIndex::load(&dir.join("scene.json")).unwrap();
    let config = CandidateConfig {
        first: 0,
        budget: 1,
        seed: 0,
        guidance: true,
        reference_only: false,
    };
    let run = generate_candidates(&knowledge, &index, &config).unwrap();
    let Some(Outcome::Candidate(c)) = run.attempts.first().map(|a| &a.outcome) else {
        panic!("candidate 0 was not sampled");
    };
    let request = &c.request;
    let knowdemo::plan::request::Step::Transport(step) = &request.steps[0] else {
        panic!("a transport step");
    };
    let tol = step.upright_tolerance_rad.expect("an upright condition");
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let limits = JointLimits::panda();
    let planned = knowdemo::plan::run::plan_one(
        &mut backend,
        request,
        &limits,
        &TaskPlanOptions::default(),
        0,
    );
    let plan = match planned.result {
        Ok(p) => p,
        Err(f) => panic!("candidate 0 did not plan: {} {:?}", f.key(), f.detail),
    };
    let transfers: Vec<_> = plan
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Transfer)
        .collect();
    assert_eq!(transfers.len(), 1);
    let seg = transfers[0];
    let (object, hand_from_object) = seg.state.attached.clone().expect("the cup is carried");
    assert_eq!(object, step.object);
    let tcp_from_object = Isometry3::translation(0.0, 0.0, -HAND_TO_TCP_M) * hand_from_object;
    let tilt = |qs: &[[f64; 7]], backend: &mut DrakeTaskBackend| -> f64 {
        let poses = backend.tcp(qs).unwrap();
        assert_eq!(poses.len(), qs.len());
        poses
            .iter()
            .map(|p| {
                let z = (p * tcp_from_object).rotation * Vector3::z();
                z.z.clamp(-1.0, 1.0).acos()
            })
            .fold(0.0, f64::max)
    };
    // Every configuration the planner's checks interpolate (5 mm of robot motion apart, finer than the
    // 2 cm of the orientation check).
    let mut checked = vec![seg.path[0]];
    for w in seg.path.windows(2) {
        checked.extend(interpolate(&w[0], &w[1], 0.005));
    }
    let worst = tilt(&checked, &mut backend);
    assert!(
        worst <= tol,
        "the cup tilts {worst} rad > {tol} along the transfer path"
    );
    // The timed trajectory's transfer samples.
    let timed: Vec<[f64; 7]> = plan
        .trajectory
        .samples
        .iter()
        .filter(|s| s.segment == Some(SegmentKind::Transfer))
        .map(|s| s.q)
        .collect();
    assert!(timed.len() > 10);
    let worst = tilt(&timed, &mut backend);
    assert!(
        worst <= tol,
        "the cup tilts {worst} rad > {tol} along the timed transfer"
    );
    // Free space kept the planning margin from the environment; interaction segments used the exact
    // geometry; the timed free-space motion is clear of the exact geometry.
    let margin = TaskPlanOptions::default().env_padding_m;
    assert!(
        margin > 0.0025,
        "the margin must exceed half the 5 mm check step"
    );
    for seg in &plan.segments {
        let free_space = matches!(seg.kind, SegmentKind::Transit | SegmentKind::Transfer);
        let expected = if free_space { margin } else { 0.0 };
        assert_eq!(seg.state.padding_m, expected, "{:?}", seg.kind);
        if !free_space {
            continue;
        }
        backend.set_state(&seg.state).unwrap();
        let inner = &seg.path[1..seg.path.len() - 1];
        if !inner.is_empty() {
            assert!(
                backend.free(inner).unwrap().iter().all(|f| *f),
                "a {:?} waypoint is within the margin",
                seg.kind
            );
        }
        let exact = knowdemo::plan::task::WorldState {
            padding_m: 0.0,
            ..seg.state.clone()
        };
        backend.set_state(&exact).unwrap();
        let timed: Vec<[f64; 7]> = plan
            .trajectory
            .samples
            .iter()
            .filter(|s| s.segment == Some(seg.kind))
            .map(|s| s.q)
            .collect();
        let clearance = backend.min_clearance(&timed, 0.05).unwrap();
        assert!(
            clearance.is_some_and(|d| d > 0.0),
            "the timed {:?} comes within {clearance:?} m",
            seg.kind
        );
    }
}

/// Cup-in-Drawer, run seed 0 (guidance): candidate 13 places the cup with a finger a few millimetres from
/// the drawer's side, where opening fully collides (it failed `withdraw:collision`): it releases at a
/// narrower opening, still wider than the grasp. Candidate 20's smooth grasp descent is one toppra finds
/// "not controllable" (`timing:infeasible`): it is timed edge by edge. Both plan completely and pass the
/// independent checker.
#[test]
fn cup_in_drawer_narrow_release_and_toppra_fallback_plan() {
    use knowdemo::attempt::{generate_candidates, CandidateConfig, Outcome};
    use knowdemo::plan::trajectory::GripperCommand;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer");
    let knowledge = knowdemo::knowledge::Knowledge::load(&dir.join("knowledge.json")).unwrap();
    let index = knowdemo::scene::SceneIndex::load(&dir.join("scene.json")).unwrap();
    let config = CandidateConfig {
        first: 0,
        budget: 21,
        seed: 0,
        guidance: true,
        reference_only: false,
    };
    let run = generate_candidates(&knowledge, &index, &config).unwrap();
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let limits = JointLimits::panda();
    for candidate in [13, 20] {
        let Some(Outcome::Candidate(c)) = run.attempts.get(candidate).map(|a| &a.outcome) else {
            panic!("candidate {candidate} was not sampled");
        };
        let planned = knowdemo::plan::run::plan_one(
            &mut backend,
            &c.request,
            &limits,
            &TaskPlanOptions::default(),
            0,
        );
        let plan = match planned.result {
            Ok(p) => p,
            Err(f) => panic!("candidate {candidate}: {} {:?}", f.key(), f.detail),
        };
        let report = check_trajectory(&plan.trajectory, &limits, &CheckOptions::default());
        assert!(report.is_ok(), "{report}");
        if candidate == 13 {
            let knowdemo::plan::request::Step::Transport(step) = &c.request.steps[0] else {
                panic!("a transport step");
            };
            let withdraw = plan
                .segments
                .iter()
                .find(|s| s.kind == SegmentKind::Withdraw)
                .expect("a withdrawal");
            let GripperCommand::Width { width_m } = withdraw.gripper else {
                panic!("expected a partial opening, got {:?}", withdraw.gripper);
            };
            assert!(width_m > step.grasp_width_m && width_m < 0.08, "{width_m}");
        }
    }
}

/// Two-Fruit Placement, run seed 5, attempt 7: the orange first, with only one plate in the scene. Placed
/// on its own the orange took the plate's middle and left the banana no room (`placement:no_placement`,
/// every banana draw overlapping the orange); the placement lookahead keeps room for the banana, so both
/// fruits go onto the plate, the banana on the place reserved for it, and the attempt plans completely.
#[test]
fn two_fruit_orange_first_leaves_room_for_the_banana_and_plans() {
    use knowdemo::attempt::{generate_candidates, CandidateConfig, Outcome};
    use knowdemo::plan::request::Step;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/two_fruit_placement");
    let knowledge = knowdemo::knowledge::Knowledge::load(&dir.join("knowledge.json")).unwrap();
    let index = knowdemo::scene::SceneIndex::load(&dir.join("scene.json")).unwrap();
    let config = CandidateConfig {
        first: 7,
        budget: 8,
        seed: 5,
        guidance: true,
        reference_only: false,
    };
    let run = generate_candidates(&knowledge, &index, &config).unwrap();
    let [attempt] = run.attempts.as_slice() else {
        panic!("{} attempts", run.attempts.len());
    };
    let Outcome::Candidate(c) = &attempt.outcome else {
        panic!("attempt 7 rejected: {:?}", attempt.outcome);
    };
    let order: Vec<&str> = c.request.steps.iter().map(Step::subtask).collect();
    assert_eq!(order, ["place_orange", "place_banana"]);
    let l = &c.request.labels;
    assert_eq!(l["destination.place_orange"], "plate_1/surface");
    assert_eq!(l["destination.place_banana"], "plate_1/surface");
    let mut backend = DrakeTaskBackend::start().expect("bridge");
    let limits = JointLimits::panda();
    let planned = knowdemo::plan::run::plan_one(
        &mut backend,
        &c.request,
        &limits,
        &TaskPlanOptions::default(),
        1,
    );
    let plan = match planned.result {
        Ok(plan) => plan,
        Err(f) => panic!("{}: {:?}", f.key(), f.detail),
    };
    let report = check_trajectory(&plan.trajectory, &limits, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    let placed: Vec<&str> = plan
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Place)
        .map(|s| s.subtask.as_str())
        .collect();
    assert_eq!(placed, ["place_orange", "place_banana"]);
}
