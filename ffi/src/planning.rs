//! Batched collision checks against a planning world (`knowdemo_bridge.planning`: Drake's
//! SceneGraphCollisionChecker over the Panda and a scene). Worlds are opened and their segment state set
//! with JSON calls (`planning.open_world`, `planning.set_state`); checks cross as numpy arrays.

use pyo3::prelude::*;

use crate::{array2, extract_bool, Bridge, BridgeError};

/// For each arm configuration (`N x 7`, flat, radians), whether it is collision-free in world `world`
/// under its current state. `joints` optionally overrides articulated joints per configuration:
/// `(names, values)` with `values` `N x names.len()`, flat.
pub fn check(
    bridge: &Bridge,
    world: u64,
    q: &[f64],
    joints: Option<(&[String], &[f64])>,
) -> Result<Vec<bool>, BridgeError> {
    const CALL: &str = "planning.check";
    if q.len() % 7 != 0 {
        return Err(BridgeError::Argument {
            call: CALL.into(),
            message: format!("{} values are not rows of 7 arm joints", q.len()),
        });
    }
    let n = q.len() / 7;
    if let Some((names, values)) = joints {
        if values.len() != n * names.len() {
            return Err(BridgeError::Argument {
                call: CALL.into(),
                message: format!(
                    "{} joint values for {n} configurations of {} joints",
                    values.len(),
                    names.len()
                ),
            });
        }
    }
    bridge.call(CALL, |py| {
        let m = crate::import_bridge_module(py, "planning")?;
        let qa = array2(py, CALL, q, 7)?;
        let out = match joints {
            Some((names, values)) if !names.is_empty() => {
                let ja = array2(py, CALL, values, names.len())?;
                m.getattr("check")?.call1((world, qa, ja, names.to_vec()))?
            }
            _ => m.getattr("check")?.call1((world, qa))?,
        };
        extract_bool(CALL, &out, &[Some(n)])
    })
}

/// The result of [`path_clear`].
#[derive(Debug, Clone, PartialEq)]
pub struct PathClearance {
    pub free: bool,
    /// Configurations evaluated.
    pub evaluations: usize,
    /// The first colliding configuration, when not free.
    pub colliding: Option<[f64; 7]>,
}

/// Conservative-advancement check of a piecewise-linear arm path (`M x 7`, flat) in world `world`:
/// `knowdemo_bridge.planning.path_clear`. `radii` bound each joint's swept distance per radian.
pub fn path_clear(
    bridge: &Bridge,
    world: u64,
    waypoints: &[f64],
    max_step_m: f64,
    radii: &[f64; 7],
) -> Result<PathClearance, BridgeError> {
    const CALL: &str = "planning.path_clear";
    bridge.call(CALL, |py| {
        let m = crate::import_bridge_module(py, "planning")?;
        let w = array2(py, CALL, waypoints, 7)?;
        let r = numpy::PyArray1::from_slice(py, radii);
        let out = m.getattr("path_clear")?.call1((world, w, max_step_m, r))?;
        let (free, evaluations, _edge, q): (bool, usize, i64, Option<Vec<f64>>) = out.extract()?;
        let colliding = q.and_then(|v| <[f64; 7]>::try_from(v.as_slice()).ok());
        Ok(PathClearance {
            free,
            evaluations,
            colliding,
        })
    })
}
