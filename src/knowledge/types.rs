//! The types of the knowledge file: CRAM-style object, location and action designators and the five parts of
//! K = (O, S, C, R, A). These are plain serde types; [`super::validate`] checks them and the accessors on
//! [`Knowledge`] (in `super::query`) serve later stages.
//!
//! Times are seconds of the source video, frames are 0-based frame indices of that video, angles are radians,
//! lengths metres. Every record carries a [`Provenance`]: video evidence (with a time span and frames) or a
//! commonsense deduction (with a rationale).

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The value of [`Knowledge::format`] this crate reads and writes.
pub const FORMAT: &str = "knowdemo.knowledge/1";

/// The role name that always denotes the robot's (in the video: the human's) gripper; it cannot be bound.
pub const GRIPPER_ROLE: &str = "gripper";

/// Manipulation knowledge K = (O, S, C, R, A) extracted from one human video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Knowledge {
    /// Format tag, always [`FORMAT`] (`"knowdemo.knowledge/1"`).
    pub format: String,
    /// Task name (the task folder's name, e.g. `drawer_storage`).
    pub task: String,
    /// The task instruction inferred from the video; stored with every generated episode.
    pub instruction: String,
    /// The source video the evidence links point into.
    pub source: SourceVideo,
    /// O: the objects and their parts.
    pub objects: Vec<ObjectRecord>,
    /// S: the subtasks and their explicit dependencies.
    pub subtasks: Vec<Subtask>,
    /// C: required conditions attached to subtasks.
    pub conditions: Vec<Condition>,
    /// R: contact and motion references and the observed order.
    pub references: References,
    /// A: permissible variations.
    pub variations: Variations,
}

/// The human video the knowledge was extracted from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SourceVideo {
    /// File name or URI of the video (informative).
    pub video: String,
    /// Frame rate, frames per second (> 0).
    pub fps: f64,
    /// Length of the video, seconds (> 0).
    pub duration_s: f64,
    /// A free description of the source camera `C` (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
}

/// Where a record comes from: seen in the video, or deduced from commonsense.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Provenance {
    /// Video evidence: the clip `[start_s, end_s]` of the source video and optional key frames in it.
    Video {
        start_s: f64,
        end_s: f64,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        frames: Vec<u64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        note: Option<String>,
    },
    /// A commonsense deduction, with the reasoning that supports it.
    Deduction { rationale: String },
}

impl Provenance {
    /// Whether this record is video evidence.
    pub fn is_video(&self) -> bool {
        matches!(self, Provenance::Video { .. })
    }
}

/// A property value in a designator: a flag, a number (SI units) or a word.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum PropertyValue {
    Flag(bool),
    Number(f64),
    Text(String),
}

/// One object of O: an id that roles bind to, its designator and where it was seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectRecord {
    /// Unique id within the file (e.g. `cabinet`, `banana`).
    pub id: String,
    pub designator: ObjectDesignator,
    pub provenance: Provenance,
}

/// A CRAM object designator: what kind of object, with which properties and parts. Resolution grounds it
/// against scene entities of the same `type` whose parts include the named parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectDesignator {
    /// Object type from the shared vocabulary (`drawer_cabinet`, `microwave`, `cup`, `banana`, ...).
    #[serde(rename = "type")]
    pub object_type: String,
    /// Properties (colour, `handleless`, `articulated`, ...), sorted by name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub properties: BTreeMap<String, PropertyValue>,
    /// The parts the task refers to.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<PartDesignator>,
}

/// A part of an object (`handle`, `drawer`, `rim`, ...), optionally moved by a joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PartDesignator {
    /// Part name from the shared vocabulary.
    pub name: String,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub properties: BTreeMap<String, PropertyValue>,
    /// The joint that moves this part, if it is articulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointDesignator>,
}

/// A joint of an articulated object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointDesignator {
    /// Joint name (`drawer_joint`, `door_joint`).
    pub name: String,
    pub kind: JointKind,
}

/// Joint kinds: prismatic positions are metres, revolute positions radians; 0 is closed, positive open.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Prismatic,
    Revolute,
}

/// A role binding: the object (and optionally one of its parts) that plays a role in a subtask.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RoleBinding {
    /// An object id of O.
    pub object: String,
    /// A part name of that object's designator; `None` means the whole object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
}

/// An interval of the source video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Interval {
    pub start_s: f64,
    pub end_s: f64,
    pub start_frame: u64,
    pub end_frame: u64,
}

