//! The digital-twin index: entities, parts, joints and regions of a scene file, and per-layout state (sampled
//! initial states x0).
//!
//! - [`asset`]: an asset = an ordinary URDF + a parts sidecar (`<stem>.parts.json`, docs/assets.md).
//! - [`region`]: contact patches, containment volumes, support regions and their membership tests.
//! - [`index`]: the scene file (docs/scene-format.md) and [`SceneIndex`], the immutable, queryable twin.
//! - [`layout`]: [`Layout`], one concrete initial state x0 (poses, joint positions, present entities).
//!
//! Frames: the world frame W is the robot base (`panda_link0`), z up, the table top at z = 0. Poses are
//! `world_from_<thing>` ([`nalgebra::Isometry3`]); lengths in metres, angles in radians.

pub mod asset;
pub mod error;
pub mod index;
mod json;
pub mod layout;
pub mod region;

pub use asset::{Asset, Collision, GeometryShape, Joint, JointKind, JointLimits, Link, Part};
pub use error::{Issue, LayoutError, QueryError, SceneError};
pub use index::{
    look_at, Camera, Entity, PartRef, RobotSpec, SceneIndex, WorldRegion, OVERLAP_TOLERANCE_M,
    SCENE_FORMAT,
};
pub use layout::{
    matrix_row_major, pose_from_row_major, Layout, PoseVariation, PresenceGroup, Variation,
};
pub use region::{Region, RegionKind, Shape};
