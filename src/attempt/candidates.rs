//! The attempt loop (Algorithm 1 up to planning): resolve (line 1), enumerate the admissible pairs
//! (line 2), then run attempt `i < B` on pair `i mod P` (round-robin) and count its rejection.
//!
//! Seeds: attempt `i` uses `splitmix64(seed ^ splitmix64(i))`; its layout seed and its sampling stream are
//! derived from that, so one attempt can be replayed alone and adding attempts never changes earlier ones.

use std::collections::BTreeMap;

use super::context::Context;
use super::enumerate::enumerate;
use super::object::object_models;
use super::outcome::run_attempt;
use super::run::{CandidateConfig, CandidateRun, Outcome};
use super::tunables::CLIP_RATE_HZ;
use crate::knowledge::Knowledge;
use crate::motion::MotionClip;
use crate::operators::{final_goals, initial_state, Literal};
use crate::resolve::{
    ground, placement_conditions, select, ResolveError, ResolveErrors, SelectOptions,
};
use crate::sampling::{GripperModel, SamplingStats};
use crate::scene::SceneIndex;

/// Mixed into an attempt's seed to give its layout seed (`LAYOUT` in ASCII).
const LAYOUT_SEED_SALT: u64 = 0x4C41_594F_5554;

/// SplitMix64: the seed mixer.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of attempt `i` of a run seeded `seed`.
pub fn attempt_seed(seed: u64, i: usize) -> u64 {
    splitmix64(seed ^ splitmix64(i as u64))
}

/// Resolves and enumerates (Algorithm 1, lines 1-2), then runs `config.budget` attempts (lines 3-8 up to
/// planning). The motion clips are loaded from the scene file's folder (the task folder); when they cannot
/// be loaded, transports use straight waypoints (each says why).
///
/// Errors: every grounding and selection error at once; no admissible combination.
pub fn generate_candidates(
    knowledge: &Knowledge,
    index: &SceneIndex,
    config: &CandidateConfig,
) -> Result<CandidateRun, ResolveErrors> {
    let dir = index
        .file
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default();
    let clips = crate::motion::load_task_motions(&dir, knowledge, CLIP_RATE_HZ)
        .map(|(_, c)| c)
        .unwrap_or_default();
    generate_candidates_with_clips(knowledge, index, &clips, config)
}

/// [`generate_candidates`] with the task's motion clips given (from [`crate::motion::load_task_motions`]);
/// with none, transports use straight waypoints.
///
/// Errors: every grounding and selection error at once; no admissible combination.
pub fn generate_candidates_with_clips(
    knowledge: &Knowledge,
    index: &SceneIndex,
    clips: &[MotionClip],
    config: &CandidateConfig,
) -> Result<CandidateRun, ResolveErrors> {
    let grounding = ground(knowledge, index).map_err(ResolveErrors)?;
    let options = SelectOptions {
        guidance: config.guidance,
        reference_only: config.reference_only,
    };
    let mut errors = Vec::new();
    let points = select(knowledge, index, &grounding, options).unwrap_or_else(|e| {
        errors.extend(e);
        Vec::new()
    });
    let placements = placement_conditions(knowledge, index, &grounding).unwrap_or_else(|e| {
        errors.extend(e);
        Vec::new()
    });
    if !errors.is_empty() {
        return Err(ResolveErrors(errors));
    }
    let topological = knowledge.admissible_orders(64);
    let orders: Vec<Vec<String>> = if config.reference_only {
        vec![knowledge.observed_order().to_vec()]
    } else {
        topological.clone()
    };
    let goals = final_goals(knowledge, &grounding);
    let initial = initial_state(index, index.nominal_layout(), &grounding);
    let enumeration = enumerate(
        knowledge,
        index,
        &grounding,
        &placements,
        &points,
        &orders,
        &initial,
        &goals,
    );
    let combinations = enumeration.combinations;
    let screened_out = enumeration.screened_out;
    if combinations.is_empty() {
        return Err(ResolveErrors(vec![ResolveError::NoAdmissibleCombination {
            reasons: screened_out
                .iter()
                .map(|s| format!("{}: {}", s.label, s.reason))
                .collect::<Vec<_>>()
                .join("; "),
        }]));
    }

    let gripper = GripperModel::panda();
    let ctx = Context {
        knowledge,
        index,
        grounding: &grounding,
        points: &points,
        placements: &placements,
        clips,
        models: object_models(knowledge, index, &grounding, gripper),
        gripper,
    };
    let mut attempts = Vec::new();
    let mut rejections: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    let mut grasp_sampling = SamplingStats::default();
    for i in 0..config.budget {
        let Some(combo) = combinations.get(i % combinations.len()) else {
            break;
        };
        let seed = attempt_seed(config.seed, i);
        let layout_seed = splitmix64(seed ^ LAYOUT_SEED_SALT);
        let attempt = run_attempt(
            &ctx,
            i,
            combo,
            seed,
            layout_seed,
            &goals,
            &mut grasp_sampling,
        );
        if let Outcome::Rejected(r) = &attempt.outcome {
            *rejections
                .entry(r.stage().name().to_string())
                .or_default()
                .entry(r.code().to_string())
                .or_default() += 1;
        }
        attempts.push(attempt);
    }
    Ok(CandidateRun {
        task: knowledge.task.clone(),
        scene: index.file.clone(),
        config: *config,
        grounding: grounding.clone(),
        choice_points: points.clone(),
        placements: placements.clone(),
        topological_orders: topological,
        admissible_orders: enumeration.admissible_orders,
        final_goals: goals.iter().map(Literal::to_string).collect(),
        combinations,
        screened_out,
        attempts,
        rejections,
        grasp_sampling,
    })
}
