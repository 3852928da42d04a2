//! Per-layout state: a [`Layout`] is one concrete initial state x0 of a scene (entity poses in the world
//! frame, joint positions, which optional entities are present), kept apart from the immutable index. The
//! scene file's variation turns a seed into a layout, deterministically.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3};
use rand::distr::uniform::{SampleUniform, UniformSampler};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::error::LayoutError;
use super::index::SceneIndex;

/// Variation of one entity's pose: offsets added to the nominal position (metres, world frame) and a yaw
/// about the world z axis through the entity's origin (radians). Each range is `(lower, upper)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct PoseVariation {
    pub dx: (f64, f64),
    pub dy: (f64, f64),
    pub dz: (f64, f64),
    pub dyaw: (f64, f64),
}

/// A group of optional entities of which between `count.0` and `count.1` are present.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PresenceGroup {
    pub entities: Vec<String>,
    pub count: (usize, usize),
}

/// The layout variation of a scene (`variation` in the scene file).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Variation {
    pub poses: BTreeMap<String, PoseVariation>,
    /// Joint ranges by entity, then joint name (metres or radians).
    pub joints: BTreeMap<String, BTreeMap<String, (f64, f64)>>,
    pub presence: Vec<PresenceGroup>,
    /// Rejection-sampling attempts before giving up.
    pub max_attempts: usize,
}

/// One concrete initial state x0: poses and joint positions of the present entities.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Layout {
    /// The seed this layout was sampled with (`None` for the nominal layout written in the scene file).
    pub seed: Option<u64>,
    /// World-from-entity (the asset's root link frame) of every present entity.
    pub world_from_entity: BTreeMap<String, Isometry3<f64>>,
    /// Positions of the movable joints of every present entity (metres or radians).
    pub joint_positions: BTreeMap<String, BTreeMap<String, f64>>,
}

impl Layout {
    /// Whether the entity is present.
    pub fn is_present(&self, entity: &str) -> bool {
        self.world_from_entity.contains_key(entity)
    }

    /// The ids of the present entities (sorted).
    pub fn present(&self) -> BTreeSet<&str> {
        self.world_from_entity.keys().map(String::as_str).collect()
    }

    /// A joint position, if the entity is present and has the joint.
    pub fn joint(&self, entity: &str, joint: &str) -> Option<f64> {
        self.joint_positions.get(entity)?.get(joint).copied()
    }

    /// The same layout with one joint position changed (for querying regions at other joint states).
    pub fn with_joint(&self, entity: &str, joint: &str, q: f64) -> Layout {
        let mut out = self.clone();
        out.joint_positions
            .entry(entity.to_string())
            .or_default()
            .insert(joint.to_string(), q);
        out
    }

    /// The layout as plain JSON: poses as row-major 4x4 matrices (`world_from_entity`), joints by entity.
    /// The format the Drake bridge (`knowdemo_bridge.scene`) reads.
    pub fn to_json(&self) -> serde_json::Value {
        let poses: serde_json::Map<String, serde_json::Value> = self
            .world_from_entity
            .iter()
            .map(|(id, pose)| (id.clone(), serde_json::json!(matrix_row_major(pose))))
            .collect();
        serde_json::json!({
            "seed": self.seed,
            "world_from_entity": poses,
            "joint_positions": self.joint_positions,
        })
    }
}

/// A pose as 16 numbers, row-major.
pub fn matrix_row_major(pose: &Isometry3<f64>) -> Vec<f64> {
    let m: Matrix4<f64> = pose.to_homogeneous();
    (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect()
}

/// A pose from 16 row-major numbers (`None` when the slice is not 16 long). The rotation is
/// re-orthonormalised through a quaternion.
pub fn pose_from_row_major(v: &[f64]) -> Option<Isometry3<f64>> {
    if v.len() != 16 {
        return None;
    }
    let m = Matrix4::from_row_slice(v);
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let rot = UnitQuaternion::from_matrix(&r);
    Some(Isometry3::from_parts(
        Translation3::from(Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])),
        rot,
    ))
}

/// Applies a sampled pose offset: translate in the world frame, then yaw about the world z axis through
/// the entity's origin.
fn offset_pose(nominal: &Isometry3<f64>, dx: f64, dy: f64, dz: f64, dyaw: f64) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dyaw) * nominal.rotation;
    let translation = nominal.translation.vector + Vector3::new(dx, dy, dz);
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

