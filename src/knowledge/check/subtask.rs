//! Subtasks: intervals, role bindings, action designators (what an action may act on, its destination and
//! pose requirements), events, supporting frames and explicit dependencies.

use std::collections::BTreeSet;

use super::time::{FRAME_SLACK, TIME_SLACK_S};
use super::{known, Checker};
use crate::knowledge::{ActionType, PoseRequirement, Problem, Subtask, GRIPPER_ROLE};

impl<'a> Checker<'a> {
    pub(super) fn subtasks(&mut self) {
        let ids: BTreeSet<&str> = self.k.subtasks.iter().map(|s| s.id.as_str()).collect();
        for (i, s) in self.k.subtasks.iter().enumerate() {
            let path = format!("$.subtasks[{i}]");
            self.interval(&s.interval, &format!("{path}.interval"));
            for (role, b) in &s.roles {
                let mut rp = format!("{path}.roles");
                crate::knowledge::locate::push_key(&mut rp, role);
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

    pub(super) fn action(&mut self, s: &Subtask, path: &str) {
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
                            .and_then(|p| self.part(&b.object, p))
                            .is_some_and(|p| p.joint.is_some());
                        if !jointed {
                            self.push(
                                format!("{ap}.object"),
                                Problem::Action(format!(
                                    "an open/close action acts on a part with a joint, but role {:?} is bound to {}",
                                    a.object,
                                    crate::knowledge::describe_binding(b)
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
}
