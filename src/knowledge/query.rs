//! Accessors later stages use on a validated [`Knowledge`]: records by id, roles, conditions per subtask and
//! phase, variations per subtask, the inferred precedence (distinct from the observed order), order freedom
//! and the admissible subtask orders.

use std::collections::{BTreeMap, BTreeSet};

use super::types::{
    AlternativeSpec, ApproachHint, Atom, Condition, ContactReference, ContactVariation,
    GraspStrategy, JointState, Knowledge, MotionReference, ObjectRecord, OrderFreedom,
    OrientationKind, PartDesignator, Phase, Predicate, RoleBinding, SpatialRelation, Subtask,
    TrackRecord, GRIPPER_ROLE,
};

/// A role of a subtask with its binding and the designator of the bound object: what resolution grounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoleRef<'a> {
    pub subtask: &'a str,
    pub role: &'a str,
    pub binding: &'a RoleBinding,
    pub designator: &'a super::types::ObjectDesignator,
}

/// An inferred precedence edge: `before` produces a state that `after` requires as a precondition.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Precedence {
    pub before: String,
    pub after: String,
    /// The produced-and-required states, in the producer's words (`joint_state(cabinet.drawer; open)`).
    pub states: Vec<String>,
}

/// A predicate argument after role resolution.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum ResolvedArg {
    Gripper,
    Bound(RoleBinding),
}

/// An atom with its roles resolved to objects and parts: two subtasks' atoms denote the same state when their
/// keys are equal (numeric tolerances are not part of the identity).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct StateKey {
    pub predicate: Predicate,
    pub args: Vec<ResolvedArg>,
    pub relation: Option<SpatialRelation>,
    pub joint: Option<JointState>,
    pub orientation: Option<OrientationKind>,
}

impl StateKey {
    /// Reads like `containment(banana, cabinet.interior)`, `joint_state(cabinet.drawer; open)`.
    pub fn describe(&self) -> String {
        let args: Vec<String> = self
            .args
            .iter()
            .map(|a| match a {
                ResolvedArg::Gripper => GRIPPER_ROLE.to_string(),
                ResolvedArg::Bound(b) => describe_binding(b),
            })
            .collect();
        let mut params = Vec::new();
        if let Some(r) = self.relation {
            params.push(relation_name(r).to_string());
        }
        if let Some(j) = self.joint {
            params.push(
                match j {
                    JointState::Open => "open",
                    JointState::Closed => "closed",
                }
                .to_string(),
            );
        }
        if let Some(OrientationKind::Upright) = self.orientation {
            params.push("upright".to_string());
        }
        if params.is_empty() {
            format!("{}({})", self.predicate.name(), args.join(", "))
        } else {
            format!(
                "{}({}; {})",
                self.predicate.name(),
                args.join(", "),
                params.join(", ")
            )
        }
    }
}

/// `object` or `object.part`.
pub fn describe_binding(b: &RoleBinding) -> String {
    match &b.part {
        Some(p) => format!("{}.{}", b.object, p),
        None => b.object.clone(),
    }
}

/// The snake_case name of a spatial relation.
pub fn relation_name(r: SpatialRelation) -> &'static str {
    match r {
        SpatialRelation::In => "in",
        SpatialRelation::On => "on",
        SpatialRelation::Above => "above",
        SpatialRelation::Below => "below",
        SpatialRelation::Near => "near",
    }
}

impl Subtask {
    /// The binding of a role (`None` for unknown roles and for `gripper`).
    pub fn role(&self, role: &str) -> Option<&RoleBinding> {
        self.roles.get(role)
    }

    /// Resolves an atom's roles; `None` when a role is unknown.
    pub fn state_key(&self, atom: &Atom) -> Option<StateKey> {
        let args = atom
            .args
            .iter()
            .map(|r| {
                if r == GRIPPER_ROLE {
                    Some(ResolvedArg::Gripper)
                } else {
                    self.roles.get(r).cloned().map(ResolvedArg::Bound)
                }
            })
            .collect::<Option<Vec<_>>>()?;
        Some(StateKey {
            predicate: atom.predicate,
            args,
            relation: atom.relation,
            joint: atom.joint.as_ref().map(|j| j.state),
            orientation: atom.orientation.as_ref().map(|o| o.kind),
        })
    }
}

