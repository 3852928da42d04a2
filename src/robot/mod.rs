//! The Franka Panda's constants: the arm's joints and their limits, the TCP frame, the gripper, the wrist
//! camera's mount on the hand and the home configuration. The lowest layer (it imports nothing from the
//! crate): Rust reads them from here, and the backend sends the ones the Python bridge needs with its
//! requests, so the bridge keeps no copies of its own.
//!
//! Limits are from Franka's datasheet ("Robot and interface specifications", the limits libfranka checks)
//! and agree with the Panda URDF's position and velocity limits. Units: radians, rad/s, rad/s², rad/s³,
//! metres. Arrays are indexed by arm joint, `panda_joint1` first.

/// Degrees of freedom of the Panda's arm (the gripper is separate).
pub const ARM_DOF: usize = 7;

/// The URDF names of the arm joints, in the order of every per-joint array.
pub const JOINT_NAMES: [&str; ARM_DOF] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];

/// Lower position limit per joint, rad.
pub const POSITION_MIN_RAD: [f64; ARM_DOF] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
/// Upper position limit per joint, rad.
pub const POSITION_MAX_RAD: [f64; ARM_DOF] =
    [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Velocity limit per joint, rad/s.
pub const VELOCITY_RAD_S: [f64; ARM_DOF] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// Acceleration limit per joint, rad/s².
pub const ACCELERATION_RAD_S2: [f64; ARM_DOF] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// Effort limit per joint, N m.
pub const EFFORT_N_M: [f64; ARM_DOF] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
/// Effort limit of each finger joint, N.
pub const FINGER_EFFORT_N: f64 = 100.0;
/// Jerk limit per joint, rad/s³.
pub const JERK_RAD_S3: [f64; ARM_DOF] = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0];

/// The arm's base link, welded at the world origin.
pub const BASE_LINK: &str = "panda_link0";

/// The shoulder: the origin of `panda_joint2`, on joint 1's axis at this height above the base, m. Joint 1
/// turns about the vertical through it, so it stays put for every configuration.
pub const SHOULDER_HEIGHT_M: f64 = 0.333;
/// The farthest the TCP can be from the shoulder, m: the sum of the arm's segment lengths from Franka's
/// kinematic parameters (shoulder to elbow hypot(0.316, 0.0825), elbow to wrist hypot(0.384, 0.0825),
/// wrist to flange hypot(0.088, 0.107), flange to TCP 0.1034), an upper bound the straightened arm does
/// not exceed.
pub const TCP_REACH_M: f64 = 0.962;
/// How far beyond the TCP the closed fingers and their pads can touch something, m (so a part out of the
/// TCP's reach by less than this may still be pushed or grasped at its edge).
pub const FINGER_REACH_M: f64 = 0.05;

/// The URDF frame of the tool centre point, between the finger pads.
pub const TCP_FRAME: &str = "panda_hand_tcp";
/// The TCP frame ([`TCP_FRAME`]) relative to `panda_hand`, m along the hand's z axis.
pub const HAND_TO_TCP_M: f64 = 0.1034;
/// Each finger's opening when the gripper is open, m.
pub const FINGERS_OPEN_M: f64 = 0.04;
/// The gripper's largest opening (distance between the fingers), m.
pub const GRIPPER_MAX_WIDTH_M: f64 = 0.08;

/// The wrist camera's optical centre in the TCP frame ([`TCP_FRAME`]), m: on the side of the hand (+x,
/// across the fingers' travel along y), level with the fingers' base, 5 cm behind the TCP.
pub const WRIST_CAMERA_POSITION_M: [f64; 3] = [0.05, 0.0, -0.05];
/// The point in the TCP frame the wrist camera's optical axis passes through, m: 10 cm past the TCP along
/// the approach axis (+z), so the view runs past the fingers (in the image's lower corners) to what they
/// grasp.
pub const WRIST_CAMERA_TARGET_M: [f64; 3] = [0.0, 0.0, 0.1];
/// The wrist camera's field of view across its square image, rad (about 80 degrees, a wide-angle wrist
/// camera's).
pub const WRIST_CAMERA_FOV_RAD: f64 = 1.4;

/// The wrist camera's optical frame (+x right, +y down, +z forward) in the TCP frame: at
/// [`WRIST_CAMERA_POSITION_M`], looking at [`WRIST_CAMERA_TARGET_M`], the image's up towards the TCP's +x
/// (the fingers at the bottom of the image, spread left and right).
pub fn tcp_from_wrist_camera() -> nalgebra::Isometry3<f64> {
    use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
    let eye = Vector3::from(WRIST_CAMERA_POSITION_M);
    let z = (Vector3::from(WRIST_CAMERA_TARGET_M) - eye).normalize();
    let x = z.cross(&Vector3::x()).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    nalgebra::Isometry3::from_parts(
        Translation3::from(eye),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The Panda's ready configuration, rad.
pub const HOME: [f64; ARM_DOF] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_constants_agree_with_each_other() {
        assert_eq!(2.0 * FINGERS_OPEN_M, GRIPPER_MAX_WIDTH_M);
        for i in 0..ARM_DOF {
            assert!(POSITION_MIN_RAD[i] < HOME[i] && HOME[i] < POSITION_MAX_RAD[i]);
        }
        assert_eq!(JOINT_NAMES[ARM_DOF - 1], "panda_joint7");
    }

    #[test]
    fn the_wrist_camera_looks_along_the_approach_axis_past_the_fingers() {
        let tcp_from_camera = tcp_from_wrist_camera();
        let target = nalgebra::Point3::from(WRIST_CAMERA_TARGET_M);
        // The target lies on the optical axis, in front of the camera.
        let in_camera = tcp_from_camera.inverse_transform_point(&target);
        assert!(in_camera.x.abs() < 1e-12 && in_camera.y.abs() < 1e-12 && in_camera.z > 0.1);
        // The optical axis points mostly along the approach axis; the TCP (between the fingers) is in
        // the lower half of the image (+y down) and inside an 80-degree view.
        let axis = tcp_from_camera.rotation * nalgebra::Vector3::z();
        assert!(axis.z > 0.7);
        let tcp = tcp_from_camera.inverse_transform_point(&nalgebra::Point3::origin());
        assert!(tcp.y > 0.0 && tcp.z > 0.0);
        assert!((tcp.y / tcp.z).atan() < WRIST_CAMERA_FOV_RAD / 2.0);
        assert!(tcp.x.abs() < 1e-12);
    }
}
