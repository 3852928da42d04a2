//! Assets: an ordinary URDF (links, joints with limits, collision geometry as boxes, cylinders, spheres or
//! OBJ meshes) plus its parts sidecar `<stem>.parts.json` (the object type and the semantic parts: which link
//! carries each part, its region, its collision pieces). Format: docs/assets.md.
//!
//! Link frames follow URDF: a joint's child frame is `parent_from_joint * motion(q)`, with `motion` a
//! translation `q * axis` (prismatic, metres) or a rotation by `q` about `axis` (revolute, radians).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use serde_json::Value;

use super::error::{Issue, SceneError};
use super::json;
use super::region::{parse_region, Region};
use crate::geometry::{Aabb, TriMesh};

/// The parts sidecar format tag.
pub const PARTS_FORMAT: &str = "knowdemo.parts/1";

/// How far (metres) a region may reach beyond the bounding box of its link's collision geometry.
pub const REGION_TOLERANCE_M: f64 = 0.01;

/// A joint's type. Continuous, floating and planar joints are rejected (no limits / not articulation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Fixed,
    /// Translation along the axis; position in metres.
    Prismatic,
    /// Rotation about the axis; position in radians.
    Revolute,
}

/// Position limits (metres or radians) and, when given, effort and velocity limits.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub effort: Option<f64>,
    pub velocity: Option<f64>,
}

impl JointLimits {
    /// Whether `q` lies within the position limits (inclusive, with `tolerance`).
    pub fn contains(&self, q: f64, tolerance: f64) -> bool {
        q >= self.lower - tolerance && q <= self.upper + tolerance
    }
}

/// A URDF joint.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// The joint frame in the parent link frame (URDF `<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// The axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Present for prismatic and revolute joints (required), absent for fixed ones.
    pub limits: Option<JointLimits>,
}

impl Joint {
    /// The child link frame in the parent link frame at position `q`.
    pub fn parent_from_child(&self, q: f64) -> Isometry3<f64> {
        let motion = match self.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
        };
        self.parent_from_joint * motion
    }

    /// Whether the joint moves (prismatic or revolute).
    pub fn is_movable(&self) -> bool {
        self.kind != JointKind::Fixed
    }
}

/// A collision shape as the URDF gives it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GeometryShape {
    Box {
        size: Vector3<f64>,
    },
    /// About z, centred on the origin (URDF and Drake).
    Cylinder {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// An OBJ mesh (Drake uses its convex hull for contact).
    Mesh {
        file: PathBuf,
        scale: Vector3<f64>,
    },
}

/// One collision piece of a link, with its triangle mesh in the link frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The URDF `name` attribute, or `<link>_collision_<k>` when absent.
    pub name: String,
    pub link_from_geometry: Isometry3<f64>,
    pub shape: GeometryShape,
    /// The piece's surface in the link frame (primitives are tessellated).
    pub mesh: TriMesh,
    /// `(static, dynamic)` Coulomb friction from `<drake:proximity_properties>`, when given.
    pub friction: Option<(f64, f64)>,
}

/// A URDF link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub name: String,
    pub mass_kg: Option<f64>,
    pub collisions: Vec<Collision>,
    /// Visual mesh files (absolute or relative to the URDF's folder as written; resolved here).
    pub visual_meshes: Vec<PathBuf>,
}

impl Link {
    /// The bounding box of all collision pieces in the link frame (`None` without collision geometry).
    pub fn collision_aabb(&self) -> Option<Aabb> {
        Aabb::from_points(self.collisions.iter().flat_map(|c| c.mesh.vertices.iter()))
    }
}

/// A semantic part of an asset.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    pub name: String,
    /// The link that carries the part.
    pub link: String,
    /// The enclosing part (`None` for a top-level part).
    pub parent: Option<String>,
    /// Indices into the link's `collisions` that make up this part.
    pub collisions: Vec<usize>,
    pub region: Option<Region>,
}

