//! The digital-twin index: entities, parts, joints and regions of a scene file, and per-layout state (sampled
//! initial states x0).
//!
//! - [`asset`]: an asset = an ordinary URDF ([`urdf`], meshes by [`tessellate`]) + a parts sidecar
//!   (`<stem>.parts.json`, [`parts`]; docs/assets.md).
//! - [`region`]: contact patches, containment volumes, support regions and their membership tests.
//! - [`index`]: [`SceneIndex`], the immutable, queryable twin; [`load`] reads it from a scene file
//!   (docs/scene-format.md, records in [`file`]), [`export`] writes it as JSON, [`overlap`] tests entities
//!   against each other.
//! - [`layout`]: [`Layout`], one concrete initial state x0 (poses, joint positions, present entities), and
//!   its sampling from the scene's variation.
//!
//! Input files are read through [`json`]: serde records with unknown fields and duplicate keys rejected,
//! every problem named by file and JSON path.
//!
//! Frames: the world frame W is the robot base (`panda_link0`), z up, the table top at z = 0. Poses are
//! `world_from_<thing>` ([`nalgebra::Isometry3`]); lengths in metres, angles in radians.

pub mod asset;
mod background;
pub mod error;
mod export;
mod file;
pub mod index;
mod json;
pub mod layout;
mod load;
mod overlap;
mod parts;
pub mod region;
mod tessellate;
mod urdf;

pub use asset::{Asset, Collision, GeometryShape, Joint, JointKind, JointLimits, Link, Part};
pub use background::Background;
pub use error::{Issue, LayoutError, QueryError, SceneError, TreeError};
pub use index::{
    look_at, Camera, Entity, PartRef, RobotSpec, SceneIndex, WorldRegion, OVERLAP_TOLERANCE_M,
    SCENE_FORMAT,
};
pub use layout::{
    matrix_row_major, pose_from_row_major, Layout, PoseVariation, PresenceGroup, Variation,
};
pub use load::DEFAULT_MAX_ATTEMPTS;
pub use parts::{PARTS_FORMAT, REGION_TOLERANCE_M};
pub use region::{Region, RegionKind, Shape};
