//! Poses as 4x4 row-major matrices (16 numbers), the form the Python bridge sends and receives.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

/// A 4x4 row-major matrix as an isometry.
pub fn isometry_from_row_major(m: &[f64; 16]) -> Isometry3<f64> {
    let mat = Matrix4::from_row_slice(m);
    let r: Matrix3<f64> = mat.fixed_view::<3, 3>(0, 0).into_owned();
    // Pinocchio's rotations are orthonormal to rounding: the unchecked constructor plus quaternion
    // normalisation is exact enough and much cheaper than iterative re-orthonormalisation.
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(
        Translation3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)]),
        rotation,
    )
}

/// An isometry as a 4x4 row-major matrix.
pub fn row_major_from_isometry(pose: &Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip() {
        let pose = Isometry3::new(
            nalgebra::Vector3::new(0.1, -0.2, 0.3),
            nalgebra::Vector3::new(0.4, 0.5, -0.6),
        );
        let m = row_major_from_isometry(&pose);
        assert_eq!(m[3], 0.1);
        assert_eq!(m[15], 1.0);
        let back = isometry_from_row_major(&m);
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-12);
    }
}
