//! Typed symbolic predicates over bound roles and the operators' preconditions and effects, with the
//! propagation that screens subtask orders before any planning: `holding(x)`, `in(x, region)`,
//! `on(x, region)`, `joint_open(j)`, `joint_closed(j)`, `gripper_clear`. Entities and regions are scene
//! names (`banana`, `cabinet/interior`, `cabinet/drawer_joint`).

use std::collections::BTreeSet;
use std::fmt;

use serde::Serialize;

use crate::knowledge::{
    Atom, JointState, Phase, Predicate, SpatialRelation, Subtask, GRIPPER_ROLE,
};
use crate::resolve::Grounding;

/// A symbolic fact.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(tag = "predicate", rename_all = "snake_case")]
pub enum Fact {
    /// The gripper holds the entity.
    Holding { object: String },
    /// The entity lies inside a containment region (`entity/part`).
    In { object: String, region: String },
    /// The entity rests on a support region (`entity/part`).
    On { object: String, region: String },
    /// A joint (`entity/joint`) is open (position above its closed tolerance).
    JointOpen { joint: String },
    /// A joint is closed.
    JointClosed { joint: String },
    /// The gripper is outside every region (withdrawn).
    GripperClear,
}

impl fmt::Display for Fact {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fact::Holding { object } => write!(f, "holding({object})"),
            Fact::In { object, region } => write!(f, "in({object}, {region})"),
            Fact::On { object, region } => write!(f, "on({object}, {region})"),
            Fact::JointOpen { joint } => write!(f, "joint_open({joint})"),
            Fact::JointClosed { joint } => write!(f, "joint_closed({joint})"),
            Fact::GripperClear => write!(f, "gripper_clear"),
        }
    }
}

/// A fact or its negation.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub struct Literal {
    pub fact: Fact,
    pub holds: bool,
}

impl Literal {
    pub fn pos(fact: Fact) -> Literal {
        Literal { fact, holds: true }
    }
    pub fn neg(fact: Fact) -> Literal {
        Literal { fact, holds: false }
    }

    /// Whether the literal holds in `state`.
    pub fn holds_in(&self, state: &State) -> bool {
        state.facts.contains(&self.fact) == self.holds
    }
}

impl fmt::Display for Literal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.holds {
            write!(f, "{}", self.fact)
        } else {
            write!(f, "not {}", self.fact)
        }
    }
}

/// A symbolic state: the facts that hold.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct State {
    pub facts: BTreeSet<Fact>,
}

impl State {
    /// Whether the gripper holds anything.
    pub fn holding_any(&self) -> bool {
        self.facts.iter().any(|f| matches!(f, Fact::Holding { .. }))
    }

    /// Applies effects: negative literals are removed, positive ones added; setting a joint open removes
    /// its closed fact and back; `in`/`on`/`holding` of an object replace its other placements.
    pub fn apply(&mut self, effects: &[Literal]) {
        for e in effects {
            if e.holds {
                match &e.fact {
                    Fact::JointOpen { joint } => {
                        self.facts.remove(&Fact::JointClosed {
                            joint: joint.clone(),
                        });
                    }
                    Fact::JointClosed { joint } => {
                        self.facts.remove(&Fact::JointOpen {
                            joint: joint.clone(),
                        });
                    }
                    Fact::In { object, .. }
                    | Fact::On { object, .. }
                    | Fact::Holding { object } => {
                        let o = object.clone();
                        self.facts.retain(|f| match f {
                            Fact::In { object, .. } | Fact::On { object, .. } => *object != o,
                            _ => true,
                        });
                    }
                    _ => {}
                }
                self.facts.insert(e.fact.clone());
            } else {
                self.facts.remove(&e.fact);
            }
        }
    }
}

