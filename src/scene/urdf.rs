//! Reading a URDF: links (mass, collision pieces as boxes, cylinders, spheres or OBJ meshes, each tessellated
//! in the link frame; visual mesh files) and joints (fixed, prismatic, revolute with position limits). Every
//! problem is an issue naming the element (`link[cup].collision[rim]`, `joint[hinge]@type`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Unit, Vector3};

use super::asset::{Collision, GeometryShape, Joint, JointKind, JointLimits, Link};
use super::error::{Issue, SceneError};
use super::json::pose_from;
use super::tessellate;

/// The model name, links by name and joints in file order.
pub(crate) type Urdf = (String, BTreeMap<String, Link>, Vec<Joint>);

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
    pose_from(xyz, rpy)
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

/// Parses the URDF text of `file`: its `<robot name>`, links (collision pieces tessellated) and joints.
///
/// Errors: [`SceneError::Syntax`] for XML that does not parse, [`SceneError::Invalid`] listing every
/// problem (paths such as `joint[drawer_joint].limit`).
pub(crate) fn parse(file: &Path, text: &str) -> Result<Urdf, SceneError> {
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
            let local = match tessellate::tessellate(&shape) {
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
