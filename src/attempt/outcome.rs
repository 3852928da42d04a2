//! One attempt (Algorithm 1, lines 4-8 up to planning): x0 sampled from the attempt's layout seed, the
//! drawn choice points' alternatives drawn, the order screened symbolically at x0, then each subtask's step
//! sampled in order (transports and articulations) into a [`PlanRequest`], or the first rejection.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::articulate::articulate;
use super::context::{Context, Riding};
use super::enumerate::{contact_label, operators_of};
use super::rejection::{Rejection, RejectionReason};
use super::run::{Attempt, Candidate, Combination, DrawnChoice, Outcome};
use super::transport::{transport, LaterStep};
use crate::knowledge::{ActionType, Phase};
use crate::operators::{initial_state, screen_order, Literal, State};
use crate::plan::request::PlanRequest;
use crate::resolve::{Alternative, ChoicePoint};
use crate::sampling::SamplingStats;
use crate::scene::Layout;

/// Attempt `index_in_run` of the run on `combo`, with its seeds; the grasp sampler's counts are added to
/// `grasp_sampling`.
pub(super) fn run_attempt(
    ctx: &Context<'_>,
    index_in_run: usize,
    combo: &Combination,
    seed: u64,
    layout_seed: u64,
    goals: &[Literal],
    grasp_sampling: &mut SamplingStats,
) -> Attempt {
    let mut notes = Vec::new();
    let mut drawn = Vec::new();
    let outcome = attempt_outcome(
        ctx,
        index_in_run,
        combo,
        seed,
        layout_seed,
        goals,
        grasp_sampling,
        (&mut notes, &mut drawn),
    );
    Attempt {
        index: index_in_run,
        combination: combo.index,
        seed,
        layout_seed,
        notes,
        drawn,
        outcome,
    }
}

/// A rejection before the steps (layout, symbolic).
fn rejected(reason: RejectionReason) -> Outcome {
    Outcome::Rejected(Rejection::new(None, reason))
}

