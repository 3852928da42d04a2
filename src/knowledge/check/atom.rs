//! Typed conditions: atoms against their predicate's signature (arity, argument kinds, parameters), and
//! interaction modes and grasp strategies against the action and the contact part.

use super::{known, Checker};
use crate::knowledge::{
    ArgKind, Atom, GraspStrategy, InteractionMode, Problem, Subtask, GRIPPER_ROLE,
};

impl<'a> Checker<'a> {
    /// Types an atom against the predicate's signature and the subtask's roles.
    pub(super) fn atom(&mut self, s: &Subtask, a: &Atom, path: &str) {
        let sig = a.predicate.signature();
        let name = a.predicate.name();
        if a.args.len() != sig.args.len() {
            let signature = format!(
                "{}({})",
                name,
                sig.args
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            self.push(
                format!("{path}.args"),
                Problem::WrongArity {
                    predicate: name,
                    expected: sig.args.len(),
                    signature,
                    found: a.args.len(),
                },
            );
        }
        for (i, (role, (arg, kind))) in a.args.iter().zip(sig.args.iter()).enumerate() {
            let rp = format!("{path}.args[{i}]");
            if !self.role_known(s, role, true, rp.clone()) {
                continue;
            }
            let found = if role == GRIPPER_ROLE {
                "the gripper".to_string()
            } else {
                match s.roles.get(role) {
                    Some(b) => match &b.part {
                        Some(p) => format!("part {p:?} of {:?}", b.object),
                        None => format!("the whole object {:?}", b.object),
                    },
                    None => continue,
                }
            };
            let ok = match kind {
                ArgKind::Gripper => role == GRIPPER_ROLE,
                _ if role == GRIPPER_ROLE => false,
                ArgKind::Region => true,
                ArgKind::Object => s.roles.get(role).is_some_and(|b| b.part.is_none()),
                ArgKind::JointPart => s.roles.get(role).is_some_and(|b| {
                    b.part
                        .as_deref()
                        .and_then(|p| self.part(&b.object, p))
                        .is_some_and(|p| p.joint.is_some())
                }),
            };
            if !ok {
                self.push(
                    rp,
                    Problem::WrongArgumentKind {
                        predicate: name,
                        arg,
                        role: role.clone(),
                        expected: kind.describe(),
                        found,
                    },
                );
            }
        }
        for (param, needed, present) in [
            ("relation", sig.needs_relation, a.relation.is_some()),
            ("joint", sig.needs_joint, a.joint.is_some()),
            (
                "orientation",
                sig.needs_orientation,
                a.orientation.is_some(),
            ),
        ] {
            if needed && !present {
                self.push(
                    format!("{path}.{param}"),
                    Problem::MissingParameter {
                        predicate: name,
                        param,
                    },
                );
            } else if !needed && present {
                self.push(
                    format!("{path}.{param}"),
                    Problem::UnexpectedParameter {
                        predicate: name,
                        param,
                    },
                );
            }
        }
        if let Some(c) = a.clearance_m {
            if !sig.allows_clearance {
                self.push(
                    format!("{path}.clearance_m"),
                    Problem::UnexpectedParameter {
                        predicate: name,
                        param: "clearance_m",
                    },
                );
            } else if !(c.is_finite() && c > 0.0) {
                self.push(
                    format!("{path}.clearance_m"),
                    Problem::Shape(format!("clearance_m must be a positive length, found {c}")),
                );
            }
        }
        if let Some(j) = &a.joint {
            if let (Some(lo), Some(hi)) = (j.min, j.max) {
                if lo > hi || !lo.is_finite() || !hi.is_finite() {
                    self.push(
                        format!("{path}.joint"),
                        Problem::Shape(format!("joint range needs min <= max, found [{lo}, {hi}]")),
                    );
                }
            }
        }
        if let Some(o) = &a.orientation {
            if !(o.tolerance_rad > 0.0 && o.tolerance_rad <= std::f64::consts::PI) {
                self.push(
                    format!("{path}.orientation.tolerance_rad"),
                    Problem::Shape(format!(
                        "tolerance_rad must lie in (0, pi], found {}",
                        o.tolerance_rad
                    )),
                );
            }
        }
    }

    pub(super) fn conditions(&mut self) {
        for (i, c) in self.k.conditions.iter().enumerate() {
            let path = format!("$.conditions[{i}]");
            if let Some(s) = self.subtask_known(&c.subtask, format!("{path}.subtask")) {
                self.atom(s, &c.holds, &format!("{path}.holds"));
            }
            self.provenance(&c.provenance, &path);
        }
    }

    pub(super) fn mode_and_strategy(
        &mut self,
        s: &Subtask,
        mode: InteractionMode,
        strategy: Option<GraspStrategy>,
        part: &str,
        path: &str,
    ) {
        let allowed = s.action.action.contact_modes();
        if !allowed.contains(&mode) {
            self.push(
                format!("{path}.mode"),
                Problem::UnsupportedMode {
                    mode: mode.name(),
                    action: format!("{:?}", s.action.action).to_lowercase(),
                    expected: known(allowed.iter().map(|m| m.name())),
                },
            );
        }
        match (mode.grasps(), strategy) {
            (true, None) => self.push(
                format!("{path}.strategy"),
                Problem::Strategy(format!(
                    "mode `{}` grasps and needs a grasp strategy (rim, body or handle)",
                    mode.name()
                )),
            ),
            (false, Some(h)) => self.push(
                format!("{path}.strategy"),
                Problem::Strategy(format!(
                    "mode `{}` does not grasp and takes no strategy, found `{}`",
                    mode.name(),
                    h.name()
                )),
            ),
            (true, Some(h)) if h.name() != part => self.push(
                format!("{path}.strategy"),
                Problem::Strategy(format!(
                    "strategy `{}` places contacts on the part `{}`, but the contact part is {part:?}",
                    h.name(),
                    h.name()
                )),
            ),
            _ => {}
        }
    }
}
