//! The structural checks of the paper on a parsed [`Knowledge`]: role and id references resolve, subtask
//! dependencies (explicit and inferred) are acyclic, modes and strategies suit their actions and parts,
//! conditions are typed (arity, argument kinds, parameters per predicate), times lie inside the video and
//! their subtasks, the observed order agrees with the inferred precedence and order freedom does not
//! contradict it. Every problem is returned, each with its JSON path.

use std::collections::{BTreeMap, BTreeSet};

use super::error::Problem;
use super::types::{
    ActionType, ArgKind, Atom, GraspStrategy, InteractionMode, Interval, Knowledge,
    PoseRequirement, Provenance, Subtask, FORMAT, GRIPPER_ROLE,
};

/// Slack allowed between a time and a frame index, in frames.
const FRAME_SLACK: f64 = 1.5;
/// Slack on times, seconds.
const TIME_SLACK_S: f64 = 1e-6;

/// Runs every check; returns (JSON path, problem) pairs, empty when the knowledge is valid.
pub fn check(k: &Knowledge) -> Vec<(String, Problem)> {
    let mut c = Checker { k, out: Vec::new() };
    c.top();
    c.objects();
    c.subtasks();
    c.conditions();
    c.references();
    c.variations();
    c.graph();
    c.out
}

struct Checker<'a> {
    k: &'a Knowledge,
    out: Vec<(String, Problem)>,
}

fn known<'a>(items: impl IntoIterator<Item = &'a str>) -> String {
    let v: Vec<String> = items.into_iter().map(|s| format!("`{s}`")).collect();
    if v.is_empty() {
        "(none)".to_string()
    } else {
        v.join(", ")
    }
}

impl<'a> Checker<'a> {
    fn push(&mut self, path: impl Into<String>, problem: Problem) {
        self.out.push((path.into(), problem));
    }

    fn top(&mut self) {
        let k = self.k;
        if k.format != FORMAT {
            self.push(
                "$.format",
                Problem::Format {
                    found: k.format.clone(),
                    expected: FORMAT,
                },
            );
        }
        if k.task.trim().is_empty() {
            self.push("$.task", Problem::Empty { what: "task name" });
        }
        if k.instruction.trim().is_empty() {
            self.push(
                "$.instruction",
                Problem::Empty {
                    what: "task instruction",
                },
            );
        }
        let s = &k.source;
        if !(s.fps.is_finite() && s.fps > 0.0) {
            self.push(
                "$.source.fps",
                Problem::Time(format!("fps must be a positive number, found {}", s.fps)),
            );
        }
        if !(s.duration_s.is_finite() && s.duration_s > 0.0) {
            self.push(
                "$.source.duration_s",
                Problem::Time(format!(
                    "duration_s must be a positive number, found {}",
                    s.duration_s
                )),
            );
        }
        self.unique(
            "object",
            k.objects.iter().map(|o| o.id.as_str()),
            "$.objects",
        );
        self.unique(
            "subtask",
            k.subtasks.iter().map(|o| o.id.as_str()),
            "$.subtasks",
        );
        self.unique(
            "condition",
            k.conditions.iter().map(|o| o.id.as_str()),
            "$.conditions",
        );
        self.unique(
            "contact reference",
            k.references.contacts.iter().map(|o| o.id.as_str()),
            "$.references.contacts",
        );
        self.unique(
            "track",
            k.references.tracks.iter().map(|o| o.id.as_str()),
            "$.references.tracks",
        );
        self.unique(
            "motion",
            k.references.motions.iter().map(|o| o.id.as_str()),
            "$.references.motions",
        );
        self.unique(
            "contact variation",
            k.variations.contacts.iter().map(|o| o.id.as_str()),
            "$.variations.contacts",
        );
        self.unique(
            "order freedom",
            k.variations.order_freedom.iter().map(|o| o.id.as_str()),
            "$.variations.order_freedom",
        );
        self.unique(
            "entity choice",
            k.variations.entity_choice.iter().map(|o| o.id.as_str()),
            "$.variations.entity_choice",
        );
    }