impl Knowledge {
    /// The object record with this id.
    pub fn object(&self, id: &str) -> Option<&ObjectRecord> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// A part of an object's designator.
    pub fn part(&self, object: &str, part: &str) -> Option<&PartDesignator> {
        self.object(object)?
            .designator
            .parts
            .iter()
            .find(|p| p.name == part)
    }

    /// The subtask with this id.
    pub fn subtask(&self, id: &str) -> Option<&Subtask> {
        self.subtasks.iter().find(|s| s.id == id)
    }

    /// The index of a subtask in `subtasks`.
    pub fn subtask_index(&self, id: &str) -> Option<usize> {
        self.subtasks.iter().position(|s| s.id == id)
    }

    /// The binding of `role` in `subtask`.
    pub fn role(&self, subtask: &str, role: &str) -> Option<&RoleBinding> {
        self.subtask(subtask)?.role(role)
    }

    /// The conditions of a subtask, optionally of one phase only, in file order.
    pub fn conditions_of<'a>(
        &'a self,
        subtask: &'a str,
        phase: Option<Phase>,
    ) -> impl Iterator<Item = &'a Condition> + 'a {
        self.conditions
            .iter()
            .filter(move |c| c.subtask == subtask && phase.is_none_or(|p| c.phase == p))
    }

    /// A subtask's goal atoms: its goal relations, then its `after` conditions, in file order.
    pub fn goal_atoms<'a>(&'a self, subtask: &'a Subtask) -> impl Iterator<Item = &'a Atom> + 'a {
        subtask.goal.iter().chain(
            self.conditions_of(&subtask.id, Some(Phase::After))
                .map(|c| &c.holds),
        )
    }

    /// The contact variations of a subtask.
    pub fn contact_variations_of<'a>(
        &'a self,
        subtask: &'a str,
    ) -> impl Iterator<Item = &'a ContactVariation> + 'a {
        self.variations
            .contacts
            .iter()
            .filter(move |v| v.subtask == subtask)
    }

    /// The candidate alternatives (part, mode, strategy) for a role of a subtask.
    pub fn alternatives(&self, subtask: &str, role: &str) -> Vec<&AlternativeSpec> {
        self.variations
            .contacts
            .iter()
            .filter(|v| v.subtask == subtask && v.role == role)
            .flat_map(|v| v.alternatives.iter())
            .collect()
    }

    /// The approach hints that apply to a grasp strategy in a subtask (hints without strategies apply to all).
    pub fn approach_hints(&self, subtask: &str, strategy: GraspStrategy) -> Vec<&ApproachHint> {
        self.variations
            .contacts
            .iter()
            .filter(|v| v.subtask == subtask)
            .flat_map(|v| v.approach.iter())
            .filter(|h| h.strategies.is_empty() || h.strategies.contains(&strategy))
            .collect()
    }

    /// The human's contacts in a subtask.
    pub fn contact_references_of<'a>(
        &'a self,
        subtask: &'a str,
    ) -> impl Iterator<Item = &'a ContactReference> + 'a {
        self.references
            .contacts
            .iter()
            .filter(move |c| c.subtask == subtask)
    }

    /// The motion references linked to a subtask.
    pub fn motions_of<'a>(
        &'a self,
        subtask: &'a str,
    ) -> impl Iterator<Item = &'a MotionReference> + 'a {
        self.references
            .motions
            .iter()
            .filter(move |m| m.subtask == subtask)
    }

    /// The track record with this id.
    pub fn track(&self, id: &str) -> Option<&TrackRecord> {
        self.references.tracks.iter().find(|t| t.id == id)
    }

    /// Every role of every subtask with its binding and object designator, in subtask order then role name
    /// (roles whose object is unknown are skipped; validation reports them).
    pub fn role_refs(&self) -> Vec<RoleRef<'_>> {
        self.subtasks
            .iter()
            .flat_map(|s| {
                s.roles.iter().filter_map(move |(role, binding)| {
                    let designator = &self.object(&binding.object)?.designator;
                    Some(RoleRef {
                        subtask: s.id.as_str(),
                        role: role.as_str(),
                        binding,
                        designator,
                    })
                })
            })
            .collect()
    }

    /// The part names of an object that the knowledge refers to (role bindings, contacts, candidate parts,
    /// tracks): a scene entity bound to the object must have all of them. Sorted.
    pub fn referenced_parts(&self, object: &str) -> BTreeSet<&str> {
        let mut parts = BTreeSet::new();
        for s in &self.subtasks {
            for b in s.roles.values().filter(|b| b.object == object) {
                parts.extend(b.part.as_deref());
            }
            let of_object = |role: &str| s.roles.get(role).is_some_and(|b| b.object == object);
            for c in self
                .contact_references_of(&s.id)
                .filter(|c| of_object(&c.role))
            {
                parts.insert(c.part.as_str());
            }
            for v in self
                .contact_variations_of(&s.id)
                .filter(|v| of_object(&v.role))
            {
                parts.extend(v.alternatives.iter().map(|a| a.part.as_str()));
            }
        }
        for t in self.references.tracks.iter().filter(|t| t.object == object) {
            parts.extend(t.part.as_deref());
        }
        parts
    }

    /// The observed order of subtask ids (from R).
    pub fn observed_order(&self) -> &[String] {
        &self.references.observed_order.subtasks
    }

    /// The order-freedom groups (from A).
    pub fn order_freedom(&self) -> &[OrderFreedom] {
        &self.variations.order_freedom
    }

    /// Whether `a` and `b` are in one order-freedom group.
    pub fn is_order_free(&self, a: &str, b: &str) -> bool {
        self.variations
            .order_freedom
            .iter()
            .any(|g| g.subtasks.iter().any(|s| s == a) && g.subtasks.iter().any(|s| s == b))
    }

    /// Explicit dependencies as (before, after) pairs, in file order.
    pub fn explicit_dependencies(&self) -> Vec<(String, String)> {
        self.subtasks
            .iter()
            .flat_map(|s| s.depends_on.iter().map(|d| (d.clone(), s.id.clone())))
            .collect()
    }

    /// The states a subtask produces: its goal relations and its `after` conditions.
    pub fn effects_of(&self, subtask: &Subtask) -> BTreeSet<StateKey> {
        subtask
            .goal
            .iter()
            .chain(
                self.conditions_of(&subtask.id, Some(Phase::After))
                    .map(|c| &c.holds),
            )
            .filter_map(|a| subtask.state_key(a))
            .collect()
    }

    /// The states a subtask requires: its `before` conditions.
    pub fn requirements_of(&self, subtask: &Subtask) -> BTreeSet<StateKey> {
        self.conditions_of(&subtask.id, Some(Phase::Before))
            .filter_map(|c| subtask.state_key(&c.holds))
            .collect()
    }

    /// Precedence edges inferred where one subtask produces a state another requires, in subtask order.
    pub fn inferred_precedence(&self) -> Vec<Precedence> {
        let effects: Vec<BTreeSet<StateKey>> =
            self.subtasks.iter().map(|s| self.effects_of(s)).collect();
        let requirements: Vec<BTreeSet<StateKey>> = self
            .subtasks
            .iter()
            .map(|s| self.requirements_of(s))
            .collect();
        let mut edges = Vec::new();
        for (a, produced) in self.subtasks.iter().zip(&effects) {
            for (b, required) in self.subtasks.iter().zip(&requirements) {
                if a.id == b.id {
                    continue;
                }
                let states: Vec<String> = produced
                    .intersection(required)
                    .map(StateKey::describe)
                    .collect();
                if !states.is_empty() {
                    edges.push(Precedence {
                        before: a.id.clone(),
                        after: b.id.clone(),
                        states,
                    });
                }
            }
        }
        edges
    }

    /// All ordering constraints (before, after): explicit dependencies, inferred precedence, and the observed
    /// order between subtasks that no order-freedom group frees.
    pub fn ordering_constraints(&self) -> BTreeSet<(String, String)> {
        let mut c: BTreeSet<(String, String)> = self.explicit_dependencies().into_iter().collect();
        c.extend(
            self.inferred_precedence()
                .into_iter()
                .map(|p| (p.before, p.after)),
        );
        let observed = self.observed_order();
        for (i, a) in observed.iter().enumerate() {
            for b in observed.iter().skip(i + 1) {
                if !self.is_order_free(a, b) {
                    c.insert((a.clone(), b.clone()));
                }
            }
        }
        c
    }

    /// The admissible subtask orders: every order of the subtasks that keeps [`Self::ordering_constraints`],
    /// the observed order first, at most `limit` of them.
    pub fn admissible_orders(&self, limit: usize) -> Vec<Vec<String>> {
        let constraints = self.ordering_constraints();
        // Start from the observed order so that it comes out first, then any subtasks it misses.
        let mut ids: Vec<String> = self.observed_order().to_vec();
        for s in &self.subtasks {
            if !ids.contains(&s.id) {
                ids.push(s.id.clone());
            }
        }
        let mut preds: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for (a, b) in &constraints {
            preds.entry(b.as_str()).or_default().push(a.as_str());
        }
        // Unsatisfiable constraints (a cycle, or a constraint on an unknown subtask) admit no order; detect
        // them first so that the enumeration below never searches dead ends.
        let mut placed: BTreeSet<&str> = BTreeSet::new();
        while placed.len() < ids.len() {
            let next = ids.iter().find(|id| {
                !placed.contains(id.as_str())
                    && preds
                        .get(id.as_str())
                        .is_none_or(|ps| ps.iter().all(|p| placed.contains(p)))
            });
            match next {
                Some(id) => {
                    placed.insert(id.as_str());
                }
                None => return Vec::new(),
            }
        }
        let mut out = Vec::new();
        let mut current: Vec<String> = Vec::new();
        extend_orders(&ids, &preds, &mut current, &mut out, limit);
        out
    }

    /// (video evidence, commonsense deductions) over every record that carries a provenance.
    pub fn evidence_counts(&self) -> (usize, usize) {
        let mut video = 0;
        let mut deduction = 0;
        for p in self.provenances() {
            if p.is_video() {
                video += 1;
            } else {
                deduction += 1;
            }
        }
        (video, deduction)
    }

    /// Every provenance of the file, in file order.
    pub fn provenances(&self) -> Vec<&super::types::Provenance> {
        let mut v = Vec::new();
        v.extend(self.objects.iter().map(|o| &o.provenance));
        v.extend(self.subtasks.iter().map(|s| &s.provenance));
        v.extend(self.conditions.iter().map(|c| &c.provenance));
        v.push(&self.references.observed_order.provenance);
        v.extend(self.references.contacts.iter().map(|c| &c.provenance));
        v.extend(self.references.tracks.iter().map(|t| &t.provenance));
        v.extend(self.references.motions.iter().map(|m| &m.provenance));
        for c in &self.variations.contacts {
            v.push(&c.provenance);
            v.extend(c.alternatives.iter().map(|a| &a.provenance));
            v.extend(c.approach.iter().map(|a| &a.provenance));
        }
        v.extend(self.variations.order_freedom.iter().map(|o| &o.provenance));
        v.extend(self.variations.entity_choice.iter().map(|e| &e.provenance));
        v
    }
}

fn extend_orders(
    ids: &[String],
    preds: &BTreeMap<&str, Vec<&str>>,
    current: &mut Vec<String>,
    out: &mut Vec<Vec<String>>,
    limit: usize,
) {
    if out.len() >= limit {
        return;
    }
    if current.len() == ids.len() {
        out.push(current.clone());
        return;
    }
    for id in ids {
        if current.contains(id) {
            continue;
        }
        let ready = preds
            .get(id.as_str())
            .is_none_or(|ps| ps.iter().all(|p| current.iter().any(|c| c == p)));
        if ready {
            current.push(id.clone());
            extend_orders(ids, preds, current, out, limit);
            current.pop();
        }
    }
}
