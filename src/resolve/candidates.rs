//! Algorithm 1 without planning: resolve (line 1), enumerate the admissible (alternative combination x
//! order) pairs (line 2), then for each attempt `i < B` take the next pair round-robin, sample x0 (line 4),
//! screen it symbolically (line 5), sample contacts, grasps and placements under the grounded constraints
//! (lines 6-7) and construct the operators' waypoints into a [`PlanRequest`] (line 8, before planning).
//! Every rejection is kept with its stage and reason and counted.
//!
//! Seeds: attempt `i` uses `splitmix64(seed ^ splitmix64(i))`; its layout seed and its sampling stream are
//! derived from that, so one attempt can be replayed alone and adding attempts never changes earlier ones.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector2, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::geometry::TriMesh;
use crate::knowledge::{ActionType, InteractionMode, Knowledge};
use crate::motion::MotionClip;
use crate::operators::waypoints::{
    articulation_path, contact_alternatives, contact_frame, transport_waypoints, WaypointSource,
};
use crate::operators::{
    final_goals, initial_state, operators_for, screen_order, Literal, Operator, State,
};
use crate::plan::request::{
    ArticulateStep, ArticulationMode, GraspOption, PlanRequest, Step, TransportStep,
};
use crate::sampling::{
    AntipodalParams, AntipodalSampler, ApproachCone, ApproachRule, ContactConstraint,
    ContactRegion, Footprint, Grasp, GraspFilter, GripperModel, MeshObstacle, Obb, Obstacle,
    OrientationRule, PlacementRegion, PlacementSampler, SamplingStats, YawRule,
};
use crate::scene::{JointKind, Layout, RegionKind, SceneIndex, Shape};

use super::ground::{ground, Grounding};
use super::select::{
    placement_conditions, select, Alternative, ChoicePoint, PlacementCondition, SelectOptions,
};
use super::world::{top_down_reach_m, WorldGeometry};
use super::{ResolveError, ResolveErrors};

/// Options of a candidate run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CandidateConfig {
    /// The attempt budget B.
    pub budget: usize,
    /// The run seed.
    pub seed: u64,
    /// Task guidance of approach rules (off: the paper's grasp ablation).
    pub guidance: bool,
    /// Keep only the demonstrated contacts and the observed order (the reference-only baseline).
    pub reference_only: bool,
}

impl Default for CandidateConfig {
    fn default() -> Self {
        CandidateConfig {
            budget: 20,
            seed: 0,
            guidance: true,
            reference_only: false,
        }
    }
}

/// One admissible (alternative combination x order) pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Combination {
    pub index: usize,
    /// The chosen alternative index per choice point (in choice-point order); `None` for a drawn point.
    pub choices: Vec<Option<usize>>,
    pub order: Vec<String>,
    /// The execution mode label: contact strategies and order.
    pub label: String,
}

/// A pair screened out before any sampling.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenedOut {
    pub label: String,
    pub reason: String,
}

/// Where in an attempt a rejection happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Sampling x0 failed.
    Layout,
    /// The symbolic conditions fail at x0 (Algorithm 1, line 5).
    Symbolic,
    /// No grasp passes the strategy's region, the approach cone and clearance.
    Grasp,
    /// No placement (or none the grasp can release at).
    Placement,
    /// No collision-free contact for an articulation.
    Contact,
    /// Waypoints could not be constructed.
    Waypoints,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Layout => "layout",
            Stage::Symbolic => "symbolic",
            Stage::Grasp => "grasp",
            Stage::Placement => "placement",
            Stage::Contact => "contact",
            Stage::Waypoints => "waypoints",
        }
    }
}

/// Why an attempt gave no candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejection {
    pub stage: Stage,
    pub subtask: Option<String>,
    /// A short reason code (counted): `no_grasp`, `no_release_pose`, `precondition`, ...
    pub code: String,
    /// What exactly failed.
    pub detail: String,
}

/// The grasp chosen for a transport.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspChoice {
    pub grasp: Grasp,
    pub world_from_gripper: Isometry3<f64>,
    /// The cone the grasp was sampled in and the angle of its approach to the cone axis (radians).
    pub cone: ApproachCone,
    pub approach_angle_rad: f64,
    /// Grasps that passed every filter in this attempt.
    pub admissible: usize,
}

/// What one step of a candidate chose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepSummary {
    pub subtask: String,
    pub alternative: String,
    pub strategy: Option<String>,
    /// The approach rule name used.
    pub approach: String,
    pub grasp: Option<GraspChoice>,
    /// The destination entity and the placement (transport).
    pub destination: Option<String>,
    pub world_from_object_goal: Option<Isometry3<f64>>,
    /// The contact position in the part frame (articulation).
    pub contact_in_part: Option<Point3<f64>>,
    pub joint: Option<(f64, f64)>,
    pub waypoints: usize,
    pub waypoint_source: Option<WaypointSource>,
}

/// A candidate: the planning request and what it chose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    pub request: PlanRequest,
    pub steps: Vec<StepSummary>,
}

/// The outcome of one attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    Candidate(Box<Candidate>),
    Rejected(Rejection),
}

/// One attempt of the loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attempt {
    pub index: usize,
    pub combination: usize,
    pub seed: u64,
    pub layout_seed: u64,
    /// Continuous conditions noted at x0 (checked later in simulation), e.g. a joint below its bound.
    pub notes: Vec<String>,
    /// What was drawn for the drawn choice points (guidance off), recorded even when rejected.
    pub drawn: Vec<DrawnChoice>,
    pub outcome: Outcome,
}

/// A strategy and approach rule drawn uniformly for one choice point (guidance off).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawnChoice {
    pub subtask: String,
    pub alternative: String,
    pub strategy: Option<String>,
    /// The approach rule's name.
    pub approach: String,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateRun {
    pub task: String,
    pub scene: PathBuf,
    pub config: CandidateConfig,
    pub grounding: Grounding,
    pub choice_points: Vec<ChoicePoint>,
    pub placements: Vec<PlacementCondition>,
    /// Topological orders of S (from the knowledge).
    pub topological_orders: Vec<Vec<String>>,
    /// Orders that survive symbolic propagation for at least one combination.
    pub admissible_orders: Vec<Vec<String>>,
    pub final_goals: Vec<String>,
    pub combinations: Vec<Combination>,
    pub screened_out: Vec<ScreenedOut>,
    pub attempts: Vec<Attempt>,
    /// Rejections counted by stage, then reason code.
    pub rejections: BTreeMap<String, BTreeMap<String, u64>>,
    /// Grasp-sampler counts over the run.
    pub grasp_sampling: SamplingStats,
}

