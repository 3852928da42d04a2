//! A rollout as a dataset [`Episode`]: per frame the joint states, the gripper width and its rate, the TCP
//! pose, the object poses, the image, and the action from consecutive TCP poses with the binary gripper
//! command (1 while the force grasp is on, see
//! [`RolloutFrame::grasping`](super::rollout::RolloutFrame::grasping)).

use crate::dataset::{
    actions_from_poses, CameraCalibration, Episode, ExecutionLabels, Frame, WristCamera,
};

use crate::scene::SceneIndex;

use super::rollout::Rollout;

/// What an episode holds besides the rollout's streams.
#[derive(Debug, Clone)]
pub struct EpisodeContext {
    pub task: String,
    pub labels: ExecutionLabels,
    pub knowledge: serde_json::Value,
    pub bindings: serde_json::Value,
    pub camera: CameraCalibration,
    /// The wrist camera, when the rollout rendered it (its frames' `wrist_image`).
    pub wrist_camera: Option<WristCamera>,
}

/// The episode of a rollout. Object poses are those of the entities that are not fixed in the scene
/// (movable objects; furniture welded to the world is left out).
pub fn episode_from_rollout(
    rollout: &Rollout,
    context: EpisodeContext,
    index: &SceneIndex,
) -> Episode {
    let poses: Vec<_> = rollout.frames.iter().map(|f| f.world_from_tcp).collect();
    let close: Vec<bool> = rollout.frames.iter().map(|f| f.grasping).collect();
    let actions = actions_from_poses(&poses, &close);
    let mut frames = Vec::with_capacity(rollout.frames.len());
    for (k, (f, action)) in rollout.frames.iter().zip(actions).enumerate() {
        let width = f.gripper_width_m();
        let gripper_velocity_m_s = match k.checked_sub(1).and_then(|j| rollout.frames.get(j)) {
            Some(prev) if f.time_s > prev.time_s => {
                (width - prev.gripper_width_m()) / (f.time_s - prev.time_s)
            }
            _ => 0.0,
        };
        frames.push(Frame {
            time_s: f.time_s,
            joint_positions_rad: f.q,
            joint_velocities_rad_s: f.qd,
            gripper_width_m: width.clamp(0.0, crate::robot::GRIPPER_MAX_WIDTH_M),
            gripper_velocity_m_s,
            world_from_tcp: f.world_from_tcp,
            world_from_objects: f
                .world_from_entity
                .iter()
                .filter(|(id, _)| index.entity(id).is_some_and(|e| !e.fixed))
                .map(|(id, p)| (id.clone(), *p))
                .collect(),
            scene_joint_positions: f
                .joint_positions
                .iter()
                .flat_map(|(entity, joints)| {
                    joints
                        .iter()
                        .map(move |(joint, q)| (format!("{entity}/{joint}"), *q))
                })
                .collect(),
            action,
            image: f.image.clone(),
            wrist_image: f.wrist_image.clone(),
        });
    }
    Episode {
        task: context.task,
        labels: context.labels,
        knowledge: context.knowledge,
        bindings: context.bindings,
        rate_hz: rollout.rate_hz,
        camera: context.camera,
        wrist_camera: context.wrist_camera,
        frames,
    }
}
