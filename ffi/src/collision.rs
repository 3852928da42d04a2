//! Batched self + world collision checks of the Panda through `knowdemo_bridge.collision`
//! (Pinocchio + coal; world meshes are BVHs, so cavities stay open).

use pyo3::prelude::*;

use crate::{array2, extract_bool, extract_f64, Bridge, BridgeError};

/// One fixed world object in the robot-base frame.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WorldObject {
    pub name: String,
    #[serde(flatten)]
    pub shape: Shape,
    /// `[x, y, z, qw, qx, qy, qz]`, metres.
    pub pose: [f64; 7],
}

/// The geometry of a world object.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// Full edge lengths, metres.
    Box {
        size: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// A triangle mesh file (OBJ/STL) with a scale per axis.
    Mesh {
        path: String,
        scale: [f64; 3],
    },
}

/// What the bridge built from a world.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct WorldSummary {
    pub objects: usize,
    pub pairs: usize,
}

/// Replaces the collision world (the robot's self-collision pairs are always checked).
pub fn set_world(bridge: &Bridge, objects: &[WorldObject]) -> Result<WorldSummary, BridgeError> {
    let request = serde_json::json!({ "objects": objects });
    let out = crate::json::call(
        bridge,
        "collision.set_world",
        "collision",
        "set_world",
        &request,
    )?;
    serde_json::from_value(out).map_err(|e| BridgeError::Argument {
        call: "collision.set_world".into(),
        message: format!("unexpected response: {e}"),
    })
}

fn rows(call: &str, q: &[f64], dof: usize) -> Result<usize, BridgeError> {
    if (dof != 7 && dof != crate::kinematics::NQ) || q.len() % dof != 0 {
        return Err(BridgeError::Argument {
            call: call.into(),
            message: format!("{} values are not configurations of 7 or 9 joints", q.len()),
        });
    }
    Ok(q.len() / dof)
}

/// For each configuration (`N x dof`, flat), whether it is in collision (self or world).
pub fn check(bridge: &Bridge, q: &[f64], dof: usize) -> Result<Vec<bool>, BridgeError> {
    let n = rows("collision.check", q, dof)?;
    bridge.call("collision.check", |py| {
        let m = crate::import_bridge_module(py, "collision")?;
        let qa = array2(py, "collision.check", q, dof)?;
        let out = m.getattr("check")?.call1((qa,))?;
        extract_bool("collision.check", &out, &[Some(n)])
    })
}

/// For each configuration, the minimum distance (metres) over every checked pair; <= 0 is contact.
pub fn min_distance(bridge: &Bridge, q: &[f64], dof: usize) -> Result<Vec<f64>, BridgeError> {
    let n = rows("collision.min_distance", q, dof)?;
    bridge.call("collision.min_distance", |py| {
        let m = crate::import_bridge_module(py, "collision")?;
        let qa = array2(py, "collision.min_distance", q, dof)?;
        let out = m.getattr("min_distance")?.call1((qa,))?;
        Ok(extract_f64("collision.min_distance", &out, &[Some(n)])?.1)
    })
}
