//! Contact alternatives of articulations and grasp strategies of transports, derived from the parts of the
//! bound scene entity (their regions' geometry and the joints that move them), screened by the operator
//! table and the operators' contact screening.

use std::collections::BTreeSet;

use crate::knowledge::{
    ActionType, AlternativeSpec, ApproachHint, ApproachRule, ContactVariation, GraspStrategy,
    InteractionMode, Knowledge, Provenance, Subtask,
};
use crate::operators::support::{executing_operator, ContactShape};
use crate::operators::{operators_for, push_direction};
use crate::resolve::select::DEFAULT_HALF_ANGLE_RAD;
use crate::resolve::{Alternative, Grounding, PlacementCondition};
use crate::sampling::GripperModel;
use crate::scene::{JointKind, PartRef, Region, SceneIndex, Shape};

use super::{Area, Finding, Verdict};

/// What the contact rules read.
pub(super) struct Ctx<'a> {
    pub knowledge: &'a Knowledge,
    pub index: &'a SceneIndex,
    pub grounding: &'a Grounding,
    pub placements: &'a [PlacementCondition],
}

/// `part/mode` or `part/mode/strategy`.
pub(super) fn label(part: &str, mode: InteractionMode, strategy: Option<GraspStrategy>) -> String {
    match strategy {
        Some(h) => format!("{part}/{}/{}", mode.name(), h.name()),
        None => format!("{part}/{}", mode.name()),
    }
}

/// The grasp strategy a contact shape offers (`None`: a face offers no antipodal pair).
fn strategy_of(shape: ContactShape) -> Option<GraspStrategy> {
    match shape {
        ContactShape::Bar => Some(GraspStrategy::Handle),
        ContactShape::Rim => Some(GraspStrategy::Rim),
        ContactShape::Solid => Some(GraspStrategy::Body),
        ContactShape::Face => None,
    }
}

/// The narrowest width the fingers close across, metres: a rim's wall, a bar's thinnest cross section,
/// a solid's narrowest horizontal extent (link frame).
fn grasp_width_m(region: &Region, shape: ContactShape) -> f64 {
    let b = region.link_aabb();
    let (dx, dy, dz) = (b.max.x - b.min.x, b.max.y - b.min.y, b.max.z - b.min.z);
    match (shape, region.shape) {
        (
            ContactShape::Rim,
            Shape::Annulus {
                inner_radius,
                outer_radius,
            },
        ) => outer_radius - inner_radius,
        (ContactShape::Bar, _) => dx.min(dy).min(dz),
        _ => dx.min(dy),
    }
}

/// Whether the fingers, at most `max_width_m` apart, close across the contact.
pub(super) fn fits_aperture(
    region: &Region,
    shape: ContactShape,
    max_width_m: f64,
) -> Result<(), String> {
    let width = grasp_width_m(region, shape);
    if width > max_width_m {
        return Err(format!(
            "{width:.3} m across at its narrowest, wider than the gripper's {max_width_m:.3} m"
        ));
    }
    Ok(())
}

/// Whether a solid lies flat: its height is below its narrowest horizontal extent (link frame).
fn lies_flat(region: &Region) -> Option<(f64, f64)> {
    let b = region.link_aabb();
    let (dx, dy, dz) = (b.max.x - b.min.x, b.max.y - b.min.y, b.max.z - b.min.z);
    (dz < dx.min(dy) - 1e-9).then_some((dz, dx.min(dy)))
}

fn deduction(rationale: String) -> Provenance {
    Provenance::Deduction { rationale }
}

/// One candidate before screening.
struct Candidate<'p> {
    part: String,
    scene_part: &'p str,
    pref: PartRef<'p>,
    region: &'p Region,
    shape: ContactShape,
    mode: InteractionMode,
    strategy: Option<GraspStrategy>,
}

