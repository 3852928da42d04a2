//! Cartesian helpers of the planner: straight TCP lines, poses backed off along their approach axis or
//! lifted, and the TCP rotation of an approach and closing direction.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Poses from `a` to `b` at most `step_m` / `step_rad` apart (excluding `a`, including `b`).
pub fn cartesian_line(
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    step_m: f64,
    step_rad: f64,
) -> Vec<Isometry3<f64>> {
    let dist = (b.translation.vector - a.translation.vector).norm();
    let angle = a.rotation.angle_to(&b.rotation);
    let n = ((dist / step_m.max(1e-6))
        .ceil()
        .max((angle / step_rad.max(1e-6)).ceil()) as usize)
        .max(1);
    (1..=n)
        .map(|k| {
            if k == n {
                return *b;
            }
            let s = k as f64 / n as f64;
            let t = a.translation.vector.lerp(&b.translation.vector, s);
            let r = a
                .rotation
                .try_slerp(&b.rotation, s, 1e-9)
                .unwrap_or(b.rotation);
            Isometry3::from_parts(Translation3::from(t), r)
        })
        .collect()
}

/// The pose moved by `offset_m` along its own -z (backing away from an approach).
pub fn backed_off(pose: &Isometry3<f64>, offset_m: f64) -> Isometry3<f64> {
    let axis = pose.rotation * Vector3::z();
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector - axis * offset_m),
        pose.rotation,
    )
}

/// The pose moved `dz` (m) up along the world's z axis.
pub fn lifted(pose: &Isometry3<f64>, dz: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(0.0, 0.0, dz)),
        pose.rotation,
    )
}

/// The rotation of a TCP whose approach axis (z) is `approach` and closing axis (y) is as close as
/// possible to `closing`.
pub fn tcp_rotation(
    approach: &Vector3<f64>,
    closing: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let z = approach.try_normalize(1e-9)?;
    let y = (closing - z * z.dot(closing)).try_normalize(1e-9)?;
    let x = y.cross(&z);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartesian_lines_respect_steps_and_end_exactly() {
        let a = Isometry3::translation(0.4, 0.0, 0.3);
        let b = Isometry3::from_parts(
            Translation3::new(0.4, 0.0, 0.2),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        );
        let line = cartesian_line(&a, &b, 0.01, 0.08);
        assert_eq!(line.len(), 10);
        assert_eq!(line.last(), Some(&b));
        let mut prev = a;
        for p in &line {
            assert!((p.translation.vector - prev.translation.vector).norm() <= 0.01 + 1e-12);
            assert!(p.rotation.angle_to(&prev.rotation) <= 0.08 + 1e-9);
            prev = *p;
        }
    }

    #[test]
    fn backing_off_moves_against_the_approach_axis() {
        let down = tcp_rotation(&Vector3::new(0.0, 0.0, -1.0), &Vector3::y()).unwrap();
        let grasp = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.1), down);
        let pre = backed_off(&grasp, 0.1);
        assert!((pre.translation.vector - Vector3::new(0.5, 0.0, 0.2)).norm() < 1e-12);
    }
}
