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