impl SceneIndex {
    /// Samples a layout x0 from the scene's variation: presence per group, pose offsets and joint positions
    /// uniformly in their ranges, rejecting layouts with overlapping entities. Deterministic: the same seed
    /// gives the same layout (ChaCha8, seeded explicitly).
    ///
    /// Errors: [`LayoutError::Exhausted`] when every attempt overlaps, [`LayoutError::BadRange`] for a range
    /// that cannot be sampled.
    pub fn sample_layout(&self, seed: u64) -> Result<Layout, LayoutError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut last = String::new();
        let attempts = self.variation.max_attempts.max(1);
        for _ in 0..attempts {
            let layout = self.draw(&mut rng, seed)?;
            match self.overlaps(&layout).into_iter().next() {
                None => return Ok(layout),
                Some((a, b, what)) => last = format!("{a} and {b}: {what}"),
            }
        }
        Err(LayoutError::Exhausted {
            seed,
            attempts,
            last_overlap: last,
        })
    }

    fn draw(&self, rng: &mut ChaCha8Rng, seed: u64) -> Result<Layout, LayoutError> {
        let mut absent: BTreeSet<&str> = BTreeSet::new();
        for (g, group) in self.variation.presence.iter().enumerate() {
            let (lo, hi) = group.count;
            let n = uniform(rng, lo, hi).ok_or_else(|| LayoutError::BadRange {
                entity: group.entities.join(", "),
                what: format!("presence[{g}].count"),
                lower: lo as f64,
                upper: hi as f64,
            })?;
            let mut names: Vec<&str> = group.entities.iter().map(String::as_str).collect();
            names.shuffle(rng);
            absent.extend(names.iter().skip(n).copied());
        }
        let mut sample = |entity: &str, what: &str, (lo, hi): (f64, f64)| {
            if lo < hi {
                uniform(rng, lo, hi).ok_or_else(|| LayoutError::BadRange {
                    entity: entity.to_string(),
                    what: what.to_string(),
                    lower: lo,
                    upper: hi,
                })
            } else {
                Ok(lo)
            }
        };
        let mut world_from_entity = BTreeMap::new();
        let mut joint_positions = BTreeMap::new();
        for e in &self.entities {
            // Draw for every entity (present or not) so that one entity's presence does not shift the
            // others' draws.
            let pose = match self.variation.poses.get(&e.id) {
                Some(v) => {
                    let dx = sample(&e.id, "dx", v.dx)?;
                    let dy = sample(&e.id, "dy", v.dy)?;
                    let dz = sample(&e.id, "dz", v.dz)?;
                    let dyaw = sample(&e.id, "dyaw", v.dyaw)?;
                    offset_pose(&e.nominal_pose, dx, dy, dz, dyaw)
                }
                None => e.nominal_pose,
            };
            let mut q = e.nominal_joints.clone();
            if let Some(ranges) = self.variation.joints.get(&e.id) {
                for (name, r) in ranges {
                    q.insert(name.clone(), sample(&e.id, name, *r)?);
                }
            }
            if absent.contains(e.id.as_str()) {
                continue;
            }
            world_from_entity.insert(e.id.clone(), pose);
            if !q.is_empty() {
                joint_positions.insert(e.id.clone(), q);
            }
        }
        Ok(Layout {
            seed: Some(seed),
            world_from_entity,
            joint_positions,
        })
    }
}

/// A uniform draw from `[lo, hi]` (the draw `Rng::random_range(lo..=hi)` makes), `None` when the range
/// cannot be sampled.
fn uniform<T: SampleUniform>(rng: &mut ChaCha8Rng, lo: T, hi: T) -> Option<T> {
    T::Sampler::sample_single_inclusive(lo, hi, rng).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip() {
        let p = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let q = pose_from_row_major(&matrix_row_major(&p)).unwrap();
        assert!((p.to_homogeneous() - q.to_homogeneous()).norm() < 1e-12);
        assert!(pose_from_row_major(&[0.0; 3]).is_none());
    }

    #[test]
    fn uniform_draws_as_random_range_and_refuses_unsampleable_ranges() {
        use rand::Rng;
        let mut a = ChaCha8Rng::seed_from_u64(3);
        let mut b = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..8 {
            assert_eq!(uniform(&mut a, -0.1, 0.2), Some(b.random_range(-0.1..=0.2)));
            assert_eq!(uniform(&mut a, 1usize, 3), Some(b.random_range(1usize..=3)));
        }
        assert_eq!(uniform(&mut a, -1e308, 1e308), None);
        assert_eq!(uniform(&mut a, 1.0, -1.0), None);
        assert_eq!(uniform(&mut a, 3usize, 1), None);
    }

    #[test]
    fn yaw_offset_turns_about_the_origin() {
        let p = Isometry3::translation(1.0, 0.0, 0.0);
        let q = offset_pose(&p, 0.0, 0.5, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q.translation.vector - Vector3::new(1.0, 0.5, 0.0)).norm() < 1e-12);
        assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }
}
