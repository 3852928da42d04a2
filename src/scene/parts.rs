//! The parts sidecar `<stem>.parts.json` of an asset (docs/assets.md): its records as serde types (unknown
//! fields rejected) and the checks against the asset's URDF: every link, parent part and collision name
//! exists, regions have the right shape for their kind and lie within their link.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use serde::Deserialize;

use super::asset::{Link, Part};
use super::error::Issue;
use super::json::{Document, Record};
use super::region::{RegionBlock, RegionKind};
use crate::geometry::Aabb;
use crate::knowledge::{closest, push_key};

/// The parts sidecar format tag.
pub const PARTS_FORMAT: &str = "knowdemo.parts/1";

/// How far (metres) a region may reach beyond the bounding box of its link's collision geometry.
pub const REGION_TOLERANCE_M: f64 = 0.01;

/// How far (metres) a collision piece's bounding box may stay from a region's and still make up its part
/// (when the part names no pieces).
const TOUCHING_M: f64 = 0.002;

/// The whole sidecar; each part is read on its own.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartsFile {
    format: String,
    #[serde(rename = "type")]
    object_type: String,
    #[serde(default)]
    description: String,
    /// The URDF the sidecar belongs to (its file name), when given.
    urdf: Option<String>,
    parts: BTreeMap<String, Record<PartBlock>>,
}

/// `parts.<name>`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartBlock {
    link: String,
    parent: Option<String>,
    collision: Option<Vec<String>>,
    region: Option<RegionBlock>,
}

/// What a sidecar says of its asset.
pub(crate) struct Sidecar {
    pub object_type: String,
    pub description: String,
    pub parts: BTreeMap<String, Part>,
}

fn fmt_point(p: &Point3<f64>) -> String {
    format!("[{:.4}, {:.4}, {:.4}]", p.x, p.y, p.z)
}

/// Reads the sidecar `doc` of the URDF `urdf` with links `links`; every problem is an issue (JSON path).
pub(crate) fn read(
    doc: &Document,
    urdf: &Path,
    links: &BTreeMap<String, Link>,
    issues: &mut Vec<Issue>,
) -> Option<Sidecar> {
    let file: PartsFile = doc.read("$", issues)?;
    super::json::check_format(&file.format, PARTS_FORMAT, issues);
    if file.object_type.is_empty() {
        issues.push(Issue::new("type", "must not be empty"));
    }
    let urdf_name = urdf
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Some(named) = file.urdf.as_ref().filter(|n| **n != urdf_name) {
        issues.push(Issue::new(
            "urdf",
            format!("names {named:?}, but the sidecar belongs to {urdf_name:?}"),
        ));
    }
    let mut parts = BTreeMap::new();
    for (name, record) in &file.parts {
        let mut at = String::from("$.parts");
        push_key(&mut at, name);
        let path = super::json::issue_path(&at);
        let Some(block) = doc.record(record, &at, issues) else {
            continue;
        };
        if let Some(part) = check_part(name, block, &path, &file.parts, links, issues) {
            parts.insert(name.clone(), part);
        }
    }
    Some(Sidecar {
        object_type: file.object_type,
        description: file.description,
        parts,
    })
}

fn check_part(
    name: &str,
    block: PartBlock,
    path: &str,
    siblings: &BTreeMap<String, Record<PartBlock>>,
    links: &BTreeMap<String, Link>,
    issues: &mut Vec<Issue>,
) -> Option<Part> {
    let Some(link) = links.get(&block.link) else {
        issues.push(Issue::new(
            format!("{path}.link"),
            format!(
                "no link {:?} in the URDF (links: {}){}",
                block.link,
                links.keys().cloned().collect::<Vec<_>>().join(", "),
                suggestion(&block.link, links.keys().map(String::as_str)),
            ),
        ));
        return None;
    };
    if let Some(p) = &block.parent {
        if !siblings.contains_key(p) || p == name {
            issues.push(Issue::new(
                format!("{path}.parent"),
                format!(
                    "no other part {p:?}{}",
                    suggestion(
                        p,
                        siblings.keys().map(String::as_str).filter(|k| *k != name)
                    ),
                ),
            ));
        }
    }
    let mut collisions = Vec::new();
    for (i, item) in block.collision.iter().flatten().enumerate() {
        match link.collisions.iter().position(|c| &c.name == item) {
            Some(k) => collisions.push(k),
            None => issues.push(Issue::new(
                format!("{path}.collision[{i}]"),
                format!(
                    "link {:?} has no collision named {item:?}{}",
                    block.link,
                    suggestion(item, link.collisions.iter().map(|c| c.name.as_str())),
                ),
            )),
        }
    }
    let region = block
        .region
        .and_then(|r| r.region(&format!("{path}.region"), issues));
    if let Some(r) = &region {
        let up = r.link_from_region * Vector3::z();
        if r.kind == RegionKind::SupportRegion && up.z < 0.9 {
            issues.push(Issue::new(
                format!("{path}.region.frame"),
                format!("a support region's normal (+z of its frame) must point up in the link frame; it is {}", fmt_point(&Point3::from(up))),
            ));
        }
        if collisions.is_empty() {
            let reach = r.link_aabb();
            collisions = link
                .collisions
                .iter()
                .enumerate()
                .filter(|(_, c)| {
                    c.mesh
                        .aabb()
                        .is_some_and(|b| b.overlaps(&reach, -TOUCHING_M))
                })
                .map(|(k, _)| k)
                .collect();
        }
        match link.collision_aabb() {
            Some(b) => {
                let lim = Aabb {
                    min: b.min - Vector3::repeat(REGION_TOLERANCE_M),
                    max: b.max + Vector3::repeat(REGION_TOLERANCE_M),
                };
                let rb = r.link_aabb();
                if !(lim.contains(&rb.min) && lim.contains(&rb.max)) {
                    issues.push(Issue::new(
                        format!("{path}.region"),
                        format!(
                            "the region (link-frame box {} .. {}) lies outside its link {:?} \
                             (collision box {} .. {}, tolerance {REGION_TOLERANCE_M} m)",
                            fmt_point(&rb.min),
                            fmt_point(&rb.max),
                            block.link,
                            fmt_point(&b.min),
                            fmt_point(&b.max)
                        ),
                    ));
                }
            }
            None => issues.push(Issue::new(
                format!("{path}.region"),
                format!(
                    "link {:?} has no collision geometry to hold a region",
                    block.link
                ),
            )),
        }
    } else if collisions.is_empty() {
        collisions = (0..link.collisions.len()).collect();
    }
    Some(Part {
        name: name.to_string(),
        link: block.link,
        parent: block.parent,
        collisions,
        region,
    })
}

/// `"; did you mean \"x\"?"` for a near miss of a known name, else nothing.
pub(crate) fn suggestion<'a>(name: &str, known: impl IntoIterator<Item = &'a str>) -> String {
    closest(name, known)
        .map(|c| format!("; did you mean {c:?}?"))
        .unwrap_or_default()
}
