//! The scene file's records as serde types (docs/scene-format.md), unknown fields rejected. The loader
//! ([`super::load`]) reads each [`Record`] on its own and then checks what the values mean.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::json::{Finite, PoseBlock, Record};

/// The whole file: its scalars, and its records read one by one.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub format: String,
    pub task: String,
    #[serde(default)]
    pub description: String,
    pub robot: Option<Record<RobotBlock>>,
    pub camera: Record<CameraBlock>,
    pub entities: Vec<Record<EntityBlock>>,
    pub variation: Option<Record<VariationBlock>>,
}

/// `robot`: the robot URDF (not read by the index), its base link, home configuration (rad) and finger
/// opening (m, each finger); the ones it leaves out are the Panda's ([`crate::robot`]).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RobotBlock {
    pub urdf: String,
    pub base_link: Option<String>,
    #[serde(default)]
    pub home: Vec<Finite>,
    pub fingers: Option<Finite>,
}

/// `camera`: pinhole intrinsics, one of the two kinds of extrinsics, and an optional background photo
/// (a path relative to the scene file).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraBlock {
    pub name: Option<String>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Option<PoseBlock>,
    pub look_at: Option<LookAt>,
    pub background: Option<String>,
}

/// `camera.intrinsics`, in pixels.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Intrinsics {
    pub width: Finite,
    pub height: Finite,
    pub fx: Finite,
    pub fy: Finite,
    pub cx: Finite,
    pub cy: Finite,
}

/// `camera.look_at`: eye and target points (m, world frame) and the up direction (default +z).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LookAt {
    pub eye: [Finite; 3],
    pub target: [Finite; 3],
    pub up: Option<[Finite; 3]>,
}

/// `entities[i]`: an asset placed in the world.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EntityBlock {
    pub id: String,
    pub asset: String,
    /// When given, it must equal the sidecar's type.
    #[serde(rename = "type")]
    pub object_type: Option<String>,
    #[serde(default)]
    pub fixed: bool,
    #[serde(default)]
    pub distractor: bool,
    /// Collides and supports but is not drawn over a camera's background.
    #[serde(default)]
    pub physics_only: bool,
    pub pose: PoseBlock,
    /// Initial joint positions by name (m or rad).
    #[serde(default)]
    pub joints: BTreeMap<String, Finite>,
}

/// `variation`: how layouts vary; each entry is a record of its own.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct VariationBlock {
    #[serde(default)]
    pub poses: BTreeMap<String, Record<PoseRanges>>,
    #[serde(default)]
    pub joints: BTreeMap<String, Record<BTreeMap<String, [Finite; 2]>>>,
    #[serde(default)]
    pub presence: Vec<Record<PresenceBlock>>,
    pub max_attempts: Option<u64>,
}

/// `variation.poses.<id>`: `[lo, hi]` offsets (m, world frame) and yaw (rad); a missing range is zero.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PoseRanges {
    pub dx: Option<[Finite; 2]>,
    pub dy: Option<[Finite; 2]>,
    pub dz: Option<[Finite; 2]>,
    pub dyaw: Option<[Finite; 2]>,
}

/// `variation.presence[k]`: optional entities of which between `count[0]` and `count[1]` are present.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PresenceBlock {
    pub entities: Vec<String>,
    pub count: [Finite; 2],
}