/// Derives the contact variation of subtask `s`'s acted-on role; `None` when nothing new is admitted.
/// Every candidate considered becomes a finding.
pub(super) fn derive(
    ctx: &Ctx<'_>,
    s: &Subtask,
    findings: &mut Vec<Finding>,
) -> Option<ContactVariation> {
    let k = ctx.knowledge;
    let role = s.action.object.as_str();
    let subject = format!("{}.{role}", s.id);
    let area = if s.action.action == ActionType::Transport {
        Area::Grasp
    } else {
        Area::Contact
    };
    let rg = ctx.grounding.role(&s.id, role)?;
    let og = ctx.grounding.objects.get(&rg.object)?;
    let object = k.object(&rg.object)?;
    let entity = rg.binding.entity.as_str();
    let reject =
        |findings: &mut Vec<Finding>, candidate: String, rule: &'static str, why: String| {
            findings.push(Finding {
                area,
                subject: subject.clone(),
                candidate,
                verdict: Verdict::Rejected { rule, why },
            })
        };
    // The articulated joint (open, close) and its kind, or a free object (transport).
    let joint: Option<(String, JointKind)> = match s.action.action {
        ActionType::Transport => None,
        ActionType::Open | ActionType::Close => {
            let name = rg.joint.clone()?;
            let kind = ctx
                .index
                .entity(entity)?
                .asset
                .joints
                .iter()
                .find(|j| j.name == name)?
                .kind;
            Some((name, kind))
        }
    };
    let opening = s.action.action == ActionType::Open;
    let existing: BTreeSet<(String, InteractionMode, Option<GraspStrategy>)> = k
        .alternatives(&s.id, role)
        .into_iter()
        .map(|a| (a.part.clone(), a.mode, a.strategy))
        .collect();
    let mut candidates = Vec::new();
    let mut reached: BTreeSet<&str> = BTreeSet::new();
    for p in &object.designator.parts {
        let scene_part = og.scene_part(&p.name);
        let Ok(pref) = ctx.index.part(entity, scene_part) else {
            reject(
                findings,
                p.name.clone(),
                "not in the scene",
                format!("{entity} has no part {scene_part}"),
            );
            continue;
        };
        reached.insert(scene_part);
        if let Some((j, _)) = &joint {
            if pref.joint().map(|x| x.name.as_str()) != Some(j.as_str()) {
                reject(
                    findings,
                    p.name.clone(),
                    "does not move with the joint",
                    format!(
                        "{entity}/{scene_part} is on link {}, which {j} does not move",
                        pref.part.link
                    ),
                );
                continue;
            }
        }
        let Some((region, shape)) = pref
            .region()
            .and_then(|r| ContactShape::of(r).map(|c| (r, c)))
        else {
            reject(
                findings,
                p.name.clone(),
                "no contact patch",
                format!(
                    "{entity}/{scene_part} carries {}, not a contact patch",
                    pref.region()
                        .map(|r| format!("a {}", r.kind.as_str()))
                        .unwrap_or_else(|| "no region".into())
                ),
            );
            continue;
        };
        let modes: &[InteractionMode] = if joint.is_some() {
            &[
                InteractionMode::GraspedArticulation,
                InteractionMode::SurfacePush,
            ]
        } else {
            &[InteractionMode::GraspTransport]
        };
        for &mode in modes {
            candidates.push(Candidate {
                part: p.name.clone(),
                scene_part,
                pref,
                region,
                shape,
                mode,
                strategy: if mode.grasps() {
                    strategy_of(shape)
                } else {
                    None
                },
            });
        }
    }
    // Scene contact patches the designator does not name: reported, never added to the designator.
    if let Ok(parts) = ctx.index.parts(entity) {
        for pref in parts {
            let n = pref.part.name.as_str();
            let moves = joint
                .as_ref()
                .is_none_or(|(j, _)| pref.joint().map(|x| x.name.as_str()) == Some(j.as_str()));
            if !reached.contains(n) && moves && pref.region().and_then(ContactShape::of).is_some() {
                reject(findings,
                    n.to_string(),
                    "not in the designator",
                    format!(
                        "{entity}/{n} is a contact patch, but the designator of {} does not name it \
                         (completion adds no parts to designators)",
                        object.id
                    ),
                );
            }
        }
    }
    let gripper = GripperModel::panda();
    let mut alternatives: Vec<AlternativeSpec> = Vec::new();
    let mut approach: Vec<ApproachHint> = Vec::new();
    for c in candidates {
        let label = label(&c.part, c.mode, c.strategy);
        if c.mode.grasps() && c.strategy.is_none() {
            reject(
                findings,
                label,
                "no grasp geometry",
                format!(
                    "{entity}/{} is a {}: it offers no antipodal pair to a parallel gripper",
                    c.scene_part,
                    c.shape.name()
                ),
            );
            continue;
        }
        if let Some(h) = c.strategy.filter(|h| h.name() != c.part) {
            reject(findings,
                label,
                "strategy part",
                format!(
                    "the {} part {} would need strategy `{}`, which places contacts on a part named `{}`",
                    c.shape.name(),
                    c.part,
                    h.name(),
                    h.name()
                ),
            );
            continue;
        }
        if c.mode == InteractionMode::SurfacePush {
            let Some((j, _)) = &joint else { continue };
            let want = if opening { 1 } else { -1 };
            let dir = push_direction(
                ctx.index,
                ctx.index.nominal_layout(),
                entity,
                j,
                c.scene_part,
            );
            if dir != Some(want) {
                reject(
                    findings,
                    label,
                    "push direction",
                    format!(
                        "pushing {entity}/{} against its outward normal does not {} {j} ({})",
                        c.scene_part,
                        if opening { "open" } else { "close" },
                        match dir {
                            Some(1) => "it opens the joint",
                            Some(-1) => "it closes the joint",
                            _ => "the push is across the joint's motion",
                        }
                    ),
                );
                continue;
            }
        }
        if c.mode == InteractionMode::GraspTransport {
            if let Err(why) = fits_aperture(c.region, c.shape, gripper.max_width_m()) {
                reject(
                    findings,
                    label,
                    "aperture",
                    format!("{entity}/{}: {why}", c.scene_part),
                );
                continue;
            }
        }
        if let Err(why) = executing_operator(c.mode, c.shape, joint.as_ref().map(|(_, kind)| *kind))
        {
            reject(findings, label, "no operator", why);
            continue;
        }
        let alt = Alternative {
            part: c.scene_part.to_string(),
            mode: c.mode,
            strategy: c.strategy,
            approaches: Vec::new(),
            position_varies: c.mode == InteractionMode::SurfacePush
                && c.shape == ContactShape::Face,
            demonstrated: false,
        };
        if let Err(e) = operators_for(k, ctx.index, ctx.grounding, ctx.placements, s, &alt) {
            reject(findings, label, "operator screening", e.to_string());
            continue;
        }
        let why = rationale(ctx, s, &c, joint.as_ref(), opening);
        if existing.contains(&(c.part.clone(), c.mode, c.strategy)) {
            findings.push(Finding {
                area,
                subject: subject.clone(),
                candidate: label,
                verdict: Verdict::Present {
                    why: format!("{why}; already listed, kept as written"),
                },
            });
            continue;
        }
        findings.push(Finding {
            area,
            subject: subject.clone(),
            candidate: label.clone(),
            verdict: Verdict::Admitted { why: why.clone() },
        });
        if let Some(h) = c.strategy.filter(|_| joint.is_none()) {
            approach.extend(approach_hints(ctx, s, &c, h, &subject, findings));
        }
        alternatives.push(AlternativeSpec {
            part: c.part.clone(),
            mode: c.mode,
            strategy: c.strategy,
            position_varies: alt.position_varies,
            provenance: deduction(why),
        });
    }
    if alternatives.is_empty() {
        return None;
    }
    let mut id = format!("{}_{role}_derived", s.id);
    while k.variations.contacts.iter().any(|v| v.id == id) {
        id.push('_');
    }
    Some(ContactVariation {
        id,
        subtask: s.id.clone(),
        role: role.to_string(),
        alternatives,
        approach,
        provenance: deduction(format!(
            "derived by knowdemo complete from the parts of {entity} in the scene and the operators that execute them"
        )),
    })
}