/// An asset: its URDF model and its parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    pub urdf: PathBuf,
    pub parts_file: PathBuf,
    /// The URDF `<robot name>`.
    pub model_name: String,
    /// The object type (`cup`, `drawer_cabinet`, ...).
    pub object_type: String,
    pub description: String,
    /// The link that no joint moves (the asset frame).
    pub root_link: String,
    pub links: BTreeMap<String, Link>,
    /// Joints in file order.
    pub joints: Vec<Joint>,
    pub parts: BTreeMap<String, Part>,
}

impl Asset {
    /// The sidecar path for a URDF: `<dir>/<stem>.parts.json`.
    pub fn sidecar_path(urdf: &Path) -> PathBuf {
        let stem = urdf
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        urdf.with_file_name(format!("{stem}.parts.json"))
    }

    /// Loads a URDF and its parts sidecar; reads every mesh. Every problem of a file is reported at once.
    pub fn load(urdf: &Path) -> Result<Asset, SceneError> {
        let text = std::fs::read_to_string(urdf).map_err(|source| SceneError::Io {
            file: urdf.to_path_buf(),
            source,
        })?;
        let (model_name, links, joints) = parse_urdf(urdf, &text)?;
        let parts_file = Asset::sidecar_path(urdf);
        let sidecar_text =
            std::fs::read_to_string(&parts_file).map_err(|source| SceneError::Io {
                file: parts_file.clone(),
                source,
            })?;
        let sidecar = json::parse(&parts_file, &sidecar_text)?;
        let mut issues = Vec::new();
        let root_link = root_of(&links, &joints);
        let (object_type, description, parts) = parse_parts(&sidecar, &links, &mut issues);
        if !issues.is_empty() {
            return Err(SceneError::Invalid {
                file: parts_file,
                issues,
            });
        }
        let Some(root_link) = root_link else {
            return Err(SceneError::Invalid {
                file: urdf.to_path_buf(),
                issues: vec![Issue::new(
                    "robot",
                    "no root link (every link is some joint's child)",
                )],
            });
        };
        Ok(Asset {
            urdf: urdf.to_path_buf(),
            parts_file,
            model_name,
            object_type,
            description,
            root_link,
            links,
            joints,
            parts,
        })
    }

    /// The joint whose child is `link`.
    pub fn joint_to(&self, link: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.child == link)
    }

    /// The movable joints (prismatic, revolute) in file order.
    pub fn movable_joints(&self) -> impl Iterator<Item = &Joint> {
        self.joints.iter().filter(|j| j.is_movable())
    }

    /// The nearest movable joint between `link` and the root (the joint that moves the link), if any.
    pub fn moving_joint(&self, link: &str) -> Option<&Joint> {
        let mut current = link;
        for _ in 0..=self.joints.len() {
            let joint = self.joint_to(current)?;
            if joint.is_movable() {
                return Some(joint);
            }
            current = &joint.parent;
        }
        None
    }

    /// The link frame in the asset (root link) frame, given joint positions by name. A movable joint
    /// missing from `q` is an error naming it.
    pub fn root_from_link(
        &self,
        link: &str,
        q: &BTreeMap<String, f64>,
    ) -> Result<Isometry3<f64>, String> {
        let mut pose = Isometry3::identity();
        let mut current = link.to_string();
        if !self.links.contains_key(link) {
            return Err(format!("no link {link:?}"));
        }
        for _ in 0..=self.joints.len() {
            if current == self.root_link {
                return Ok(pose);
            }
            let Some(joint) = self.joint_to(&current) else {
                return Err(format!("link {current:?} is not connected to the root"));
            };
            let value = if joint.is_movable() {
                *q.get(&joint.name).ok_or_else(|| joint.name.clone())?
            } else {
                0.0
            };
            pose = joint.parent_from_child(value) * pose;
            current = joint.parent.clone();
        }
        Err(format!("the joints above {link:?} form a cycle"))
    }
}

fn root_of(links: &BTreeMap<String, Link>, joints: &[Joint]) -> Option<String> {
    let mut roots = links
        .keys()
        .filter(|l| !joints.iter().any(|j| &j.child == *l));
    let first = roots.next()?;
    roots.next().is_none().then(|| first.clone())
}

type Urdf = (String, BTreeMap<String, Link>, Vec<Joint>);