    fn unique<'i>(&mut self, kind: &'static str, ids: impl Iterator<Item = &'i str>, base: &str) {
        let mut seen = BTreeSet::new();
        for (i, id) in ids.enumerate() {
            if id.trim().is_empty() {
                self.push(format!("{base}[{i}].id"), Problem::Empty { what: "id" });
            } else if !seen.insert(id) {
                self.push(
                    format!("{base}[{i}].id"),
                    Problem::DuplicateId {
                        kind,
                        id: id.to_string(),
                    },
                );
            }
        }
    }

    fn provenance(&mut self, p: &Provenance, path: &str) {
        let (fps, duration) = (self.k.source.fps, self.k.source.duration_s);
        match p {
            Provenance::Video {
                start_s,
                end_s,
                frames,
                ..
            } => {
                if !(start_s.is_finite()
                    && end_s.is_finite()
                    && *start_s >= -TIME_SLACK_S
                    && start_s <= end_s
                    && *end_s <= duration + TIME_SLACK_S)
                {
                    self.push(
                        format!("{path}.provenance"),
                        Problem::Time(format!(
                            "video evidence [{start_s}, {end_s}] s must satisfy 0 <= start_s <= end_s <= {duration} (the video's length)"
                        )),
                    );
                }
                for (i, f) in frames.iter().enumerate() {
                    let t = *f as f64 / fps;
                    if t < start_s - FRAME_SLACK / fps || t > end_s + FRAME_SLACK / fps {
                        self.push(
                            format!("{path}.provenance.frames[{i}]"),
                            Problem::Time(format!(
                                "frame {f} ({t:.3} s) lies outside the evidence clip [{start_s}, {end_s}] s"
                            )),
                        );
                    }
                }
            }
            Provenance::Deduction { rationale } => {
                if rationale.trim().is_empty() {
                    self.push(
                        format!("{path}.provenance.rationale"),
                        Problem::Empty {
                            what: "deduction rationale",
                        },
                    );
                }
            }
        }
    }

    fn objects(&mut self) {
        for (i, o) in self.k.objects.iter().enumerate() {
            let path = format!("$.objects[{i}]");
            if o.designator.object_type.trim().is_empty() {
                self.push(
                    format!("{path}.designator.type"),
                    Problem::Empty {
                        what: "object type",
                    },
                );
            }
            let mut seen = BTreeSet::new();
            for (j, p) in o.designator.parts.iter().enumerate() {
                if !seen.insert(p.name.as_str()) {
                    self.push(
                        format!("{path}.designator.parts[{j}].name"),
                        Problem::DuplicateId {
                            kind: "part",
                            id: p.name.clone(),
                        },
                    );
                }
            }
            self.provenance(&o.provenance, &path);
        }
    }

    fn object_known(&mut self, object: &str, path: String) -> bool {
        if self.k.object(object).is_some() {
            return true;
        }
        let known_objects = known(self.k.objects.iter().map(|o| o.id.as_str()));
        self.push(
            path,
            Problem::UnknownObject {
                object: object.to_string(),
                known: known_objects,
            },
        );
        false
    }

    fn part_known(&mut self, object: &str, part: &str, path: String) -> bool {
        let Some(o) = self.k.object(object) else {
            return false;
        };
        if o.designator.parts.iter().any(|p| p.name == part) {
            return true;
        }
        self.push(
            path,
            Problem::UnknownPart {
                object: object.to_string(),
                part: part.to_string(),
                known: known(o.designator.parts.iter().map(|p| p.name.as_str())),
            },
        );
        false
    }

    /// Checks that `role` is bound in `s` (the gripper counts only if `gripper_ok`).
    fn role_known(&mut self, s: &Subtask, role: &str, gripper_ok: bool, path: String) -> bool {
        if role == GRIPPER_ROLE && gripper_ok {
            return true;
        }
        if s.roles.contains_key(role) {
            return true;
        }
        self.push(
            path,
            Problem::UnknownRole {
                subtask: s.id.clone(),
                role: role.to_string(),
                known: known(s.roles.keys().map(String::as_str)),
            },
        );
        false
    }

    fn interval(&mut self, iv: &Interval, path: &str) {
        let (fps, duration) = (self.k.source.fps, self.k.source.duration_s);
        if !(iv.start_s.is_finite()
            && iv.end_s.is_finite()
            && iv.start_s >= -TIME_SLACK_S
            && iv.start_s < iv.end_s
            && iv.end_s <= duration + TIME_SLACK_S)
        {
            self.push(
                path.to_string(),
                Problem::Time(format!(
                    "interval [{}, {}] s must satisfy 0 <= start_s < end_s <= {duration} (the video's length)",
                    iv.start_s, iv.end_s
                )),
            );
            return;
        }
        for (name, frame, t) in [
            ("start_frame", iv.start_frame, iv.start_s),
            ("end_frame", iv.end_frame, iv.end_s),
        ] {
            if (frame as f64 - t * fps).abs() > FRAME_SLACK {
                self.push(
                    format!("{path}.{name}"),
                    Problem::Time(format!(
                        "frame {frame} does not match {t} s at {fps} fps (expected about {:.0})",
                        t * fps
                    )),
                );
            }
        }
    }

    fn subtasks(&mut self) {
        let ids: BTreeSet<&str> = self.k.subtasks.iter().map(|s| s.id.as_str()).collect();
        for (i, s) in self.k.subtasks.iter().enumerate() {
            let path = format!("$.subtasks[{i}]");
            self.interval(&s.interval, &format!("{path}.interval"));
            for (role, b) in &s.roles {
                let mut rp = format!("{path}.roles");
                super::locate::push_key(&mut rp, role);
                if role == GRIPPER_ROLE {
                    self.push(rp.clone(), Problem::ReservedRole);
                }
                if self.object_known(&b.object, format!("{rp}.object")) {
                    if let Some(part) = &b.part {
                        self.part_known(&b.object, part, format!("{rp}.part"));
                    }
                }
            }
            self.action(s, &path);
            for (j, a) in s.initial.iter().enumerate() {
                self.atom(s, a, &format!("{path}.initial[{j}]"));
            }
            for (j, a) in s.goal.iter().enumerate() {
                self.atom(s, a, &format!("{path}.goal[{j}]"));
            }
            if s.goal.is_empty() {
                self.push(
                    format!("{path}.goal"),
                    Problem::Empty {
                        what: "goal relation list (a subtask must produce a state)",
                    },
                );
            }
            let fps = self.k.source.fps;
            for (j, e) in s.events.iter().enumerate() {
                let ep = format!("{path}.events[{j}]");
                self.role_known(s, &e.role, false, format!("{ep}.role"));
                if e.time_s < s.interval.start_s - TIME_SLACK_S
                    || e.time_s > s.interval.end_s + TIME_SLACK_S
                    || !e.time_s.is_finite()
                {
                    self.push(
                        format!("{ep}.time_s"),
                        Problem::Time(format!(
                            "event at {} s lies outside the subtask interval [{}, {}] s",
                            e.time_s, s.interval.start_s, s.interval.end_s
                        )),
                    );
                } else if (e.frame as f64 - e.time_s * fps).abs() > FRAME_SLACK {
                    self.push(
                        format!("{ep}.frame"),
                        Problem::Time(format!(
                            "frame {} does not match {} s at {fps} fps",
                            e.frame, e.time_s
                        )),
                    );
                }
            }
            for (j, f) in s.supporting_frames.iter().enumerate() {
                let lo = s.interval.start_frame as f64 - FRAME_SLACK;
                let hi = s.interval.end_frame as f64 + FRAME_SLACK;
                if (*f as f64) < lo || (*f as f64) > hi {
                    self.push(
                        format!("{path}.supporting_frames[{j}]"),
                        Problem::Time(format!(
                            "frame {f} lies outside the subtask's frames {}..{}",
                            s.interval.start_frame, s.interval.end_frame
                        )),
                    );
                }
            }
            for (j, d) in s.depends_on.iter().enumerate() {
                let dp = format!("{path}.depends_on[{j}]");
                if d == &s.id {
                    self.push(
                        dp,
                        Problem::SelfDependency {
                            subtask: s.id.clone(),
                        },
                    );
                } else if !ids.contains(d.as_str()) {
                    self.push(
                        dp,
                        Problem::UnknownSubtask {
                            subtask: d.clone(),
                            known: known(ids.iter().copied()),
                        },
                    );
                }
            }
            self.provenance(&s.provenance, &path);
        }
    }

    fn action(&mut self, s: &Subtask, path: &str) {
        let a = &s.action;
        let ap = format!("{path}.action");
        if self.role_known(s, &a.object, false, format!("{ap}.object")) {
            if let Some(b) = s.roles.get(&a.object) {
                match a.action {
                    ActionType::Transport => {
                        if let Some(p) = &b.part {
                            self.push(
                                format!("{ap}.object"),
                                Problem::Action(format!(
                                    "a transport action moves a whole object, but role {:?} is bound to part {p:?} of {:?}",
                                    a.object, b.object
                                )),
                            );
                        }
                    }
                    ActionType::Open | ActionType::Close => {
                        let jointed = b
                            .part
                            .as_deref()
                            .and_then(|p| self.k.part(&b.object, p))
                            .is_some_and(|p| p.joint.is_some());
                        if !jointed {
                            self.push(
                                format!("{ap}.object"),
                                Problem::Action(format!(
                                    "an open/close action acts on a part with a joint, but role {:?} is bound to {}",
                                    a.object,
                                    super::query::describe_binding(b)
                                )),
                            );
                        }
                    }
                }
            }
        }
        match (a.action, &a.destination) {
            (ActionType::Transport, None) => self.push(
                format!("{ap}.destination"),
                Problem::MissingCriticalField {
                    field: "destination".into(),
                    expected: "a location designator for the transported object",
                },
            ),
            (ActionType::Open | ActionType::Close, Some(_)) => self.push(
                format!("{ap}.destination"),
                Problem::Action("open/close actions take no destination".into()),
            ),
            _ => {}
        }
        if let Some(d) = &a.destination {
            let dp = format!("{ap}.destination");
            self.role_known(s, &d.reference, false, format!("{dp}.reference"));
            for (j, p) in d.pose.iter().enumerate() {
                match p {
                    PoseRequirement::WithinRegion { role } => {
                        self.role_known(s, role, false, format!("{dp}.pose[{j}].role"));
                    }
                    PoseRequirement::Upright { tolerance_rad } => {
                        if !(*tolerance_rad > 0.0 && *tolerance_rad <= std::f64::consts::PI) {
                            self.push(
                                format!("{dp}.pose[{j}].tolerance_rad"),
                                Problem::Action(format!(
                                    "tolerance_rad must lie in (0, pi], found {tolerance_rad}"
                                )),
                            );
                        }
                    }
                    PoseRequirement::Stable => {}
                }
            }
        }
    }

    /// Types an atom against the predicate's signature and the subtask's roles.
    fn atom(&mut self, s: &Subtask, a: &Atom, path: &str) {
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
                        .and_then(|p| self.k.part(&b.object, p))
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

    fn subtask_known(&mut self, id: &str, path: String) -> Option<&'a Subtask> {
        let k = self.k;
        let found = k.subtask(id);
        if found.is_none() {
            self.push(
                path,
                Problem::UnknownSubtask {
                    subtask: id.to_string(),
                    known: known(k.subtasks.iter().map(|s| s.id.as_str())),
                },
            );
        }
        found
    }

    fn conditions(&mut self) {
        for (i, c) in self.k.conditions.iter().enumerate() {
            let path = format!("$.conditions[{i}]");
            if let Some(s) = self.subtask_known(&c.subtask, format!("{path}.subtask")) {
                self.atom(s, &c.holds, &format!("{path}.holds"));
            }
            self.provenance(&c.provenance, &path);
        }
    }

    fn mode_and_strategy(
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

    fn references(&mut self) {
        let k = self.k;
        let r = &k.references;
        // Observed order: a permutation of the subtasks.
        let mut seen = BTreeSet::new();
        for (i, id) in r.observed_order.subtasks.iter().enumerate() {
            let p = format!("$.references.observed_order.subtasks[{i}]");
            if self.subtask_known(id, p.clone()).is_some() && !seen.insert(id.as_str()) {
                self.push(
                    p,
                    Problem::Order(format!(
                        "subtask {id:?} appears twice in the observed order"
                    )),
                );
            }
        }
        for s in &k.subtasks {
            if !seen.contains(s.id.as_str()) && !r.observed_order.subtasks.contains(&s.id) {
                self.push(
                    "$.references.observed_order.subtasks",
                    Problem::Order(format!(
                        "subtask {:?} is missing from the observed order",
                        s.id
                    )),
                );
            }
        }
        self.provenance(&r.observed_order.provenance, "$.references.observed_order");

        for (i, c) in r.contacts.iter().enumerate() {
            let path = format!("$.references.contacts[{i}]");
            if let Some(s) = self.subtask_known(&c.subtask, format!("{path}.subtask")) {
                if self.role_known(s, &c.role, false, format!("{path}.role")) {
                    if let Some(b) = s.roles.get(&c.role) {
                        self.part_known(&b.object, &c.part, format!("{path}.part"));
                    }
                }
                self.mode_and_strategy(s, c.mode, c.strategy, &c.part, &path);
            }
            self.provenance(&c.provenance, &path);
        }
        for (i, t) in r.tracks.iter().enumerate() {
            let path = format!("$.references.tracks[{i}]");
            if self.object_known(&t.object, format!("{path}.object")) {
                if let Some(p) = &t.part {
                    self.part_known(&t.object, p, format!("{path}.part"));
                }
            }
            let f = std::path::Path::new(&t.file);
            if t.file.trim().is_empty()
                || f.is_absolute()
                || f.components()
                    .any(|c| matches!(c, std::path::Component::ParentDir))
            {
                self.push(
                    format!("{path}.file"),
                    Problem::Motion(format!(
                        "track file {:?} must be a path inside the task folder (relative, no `..`)",
                        t.file
                    )),
                );
            }
            self.provenance(&t.provenance, &path);
        }
        let tracks: BTreeSet<&str> = r.tracks.iter().map(|t| t.id.as_str()).collect();
        for (i, m) in r.motions.iter().enumerate() {
            let path = format!("$.references.motions[{i}]");
            for (field, id) in [("moving", &m.moving), ("relative_to", &m.relative_to)] {
                if !tracks.contains(id.as_str()) {
                    self.push(
                        format!("{path}.{field}"),
                        Problem::UnknownTrack {
                            track: id.clone(),
                            known: known(tracks.iter().copied()),
                        },
                    );
                }
            }
            if m.moving == m.relative_to {
                self.push(
                    format!("{path}.relative_to"),
                    Problem::Motion("a motion must be relative to another track".into()),
                );
            }
            if let Some(s) = self.subtask_known(&m.subtask, format!("{path}.subtask")) {
                let iv = &s.interval;
                if !(m.start_s < m.end_s
                    && m.start_s >= iv.start_s - TIME_SLACK_S
                    && m.end_s <= iv.end_s + TIME_SLACK_S)
                {
                    self.push(
                        format!("{path}.start_s"),
                        Problem::Time(format!(
                            "motion clip [{}, {}] s must be non-empty and lie inside subtask {:?} [{}, {}] s",
                            m.start_s, m.end_s, s.id, iv.start_s, iv.end_s
                        )),
                    );
                }
            }
            self.provenance(&m.provenance, &path);
        }
    }

    fn variations(&mut self) {
        let k = self.k;
        for (i, v) in k.variations.contacts.iter().enumerate() {
            let path = format!("$.variations.contacts[{i}]");
            if let Some(s) = self.subtask_known(&v.subtask, format!("{path}.subtask")) {
                let bound = if self.role_known(s, &v.role, false, format!("{path}.role")) {
                    s.roles.get(&v.role)
                } else {
                    None
                };
                if v.alternatives.is_empty() {
                    self.push(
                        format!("{path}.alternatives"),
                        Problem::Empty {
                            what: "alternative list",
                        },
                    );
                }
                for (j, a) in v.alternatives.iter().enumerate() {
                    let ap = format!("{path}.alternatives[{j}]");
                    if let Some(b) = bound {
                        self.part_known(&b.object, &a.part, format!("{ap}.part"));
                    }
                    self.mode_and_strategy(s, a.mode, a.strategy, &a.part, &ap);
                    self.provenance(&a.provenance, &ap);
                }
                for (j, h) in v.approach.iter().enumerate() {
                    let hp = format!("{path}.approach[{j}]");
                    if !(h.half_angle_rad > 0.0 && h.half_angle_rad <= std::f64::consts::FRAC_PI_2)
                    {
                        self.push(
                            format!("{hp}.half_angle_rad"),
                            Problem::Strategy(format!(
                                "half_angle_rad must lie in (0, pi/2], found {}",
                                h.half_angle_rad
                            )),
                        );
                    }
                    for (n, st) in h.strategies.iter().enumerate() {
                        if !v.alternatives.iter().any(|a| a.strategy == Some(*st)) {
                            self.push(
                                format!("{hp}.strategies[{n}]"),
                                Problem::Strategy(format!(
                                    "no alternative of this variation uses strategy `{}`",
                                    st.name()
                                )),
                            );
                        }
                    }
                    self.provenance(&h.provenance, &hp);
                }
            }
            self.provenance(&v.provenance, &path);
        }
        for (i, g) in k.variations.order_freedom.iter().enumerate() {
            let path = format!("$.variations.order_freedom[{i}]");
            if g.subtasks.len() < 2 {
                self.push(
                    format!("{path}.subtasks"),
                    Problem::Order("an order-freedom group needs at least two subtasks".into()),
                );
            }
            for (j, id) in g.subtasks.iter().enumerate() {
                self.subtask_known(id, format!("{path}.subtasks[{j}]"));
            }
            self.provenance(&g.provenance, &path);
        }
        for (i, e) in k.variations.entity_choice.iter().enumerate() {
            let path = format!("$.variations.entity_choice[{i}]");
            self.object_known(&e.object, format!("{path}.object"));
            self.provenance(&e.provenance, &path);
        }
    }

    /// Acyclic dependencies (explicit and inferred), observed order vs precedence, order freedom vs precedence.
    fn graph(&mut self) {
        let k = self.k;
        let index: BTreeMap<&str, usize> = k
            .subtasks
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id.as_str(), i))
            .collect();
        let n = k.subtasks.len();
        let mut succ: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); n];
        for (i, s) in k.subtasks.iter().enumerate() {
            for d in &s.depends_on {
                if let Some(&j) = index.get(d.as_str()) {
                    if j != i {
                        if let Some(set) = succ.get_mut(j) {
                            set.insert(i);
                        }
                    }
                }
            }
        }
        let inferred = k.inferred_precedence();
        for p in &inferred {
            if let (Some(&a), Some(&b)) =
                (index.get(p.before.as_str()), index.get(p.after.as_str()))
            {
                if let Some(set) = succ.get_mut(a) {
                    set.insert(b);
                }
            }
        }
        let cycles = find_cycles(&succ);
        for cycle in &cycles {
            let names: Vec<String> = cycle
                .iter()
                .filter_map(|&i| k.subtasks.get(i).map(|s| s.id.clone()))
                .collect();
            let first = cycle.first().copied().unwrap_or(0);
            let mut closed = names.clone();
            if let Some(f) = names.first() {
                closed.push(f.clone());
            }
            self.push(
                format!("$.subtasks[{first}].depends_on"),
                Problem::Cycle { cycle: closed },
            );
        }
        if !cycles.is_empty() {
            return;
        }
        // Reachability for the order checks.
        let reach = |from: usize, to: usize| -> bool {
            let mut stack = vec![from];
            let mut seen = vec![false; n];
            while let Some(x) = stack.pop() {
                if x == to {
                    return true;
                }
                if let Some(v) = seen.get_mut(x) {
                    if *v {
                        continue;
                    }
                    *v = true;
                }
                if let Some(ns) = succ.get(x) {
                    stack.extend(ns.iter().copied());
                }
            }
            false
        };
        let observed = k.observed_order();
        let pos: BTreeMap<&str, usize> = observed
            .iter()
            .enumerate()
            .map(|(i, s)| (s.as_str(), i))
            .collect();
        for (a, b) in k
            .explicit_dependencies()
            .into_iter()
            .chain(inferred.iter().map(|p| (p.before.clone(), p.after.clone())))
        {
            if let (Some(pa), Some(pb)) = (pos.get(a.as_str()), pos.get(b.as_str())) {
                if pa > pb {
                    self.push(
                        format!("$.references.observed_order.subtasks[{pb}]"),
                        Problem::Order(format!(
                            "the observed order has {b:?} before {a:?}, but {a:?} must precede {b:?}"
                        )),
                    );
                }
            }
        }
        for (i, g) in k.variations.order_freedom.iter().enumerate() {
            for (x, a) in g.subtasks.iter().enumerate() {
                for b in g.subtasks.iter().skip(x + 1) {
                    let (Some(&ia), Some(&ib)) = (index.get(a.as_str()), index.get(b.as_str()))
                    else {
                        continue;
                    };
                    if reach(ia, ib) || reach(ib, ia) {
                        self.push(
                            format!("$.variations.order_freedom[{i}].subtasks"),
                            Problem::Order(format!(
                                "{a:?} and {b:?} are declared free in order, but precedence orders them"
                            )),
                        );
                    }
                }
            }
        }
    }
}