/// Why an admitted candidate is admitted.
fn rationale(
    ctx: &Ctx<'_>,
    s: &Subtask,
    c: &Candidate<'_>,
    joint: Option<&(String, JointKind)>,
    opening: bool,
) -> String {
    let entity = c.pref.entity.id.as_str();
    let goal = if opening { "open" } else { "close" };
    let mut why = match (c.mode, joint) {
        (InteractionMode::GraspedArticulation, Some((j, JointKind::Revolute))) => format!(
            "{entity}/{} is a handle (a bar) on the link that {j} (revolute) turns; grasped, it is swung along \
             the joint's arc to {goal} it, the hand following the handle's pose",
            c.scene_part
        ),
        (InteractionMode::GraspedArticulation, Some((j, _))) => format!(
            "{entity}/{} is a handle (a bar) on the link that {j} (prismatic) moves; grasped, it is pulled or \
             pushed along the joint's motion to {goal} it",
            c.scene_part
        ),
        (InteractionMode::SurfacePush, Some((j, _))) if c.shape == ContactShape::Bar => format!(
            "{entity}/{} is a handle (a bar) on the link that {j} moves, and a push with the closed hand on its \
             outer face, against its outward normal, drives {j} to {goal}; no grasp",
            c.scene_part
        ),
        (InteractionMode::SurfacePush, Some((j, _))) => format!(
            "{entity}/{} is a face on the link that {j} moves, and a push against its outward normal drives {j} to \
             {goal}; the contact position varies within the face (one mode)",
            c.scene_part
        ),
        _ => match c.strategy {
            Some(GraspStrategy::Rim) => format!(
                "{entity}/{} is a thin ring ({:.3} m wall) the fingers straddle from above",
                c.scene_part,
                grasp_width_m(c.region, c.shape)
            ),
            Some(GraspStrategy::Body) => format!(
                "{entity}/{} is a solid {:.3} m across at its narrowest, within the gripper's aperture",
                c.scene_part,
                grasp_width_m(c.region, c.shape)
            ),
            _ => format!(
                "{entity}/{} is a bar the fingers close across",
                c.scene_part
            ),
        },
    };
    why.push_str("; the operators admit it");
    if let Some(r) = ctx.knowledge.contact_references_of(&s.id).find(|r| {
        r.role == s.action.object
            && r.part == c.part
            && r.mode == c.mode
            && r.strategy == c.strategy
    }) {
        why.push_str(&format!(
            "; the human used it (references.contacts {})",
            r.id
        ));
    }
    why
}