fn attr_numbers<const N: usize>(
    node: roxmltree::Node<'_, '_>,
    name: &str,
    path: &str,
    issues: &mut Vec<Issue>,
) -> Option<[f64; N]> {
    let text = node.attribute(name)?;
    let values: Vec<f64> = text
        .split_whitespace()
        .filter_map(|t| t.parse::<f64>().ok())
        .collect();
    let count = text.split_whitespace().count();
    if values.len() != N || count != N || values.iter().any(|v| !v.is_finite()) {
        issues.push(Issue::new(
            format!("{path}@{name}"),
            format!("expected {N} finite numbers, found {text:?}"),
        ));
        return None;
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&values);
    Some(out)
}

fn attr_number(
    node: roxmltree::Node<'_, '_>,
    name: &str,
    path: &str,
    issues: &mut Vec<Issue>,
) -> Option<f64> {
    attr_numbers::<1>(node, name, path, issues).map(|[x]| x)
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn origin(node: roxmltree::Node<'_, '_>, path: &str, issues: &mut Vec<Issue>) -> Isometry3<f64> {
    let Some(o) = child(node, "origin") else {
        return Isometry3::identity();
    };
    let p = format!("{path}.origin");
    let xyz = attr_numbers::<3>(o, "xyz", &p, issues).unwrap_or([0.0; 3]);
    let rpy = attr_numbers::<3>(o, "rpy", &p, issues).unwrap_or([0.0; 3]);
    json::pose_from(xyz, rpy)
}

fn resolve_mesh(urdf: &Path, filename: &str) -> Result<PathBuf, String> {
    if filename.starts_with("package://") {
        return Err(format!(
            "{filename:?}: package:// URIs are not supported; use a path relative to the URDF"
        ));
    }
    let plain = filename.strip_prefix("file://").unwrap_or(filename);
    let p = Path::new(plain);
    Ok(if p.is_absolute() {
        p.to_path_buf()
    } else {
        urdf.parent().unwrap_or(Path::new(".")).join(p)
    })
}

fn parse_urdf(file: &Path, text: &str) -> Result<Urdf, SceneError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let pos = e.pos();
        SceneError::Syntax {
            file: file.to_path_buf(),
            line: pos.row as usize,
            column: pos.col as usize,
            message: e.to_string(),
        }
    })?;
    let robot = doc.root_element();
    let mut issues = Vec::new();
    if robot.tag_name().name() != "robot" {
        issues.push(Issue::new(
            robot.tag_name().name(),
            "the root element of a URDF must be <robot>",
        ));
    }
    let model_name = robot.attribute("name").unwrap_or_default().to_string();
    let mut links = BTreeMap::new();
    for node in robot
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "link")
    {
        let name = node.attribute("name").unwrap_or_default().to_string();
        let path = format!("link[{name}]");
        if name.is_empty() {
            issues.push(Issue::new("link", "a <link> needs a name"));
            continue;
        }
        let mass_kg = child(node, "inertial")
            .and_then(|i| child(i, "mass"))
            .and_then(|m| attr_number(m, "value", &format!("{path}.inertial.mass"), &mut issues));
        let mut collisions = Vec::new();
        for (k, c) in node
            .children()
            .filter(|c| c.is_element() && c.tag_name().name() == "collision")
            .enumerate()
        {
            let cname = c
                .attribute("name")
                .map(str::to_string)
                .unwrap_or_else(|| format!("{name}_collision_{k}"));
            let cpath = format!("{path}.collision[{cname}]");
            let link_from_geometry = origin(c, &cpath, &mut issues);
            let friction = child(c, "proximity_properties").and_then(|pp| {
                let read = |tag: &str, issues: &mut Vec<Issue>| {
                    child(pp, tag)
                        .and_then(|n| attr_number(n, "value", &format!("{cpath}.{tag}"), issues))
                };
                let d = read("mu_dynamic", &mut issues);
                let s = read("mu_static", &mut issues).or(d);
                Some((s?, d.or(s)?))
            });
            let Some(g) = child(c, "geometry").and_then(|g| g.children().find(|n| n.is_element()))
            else {
                issues.push(Issue::new(format!("{cpath}.geometry"), "missing geometry"));
                continue;
            };
            let gpath = format!("{cpath}.geometry.{}", g.tag_name().name());
            let shape = match g.tag_name().name() {
                "box" => {
                    attr_numbers::<3>(g, "size", &gpath, &mut issues).map(|s| GeometryShape::Box {
                        size: Vector3::from(s),
                    })
                }
                "cylinder" => match (
                    attr_number(g, "radius", &gpath, &mut issues),
                    attr_number(g, "length", &gpath, &mut issues),
                ) {
                    (Some(radius), Some(length)) => {
                        Some(GeometryShape::Cylinder { radius, length })
                    }
                    _ => None,
                },
                "sphere" => attr_number(g, "radius", &gpath, &mut issues)
                    .map(|radius| GeometryShape::Sphere { radius }),
                "mesh" => {
                    let scale = match g.attribute("scale") {
                        Some(_) => {
                            attr_numbers::<3>(g, "scale", &gpath, &mut issues).map(Vector3::from)
                        }
                        None => Some(Vector3::new(1.0, 1.0, 1.0)),
                    };
                    match resolve_mesh(file, g.attribute("filename").unwrap_or_default()) {
                        Ok(f) => scale.map(|scale| GeometryShape::Mesh { file: f, scale }),
                        Err(m) => {
                            issues.push(Issue::new(format!("{gpath}@filename"), m));
                            None
                        }
                    }
                }
                other => {
                    issues.push(Issue::new(
                        gpath.clone(),
                        format!("unsupported geometry <{other}>"),
                    ));
                    None
                }
            };
            let Some(shape) = shape else { continue };
            let local = match tessellate(&shape) {
                Ok(m) => m,
                Err(m) => {
                    issues.push(Issue::new(gpath, m));
                    continue;
                }
            };
            collisions.push(Collision {
                name: cname,
                link_from_geometry,
                mesh: local.transformed(&link_from_geometry),
                shape,
                friction,
            });
        }
        let visual_meshes = node
            .children()
            .filter(|c| c.is_element() && c.tag_name().name() == "visual")
            .filter_map(|v| child(v, "geometry").and_then(|g| child(g, "mesh")))
            .filter_map(|m| resolve_mesh(file, m.attribute("filename").unwrap_or_default()).ok())
            .collect();
        if links.contains_key(&name) {
            issues.push(Issue::new(path, "duplicate link name"));
            continue;
        }
        links.insert(
            name.clone(),
            Link {
                name,
                mass_kg,
                collisions,
                visual_meshes,
            },
        );
    }
    let mut joints: Vec<Joint> = Vec::new();
    for node in robot
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "joint")
    {
        let name = node.attribute("name").unwrap_or_default().to_string();
        let path = format!("joint[{name}]");
        let type_name = node.attribute("type").unwrap_or_default();
        let kind = match type_name {
            "fixed" => JointKind::Fixed,
            "prismatic" => JointKind::Prismatic,
            "revolute" => JointKind::Revolute,
            "continuous" => {
                issues.push(Issue::new(
                    format!("{path}@type"),
                    "a continuous joint has no limits; use type=\"revolute\" with <limit lower upper>",
                ));
                continue;
            }
            other => {
                issues.push(Issue::new(
                    format!("{path}@type"),
                    format!("unsupported joint type {other:?} (fixed, prismatic, revolute)"),
                ));
                continue;
            }
        };
        let parent = child(node, "parent")
            .and_then(|p| p.attribute("link"))
            .unwrap_or_default()
            .to_string();
        let child_link = child(node, "child")
            .and_then(|p| p.attribute("link"))
            .unwrap_or_default()
            .to_string();
        for (role, l) in [("parent", &parent), ("child", &child_link)] {
            if !links.contains_key(l.as_str()) {
                issues.push(Issue::new(
                    format!("{path}.{role}"),
                    format!("no link {l:?} in this URDF"),
                ));
            }
        }
        let parent_from_joint = origin(node, &path, &mut issues);
        let axis = match child(node, "axis") {
            Some(a) => attr_numbers::<3>(a, "xyz", &format!("{path}.axis"), &mut issues)
                .and_then(|v| Unit::try_new(Vector3::from(v), 1e-9))
                .unwrap_or_else(Vector3::x_axis),
            None => Vector3::x_axis(),
        };
        let limits = if kind == JointKind::Fixed {
            None
        } else {
            let lpath = format!("{path}.limit");
            let limit = child(node, "limit");
            let lower = limit.and_then(|l| attr_number(l, "lower", &lpath, &mut issues));
            let upper = limit.and_then(|l| attr_number(l, "upper", &lpath, &mut issues));
            match (lower, upper) {
                (Some(lower), Some(upper)) if lower <= upper => Some(JointLimits {
                    lower,
                    upper,
                    effort: limit.and_then(|l| attr_number(l, "effort", &lpath, &mut issues)),
                    velocity: limit.and_then(|l| attr_number(l, "velocity", &lpath, &mut issues)),
                }),
                (Some(lower), Some(upper)) => {
                    issues.push(Issue::new(lpath, format!("lower {lower} > upper {upper}")));
                    None
                }
                _ => {
                    issues.push(Issue::new(
                        lpath,
                        format!("the {type_name} joint has no position limits: add <limit lower=\"..\" upper=\"..\"/>"),
                    ));
                    None
                }
            }
        };
        if kind != JointKind::Fixed && limits.is_none() {
            continue;
        }
        if joints.iter().any(|j| j.name == name) {
            issues.push(Issue::new(path, "duplicate joint name"));
            continue;
        }
        if joints.iter().any(|j| j.child == child_link) {
            issues.push(Issue::new(
                format!("{path}.child"),
                format!("link {child_link:?} already has a parent joint"),
            ));
            continue;
        }
        joints.push(Joint {
            name,
            kind,
            parent,
            child: child_link,
            parent_from_joint,
            axis,
            limits,
        });
    }
    if links.is_empty() {
        issues.push(Issue::new("robot", "the URDF has no links"));
    }
    if issues.is_empty() {
        Ok((model_name, links, joints))
    } else {
        Err(SceneError::Invalid {
            file: file.to_path_buf(),
            issues,
        })
    }
}

