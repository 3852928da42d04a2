//! The admissible (alternative combination x order) pairs of a task (Algorithm 1, line 2): every
//! combination of the choice points' alternatives (a drawn point is one slot) paired with every order,
//! screened by symbolic propagation from the nominal layout; and the labels of a combination.

use std::collections::BTreeMap;

use super::rejection::ScreenFailure;
use super::run::{Combination, ScreenedOut};
use crate::knowledge::Knowledge;
use crate::operators::{operators_for, screen_order, Literal, Operator, OperatorError, State};
use crate::resolve::{ChoicePoint, Grounding, PlacementCondition};
use crate::scene::SceneIndex;

/// The pairs that survive screening, those screened out, and the orders admissible for at least one
/// combination (in order of first appearance).
pub(super) struct Enumeration {
    pub combinations: Vec<Combination>,
    pub screened_out: Vec<ScreenedOut>,
    pub admissible_orders: Vec<Vec<String>>,
}

/// Every combination of alternative indices, in choice-point order; a drawn point is `None`.
fn alternative_choices(points: &[ChoicePoint]) -> Vec<Vec<Option<usize>>> {
    let mut combos: Vec<Vec<Option<usize>>> = vec![Vec::new()];
    for p in points {
        let mut next = Vec::new();
        for c in &combos {
            if p.drawn {
                let mut c = c.clone();
                c.push(None);
                next.push(c);
            } else {
                for k in 0..p.alternatives.len() {
                    let mut c = c.clone();
                    c.push(Some(k));
                    next.push(c);
                }
            }
        }
        combos = next;
    }
    combos
}

/// Pairs every combination with every order and screens each pair from `initial` towards `goals`.
#[allow(clippy::too_many_arguments)]
pub(super) fn enumerate(
    knowledge: &Knowledge,
    index: &SceneIndex,
    grounding: &Grounding,
    placements: &[PlacementCondition],
    points: &[ChoicePoint],
    orders: &[Vec<String>],
    initial: &State,
    goals: &[Literal],
) -> Enumeration {
    let mut combinations = Vec::new();
    let mut screened_out = Vec::new();
    let mut admissible_orders: Vec<Vec<String>> = Vec::new();
    for choice in &alternative_choices(points) {
        let label_contacts = contact_label(points, choice, None);
        let ops = match operators_of(knowledge, index, grounding, placements, points, choice) {
            Ok(o) => o,
            Err(e) => {
                screened_out.push(ScreenedOut {
                    label: label_contacts,
                    reason: ScreenFailure::Operator(e),
                });
                continue;
            }
        };
        for order in orders {
            let label = format!("{label_contacts} | order {}", order.join(" > "));
            match screen_order(initial, order, &ops, goals) {
                Ok(_) => {
                    if !admissible_orders.contains(order) {
                        admissible_orders.push(order.clone());
                    }
                    combinations.push(Combination {
                        index: combinations.len(),
                        choices: choice.clone(),
                        order: order.clone(),
                        label,
                    });
                }
                Err(e) => screened_out.push(ScreenedOut {
                    label,
                    reason: ScreenFailure::Order(e),
                }),
            }
        }
    }
    Enumeration {
        combinations,
        screened_out,
        admissible_orders,
    }
}

/// `insert_banana: body/grasp_transport/body, close_drawer: front_panel/surface_push`; a drawn point shows
/// `drawn` (or the drawn alternative when given).
pub(super) fn contact_label(
    points: &[ChoicePoint],
    choice: &[Option<usize>],
    drawn: Option<&BTreeMap<usize, usize>>,
) -> String {
    points
        .iter()
        .zip(choice)
        .enumerate()
        .map(|(k, (p, c))| {
            let alt = c
                .or_else(|| drawn.and_then(|d| d.get(&k).copied()))
                .and_then(|i| p.alternatives.get(i));
            match alt {
                Some(a) => format!("{}: {}", p.subtask, a.label()),
                None => format!("{}: drawn", p.subtask),
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The operators of every choice point's chosen alternative, by subtask.
pub(super) fn operators_of(
    knowledge: &Knowledge,
    index: &SceneIndex,
    grounding: &Grounding,
    placements: &[PlacementCondition],
    points: &[ChoicePoint],
    choice: &[Option<usize>],
) -> Result<BTreeMap<String, Vec<Operator>>, OperatorError> {
    let mut ops = BTreeMap::new();
    for (p, c) in points.iter().zip(choice) {
        let Some(subtask) = knowledge.subtask(&p.subtask) else {
            continue;
        };
        // A drawn point is screened with its first alternative (all share mode and operators).
        let Some(alt) = p.alternatives.get(c.unwrap_or(0)) else {
            continue;
        };
        let o = operators_for(knowledge, index, grounding, placements, subtask, alt)?;
        ops.insert(p.subtask.clone(), o);
    }
    Ok(ops)
}