/// Maps a knowledge atom of a subtask to a literal over the grounding; `None` for continuous atoms
/// (orientation, `above`/`below`/`near` placement) that stay attached to the subtask for geometric and
/// physical validation.
pub fn literal_of(atom: &Atom, subtask: &Subtask, grounding: &Grounding) -> Option<Literal> {
    let bound = |i: usize| -> Option<(String, String)> {
        let role = atom.args.get(i)?;
        let rg = grounding.role(&subtask.id, role)?;
        Some((rg.binding.entity.clone(), rg.binding.label()))
    };
    match atom.predicate {
        Predicate::Containment => {
            let (object, _) = bound(0)?;
            let (_, region) = bound(1)?;
            Some(Literal::pos(Fact::In { object, region }))
        }
        Predicate::RelativePlacement => {
            let (object, _) = bound(0)?;
            let (_, region) = bound(1)?;
            match atom.relation? {
                SpatialRelation::On => Some(Literal::pos(Fact::On { object, region })),
                SpatialRelation::In => Some(Literal::pos(Fact::In { object, region })),
                _ => None,
            }
        }
        Predicate::JointState => {
            let role = atom.args.first()?;
            let rg = grounding.role(&subtask.id, role)?;
            let joint = format!("{}/{}", rg.binding.entity, rg.joint.as_ref()?);
            Some(Literal::pos(match atom.joint.as_ref()?.state {
                JointState::Open => Fact::JointOpen { joint },
                JointState::Closed => Fact::JointClosed { joint },
            }))
        }
        Predicate::Release => {
            let (object, _) = bound(0)?;
            Some(Literal::neg(Fact::Holding { object }))
        }
        Predicate::GripperClearance => (atom.args.first().map(String::as_str)
            == Some(GRIPPER_ROLE))
        .then(|| Literal::pos(Fact::GripperClear)),
        Predicate::Orientation => None,
    }
}

/// The subtask's required literals: its `before` conditions.
pub fn required_literals(
    knowledge: &crate::knowledge::Knowledge,
    subtask: &Subtask,
    grounding: &Grounding,
) -> Vec<Literal> {
    let mut v: Vec<Literal> = knowledge
        .conditions_of(&subtask.id, Some(Phase::Before))
        .filter_map(|c| literal_of(&c.holds, subtask, grounding))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// The subtask's goal literals: its goal relations and its `after` conditions.
pub fn goal_literals(
    knowledge: &crate::knowledge::Knowledge,
    subtask: &Subtask,
    grounding: &Grounding,
) -> Vec<Literal> {
    let mut v: Vec<Literal> = knowledge
        .goal_atoms(subtask)
        .filter_map(|a| literal_of(a, subtask, grounding))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Whether two literals contradict (the same fact with opposite truth, or a joint open vs closed).
pub fn conflicts(a: &Literal, b: &Literal) -> bool {
    if a.fact == b.fact {
        return a.holds != b.holds;
    }
    match (&a.fact, &b.fact) {
        (Fact::JointOpen { joint: x }, Fact::JointClosed { joint: y })
        | (Fact::JointClosed { joint: x }, Fact::JointOpen { joint: y }) => {
            x == y && a.holds && b.holds
        }
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn effects_replace_joint_states_and_placements() {
        let mut s = State::default();
        let j = "cabinet/drawer_joint".to_string();
        s.apply(&[
            Literal::pos(Fact::JointClosed { joint: j.clone() }),
            Literal::pos(Fact::On {
                object: "cup".into(),
                region: "table/top".into(),
            }),
        ]);
        s.apply(&[Literal::pos(Fact::JointOpen { joint: j.clone() })]);
        assert!(!s.facts.contains(&Fact::JointClosed { joint: j.clone() }));
        s.apply(&[Literal::pos(Fact::Holding {
            object: "cup".into(),
        })]);
        assert!(s.holding_any());
        assert!(!s.facts.iter().any(|f| matches!(f, Fact::On { .. })));
        s.apply(&[
            Literal::neg(Fact::Holding {
                object: "cup".into(),
            }),
            Literal::pos(Fact::In {
                object: "cup".into(),
                region: "cabinet/interior".into(),
            }),
        ]);
        assert!(!s.holding_any());
        assert_eq!(s.facts.len(), 2, "{:?}", s.facts);
    }

    #[test]
    fn open_and_closed_conflict_only_on_the_same_joint() {
        let open = |j: &str| Literal::pos(Fact::JointOpen { joint: j.into() });
        let closed = |j: &str| Literal::pos(Fact::JointClosed { joint: j.into() });
        assert!(conflicts(&open("a/j"), &closed("a/j")));
        assert!(!conflicts(&open("a/j"), &closed("b/j")));
        assert!(conflicts(
            &Literal::pos(Fact::GripperClear),
            &Literal::neg(Fact::GripperClear)
        ));
        assert!(!conflicts(&open("a/j"), &open("a/j")));
        assert_eq!(
            Literal::neg(Fact::Holding {
                object: "banana".into()
            })
            .to_string(),
            "not holding(banana)"
        );
    }
}
