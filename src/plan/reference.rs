//! A hand-built reference candidate: Cup-in-Drawer with a top-down rim grasp on the cup's -y wall and a
//! placement at the front of the open drawer (clear of the cabinet body above the drawer's back), at the
//! scene's nominal layout. Tests and benchmarks of planning and simulation share it, so they exercise the
//! same motion without depending on the sampler's choices.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::request::{PlanRequest, Step, TransportStep};
use super::task::tcp_rotation;
use crate::robot::HOME;
use crate::scene::{QueryError, SceneError, SceneIndex};

/// Why the reference candidate cannot be built from a scene file.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Query(#[from] QueryError),
    #[error("the scene has no entity `cup` in its nominal layout")]
    NoCup,
}

/// The Cup-in-Drawer reference request for `scene` (the bundled `models/tasks/cup_in_drawer/scene.json`).
pub fn cup_in_drawer_rim_request(scene: &Path) -> Result<PlanRequest, ReferenceError> {
    let index = SceneIndex::load(scene)?;
    let layout = index.nominal_layout().clone();
    let cup = *layout
        .world_from_entity
        .get("cup")
        .ok_or(ReferenceError::NoCup)?;
    // Rim grasp from above on the cup's -y wall: the fingers close across the wall (along y).
    let down = tcp_rotation(&Vector3::new(0.0, 0.0, -1.0), &Vector3::y())
        .unwrap_or_else(UnitQuaternion::identity);
    let rim = cup.translation.vector + Vector3::new(0.0, -0.033, 0.085 - 0.012);
    let world_from_tcp = Isometry3::from_parts(Translation3::from(rim), down);
    let bottom = index.world_from_part(&layout, "cabinet", "drawer_bottom")?;
    let goal = Isometry3::from_parts(
        Translation3::from(bottom.translation.vector + Vector3::new(-0.07, 0.0, 0.001)),
        UnitQuaternion::identity(),
    );
    Ok(PlanRequest {
        task: "cup_in_drawer".into(),
        candidate: 0,
        scene: scene.to_path_buf(),
        layout: layout.to_json(),
        start_q: HOME,
        steps: vec![Step::Transport(TransportStep {
            subtask: "cup_into_drawer".into(),
            object: "cup".into(),
            object_from_gripper: cup.inverse() * world_from_tcp,
            grasp_width_m: 0.004,
            world_from_object_start: cup,
            world_from_object_waypoints: vec![],
            world_from_object_goal: goal,
            lift_m: 0.12,
            withdraw_m: 0.12,
            support: vec!["cabinet".into()],
            upright_tolerance_rad: Some(0.5),
            alternative_grasps: Vec::new(),
        })],
        labels: Default::default(),
    })
}