/// The triangle mesh of a collision shape in the geometry frame.
fn tessellate(shape: &GeometryShape) -> Result<TriMesh, String> {
    match shape {
        GeometryShape::Box { size } => Ok(box_mesh(size)),
        GeometryShape::Cylinder { radius, length } => Ok(cylinder_mesh(*radius, *length, 32)),
        GeometryShape::Sphere { radius } => Ok(sphere_mesh(*radius, 12, 24)),
        GeometryShape::Mesh { file, scale } => {
            let m = TriMesh::load_obj(file).map_err(|e| e.to_string())?;
            Ok(TriMesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|p| Point3::from(p.coords.component_mul(scale)))
                    .collect(),
                triangles: m.triangles,
            })
        }
    }
}

fn box_mesh(size: &Vector3<f64>) -> TriMesh {
    let h = size / 2.0;
    let vertices = (0..8)
        .map(|k| {
            Point3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    TriMesh {
        vertices,
        triangles,
    }
}

fn cylinder_mesh(radius: f64, length: f64, n: u32) -> TriMesh {
    let mut vertices = Vec::new();
    for z in [-length / 2.0, length / 2.0] {
        for k in 0..n {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
            vertices.push(Point3::new(radius * a.cos(), radius * a.sin(), z));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, -length / 2.0));
    vertices.push(Point3::new(0.0, 0.0, length / 2.0));
    let (bottom, top) = (2 * n, 2 * n + 1);
    let mut triangles = Vec::new();
    for k in 0..n {
        let k1 = (k + 1) % n;
        triangles.push([k, k1, n + k1]);
        triangles.push([k, n + k1, n + k]);
        triangles.push([bottom, k1, k]);
        triangles.push([top, n + k, n + k1]);
    }
    TriMesh {
        vertices,
        triangles,
    }
}

fn sphere_mesh(radius: f64, rings: u32, sides: u32) -> TriMesh {
    let mut vertices = vec![Point3::new(0.0, 0.0, -radius)];
    for i in 1..rings {
        let phi =
            std::f64::consts::PI * f64::from(i) / f64::from(rings) - std::f64::consts::FRAC_PI_2;
        for k in 0..sides {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(sides);
            vertices.push(Point3::new(
                radius * phi.cos() * a.cos(),
                radius * phi.cos() * a.sin(),
                radius * phi.sin(),
            ));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, radius));
    let top = (vertices.len() - 1) as u32;
    let ring = |i: u32, k: u32| 1 + i * sides + k % sides;
    let mut triangles = Vec::new();
    for k in 0..sides {
        triangles.push([0, ring(0, k + 1), ring(0, k)]);
        triangles.push([top, ring(rings - 2, k), ring(rings - 2, k + 1)]);
    }
    for i in 0..rings - 2 {
        for k in 0..sides {
            triangles.push([ring(i, k), ring(i, k + 1), ring(i + 1, k + 1)]);
            triangles.push([ring(i, k), ring(i + 1, k + 1), ring(i + 1, k)]);
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

type Parts = (String, String, BTreeMap<String, Part>);

fn fmt_point(p: &Point3<f64>) -> String {
    format!("[{:.4}, {:.4}, {:.4}]", p.x, p.y, p.z)
}

fn parse_parts(v: &Value, links: &BTreeMap<String, Link>, issues: &mut Vec<Issue>) -> Parts {
    match v.get("format").and_then(Value::as_str) {
        Some(PARTS_FORMAT) => {}
        Some(other) => issues.push(Issue::new(
            "format",
            format!("unknown format {other:?} (expected {PARTS_FORMAT:?})"),
        )),
        None => issues.push(Issue::new(
            "format",
            format!("missing (expected {PARTS_FORMAT:?})"),
        )),
    }
    let object_type = json::string(v, "", "type", issues).unwrap_or_default();
    let description = v
        .get("description")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_string();
    let mut parts = BTreeMap::new();
    let Some(obj) = json::field(v, "", "parts", issues).and_then(|p| {
        let o = p.as_object();
        if o.is_none() {
            issues.push(Issue::new(
                "parts",
                format!(
                    "expected an object of parts by name, found {}",
                    json::kind(p)
                ),
            ));
        }
        o
    }) else {
        return (object_type, description, parts);
    };
    for (name, body) in obj {
        let path = json::key("parts", name);
        let Some(link_name) = json::string(body, &path, "link", issues) else {
            continue;
        };
        let Some(link) = links.get(&link_name) else {
            issues.push(Issue::new(
                json::key(&path, "link"),
                format!(
                    "no link {link_name:?} in the URDF (links: {})",
                    links.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            ));
            continue;
        };
        let parent = body
            .get("parent")
            .and_then(Value::as_str)
            .map(str::to_string);
        if let Some(p) = &parent {
            if !obj.contains_key(p) || p == name {
                issues.push(Issue::new(
                    json::key(&path, "parent"),
                    format!("no other part {p:?}"),
                ));
            }
        }
        let mut collisions = Vec::new();
        if let Some(list) = body.get("collision") {
            let cpath = json::key(&path, "collision");
            match list.as_array() {
                Some(items) => {
                    for (i, item) in items.iter().enumerate() {
                        let found = item
                            .as_str()
                            .and_then(|n| link.collisions.iter().position(|c| c.name == n));
                        match found {
                            Some(k) => collisions.push(k),
                            None => issues.push(Issue::new(
                                json::index(&cpath, i),
                                format!("link {link_name:?} has no collision named {item}"),
                            )),
                        }
                    }
                }
                None => issues.push(Issue::new(cpath, "expected an array of collision names")),
            }
        }
        let region = body
            .get("region")
            .and_then(|r| parse_region(r, &json::key(&path, "region"), issues));
        if let Some(r) = &region {
            let up = r.link_from_region * Vector3::z();
            if r.kind == super::region::RegionKind::SupportRegion && up.z < 0.9 {
                issues.push(Issue::new(
                    json::key(&path, "region.frame"),
                    format!("a support region's normal (+z of its frame) must point up in the link frame; it is {}", fmt_point(&Point3::from(up))),
                ));
            }
            if collisions.is_empty() {
                let reach = r.link_aabb();
                collisions = link
                    .collisions
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| c.mesh.aabb().is_some_and(|b| b.overlaps(&reach, -0.002)))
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
                            json::key(&path, "region"),
                            format!(
                                "the region (link-frame box {} .. {}) lies outside its link {link_name:?} \
                                 (collision box {} .. {}, tolerance {REGION_TOLERANCE_M} m)",
                                fmt_point(&rb.min),
                                fmt_point(&rb.max),
                                fmt_point(&b.min),
                                fmt_point(&b.max)
                            ),
                        ));
                    }
                }
                None => issues.push(Issue::new(
                    json::key(&path, "region"),
                    format!("link {link_name:?} has no collision geometry to hold a region"),
                )),
            }
        } else if collisions.is_empty() {
            collisions = (0..link.collisions.len()).collect();
        }
        parts.insert(
            name.clone(),
            Part {
                name: name.clone(),
                link: link_name,
                parent,
                collisions,
                region,
            },
        );
    }
    (object_type, description, parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const LINKS: &str = r#"<link name="base"><collision name="c"><geometry><box size="0.2 0.2 0.2"/></geometry></collision></link>
        <link name="lid"><collision name="l"><origin xyz="0 0.1 0.1"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></collision></link>"#;

    fn urdf(joint: &str) -> String {
        format!(r#"<?xml version="1.0"?><robot name="t">{LINKS}{joint}</robot>"#)
    }

    const PARTS: &str =
        r#"{"format": "knowdemo.parts/1", "type": "thing", "parts": {"lid": {"link": "lid"}}}"#;

    #[test]
    fn a_continuous_joint_is_rejected_for_lack_of_limits() {
        let dir = tempfile::tempdir().unwrap();
        let j = r#"<joint name="hinge" type="continuous"><parent link="base"/><child link="lid"/></joint>"#;
        let p = write(dir.path(), "t.urdf", &urdf(j));
        write(dir.path(), "t.parts.json", PARTS);
        let err = Asset::load(&p).unwrap_err();
        assert_eq!(err.issues().len(), 1, "{err}");
        assert_eq!(err.issues()[0].path, "joint[hinge]@type");
    }

    #[test]
    fn revolute_links_turn_about_the_joint_axis() {
        let dir = tempfile::tempdir().unwrap();
        let j = r#"<joint name="hinge" type="revolute"><origin xyz="0 0.1 0.1"/><parent link="base"/><child link="lid"/>
            <axis xyz="1 0 0"/><limit lower="0" upper="1.5"/></joint>"#;
        let p = write(dir.path(), "t.urdf", &urdf(j));
        write(dir.path(), "t.parts.json", PARTS);
        let a = Asset::load(&p).unwrap();
        assert_eq!(a.root_link, "base");
        let q = BTreeMap::from([("hinge".to_string(), std::f64::consts::FRAC_PI_2)]);
        let x = a.root_from_link("lid", &q).unwrap();
        assert!((x * Point3::new(0.0, 1.0, 0.0) - Point3::new(0.0, 0.1, 1.1)).norm() < 1e-12);
        assert_eq!(
            a.root_from_link("lid", &BTreeMap::new()).unwrap_err(),
            "hinge"
        );
        assert_eq!(
            a.moving_joint("lid").map(|j| j.name.as_str()),
            Some("hinge")
        );
        assert!(a.moving_joint("base").is_none());
        // The cylinder is tessellated in the link frame, where its origin puts it.
        let b = a.links["lid"].collision_aabb().unwrap();
        assert!(
            (b.max.z - 0.11).abs() < 1e-12 && (b.min.z - 0.09).abs() < 1e-12,
            "{b:?}"
        );
    }

    #[test]
    fn a_support_region_must_face_up() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "t.urdf", &urdf(""));
        write(
            dir.path(),
            "t.parts.json",
            r#"{"format": "knowdemo.parts/1", "type": "thing", "parts": {
                "top": {"link": "base", "region": {"kind": "support_region", "frame": {"xyz": [0, 0, 0.1], "rpy": [3.14159, 0, 0]},
                        "shape": {"disc": {"radius": 0.05}}}}}}"#,
        );
        let err = Asset::load(&p).unwrap_err();
        assert!(err.to_string().contains("parts.top.region.frame"), "{err}");
    }
}