/// S: one subtask, as segmented from the video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Subtask {
    /// Unique id (e.g. `open_drawer`).
    pub id: String,
    /// A short human-readable description.
    pub description: String,
    /// The video interval the subtask occupies.
    pub interval: Interval,
    /// Object roles: role name -> the object (part) playing it. Sorted by role name.
    pub roles: BTreeMap<String, RoleBinding>,
    /// The action designator; its open execution parameters are resolved in the target scene.
    pub action: ActionDesignator,
    /// Relations that hold when the subtask starts (observed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub initial: Vec<Atom>,
    /// Relations the subtask produces (its effects); matched against other subtasks' preconditions.
    pub goal: Vec<Atom>,
    /// Contact and release events in the video.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<Event>,
    /// Frames of the video that best show the subtask (for re-examination).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub supporting_frames: Vec<u64>,
    /// Explicit dependencies: subtask ids that must finish before this one starts.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub depends_on: Vec<String>,
    pub provenance: Provenance,
}

/// A CRAM action designator. It names the action and the roles it acts on; how it is executed (contact part,
/// mode, strategy, approach, poses) is left open (`resolve`) and chosen from A in the target scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ActionDesignator {
    #[serde(rename = "type")]
    pub action: ActionType,
    /// The role acted on: the moved object (transport) or the articulated part (open, close).
    pub object: String,
    /// Where the object must end up (transport only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub destination: Option<LocationDesignator>,
    /// The execution parameters to resolve in the target scene.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resolve: Vec<ExecutionParameter>,
}

/// Action types.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ActionType {
    /// Move an object to a destination (operators: grasp-and-transport, then place-release with withdrawal).
    Transport,
    /// Open an articulated part (drive its joint to open).
    Open,
    /// Close an articulated part (drive its joint to closed).
    Close,
}

impl ActionType {
    /// The interaction modes a contact alternative of this action may use.
    pub fn contact_modes(self) -> &'static [InteractionMode] {
        match self {
            ActionType::Transport => &[InteractionMode::GraspTransport],
            ActionType::Open | ActionType::Close => &[
                InteractionMode::GraspedArticulation,
                InteractionMode::SurfacePush,
            ],
        }
    }
}

/// Execution parameters an action designator leaves open.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ExecutionParameter {
    ContactPart,
    InteractionMode,
    GraspStrategy,
    ApproachDirection,
    GraspPose,
    PlacementPose,
    ContactPosition,
}

/// A CRAM location designator: a spatial relation to a reference role plus pose requirements. The resolver
/// turns it into sampling conditions in the target scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LocationDesignator {
    pub relation: SpatialRelation,
    /// The role the relation refers to (e.g. `container`, `support`).
    pub reference: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pose: Vec<PoseRequirement>,
}

/// Spatial relations of location designators and relative-placement atoms.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SpatialRelation {
    In,
    On,
    Above,
    /// Underneath the reference (e.g. a cup beneath an extended drawer).
    Below,
    Near,
}

/// Pose requirements of a location designator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PoseRequirement {
    /// The object's up axis within `tolerance_rad` of the world's z axis.
    Upright { tolerance_rad: f64 },
    /// The object's footprint lies within the region bound to `role`.
    WithinRegion { role: String },
    /// The object rests statically after release.
    Stable,
}

/// The predicates conditions and relations may use.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Predicate {
    /// `containment(object, container)`: the object lies inside the container region.
    Containment,
    /// `relative_placement(object, reference)` with a `relation` (on, above, near, in).
    RelativePlacement,
    /// `orientation(object)` with an `orientation` requirement.
    Orientation,
    /// `joint_state(part)` with a `joint` requirement; the part must have a joint.
    JointState,
    /// `release(object)`: the gripper no longer holds the object.
    Release,
    /// `gripper_clearance(gripper, region)`: the gripper is outside the region, by `clearance_m` if given.
    GripperClearance,
}

/// The kind of thing a predicate argument must be bound to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ArgKind {
    /// A whole object (a role bound without a part).
    Object,
    /// A region: an object or one of its parts.
    Region,
    /// A part that carries a joint.
    JointPart,
    /// The literal role `gripper`.
    Gripper,
}

impl ArgKind {
    /// A short description used in error messages.
    pub fn describe(self) -> &'static str {
        match self {
            ArgKind::Object => "a role bound to a whole object (no part)",
            ArgKind::Region => "a role bound to an object or part",
            ArgKind::JointPart => "a role bound to a part with a joint",
            ArgKind::Gripper => "the role `gripper`",
        }
    }
}