/// The elementary cycles found by a depth-first search (one per back edge, deduplicated by node set).
fn find_cycles(succ: &[BTreeSet<usize>]) -> Vec<Vec<usize>> {
    let n = succ.len();
    let mut state = vec![0u8; n]; // 0 new, 1 on stack, 2 done
    let mut stack: Vec<usize> = Vec::new();
    let mut cycles = Vec::new();
    let mut sets: BTreeSet<Vec<usize>> = BTreeSet::new();
    fn dfs(
        v: usize,
        succ: &[BTreeSet<usize>],
        state: &mut [u8],
        stack: &mut Vec<usize>,
        cycles: &mut Vec<Vec<usize>>,
        sets: &mut BTreeSet<Vec<usize>>,
    ) {
        if let Some(s) = state.get_mut(v) {
            *s = 1;
        }
        stack.push(v);
        for &w in succ.get(v).into_iter().flatten() {
            match state.get(w).copied() {
                Some(0) => dfs(w, succ, state, stack, cycles, sets),
                Some(1) => {
                    if let Some(at) = stack.iter().position(|&x| x == w) {
                        let cycle: Vec<usize> = stack.get(at..).unwrap_or(&[]).to_vec();
                        let mut key = cycle.clone();
                        key.sort_unstable();
                        if sets.insert(key) {
                            cycles.push(cycle);
                        }
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        if let Some(s) = state.get_mut(v) {
            *s = 2;
        }
    }
    for v in 0..n {
        if state.get(v) == Some(&0) {
            dfs(v, succ, &mut state, &mut stack, &mut cycles, &mut sets);
        }
    }
    cycles
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles_are_found_once() {
        let succ = vec![
            BTreeSet::from([1]),
            BTreeSet::from([2]),
            BTreeSet::from([0]),
            BTreeSet::new(),
        ];
        let c = find_cycles(&succ);
        assert_eq!(c, vec![vec![0, 1, 2]]);
        let dag = vec![BTreeSet::from([1, 2]), BTreeSet::from([2]), BTreeSet::new()];
        assert!(find_cycles(&dag).is_empty());
    }

    #[test]
    fn known_lists_are_quoted() {
        assert_eq!(known(["a", "b"]), "`a`, `b`");
        assert_eq!(known([]), "(none)");
    }
}
