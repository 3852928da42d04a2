//! Batched Panda kinematics through `knowdemo_bridge.kinematics` (Pinocchio).
//!
//! Configurations are flat row-major `f64` slices of `N x dof`, with `dof` 7 (arm joints; fingers open) or
//! 9 (arm + two finger joints, metres each). Poses are row-major homogeneous 4x4 matrices in the robot-base
//! frame, metres.

use pyo3::prelude::*;

use crate::{array2, extract_bool, extract_f64, Bridge, BridgeError, CallError};

/// Degrees of freedom of the full Pinocchio configuration (7 arm joints + 2 fingers).
pub const NQ: usize = 9;

/// A row-major homogeneous transform.
pub type Mat4 = [f64; 16];

fn check_dof(call: &str, q: &[f64], dof: usize) -> Result<usize, BridgeError> {
    if (dof != 7 && dof != NQ) || q.len() % dof != 0 {
        return Err(BridgeError::Argument {
            call: call.into(),
            message: format!(
                "{} values are not configurations of 7 or 9 joints (dof {dof})",
                q.len()
            ),
        });
    }
    Ok(q.len() / dof)
}

fn mats(data: Vec<f64>) -> Vec<Mat4> {
    data.chunks_exact(16)
        .map(|c| {
            let mut m = [0.0; 16];
            m.copy_from_slice(c);
            m
        })
        .collect()
}

/// World-from-frame poses for every configuration and frame: `N * frames.len()` matrices, configuration
/// major.
pub fn fk(
    bridge: &Bridge,
    frames: &[&str],
    q: &[f64],
    dof: usize,
) -> Result<Vec<Mat4>, BridgeError> {
    let n = check_dof("kinematics.fk", q, dof)?;
    let names: Vec<String> = frames.iter().map(|f| f.to_string()).collect();
    let nf = names.len();
    bridge.call("kinematics.fk", |py| {
        let m = crate::import_bridge_module(py, "kinematics")?;
        let qa = array2(py, "kinematics.fk", q, dof)?;
        let out = m.getattr("fk")?.call1((names, qa))?;
        let (_, data) = extract_f64(
            "kinematics.fk",
            &out,
            &[Some(n), Some(nf), Some(4), Some(4)],
        )?;
        Ok(mats(data))
    })
}

/// Frame Jacobians (LOCAL_WORLD_ALIGNED, linear rows first): `N` row-major 6 x 9 blocks, flat.
pub fn jacobian(
    bridge: &Bridge,
    frame: &str,
    q: &[f64],
    dof: usize,
) -> Result<Vec<f64>, BridgeError> {
    let n = check_dof("kinematics.jacobian", q, dof)?;
    bridge.call("kinematics.jacobian", |py| {
        let m = crate::import_bridge_module(py, "kinematics")?;
        let qa = array2(py, "kinematics.jacobian", q, dof)?;
        let out = m.getattr("jacobian")?.call1((frame, qa))?;
        let (_, data) = extract_f64("kinematics.jacobian", &out, &[Some(n), Some(6), Some(NQ)])?;
        Ok(data)
    })
}

/// The result of a batch of IK solves.
#[derive(Debug, Clone)]
pub struct IkSolutions {
    /// `N` full configurations (9 values each), the best found for each target.
    pub q: Vec<[f64; NQ]>,
    /// Whether each target was reached within tolerance.
    pub solved: Vec<bool>,
    /// The final 6-D log error norm of each solve.
    pub error: Vec<f64>,
}

/// Damped-least-squares 6-D pose IK of the arm joints within joint limits, one solve per target, each
/// started from its seed (`seeds`: `N x seed_dof`).
pub fn ik(
    bridge: &Bridge,
    frame: &str,
    targets: &[Mat4],
    seeds: &[f64],
    seed_dof: usize,
) -> Result<IkSolutions, BridgeError> {
    let n = check_dof("kinematics.ik", seeds, seed_dof)?;
    if n != targets.len() {
        return Err(BridgeError::Argument {
            call: "kinematics.ik".into(),
            message: format!("{} targets but {n} seeds", targets.len()),
        });
    }
    let flat: Vec<f64> = targets.iter().flatten().copied().collect();
    bridge.call("kinematics.ik", |py| {
        use numpy::PyArrayMethods;
        let m = crate::import_bridge_module(py, "kinematics")?;
        let t = numpy::PyArray1::from_slice(py, &flat).reshape([n, 4, 4])?;
        let s = array2(py, "kinematics.ik", seeds, seed_dof)?;
        let out = m.getattr("ik")?.call1((frame, t, s))?;
        ik_result("kinematics.ik", &out, n)
    })
}

/// Converts an IK function's `(q, solved, error)` tuple for `n` targets.
fn ik_result(call: &str, out: &Bound<'_, PyAny>, n: usize) -> Result<IkSolutions, CallError> {
    let (q, solved, error): (Bound<PyAny>, Bound<PyAny>, Bound<PyAny>) = out.extract()?;
    let (_, q) = extract_f64(call, &q, &[Some(n), Some(NQ)])?;
    let solved = extract_bool(call, &solved, &[Some(n)])?;
    let (_, error) = extract_f64(call, &error, &[Some(n)])?;
    let q = q
        .chunks_exact(NQ)
        .map(|c| {
            let mut a = [0.0; NQ];
            a.copy_from_slice(c);
            a
        })
        .collect();
    Ok(IkSolutions { q, solved, error })
}