impl CandidateRun {
    /// The candidates (attempts that gave a request).
    pub fn candidates(&self) -> impl Iterator<Item = (&Attempt, &Candidate)> {
        self.attempts.iter().filter_map(|a| match &a.outcome {
            Outcome::Candidate(c) => Some((a, c.as_ref())),
            Outcome::Rejected(_) => None,
        })
    }
}

/// Surface samples drawn per approach cone per attempt.
pub const GRASP_SURFACE_SAMPLES: usize = 250;
/// Placement draws per attempt (each up to [`PLACEMENT_TRIES`] sampler attempts).
pub const PLACEMENT_DRAWS: usize = 12;
pub const PLACEMENT_TRIES: usize = 40;
/// Lift and withdrawal distances of transports and articulations (m).
pub const LIFT_M: f64 = 0.08;
pub const WITHDRAW_M: f64 = 0.10;
/// The longest withdrawal a transport asks for (m).
pub const MAX_WITHDRAW_M: f64 = 0.30;
pub const ARTICULATION_APPROACH_M: f64 = 0.08;
/// Path resolution of articulations: metres for prismatic joints, radians for revolute ones.
pub const PRISMATIC_STEP_M: f64 = 0.02;
pub const REVOLUTE_STEP_RAD: f64 = 0.1;
/// Gripper clearance against other entities during grasp filtering (m).
pub const GRASP_CLEARANCE_M: f64 = 0.003;
/// Motion clips are sampled at this rate (Hz).
pub const CLIP_RATE_HZ: f64 = 10.0;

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

/// The object's grasp geometry: its mesh in the object frame and a sampler over it.
struct ObjectModel {
    sampler: AntipodalSampler,
    mesh: TriMesh,
    /// The boxes of the object's collision pieces (object frame), for exact-ish placement overlap tests.
    boxes: Vec<crate::geometry::Aabb>,
}

impl ObjectModel {
    /// Whether the object at `world_from_object` meets any obstacle.
    fn overlaps(
        &self,
        world_from_object: &Isometry3<f64>,
        obstacles: &[crate::sampling::Obstacle],
    ) -> bool {
        self.boxes.iter().any(|b| {
            let body = Obb::from_aabb(b).transformed(world_from_object);
            obstacles.iter().any(|o| o.overlaps(&body))
        })
    }
}

fn piece_boxes(index: &SceneIndex, entity: &str, mesh: &TriMesh) -> Vec<crate::geometry::Aabb> {
    let boxes: Vec<crate::geometry::Aabb> = index
        .entity(entity)
        .and_then(|e| e.asset.links.get(&e.asset.root_link))
        .map(|l| l.collisions.iter().filter_map(|c| c.mesh.aabb()).collect())
        .unwrap_or_default();
    if boxes.is_empty() {
        mesh.aabb().into_iter().collect()
    } else {
        boxes
    }
}