/// The approach hints of a newly derived grasp strategy `h`, unless the subtask already has hints for it
/// (those are kept and decide).
fn approach_hints(
    ctx: &Ctx<'_>,
    s: &Subtask,
    c: &Candidate<'_>,
    h: GraspStrategy,
    subject: &str,
    findings: &mut Vec<Finding>,
) -> Vec<ApproachHint> {
    let candidate = |rule: ApproachRule| format!("{}/{}", h.name(), rule.name());
    if !ctx.knowledge.approach_hints(&s.id, h).is_empty() {
        findings.push(Finding {
            area: Area::Approach,
            subject: subject.to_string(),
            candidate: h.name().to_string(),
            verdict: Verdict::Present {
                why: format!(
                    "the knowledge's approach hints for `{}` are kept and decide",
                    h.name()
                ),
            },
        });
        return Vec::new();
    }
    let mut rules: Vec<(ApproachRule, String)> = Vec::new();
    match h {
        GraspStrategy::Rim => rules.push((
            ApproachRule::TopDown,
            "the fingers straddle the rim's wall from above".into(),
        )),
        GraspStrategy::Handle => rules.push((
            ApproachRule::SurfaceNormal,
            "the gripper moves against the handle's outward normal".into(),
        )),
        GraspStrategy::Body => {
            rules.push((
                ApproachRule::TopDown,
                "a body grasp from above reaches any resting object".into(),
            ));
            match lies_flat(c.region) {
                Some((height, width)) => findings.push(Finding {
                    area: Area::Approach,
                    subject: subject.to_string(),
                    candidate: candidate(ApproachRule::Side),
                    verdict: Verdict::Rejected {
                        rule: "lies flat",
                        why: format!(
                            "{} is {height:.3} m tall, below its {width:.3} m width: a side grasp would close \
                             on its low profile beside the support",
                            c.pref.label()
                        ),
                    },
                }),
                None => rules.push((
                    ApproachRule::Side,
                    "the body stands at least as tall as it is wide, so the fingers reach it from the side"
                        .into(),
                )),
            }
        }
    }
    rules
        .into_iter()
        .map(|(rule, reason)| {
            findings.push(Finding {
                area: Area::Approach,
                subject: subject.to_string(),
                candidate: candidate(rule),
                verdict: Verdict::Admitted {
                    why: reason.clone(),
                },
            });
            ApproachHint {
                rule,
                half_angle_rad: DEFAULT_HALF_ANGLE_RAD,
                strategies: vec![h],
                reason: reason.clone(),
                provenance: deduction(format!(
                    "the approach rules the geometry of {} allows",
                    c.pref.label()
                )),
            }
        })
        .collect()
}
