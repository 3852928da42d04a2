//! The index as plain JSON, for grounding prompts, tools and `knowdemo scene --json`.

use serde_json::Value;

use super::index::{SceneIndex, SCENE_FORMAT};
use super::layout::matrix_row_major;

impl SceneIndex {
    /// The index as plain JSON, for grounding prompts and tools: entities (type, flags, asset, links,
    /// joints with limits, parts with their regions in link frames) and the camera; poses are row-major 4x4.
    pub fn to_json(&self) -> Value {
        let entities: Vec<Value> = self
            .entities
            .iter()
            .map(|e| {
                let joints: Vec<Value> = e
                    .asset
                    .movable_joints()
                    .map(|j| {
                        let (lower, upper) = j.limits.map(|l| (l.lower, l.upper)).unwrap_or_default();
                        serde_json::json!({
                            "name": j.name, "type": j.kind, "parent": j.parent, "child": j.child,
                            "axis": [j.axis.x, j.axis.y, j.axis.z], "lower": lower, "upper": upper,
                        })
                    })
                    .collect();
                let parts: Vec<Value> = e
                    .asset
                    .parts
                    .values()
                    .map(|p| {
                        let region = p.region.as_ref().map(|r| {
                            serde_json::json!({
                                "kind": r.kind,
                                "shape": r.shape.to_json(),
                                "link_from_region": matrix_row_major(&r.link_from_region),
                                "axis": r.axis.map(|a| [a.x, a.y, a.z]),
                                "normal": r.normal_local().map(|n| [n.x, n.y, n.z]),
                            })
                        });
                        serde_json::json!({
                            "name": p.name, "link": p.link, "parent": p.parent,
                            "joint": e.asset.moving_joint(&p.link).map(|j| j.name.clone()),
                            "collision_pieces": p.collisions.len(), "region": region,
                        })
                    })
                    .collect();
                serde_json::json!({
                    "id": e.id, "type": e.object_type(), "description": e.asset.description,
                    "asset": e.asset_path.to_string_lossy(), "fixed": e.fixed, "distractor": e.distractor,
                    "optional": e.optional, "links": e.asset.links.keys().collect::<Vec<_>>(),
                    "joints": joints, "parts": parts,
                })
            })
            .collect();
        serde_json::json!({
            "format": SCENE_FORMAT,
            "file": self.file.to_string_lossy(),
            "task": self.task,
            "description": self.description,
            "camera": self.camera.to_json(),
            "entities": entities,
        })
    }
}