fn object_mesh(index: &SceneIndex, entity: &str) -> Option<TriMesh> {
    let e = index.entity(entity)?;
    let link = e.asset.links.get(&e.asset.root_link)?;
    if let Some(m) = link
        .visual_meshes
        .iter()
        .find_map(|p| TriMesh::load_obj(p).ok())
        .filter(|m| !m.triangles.is_empty())
    {
        return Some(m);
    }
    let mut out = TriMesh {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    for c in &link.collisions {
        let base = out.vertices.len() as u32;
        out.vertices.extend(c.mesh.vertices.iter().copied());
        out.triangles
            .extend(c.mesh.triangles.iter().map(|t| t.map(|k| k + base)));
    }
    (!out.triangles.is_empty()).then_some(out)
}

/// The contact constraint of a grasp strategy on a part's region (object frame = the root link frame).
fn contact_constraint(index: &SceneIndex, entity: &str, part: &str) -> ContactConstraint {
    let Ok(pref) = index.part(entity, part) else {
        return ContactConstraint::any();
    };
    let Some(region) = pref.region() else {
        return ContactConstraint::any();
    };
    let c = region.link_from_region.translation.vector;
    let has_rim = index.part(entity, "rim").is_ok();
    match region.shape {
        Shape::Annulus {
            inner_radius,
            outer_radius,
        } => {
            let wall = outer_radius - inner_radius;
            ContactConstraint {
                region: ContactRegion::AllOf {
                    regions: vec![
                        ContactRegion::HeightBand {
                            z_min_m: c.z - 0.015,
                            z_max_m: c.z + 0.001,
                        },
                        ContactRegion::RadialBand {
                            center_x_m: c.x,
                            center_y_m: c.y,
                            r_min_m: inner_radius - 0.003,
                            r_max_m: outer_radius + 0.003,
                        },
                    ],
                },
                width_range_m: Some((0.0, 2.0 * wall + 0.004)),
            }
        }
        Shape::CylinderSide { radius, height } => {
            let band = if has_rim { 0.015 } else { 0.0 };
            ContactConstraint::within(ContactRegion::AllOf {
                regions: vec![
                    ContactRegion::HeightBand {
                        z_min_m: c.z - 0.001,
                        z_max_m: c.z + height - band,
                    },
                    ContactRegion::RadialBand {
                        center_x_m: c.x,
                        center_y_m: c.y,
                        r_min_m: radius - 0.004,
                        r_max_m: f64::INFINITY,
                    },
                ],
            })
        }
        Shape::Box { size } => ContactConstraint::within(ContactRegion::Box {
            obb: Obb::new(&region.link_from_region, size * 0.5).inflated(0.005),
        }),
        Shape::Sphere { .. } | Shape::Cylinder { .. } => {
            ContactConstraint::within(ContactRegion::Aabb {
                aabb: {
                    let mut b = region.link_aabb();
                    b.min -= Vector3::repeat(0.005);
                    b.max += Vector3::repeat(0.005);
                    b
                },
            })
        }
        Shape::Rectangle { .. } | Shape::Disc { .. } => ContactConstraint::any(),
    }
}

/// The joint target of an articulation: closed -> the lower limit; open -> the largest `min` any atom of
/// the knowledge asks of the joint plus 2 cm (or 0.1 rad), at least 3/4 of the range, within the limits.
fn joint_goal(
    knowledge: &Knowledge,
    grounding: &Grounding,
    entity: &str,
    joint: &str,
    kind: JointKind,
    limits: (f64, f64),
    opening: bool,
) -> f64 {
    let (lower, upper) = limits;
    if !opening {
        return lower;
    }
    let mut min_req = lower;
    for s in &knowledge.subtasks {
        let atoms = s
            .goal
            .iter()
            .chain(&s.initial)
            .chain(knowledge.conditions_of(&s.id, None).map(|c| &c.holds));
        for a in atoms {
            let Some(j) = &a.joint else { continue };
            let Some(role) = a.args.first() else { continue };
            let Some(rg) = grounding.role(&s.id, role) else {
                continue;
            };
            if rg.binding.entity == entity && rg.joint.as_deref() == Some(joint) {
                if let Some(m) = j.min {
                    min_req = min_req.max(m);
                }
            }
        }
    }
    let extra = if kind == JointKind::Revolute {
        0.1
    } else {
        0.02
    };
    (min_req + extra)
        .max(lower + 0.75 * (upper - lower))
        .min(upper)
}

/// The hand at `world_from_tcp` with the fingers `width_m` apart, as a [`Grasp`] in the world frame for
/// [`GraspFilter`]'s clearance checks (no contacts of its own).
fn hand_at(world_from_tcp: &Isometry3<f64>, width_m: f64) -> Grasp {
    Grasp {
        object_from_gripper: *world_from_tcp,
        contacts: [Point3::origin(), Point3::origin()],
        normals: [Vector3::z_axis(), Vector3::z_axis()],
        width_m,
        approach: Vector3::z_axis(),
        axis: Vector3::y_axis(),
        quality: 1.0,
    }
}

/// Clearance (m) a pushing hand keeps from the pushed entity's other contact parts.
pub const PUSH_PART_CLEARANCE_M: f64 = 0.003;

/// `Some(reason)` when the hand at `world_from_tcp` (and its pre-contact retreat) comes within
/// [`PUSH_PART_CLEARANCE_M`] of a contact-patch part of `entity` other than `pushed` that moves with the
/// same link (the label check would then see the push touch, say, the handle).
fn push_hits_other_part(
    index: &SceneIndex,
    layout: &Layout,
    gripper: GripperModel,
    entity: &str,
    pushed: &str,
    world_from_tcp: &Isometry3<f64>,
) -> Option<String> {
    let link = index.part(entity, pushed).ok()?.part.link.clone();
    let parts = index.parts(entity).ok()?;
    let hand = hand_at(world_from_tcp, 0.0);
    for p in parts {
        let kind = p.region().map(|r| r.kind);
        if p.part.name == pushed || p.part.link != link || kind != Some(RegionKind::ContactPatch) {
            continue;
        }
        let Ok(meshes) = index.part_collision_meshes(layout, entity, &p.part.name) else {
            continue;
        };
        let obstacles: Vec<Obstacle> = meshes
            .iter()
            .map(|m| Obstacle::Mesh(Arc::new(MeshObstacle::new(m, Isometry3::identity(), true))))
            .collect();
        let filter = GraspFilter {
            gripper,
            contact: ContactConstraint::any(),
            cone: None,
            obstacles: &obstacles,
            clearance_m: PUSH_PART_CLEARANCE_M,
            check_pregrasp: true,
        };
        if filter.check(&hand, &Isometry3::identity()).is_some() {
            return Some(format!(
                "the pushing hand comes within {:.1} mm of {entity}/{}",
                PUSH_PART_CLEARANCE_M * 1e3,
                p.part.name
            ));
        }
    }
    None
}

/// Where an object rides after placement: on a link of an entity (so it moves with that link's joint).
#[derive(Debug, Clone)]
struct Riding {
    entity: String,
    link: String,
    link_from_object: Isometry3<f64>,
}

struct Context<'a> {
    knowledge: &'a Knowledge,
    index: &'a SceneIndex,
    grounding: &'a Grounding,
    points: &'a [ChoicePoint],
    placements: &'a [PlacementCondition],
    clips: &'a [MotionClip],
    models: BTreeMap<String, ObjectModel>,
    gripper: GripperModel,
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

    // Enumerate alternative combinations (drawn points are one slot).
    let mut combos: Vec<Vec<Option<usize>>> = vec![Vec::new()];
    for p in &points {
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
    let mut combinations = Vec::new();
    let mut screened_out = Vec::new();
    let mut admissible_orders: Vec<Vec<String>> = Vec::new();
    for choice in &combos {
        let label_contacts = contact_label(&points, choice, None);
        let ops = match operators_of(knowledge, index, &grounding, &placements, &points, choice) {
            Ok(o) => o,
            Err(e) => {
                screened_out.push(ScreenedOut {
                    label: label_contacts,
                    reason: e,
                });
                continue;
            }
        };
        for order in &orders {
            let label = format!("{label_contacts} | order {}", order.join(" > "));
            match screen_order(&initial, order, &ops, &goals) {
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
                Err(reason) => screened_out.push(ScreenedOut { label, reason }),
            }
        }
    }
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
    let mut models = BTreeMap::new();
    for s in &knowledge.subtasks {
        if s.action.action != ActionType::Transport {
            continue;
        }
        let Some(rg) = grounding.role(&s.id, &s.action.object) else {
            continue;
        };
        let e = rg.binding.entity.clone();
        if models.contains_key(&e) {
            continue;
        }
        if let Some(mesh) = object_mesh(index, &e) {
            if let Ok(sampler) = AntipodalSampler::new(&mesh, gripper, AntipodalParams::default()) {
                let boxes = piece_boxes(index, &e, &mesh);
                models.insert(
                    e,
                    ObjectModel {
                        sampler,
                        mesh,
                        boxes,
                    },
                );
            }
        }
    }
    let ctx = Context {
        knowledge,
        index,
        grounding: &grounding,
        points: &points,
        placements: &placements,
        clips,
        models,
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
        let layout_seed = splitmix64(seed ^ 0x4C41_594F_5554);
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
                .entry(r.stage.name().to_string())
                .or_default()
                .entry(r.code.clone())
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
        admissible_orders,
        final_goals: goals.iter().map(Literal::to_string).collect(),
        combinations,
        screened_out,
        attempts,
        rejections,
        grasp_sampling,
    })
}