/// Which parameter fields an atom of a predicate needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signature {
    pub args: &'static [(&'static str, ArgKind)],
    pub needs_relation: bool,
    pub needs_joint: bool,
    pub needs_orientation: bool,
    pub allows_clearance: bool,
}

impl Predicate {
    /// Every supported predicate.
    pub const ALL: [Predicate; 6] = [
        Predicate::Containment,
        Predicate::RelativePlacement,
        Predicate::Orientation,
        Predicate::JointState,
        Predicate::Release,
        Predicate::GripperClearance,
    ];

    /// The snake_case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Predicate::Containment => "containment",
            Predicate::RelativePlacement => "relative_placement",
            Predicate::Orientation => "orientation",
            Predicate::JointState => "joint_state",
            Predicate::Release => "release",
            Predicate::GripperClearance => "gripper_clearance",
        }
    }

    /// The argument kinds and parameter fields of the predicate.
    pub fn signature(self) -> Signature {
        let none = Signature {
            args: &[],
            needs_relation: false,
            needs_joint: false,
            needs_orientation: false,
            allows_clearance: false,
        };
        match self {
            Predicate::Containment => Signature {
                args: &[("object", ArgKind::Object), ("container", ArgKind::Region)],
                ..none
            },
            Predicate::RelativePlacement => Signature {
                args: &[("object", ArgKind::Object), ("reference", ArgKind::Region)],
                needs_relation: true,
                ..none
            },
            Predicate::Orientation => Signature {
                args: &[("object", ArgKind::Object)],
                needs_orientation: true,
                ..none
            },
            Predicate::JointState => Signature {
                args: &[("part", ArgKind::JointPart)],
                needs_joint: true,
                ..none
            },
            Predicate::Release => Signature {
                args: &[("object", ArgKind::Object)],
                ..none
            },
            Predicate::GripperClearance => Signature {
                args: &[("gripper", ArgKind::Gripper), ("region", ArgKind::Region)],
                allows_clearance: true,
                ..none
            },
        }
    }
}

/// A predicate applied to role arguments, with its typed parameters. Used for initial/goal relations of
/// subtasks and for conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Atom {
    pub predicate: Predicate,
    /// Role names of the subtask, in the predicate's argument order.
    pub args: Vec<String>,
    /// relative_placement: the spatial relation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relation: Option<SpatialRelation>,
    /// joint_state: the required joint state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointRequirement>,
    /// orientation: the required orientation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<OrientationRequirement>,
    /// gripper_clearance: the minimum distance between gripper and region, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
}

/// A joint-state requirement. Positions in the joint's units (metres or radians), 0 = closed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointRequirement {
    pub state: JointState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}

/// Qualitative joint states.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum JointState {
    Open,
    Closed,
}

/// An orientation requirement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OrientationRequirement {
    pub kind: OrientationKind,
    /// Allowed deviation, radians.
    pub tolerance_rad: f64,
}

/// Orientation kinds.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum OrientationKind {
    /// The object's up axis along world +z.
    Upright,
}

/// A contact or release event seen in the video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Event {
    pub kind: EventKind,
    /// The role touched or released.
    pub role: String,
    pub time_s: f64,
    pub frame: u64,
}

/// Event kinds.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    Contact,
    Release,
}

/// When a condition must hold relative to its subtask.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// A precondition: holds when the subtask starts.
    Before,
    /// Holds throughout the subtask.
    During,
    /// Holds when the subtask ends (checked on the rollout).
    After,
}

/// C: a required condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    pub id: String,
    /// The subtask whose roles the arguments name.
    pub subtask: String,
    pub phase: Phase,
    pub holds: Atom,
    pub provenance: Provenance,
}

/// R: references recorded from the video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct References {
    /// The order in which the human performed the subtasks (distinct from inferred precedence).
    pub observed_order: ObservedOrder,
    /// How the human touched things.
    #[serde(default)]
    pub contacts: Vec<ContactReference>,
    /// Pose tracks (files of the task folder) by id.
    #[serde(default)]
    pub tracks: Vec<TrackRecord>,
    /// Relative motions ^bT_o(t) linked to subtasks.
    #[serde(default)]
    pub motions: Vec<MotionReference>,
}

/// The observed order of subtasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObservedOrder {
    pub subtasks: Vec<String>,
    pub provenance: Provenance,
}

/// A contact reference: the part the human touched in a subtask and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactReference {
    pub id: String,
    pub subtask: String,
    /// The role whose object was touched.
    pub role: String,
    /// The part touched (a part of the role's object).
    pub part: String,
    pub mode: InteractionMode,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<GraspStrategy>,
    pub provenance: Provenance,
}

