use super::*;
use crate::dataset::sample::{drawer_storage_episode, Closure};

/// The sample episode with the gripper command closed exactly on `closed` frames.
fn with_gripper(closure: Closure, frames: usize, closed: &[(usize, usize)]) -> Episode {
    let mut episode = drawer_storage_episode(frames, closure, 0, 0);
    for (k, frame) in episode.frames.iter_mut().enumerate() {
        frame.action.gripper_close = closed.iter().any(|&(from, to)| (from..to).contains(&k));
    }
    episode
}

#[test]
fn grasping_subtasks_end_at_their_release_and_the_last_at_the_last_frame() {
    // Closed frames [from, to): open (handle grasp) 5-10, insert (body grasp) 14-20, close (handle) 24-28.
    let episode = with_gripper(Closure::HandleGrasp, 30, &[(5, 10), (14, 20), (24, 28)]);
    assert_eq!(subtask_ends(&episode), Ok(vec![10, 20, 29]));
    let positions = subtask_positions(30, &[10, 20, 29]);
    assert_eq!(positions[10], 0);
    assert_eq!(positions[11], 1);
    assert_eq!(positions[29], 2);
    assert_eq!(term_signal(30, 10)[9..12], [0, 1, 1]);
}

#[test]
fn a_push_at_the_end_takes_the_frames_after_the_last_release() {
    let episode = with_gripper(Closure::PanelPush, 30, &[(5, 10), (14, 20)]);
    assert_eq!(subtask_ends(&episode), Ok(vec![10, 20, 29]));
}

#[test]
fn a_push_before_a_grasp_shares_the_gap_with_that_grasps_approach() {
    let mut episode = with_gripper(Closure::PanelPush, 30, &[(20, 25)]);
    // Order: close (push), open... relabel as push, then one grasping subtask.
    let labels = &mut episode.labels.subtasks;
    labels.swap(0, 2);
    labels.truncate(2);
    labels[1].grasp_strategy = Some("handle".into());
    // The push shares frames 0..=20 with the grasp's approach: it ends at 10.
    assert_eq!(subtask_ends(&episode), Ok(vec![10, 29]));
}

#[test]
fn a_grasp_count_that_does_not_match_the_labels_is_an_error() {
    let episode = with_gripper(Closure::HandleGrasp, 30, &[(5, 10)]);
    assert_eq!(
        subtask_ends(&episode),
        Err(BoundaryError::GraspCount {
            closings: 1,
            grasping: 3
        })
    );
}

#[test]
fn joint_position_actions_are_the_next_frames_joints_and_the_gripper_command() {
    let episode = with_gripper(Closure::HandleGrasp, 4, &[(1, 3)]);
    let action = action(&episode, ActionKind::JointPosition);
    let state = state(&episode);
    assert_eq!(action.len(), 4 * 8);
    for k in 0..4 {
        let next = (k + 1).min(3);
        assert_eq!(action[k * 8..k * 8 + 7], state[next * 8..next * 8 + 7]);
        assert_eq!(
            action[k * 8 + 7],
            if (1..3).contains(&k) { 1.0 } else { 0.0 }
        );
    }
    assert_eq!(ActionKind::JointPosition.names().len(), 8);
    assert_eq!(state_names()[7], GRIPPER_STATE_NAME);
}

#[test]
fn eef_delta_actions_are_the_recorded_pose_increments() {
    let episode = with_gripper(Closure::HandleGrasp, 4, &[(1, 3)]);
    let action = action(&episode, ActionKind::EefDelta);
    assert_eq!(action.len(), 4 * 7);
    let a = &episode.frames[1].action;
    assert_eq!(action[7] as f64, a.translation_m.x as f32 as f64);
    assert_eq!(action[7 + 5] as f64, a.rotation_vector_rad.z as f32 as f64);
    assert_eq!(action[7 + 6], 1.0);
    assert_eq!(ActionKind::EefDelta.names().len(), 7);
}

#[test]
fn homogeneous_matrices_and_quaternions_are_row_major_and_xyzw() {
    let pose = Isometry3::new(
        nalgebra::Vector3::new(0.1, 0.2, 0.3),
        nalgebra::Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let m = homogeneous(&pose);
    assert!((m[3] - 0.1).abs() < 1e-12 && (m[7] - 0.2).abs() < 1e-12 && m[15] == 1.0);
    // A quarter turn about z: row 0 is (0, -1, 0).
    assert!(m[0].abs() < 1e-12 && (m[1] + 1.0).abs() < 1e-12);
    let p = pos_quat_xyzw(&pose);
    assert!((p[5] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    assert!((p[6] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
}

#[test]
fn environment_state_holds_each_objects_pose_with_a_non_negative_qw_and_zeros_when_absent() {
    let mut episode = drawer_storage_episode(3, Closure::HandleGrasp, 0, 0);
    let ids: Vec<String> = episode.frames[0]
        .world_from_objects
        .keys()
        .cloned()
        .collect();
    assert!(!ids.is_empty());
    // A half turn and a bit about z: nalgebra's quaternion for it has qw < 0 or > 0 by construction;
    // the canonical one always has qw >= 0 and the same rotation.
    let turned = Isometry3::new(
        nalgebra::Vector3::new(0.1, 0.2, 0.3),
        nalgebra::Vector3::z() * 3.5,
    );
    episode.frames[1]
        .world_from_objects
        .insert(ids[0].clone(), turned);
    let state = environment_state(&episode, &ids, &[]);
    assert_eq!(state.len(), 3 * 7 * ids.len());
    let row = &state[7 * ids.len()..7 * ids.len() + 7];
    assert!((row[0] - 0.1).abs() < 1e-6 && (row[2] - 0.3).abs() < 1e-6);
    assert!(row[6] >= 0.0, "qw {}", row[6]);
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        f64::from(row[6]),
        f64::from(row[3]),
        f64::from(row[4]),
        f64::from(row[5]),
    ));
    assert!(q.angle_to(&turned.rotation) < 1e-6);
    let names = environment_state_names(&ids, &[]);
    assert_eq!(names.len(), 7 * ids.len());
    assert_eq!(names[0], format!("{}.x", ids[0]));
    assert_eq!(names[6], format!("{}.qw", ids[0]));
    // an object absent from a frame: seven zeros
    episode.frames[2].world_from_objects.remove(&ids[0]);
    let state = environment_state(&episode, &ids, &[]);
    assert_eq!(state[14 * ids.len()..14 * ids.len() + 7], [0.0; 7]);
    // the scene's joints follow the objects, in the order given; one a frame does not record is 0
    let joints = vec![
        "drawer_cabinet_1/drawer_joint".to_string(),
        "gone/joint".to_string(),
    ];
    let names = environment_state_names(&ids, &joints);
    assert_eq!(names[7 * ids.len()..], joints[..]);
    let state = environment_state(&episode, &ids, &joints);
    let width = 7 * ids.len() + 2;
    assert_eq!(state.len(), 3 * width);
    for (k, frame) in episode.frames.iter().enumerate() {
        let drawer = frame.scene_joint_positions["drawer_cabinet_1/drawer_joint"] as f32;
        assert_eq!(state[k * width + 7 * ids.len()], drawer);
        assert_eq!(state[k * width + 7 * ids.len() + 1], 0.0);
    }
}