/// `insert_banana: body/grasp_transport/body, close_drawer: front_panel/surface_push`; a drawn point shows
/// `drawn` (or the drawn alternative when given).
fn contact_label(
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

fn operators_of(
    knowledge: &Knowledge,
    index: &SceneIndex,
    grounding: &Grounding,
    placements: &[PlacementCondition],
    points: &[ChoicePoint],
    choice: &[Option<usize>],
) -> Result<BTreeMap<String, Vec<Operator>>, String> {
    let mut ops = BTreeMap::new();
    for (p, c) in points.iter().zip(choice) {
        let Some(subtask) = knowledge.subtask(&p.subtask) else {
            continue;
        };
        // A drawn point is screened with its first alternative (all share mode and operators).
        let Some(alt) = p.alternatives.get(c.unwrap_or(0)) else {
            continue;
        };
        let o = operators_for(knowledge, index, grounding, placements, subtask, alt)
            .map_err(|e| e.to_string())?;
        ops.insert(p.subtask.clone(), o);
    }
    Ok(ops)
}

fn reject(stage: Stage, subtask: Option<&str>, code: &str, detail: String) -> Outcome {
    Outcome::Rejected(Rejection {
        stage,
        subtask: subtask.map(str::to_string),
        code: code.to_string(),
        detail,
    })
}

fn run_attempt(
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
        Err(e) => return reject(Stage::Layout, None, "no_layout", e.to_string()),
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
        Err(e) => return reject(Stage::Symbolic, None, "operator", e),
    };
    let initial: State = initial_state(index, &x0, ctx.grounding);
    if let Err(reason) = screen_order(&initial, &combo.order, &ops, goals) {
        return reject(Stage::Symbolic, None, "precondition", reason);
    }
    continuous_notes(ctx, &x0, notes);

    let mut current = x0.clone();
    let mut riding: BTreeMap<String, Riding> = BTreeMap::new();
    let mut steps = Vec::new();
    let mut summaries = Vec::new();
    let mut labels = BTreeMap::new();
    labels.insert("order".to_string(), combo.order.join(","));
    for id in &combo.order {
        let Some(k) = ctx.points.iter().position(|p| &p.subtask == id) else {
            continue;
        };
        let (Some(point), Some(Some(alt_index))) = (ctx.points.get(k), chosen.get(k)) else {
            continue;
        };
        let Some(alt) = point.alternatives.get(*alt_index) else {
            continue;
        };
        labels.insert(format!("contact.{id}"), alt.label());
        let result = match point.action {
            ActionType::Transport => transport(
                ctx,
                point,
                alt,
                drawn_rule.get(&k).copied(),
                &mut current,
                &mut riding,
                &mut rng,
                grasp_sampling,
            ),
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
            Err(o) => return o,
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
    let start_q = index
        .robot
        .as_ref()
        .and_then(|r| <[f64; 7]>::try_from(r.home.as_slice()).ok())
        .unwrap_or([0.0; 7]);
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
        if c.phase != crate::knowledge::Phase::Before {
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

fn resolve_cone(rule: &ApproachRule, world_from_target: &Isometry3<f64>) -> Option<ApproachCone> {
    rule.resolve(world_from_target).ok()
}

fn pose_after_joint(index: &SceneIndex, layout: &Layout, r: &Riding) -> Option<Isometry3<f64>> {
    index
        .world_from_link(layout, &r.entity, &r.link)
        .ok()
        .map(|w| w * r.link_from_object)
}

#[allow(clippy::too_many_arguments)]
fn transport(
    ctx: &Context<'_>,
    point: &ChoicePoint,
    alt: &Alternative,
    drawn_rule: Option<usize>,
    current: &mut Layout,
    riding: &mut BTreeMap<String, Riding>,
    rng: &mut ChaCha8Rng,
    grasp_sampling: &mut SamplingStats,
) -> Result<(Step, StepSummary), Outcome> {
    let index = ctx.index;
    let id = point.subtask.as_str();
    let object = point.entity.as_str();
    let Some(model) = ctx.models.get(object) else {
        return Err(reject(
            Stage::Grasp,
            Some(id),
            "no_mesh",
            format!("{object} has no mesh to sample grasps on"),
        ));
    };
    let Some(world_from_object) = current.world_from_entity.get(object).copied() else {
        return Err(reject(
            Stage::Grasp,
            Some(id),
            "not_present",
            format!("{object} is not present"),
        ));
    };
    let world = WorldGeometry::new(index, current);
    let object_box = world.entity_aabb(object);
    let obstacles = world.grasp_obstacles(&[object], object_box.as_ref());
    let contact = contact_constraint(index, object, &alt.part);
    // The approach rules: all of the alternative's (guided), or one drawn uniformly (guidance off).
    let rules: Vec<&ApproachRule> = if let Some(k) = drawn_rule {
        alt.approaches.get(k).map(|a| &a.rule).into_iter().collect()
    } else {
        alt.approaches.iter().map(|a| &a.rule).collect()
    };
    let mut grasps: Vec<(Grasp, ApproachCone, &'static str)> = Vec::new();
    let mut stats = SamplingStats::default();
    for rule in &rules {
        let Some(cone) = resolve_cone(rule, &world_from_object) else {
            continue;
        };
        let filter = GraspFilter {
            gripper: ctx.gripper,
            contact: contact.clone(),
            cone: Some(cone),
            obstacles: &obstacles,
            clearance_m: GRASP_CLEARANCE_M,
            check_pregrasp: true,
        };
        let (found, s) =
            model
                .sampler
                .sample_filtered(rng, GRASP_SURFACE_SAMPLES, &world_from_object, &filter);
        stats.merge(&s);
        grasps.extend(found.into_iter().map(|g| (g, cone, rule.name())));
    }
    grasp_sampling.merge(&stats);
    let approach_names: Vec<&str> = rules.iter().map(|r| r.name()).collect();
    if grasps.is_empty() {
        return Err(reject(
            Stage::Grasp,
            Some(id),
            "no_grasp",
            format!(
                "no {} grasp of {object} within the {} cone(s): {stats}",
                alt.strategy.map(|h| h.name()).unwrap_or("-"),
                approach_names.join("/")
            ),
        ));
    }
    let admissible = grasps.len();
    grasps.sort_by(|a, b| b.0.quality.total_cmp(&a.0.quality));

    // Placement (destination region from the bindings).
    let Some(pc) = ctx.placements.iter().find(|p| p.subtask == id) else {
        return Err(reject(
            Stage::Placement,
            Some(id),
            "no_destination",
            "the transport has no destination".into(),
        ));
    };
    let mut present: Vec<&str> = pc
        .references
        .iter()
        .map(|b| b.entity.as_str())
        .filter(|e| current.is_present(e))
        .collect();
    if present.is_empty() {
        return Err(reject(
            Stage::Placement,
            Some(id),
            "destination_absent",
            "no destination entity is present".into(),
        ));
    }
    // Entity-choice destinations (plates) are tried in a seeded order; the choice is not a mode.
    present.shuffle(rng);
    let mut failures = Vec::new();
    let mut found = None;
    for dest in &present {
        match place_on(
            ctx,
            pc,
            model,
            object,
            dest,
            &world_from_object,
            &world,
            &grasps,
            current,
            rng,
        ) {
            Ok(v) => {
                found = Some((*dest, v));
                break;
            }
            Err(f) => failures.push(f),
        }
    }
    let Some((dest_entity, (placement, grasp, cone, approach, alternatives))) = found else {
        let code = if failures.iter().any(|(c, _)| *c == "no_release_pose") {
            "no_release_pose"
        } else {
            failures.first().map_or("no_placement", |(c, _)| *c)
        };
        let detail = failures
            .into_iter()
            .map(|(_, d)| d)
            .collect::<Vec<_>>()
            .join("; ");
        return Err(reject(Stage::Placement, Some(id), code, detail));
    };
    let goal = placement.world_from_object;
    // Withdraw far enough to clear the destination: for a containment volume, until the fingertips are
    // `clearance_m` above its top along the retreat (opposite the approach).
    let mut withdraw_m = WITHDRAW_M;
    if let (Some(volume), Some(clearance)) = (&pc.volume_part, pc.clearance_m) {
        let top = index
            .part(dest_entity, volume)
            .ok()
            .and_then(|p| p.region().map(|r| r.shape.aabb()))
            .zip(index.world_from_part(current, dest_entity, volume).ok())
            .map(|(b, w)| b.transformed(&w).max.z);
        if let Some(top) = top {
            let tcp = goal * grasp.object_from_gripper;
            let up = -crate::plan::request::approach_axis(&tcp).z;
            let need = (top + clearance - tcp.translation.z) / up.max(0.1) + 0.01;
            withdraw_m = withdraw_m.max(need.min(MAX_WITHDRAW_M));
        }
    }

    // Waypoints: the subtask's motion reference if its reference object is the destination's entity.
    let (clip_input, source) = fitting_clip(ctx, id, object, dest_entity, current);
    let waypoints = match transport_waypoints(
        clip_input.as_ref().map(|(c, w, e)| (*c, w, e)),
        &world_from_object,
        &goal,
        LIFT_M,
    ) {
        Ok(w) => w,
        Err(e) => return Err(reject(Stage::Waypoints, Some(id), "retarget", e)),
    };
    let mut support = Vec::new();
    for e in [
        supporting_entity(index, current, object),
        Some(dest_entity.to_string()),
    ]
    .into_iter()
    .flatten()
    {
        if !support.contains(&e) {
            support.push(e);
        }
    }
    let step = TransportStep {
        subtask: id.to_string(),
        object: object.to_string(),
        object_from_gripper: grasp.object_from_gripper,
        grasp_width_m: grasp.width_m,
        world_from_object_start: world_from_object,
        world_from_object_waypoints: waypoints.clone(),
        world_from_object_goal: goal,
        lift_m: LIFT_M,
        withdraw_m,
        support,
        // The knowledge's orientation conditions hold after placement (checked in simulation), not
        // while carrying.
        upright_tolerance_rad: pc.upright_tolerance_rad,
        alternative_grasps: alternatives
            .iter()
            .map(|g| GraspOption {
                object_from_gripper: g.object_from_gripper,
                grasp_width_m: g.width_m,
            })
            .collect(),
    };
    // The object now rests at the goal; on a moving link it rides along with later joint motion.
    current.world_from_entity.insert(object.to_string(), goal);
    if let Ok(sp) = index.part(dest_entity, &pc.support_part) {
        if sp.joint().is_some() {
            if let Ok(w) = index.world_from_link(current, dest_entity, &sp.part.link) {
                riding.insert(
                    object.to_string(),
                    Riding {
                        entity: dest_entity.to_string(),
                        link: sp.part.link.clone(),
                        link_from_object: w.inverse() * goal,
                    },
                );
            }
        }
    }
    let world_from_gripper = world_from_object * grasp.object_from_gripper;
    let summary = StepSummary {
        subtask: id.to_string(),
        alternative: alt.label(),
        strategy: alt.strategy.map(|h| h.name().to_string()),
        approach: approach.to_string(),
        grasp: Some(GraspChoice {
            grasp,
            world_from_gripper,
            cone,
            approach_angle_rad: cone.angle_to(&grasp.approach_world(&world_from_object)),
            admissible,
        }),
        destination: Some(format!("{dest_entity}/{}", pc.support_part)),
        world_from_object_goal: Some(goal),
        contact_in_part: None,
        joint: None,
        waypoints: waypoints.len(),
        waypoint_source: Some(source),
    };
    Ok((Step::Transport(step), summary))
}

type PlaceFailure = (&'static str, String);

/// How far (rad) a side-grasped object's placement yaw may differ from its start yaw.
pub const SIDE_GRASP_YAW_RAD: f64 = 0.5;

/// How many further grasps a transport's goal set holds besides the sampled one.
pub const ALTERNATIVE_GRASPS: usize = 7;

/// Whether `g` differs from every grasp in `chosen` by more than 2 cm (TCP position) or 0.3 rad (TCP
/// rotation), both in the object frame: a goal set of near-duplicates would fail alike.
fn distinct_from(g: &Grasp, chosen: &[Grasp]) -> bool {
    chosen.iter().all(|c| {
        let dp = (g.object_from_gripper.translation.vector
            - c.object_from_gripper.translation.vector)
            .norm();
        let dr = g
            .object_from_gripper
            .rotation
            .angle_to(&c.object_from_gripper.rotation);
        dp > 0.02 || dr > 0.3
    })
}

/// Samples a placement of `object` on `dest`'s support region whose release is collision-free for one of
/// the grasps (best quality first); the placement, that grasp, its cone and rule name.
#[allow(clippy::too_many_arguments)]
fn place_on(
    ctx: &Context<'_>,
    pc: &PlacementCondition,
    model: &ObjectModel,
    object: &str,
    dest_entity: &str,
    world_from_object: &Isometry3<f64>,
    world: &WorldGeometry,
    grasps: &[(Grasp, ApproachCone, &'static str)],
    current: &Layout,
    rng: &mut ChaCha8Rng,
) -> Result<
    (
        crate::sampling::Placement,
        Grasp,
        ApproachCone,
        &'static str,
        Vec<Grasp>,
    ),
    PlaceFailure,
> {
    let index = ctx.index;
    let label = format!("{dest_entity}/{}", pc.support_part);
    let Ok(world_from_support) = index.world_from_part(current, dest_entity, &pc.support_part)
    else {
        return Err(("support", format!("{label} has no pose")));
    };
    let Some(shape) = index
        .part(dest_entity, &pc.support_part)
        .ok()
        .and_then(|p| p.region())
        .map(|r| r.shape)
    else {
        return Err(("support", format!("{label} has no region")));
    };
    let (hx, hy, disc) = match shape {
        Shape::Rectangle { size_x, size_y } => (0.5 * size_x, 0.5 * size_y, None),
        Shape::Disc { radius } => (radius, radius, Some(radius)),
        other => {
            return Err((
                "support",
                format!("{label}: support shape {} is not planar", other.name()),
            ))
        }
    };
    let region = PlacementRegion {
        world_from_surface: world_from_support,
        half_extents_m: Vector2::new(hx, hy),
        margin_m: pc.margin_m,
        max_height_m: pc.max_height_m,
        clearance_above_support_m: 0.002,
    };
    let footprint = Footprint::from_mesh(&model.mesh);
    // Keep the object's resting attitude (its rotation without yaw) at the goal.
    let (r, p, _) = world_from_object.rotation.euler_angles();
    // A side grasp keeps its world approach direction only if the object keeps its yaw: a free yaw would
    // turn the approach away from the robot at the goal (out of reach). So side grasps place the object
    // within SIDE_GRASP_YAW_RAD of its start yaw (in the support's frame); others turn freely.
    let side = grasps.iter().all(|(_, _, name)| *name == "side");
    let yaw = if side {
        let (_, _, start) =
            (world_from_support.rotation.inverse() * world_from_object.rotation).euler_angles();
        YawRule::Range {
            min_rad: start - SIDE_GRASP_YAW_RAD,
            max_rad: start + SIDE_GRASP_YAW_RAD,
        }
    } else {
        YawRule::Free
    };
    let rule = OrientationRule {
        surface_from_object_rest: UnitQuaternion::from_euler_angles(r, p, 0.0),
        yaw,
    };
    let sampler = PlacementSampler::new(region, &footprint, rule)
        .map_err(|e| ("support", format!("{label}: {e}")))?;
    let height = model.mesh.aabb().map(|b| b.extent().z).unwrap_or(0.1);
    let reach = top_down_reach_m(&ctx.gripper);
    let centre = Point3::from(world_from_support.translation.vector);
    let near = crate::geometry::Aabb {
        min: centre - Vector3::new(hx, hy, 0.0),
        max: centre + Vector3::new(hx, hy, 0.0),
    };
    let place_obstacles = world.placement_obstacles(
        &[object],
        world_from_support.translation.z,
        height + reach,
        &near,
    );
    let mut above = near;
    above.max.z += height + reach;
    let release_obstacles = world.grasp_obstacles(&[object], Some(&above));
    let release_filter = GraspFilter {
        gripper: ctx.gripper,
        contact: ContactConstraint::any(),
        cone: None,
        obstacles: &release_obstacles,
        clearance_m: 0.0,
        check_pregrasp: true,
    };
    let mut stats = SamplingStats::default();
    let mut release_blocked = 0usize;
    for _ in 0..PLACEMENT_DRAWS {
        let p = match disc {
            // A disc: the origin drawn where the whole footprint fits (its enclosing circle inside the
            // disc), then the yawed object box tested against the obstacles.
            Some(r) => sample_on_disc(
                &world_from_support,
                r - pc.margin_m,
                model,
                &footprint,
                &rule,
                pc.max_height_m,
                &place_obstacles,
                rng,
                &mut stats,
            ),
            None => {
                let mut found = None;
                for _ in 0..PLACEMENT_TRIES {
                    let (p, s) = sampler.sample(&[], rng, 1);
                    stats.merge(&s);
                    let Some(p) = p else { continue };
                    if model.overlaps(&p.world_from_object, &place_obstacles) {
                        stats.accepted = stats.accepted.saturating_sub(1);
                        stats.reject(crate::sampling::RejectReason::Overlap);
                        continue;
                    }
                    found = Some(p);
                    break;
                }
                found
            }
        };
        let Some(p) = p else { continue };
        for (k, (g, cone, name)) in grasps.iter().take(60).enumerate() {
            if release_filter.check(g, &p.world_from_object).is_none() {
                // A goal set: further distinct grasps of the same rule that release here too.
                let mut chosen = vec![*g];
                for (h, _, other) in grasps.iter().skip(k + 1) {
                    if chosen.len() > ALTERNATIVE_GRASPS {
                        break;
                    }
                    if other != name || !distinct_from(h, &chosen) {
                        continue;
                    }
                    if release_filter.check(h, &p.world_from_object).is_none() {
                        chosen.push(*h);
                    }
                }
                chosen.remove(0);
                return Ok((p, *g, *cone, name, chosen));
            }
            release_blocked += 1;
        }
    }
    let code = if release_blocked > 0 {
        "no_release_pose"
    } else {
        "no_placement"
    };
    Err((
        code,
        format!("on {label}: {stats}; grasp-placement pairs blocked at release: {release_blocked}"),
    ))
}

/// Up to [`PLACEMENT_TRIES`] draws on a disc of radius `radius` (the support frame's xy plane): a free yaw,
/// the footprint's enclosing circle (approximated by Badoiu-Clarkson iterations) placed uniformly inside
/// the disc, the object resting on the surface; rejected when it is taller than `max_height_m` or its box
/// meets an obstacle.
#[allow(clippy::too_many_arguments)]
fn sample_on_disc(
    world_from_surface: &Isometry3<f64>,
    radius: f64,
    model: &ObjectModel,
    footprint: &Footprint,
    rule: &OrientationRule,
    max_height_m: Option<f64>,
    obstacles: &[crate::sampling::Obstacle],
    rng: &mut ChaCha8Rng,
    stats: &mut SamplingStats,
) -> Option<crate::sampling::Placement> {
    use crate::sampling::RejectReason;
    let rested: Vec<Point3<f64>> = footprint
        .points
        .iter()
        .map(|p| rule.surface_from_object_rest * p)
        .collect();
    let aabb = crate::geometry::Aabb::from_points(&rested)?;
    let height = aabb.max.z - aabb.min.z;
    // Enclosing circle of the rested footprint in the plane.
    let mut c = nalgebra::Vector2::new(aabb.center().x, aabb.center().y);
    for k in 1..200 {
        let far = rested
            .iter()
            .map(|p| nalgebra::Vector2::new(p.x, p.y))
            .max_by(|a, b| (a - c).norm().total_cmp(&(b - c).norm()))?;
        c += (far - c) / (f64::from(k) + 1.0);
    }
    let rho = rested
        .iter()
        .map(|p| (nalgebra::Vector2::new(p.x, p.y) - c).norm())
        .fold(0.0, f64::max);
    for _ in 0..PLACEMENT_TRIES {
        stats.samples += 1;
        if max_height_m.is_some_and(|h| height > h) {
            stats.reject(RejectReason::TooTall);
            continue;
        }
        let room = radius - rho;
        if room < 0.0 {
            stats.reject(RejectReason::OutsideRegion);
            continue;
        }
        let yaw = rng.random::<f64>() * std::f64::consts::TAU - std::f64::consts::PI;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let cr = rot * Vector3::new(c.x, c.y, 0.0);
        let a = rng.random::<f64>() * std::f64::consts::TAU;
        let d = room * rng.random::<f64>().sqrt();
        let x = d * a.cos() - cr.x;
        let y = d * a.sin() - cr.y;
        let surface_from_rest =
            Isometry3::from_parts(nalgebra::Translation3::new(x, y, 0.002 - aabb.min.z), rot);
        let world_from_rest = world_from_surface * surface_from_rest;
        let world_from_object = world_from_rest
            * Isometry3::from_parts(
                nalgebra::Translation3::identity(),
                rule.surface_from_object_rest,
            );
        if model.overlaps(&world_from_object, obstacles) {
            stats.reject(RejectReason::Overlap);
            continue;
        }
        stats.accepted += 1;
        return Some(crate::sampling::Placement {
            world_from_object,
            yaw_rad: yaw,
            surface_xy_m: nalgebra::Point2::new(x, y),
        });
    }
    None
}

/// The entity whose support region the object rests on in the layout (its origin within 2 cm above it).
fn supporting_entity(index: &SceneIndex, layout: &Layout, object: &str) -> Option<String> {
    let origin = Point3::from(layout.world_from_entity.get(object)?.translation.vector);
    let mut best: Option<(f64, String)> = None;
    for r in index.regions(crate::scene::RegionKind::SupportRegion) {
        if r.entity.id == object || !layout.is_present(&r.entity.id) {
            continue;
        }
        if let Ok(Some(h)) = index.height_above_support(layout, &r.entity.id, &r.part.name, &origin)
        {
            if (-0.02..=0.02).contains(&h) && best.as_ref().is_none_or(|(b, _)| h.abs() < *b) {
                best = Some((h.abs(), r.entity.id.clone()));
            }
        }
    }
    best.map(|(_, e)| e)
}

type ClipInput<'a> = (&'a MotionClip, Isometry3<f64>, Vector3<f64>);

/// The subtask's motion clip if it fits: its moving track follows the carried object and its reference
/// track follows the destination's entity; with the reference's world pose and target extent.
fn fitting_clip<'a>(
    ctx: &'a Context<'_>,
    subtask: &str,
    object: &str,
    dest_entity: &str,
    layout: &Layout,
) -> (Option<ClipInput<'a>>, WaypointSource) {
    let k = ctx.knowledge;
    let Some(motion) = k.motions_of(subtask).next() else {
        return (
            None,
            WaypointSource::Straight {
                reason: "no motion reference".into(),
            },
        );
    };
    let straight = |reason: String| WaypointSource::Straight { reason };
    let (Some(moving), Some(reference)) = (k.track(&motion.moving), k.track(&motion.relative_to))
    else {
        return (None, straight("a track is missing".into()));
    };
    let bound = |obj: &str| {
        ctx.grounding
            .roles
            .values()
            .find(|r| r.object == obj)
            .map(|r| r.binding.entity.clone())
    };
    let moving_entity = bound(&moving.object);
    let reference_entity = bound(&reference.object);
    // An entity choice (a plate) binds the reference to whichever candidate was chosen.
    let reference_matches = reference_entity.as_deref() == Some(dest_entity)
        || ctx
            .grounding
            .objects
            .get(&reference.object)
            .is_some_and(|o| o.entity_choice && o.candidates.iter().any(|c| c == dest_entity));
    if moving_entity.as_deref() != Some(object) || !reference_matches {
        return (
            None,
            straight(format!(
                "reference {} moves {} relative to {}, not {object} relative to {dest_entity}",
                motion.id, moving.object, reference.object
            )),
        );
    }
    let Some(clip) = ctx.clips.iter().find(|c| c.id == motion.id) else {
        return (None, straight(format!("clip {} not loaded", motion.id)));
    };
    let Some(entity) = ctx.index.entity(dest_entity) else {
        return (None, straight("destination entity missing".into()));
    };
    let link = match &reference.part {
        Some(p) => ctx
            .index
            .part(dest_entity, p)
            .map(|r| r.part.link.clone())
            .unwrap_or_else(|_| entity.asset.root_link.clone()),
        None => entity.asset.root_link.clone(),
    };
    let Some(extent) = entity
        .asset
        .links
        .get(&link)
        .and_then(|l| l.collision_aabb())
        .map(|b| b.extent())
    else {
        return (
            None,
            straight(format!("{dest_entity}/{link} has no extent")),
        );
    };
    let Ok(world_from_reference) = ctx.index.world_from_link(layout, dest_entity, &link) else {
        return (None, straight(format!("{dest_entity}/{link} has no pose")));
    };
    (
        Some((clip, world_from_reference, extent)),
        WaypointSource::Reference {
            motion: motion.id.clone(),
        },
    )
}

fn articulate(
    ctx: &Context<'_>,
    point: &ChoicePoint,
    alt: &Alternative,
    current: &mut Layout,
    riding: &BTreeMap<String, Riding>,
    rng: &mut ChaCha8Rng,
) -> Result<(Step, StepSummary), Outcome> {
    let index = ctx.index;
    let id = point.subtask.as_str();
    let entity = point.entity.as_str();
    let fail = |code: &str, detail: String| reject(Stage::Contact, Some(id), code, detail);
    let Some(rg) = ctx.grounding.role(id, &point.role) else {
        return Err(fail("unbound", format!("role {} is not bound", point.role)));
    };
    let Some(joint_name) = rg.joint.clone() else {
        return Err(fail(
            "no_joint",
            format!("{} has no joint", rg.binding.label()),
        ));
    };
    let Some(joint) = index
        .entity(entity)
        .and_then(|e| e.asset.joints.iter().find(|j| j.name == joint_name))
    else {
        return Err(fail(
            "no_joint",
            format!("{entity} has no joint {joint_name}"),
        ));
    };
    let limits = joint.limits.map_or((0.0, 0.0), |l| (l.lower, l.upper));
    let Some(q_start) = current.joint(entity, &joint_name) else {
        return Err(fail(
            "no_joint",
            format!("{entity}/{joint_name} has no position"),
        ));
    };
    let opening = point.action == ActionType::Open;
    let q_goal = joint_goal(
        ctx.knowledge,
        ctx.grounding,
        entity,
        &joint_name,
        joint.kind,
        limits,
        opening,
    );
    let Ok(pref) = index.part(entity, &alt.part) else {
        return Err(fail(
            "no_part",
            format!("{entity} has no part {}", alt.part),
        ));
    };
    let Some(region) = pref.region() else {
        return Err(fail(
            "no_region",
            format!("{entity}/{} has no region", alt.part),
        ));
    };
    let normal = region
        .normal_local()
        .map(|n| n.into_inner())
        .unwrap_or_else(Vector3::z);
    let axis = region.axis.map(|a| a.into_inner());
    let grasped = alt.mode == InteractionMode::GraspedArticulation;
    // The contact position in the region frame: the handle's centre shifted along its bar, or a point of
    // the pushed panel (sampled when the position varies).
    let contact = match region.shape {
        Shape::Box { size } if grasped => {
            let along = axis.unwrap_or_else(Vector3::y);
            let half = 0.5 * size.dot(&along.abs());
            let s = (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * half;
            Point3::from(along * s)
        }
        Shape::Rectangle { size_x, size_y } => {
            let (u, v) = if alt.position_varies {
                (
                    (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * size_x,
                    (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * size_y,
                )
            } else {
                (0.0, 0.0)
            };
            Point3::new(u, v, 0.0)
        }
        _ => Point3::origin(),
    };
    let region_from_tcp = contact_frame(&contact, &normal, axis.as_ref());
    // Fingers close across the handle (its size along the closing axis), or stay shut for a push.
    let fingers_m = match region.shape {
        Shape::Box { size } if grasped => {
            let y = region_from_tcp.rotation * Vector3::y();
            (0.5 * size.dot(&y.abs())).min(0.5 * ctx.gripper.max_aperture_m)
        }
        _ => 0.0,
    };
    let step_size = if joint.kind == JointKind::Revolute {
        REVOLUTE_STEP_RAD
    } else {
        PRISMATIC_STEP_M
    };
    let path = match articulation_path(
        index,
        current,
        entity,
        &joint_name,
        &alt.part,
        &region_from_tcp,
        q_start,
        q_goal,
        step_size,
    ) {
        Ok(p) => p,
        Err(e) => return Err(reject(Stage::Waypoints, Some(id), "path", e.to_string())),
    };
    let Some((_, first)) = path.first().copied() else {
        return Err(reject(
            Stage::Waypoints,
            Some(id),
            "path",
            "empty path".into(),
        ));
    };
    // The approach rule: the TCP approach must lie in the cone about the part's inward normal.
    let world_from_part = index
        .world_from_part(current, entity, &alt.part)
        .unwrap_or(Isometry3::identity());
    let approach = alt.approaches.first();
    let cone = approach.and_then(|a| resolve_cone(&a.rule, &world_from_part));
    if let Some(c) = &cone {
        if !c.admits(&crate::plan::request::approach_axis(&first)) {
            return Err(fail(
                "approach_cone",
                format!("contact approach outside the {} cone", alt.label()),
            ));
        }
    }
    let mut path = path;
    let mut alternatives =
        contact_alternatives(cone.as_ref().map_or(0.0, |c| c.half_angle_rad), !grasped);
    // A push touches the pushed part only: the hand keeps clear of the entity's other contact parts on
    // the same link (a drawer's handle on its front panel). The hand rides rigidly with the part, so the
    // contact pose stands for the whole push. Grips that come near such a part are dropped; when the
    // nominal one is among them, the first clear alternative becomes the nominal grip.
    if !grasped {
        let clear = |r: &UnitQuaternion<f64>| {
            let pose = first * Isometry3::from_parts(nalgebra::Translation3::identity(), *r);
            push_hits_other_part(index, current, ctx.gripper, entity, &alt.part, &pose)
        };
        let nominal = clear(&UnitQuaternion::identity());
        let mut kept: Vec<UnitQuaternion<f64>> = alternatives
            .iter()
            .filter(|r| clear(r).is_none())
            .copied()
            .collect();
        if let Some(reason) = nominal {
            if kept.is_empty() {
                return Err(fail("push_touches_part", reason));
            }
            let base = kept.remove(0);
            let turn = Isometry3::from_parts(nalgebra::Translation3::identity(), base);
            for (_, pose) in path.iter_mut() {
                *pose *= turn;
            }
            kept = kept.iter().map(|r| base.inverse() * r).collect();
        }
        alternatives = kept;
    }
    let first = path.first().map_or(first, |(_, pose)| *pose);
    // Clearance of the hand at the contact and along the approach, against other entities.
    let world = WorldGeometry::new(index, current);
    let mut except: Vec<&str> = vec![entity];
    except.extend(riding.keys().map(String::as_str));
    let at = Point3::from(first.translation.vector);
    let contact_box = crate::geometry::Aabb { min: at, max: at };
    let others = world.grasp_obstacles(&except, Some(&contact_box));
    let width = 2.0 * fingers_m;
    let clear = GraspFilter {
        gripper: ctx.gripper,
        contact: ContactConstraint::any(),
        cone: None,
        obstacles: &others,
        clearance_m: 0.0,
        check_pregrasp: true,
    };
    if let Some(reason) = clear.check(&hand_at(&first, width), &Isometry3::identity()) {
        return Err(fail(
            "gripper_collision",
            format!(
                "the hand at the {} contact meets another entity ({})",
                alt.part,
                reason.name()
            ),
        ));
    }
    let link = pref.part.link.clone();
    let step = ArticulateStep {
        subtask: id.to_string(),
        entity: entity.to_string(),
        joint: joint_name.clone(),
        mode: if grasped {
            ArticulationMode::Grasped
        } else {
            ArticulationMode::Push
        },
        joint_start: q_start,
        joint_goal: q_goal,
        gripper_path: path.clone(),
        approach_m: ARTICULATION_APPROACH_M,
        withdraw_m: WITHDRAW_M,
        fingers_m,
        allowed_contacts: vec![format!("{entity}/{link}")],
        contact_alternatives: alternatives,
    };
    // The joint now rests at its goal; objects riding on its links move with it.
    *current = current.with_joint(entity, &joint_name, q_goal);
    for (object, r) in riding {
        if r.entity == entity {
            if let Some(p) = pose_after_joint(index, current, r) {
                current.world_from_entity.insert(object.clone(), p);
            }
        }
    }
    let summary = StepSummary {
        subtask: id.to_string(),
        alternative: alt.label(),
        strategy: alt.strategy.map(|h| h.name().to_string()),
        approach: approach
            .map(|a| a.rule.name().to_string())
            .unwrap_or_default(),
        grasp: None,
        destination: None,
        world_from_object_goal: None,
        contact_in_part: Some(contact),
        joint: Some((q_start, q_goal)),
        waypoints: path.len(),
        waypoint_source: None,
    };
    Ok((Step::Articulate(step), summary))
}