#[allow(clippy::too_many_arguments)]
fn attempt_outcome(
    ctx: &Context<'_>,
    index_in_run: usize,
    combo: &Combination,
    seed: u64,
    layout_seed: u64,
    goals: &[Literal],
    grasp_sampling: &mut SamplingStats,
    (notes, drawn_out): (&mut Vec<String>, &mut Vec<DrawnChoice>),
) -> Outcome {
    let index = ctx.index;
    let x0 = match index.sample_layout(layout_seed) {
        Ok(l) => l,
        Err(e) => return rejected(RejectionReason::NoLayout(e)),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Draw the drawn choice points' alternatives.
    let mut drawn: BTreeMap<usize, usize> = BTreeMap::new();
    let mut drawn_rule: BTreeMap<usize, usize> = BTreeMap::new();
    for (k, (p, c)) in ctx.points.iter().zip(&combo.choices).enumerate() {
        if c.is_none() && !p.alternatives.is_empty() {
            let a = rng.random_range(0..p.alternatives.len());
            drawn.insert(k, a);
            if let Some(alt) = p.alternatives.get(a) {
                let r = rng.random_range(0..alt.approaches.len().max(1));
                drawn_rule.insert(k, r);
                drawn_out.push(DrawnChoice {
                    subtask: p.subtask.clone(),
                    alternative: alt.label(),
                    strategy: alt.strategy.map(|h| h.name().to_string()),
                    approach: alt
                        .approaches
                        .get(r)
                        .map(|x| x.rule.name().to_string())
                        .unwrap_or_default(),
                });
            }
        }
    }
    let chosen: Vec<Option<usize>> = combo
        .choices
        .iter()
        .enumerate()
        .map(|(k, c)| c.or_else(|| drawn.get(&k).copied()))
        .collect();
    // Symbolic conditions at x0 (line 5).
    let ops = match operators_of(
        ctx.knowledge,
        index,
        ctx.grounding,
        ctx.placements,
        ctx.points,
        &chosen,
    ) {
        Ok(o) => o,
        Err(e) => return rejected(RejectionReason::Operator(e)),
    };
    let initial: State = initial_state(index, &x0, ctx.grounding);
    if let Err(e) = screen_order(&initial, &combo.order, &ops, goals) {
        return rejected(RejectionReason::Precondition(e));
    }
    continuous_notes(ctx, &x0, notes);

    // The steps of the order, resolved to their choice point and chosen alternative.
    let resolved: Vec<(usize, &ChoicePoint, &Alternative)> = combo
        .order
        .iter()
        .filter_map(|id| {
            let k = ctx.points.iter().position(|p| &p.subtask == id)?;
            let (Some(point), Some(Some(alt_index))) = (ctx.points.get(k), chosen.get(k)) else {
                return None;
            };
            Some((k, point, point.alternatives.get(*alt_index)?))
        })
        .collect();
    let mut current = x0.clone();
    let mut riding: BTreeMap<String, Riding> = BTreeMap::new();
    // Placements kept for later transports by the lookahead of earlier ones (`place::place_on`).
    let mut reserved = BTreeMap::new();
    let mut steps = Vec::new();
    let mut summaries = Vec::new();
    let mut labels = BTreeMap::new();
    labels.insert("order".to_string(), combo.order.join(","));
    for (i, &(k, point, alt)) in resolved.iter().enumerate() {
        let id = &point.subtask;
        labels.insert(format!("contact.{id}"), alt.label());
        let result = match point.action {
            ActionType::Transport => {
                let later: Vec<LaterStep<'_>> = resolved
                    .iter()
                    .skip(i + 1)
                    .filter(|(_, p, _)| p.action == ActionType::Transport)
                    .map(|&(j, p, a)| LaterStep {
                        point: p,
                        alt: a,
                        drawn_rule: drawn_rule.get(&j).copied(),
                    })
                    .collect();
                transport(
                    ctx,
                    point,
                    alt,
                    drawn_rule.get(&k).copied(),
                    &later,
                    &mut current,
                    &mut riding,
                    &mut reserved,
                    &mut rng,
                    grasp_sampling,
                )
            }
            ActionType::Open | ActionType::Close => {
                articulate(ctx, point, alt, &mut current, &riding, &mut rng)
            }
        };
        match result {
            Ok((step, summary)) => {
                labels.insert(format!("approach.{id}"), summary.approach.clone());
                if let Some(d) = &summary.destination {
                    labels.insert(format!("destination.{id}"), d.clone());
                }
                steps.push(step);
                summaries.push(summary);
            }
            Err(r) => return Outcome::Rejected(r),
        }
    }
    for (key, rg) in &ctx.grounding.roles {
        labels.insert(format!("binding.{key}"), rg.binding.label());
    }
    labels.insert(
        "execution_mode".to_string(),
        contact_label(ctx.points, &combo.choices, Some(&drawn))
            + " | order "
            + &combo.order.join(" > "),
    );
    let start_q = index.home();
    Outcome::Candidate(Box::new(Candidate {
        request: PlanRequest {
            task: ctx.knowledge.task.clone(),
            candidate: index_in_run,
            scene: index.file.clone(),
            layout: x0.to_json(),
            start_q,
            steps,
            labels,
        },
        steps: summaries,
    }))
}

/// Notes continuous joint bounds of `before` conditions that x0 does not meet (checked in simulation).
fn continuous_notes(ctx: &Context<'_>, x0: &Layout, notes: &mut Vec<String>) {
    for c in &ctx.knowledge.conditions {
        let Some(j) = &c.holds.joint else { continue };
        if c.phase != Phase::Before {
            continue;
        }
        let Some(role) = c.holds.args.first() else {
            continue;
        };
        let Some(rg) = ctx.grounding.role(&c.subtask, role) else {
            continue;
        };
        let Some(joint) = &rg.joint else { continue };
        let Some(q) = x0.joint(&rg.binding.entity, joint) else {
            continue;
        };
        // Only conditions on the first subtask touching the joint see x0 directly.
        let first = ctx.knowledge.observed_order().first() == Some(&c.subtask);
        if !first {
            continue;
        }
        let below = j
            .min
            .filter(|m| q < *m)
            .map(|m| format!("below its min {m}"));
        let above = j
            .max
            .filter(|m| q > *m)
            .map(|m| format!("above its max {m}"));
        if let Some(what) = below.or(above) {
            notes.push(format!(
                "{}: condition {} has {}/{joint} = {q:.3} at x0, {what} (continuous; checked in simulation)",
                c.subtask, c.id, rg.binding.entity
            ));
        }
    }
}