/// A pose track file of the task folder (format `knowdemo.pose_track/1`, read by `knowdemo::motion`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackRecord {
    /// Track id, referenced by motions.
    pub id: String,
    /// The object tracked.
    pub object: String,
    /// The rigid part tracked, if not the whole object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// Path relative to the task folder (e.g. `motion/banana.json`).
    pub file: String,
    pub provenance: Provenance,
}

/// A motion reference: the motion of track `moving` relative to track `relative_to` during a clip,
/// ^bT_o(t) = (^C T_b(t))^-1 ^C T_o(t), linked to a subtask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionReference {
    pub id: String,
    pub subtask: String,
    /// Track id of the moving object o.
    pub moving: String,
    /// Track id of the reference object b.
    pub relative_to: String,
    pub start_s: f64,
    pub end_s: f64,
    pub provenance: Provenance,
}

/// Interaction modes (each maps to an operator).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum InteractionMode {
    GraspTransport,
    PlaceRelease,
    GraspedArticulation,
    SurfacePush,
}

impl InteractionMode {
    /// The snake_case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            InteractionMode::GraspTransport => "grasp_transport",
            InteractionMode::PlaceRelease => "place_release",
            InteractionMode::GraspedArticulation => "grasped_articulation",
            InteractionMode::SurfacePush => "surface_push",
        }
    }

    /// Whether the mode grasps (and so needs a grasp strategy).
    pub fn grasps(self) -> bool {
        matches!(
            self,
            InteractionMode::GraspTransport | InteractionMode::GraspedArticulation
        )
    }
}

/// Grasp strategies: contacts on the rim, the outer body or a handle.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum GraspStrategy {
    Rim,
    Body,
    Handle,
}

impl GraspStrategy {
    /// The snake_case name; also the part name the strategy's contacts lie on.
    pub fn name(self) -> &'static str {
        match self {
            GraspStrategy::Rim => "rim",
            GraspStrategy::Body => "body",
            GraspStrategy::Handle => "handle",
        }
    }
}

/// Approach-direction rules for grasp sampling.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ApproachRule {
    /// Along world -z (gravity).
    TopDown,
    /// Horizontal, perpendicular to gravity.
    Side,
    /// Along an axis of the bound part's frame.
    PartFrame,
    /// Against the bound surface's normal.
    SurfaceNormal,
}

impl ApproachRule {
    /// The snake_case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            ApproachRule::TopDown => "top_down",
            ApproachRule::Side => "side",
            ApproachRule::PartFrame => "part_frame",
            ApproachRule::SurfaceNormal => "surface_normal",
        }
    }
}

/// A: permissible variations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Variations {
    /// Candidate contacts per subtask role.
    #[serde(default)]
    pub contacts: Vec<ContactVariation>,
    /// Groups of subtasks whose relative order may differ from the observed one.
    #[serde(default)]
    pub order_freedom: Vec<OrderFreedom>,
    /// Objects for which any matching scene entity may be bound (not an execution mode).
    #[serde(default)]
    pub entity_choice: Vec<EntityChoice>,
}

/// Candidate contact alternatives for one role of a subtask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactVariation {
    pub id: String,
    pub subtask: String,
    /// The role contacted (its object owns the candidate parts).
    pub role: String,
    pub alternatives: Vec<AlternativeSpec>,
    /// Approach-direction hints for the grasping alternatives.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub approach: Vec<ApproachHint>,
    pub provenance: Provenance,
}

/// One candidate xi = (part, mode, strategy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AlternativeSpec {
    /// Candidate contact part of the role's object.
    pub part: String,
    pub mode: InteractionMode,
    /// Grasp strategy; required for grasping modes, absent for surface_push.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<GraspStrategy>,
    /// Whether the contact position may vary within the part (not a separate mode).
    #[serde(default)]
    pub position_varies: bool,
    pub provenance: Provenance,
}

/// An approach-direction hint: a rule with a tolerance, for some strategies (all if empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ApproachHint {
    pub rule: ApproachRule,
    /// Cone half-angle alpha, radians, in (0, pi/2].
    pub half_angle_rad: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub strategies: Vec<GraspStrategy>,
    pub reason: String,
    pub provenance: Provenance,
}

/// Subtasks that may be performed in any order relative to each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OrderFreedom {
    pub id: String,
    pub subtasks: Vec<String>,
    pub provenance: Provenance,
}

/// Any scene entity matching the object's designator may be bound; the choice is not an execution mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EntityChoice {
    pub id: String,
    pub object: String,
    pub provenance: Provenance,
}
