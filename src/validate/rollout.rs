//! Simulation requests and their results as plain data: a [`SimulationRequest`] (scene, layout, timed
//! trajectory, recording rate, render flag) goes to the backend's contact simulation; a [`Rollout`] comes
//! back with frames at the recording rate.
//!
//! Frames: every pose is `world_from_<thing>` in the world frame `W` (the robot base `panda_link0`); metres,
//! radians, seconds, newtons.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{Isometry3, Point3};

use crate::dataset::RgbImage;
use crate::plan::trajectory::{GripperCommand, JointTrajectory, SegmentKind};
use crate::scene::Camera;

/// Drake's contact model for the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ContactModel {
    /// The scene builder's model: hydroelastic where both geometries have hydroelastic properties (the
    /// assets' objects and furniture), point contact otherwise (the Panda). Objects rest on flat faces.
    #[default]
    #[value(name = "hydroelastic")]
    HydroelasticWithFallback,
    /// Point contact everywhere (meshes as their convex hulls, so the assets' concave parts are
    /// made of convex pieces): about twice as fast, and the default of validation.
    Point,
}

impl ContactModel {
    /// Drake's `MultibodyPlantConfig.contact_model` string.
    pub fn as_str(self) -> &'static str {
        match self {
            ContactModel::HydroelasticWithFallback => "hydroelastic_with_fallback",
            ContactModel::Point => "point",
        }
    }
}

/// How the bridge builds the Drake plant of a scene, for the scene calls (poses, rest check, render) and the
/// contact simulation alike. The bridge has no values of its own: these are sent with every request.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PlantSettings {
    /// Point-contact stiffness is chosen so that a resting object sinks about this much, m.
    pub penetration_allowance_m: f64,
    /// Hydroelastic modulus given to the collision geometry of free bodies whose asset declares none, Pa
    /// (furniture without properties becomes rigid hydroelastic).
    pub hydroelastic_modulus_pa: f64,
    /// Resolution hint of the hydroelastic geometry the bridge declares, m.
    pub hydroelastic_resolution_hint_m: f64,
    /// Nearest distance the camera renders, m.
    pub clip_near_m: f64,
    /// Farthest distance the camera renders, m.
    pub clip_far_m: f64,
}

impl Default for PlantSettings {
    fn default() -> Self {
        PlantSettings {
            penetration_allowance_m: 1e-4,
            hydroelastic_modulus_pa: 1e7,
            hydroelastic_resolution_hint_m: 0.01,
            clip_near_m: 0.01,
            clip_far_m: 10.0,
        }
    }
}

/// The compliant fingertip pads of the simulated Franka Hand (its rubber pads): a grid of point-contact
/// spheres on each fingertip's inner face, protruding beyond the rigid collision box. Several pads touch a
/// curved object, so the pinch resists twisting (torsional friction), which one contact per finger cannot.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FingerPads {
    /// How far each sphere protrudes beyond the fingertip box, m.
    pub protrusion_m: f64,
    /// Radius of each sphere, m.
    pub sphere_radius_m: f64,
    /// Spheres across the finger.
    pub columns: u32,
    /// Spheres along the finger.
    pub rows: u32,
    /// Inset of the outer spheres from the face's edges, m.
    pub inset_m: f64,
    /// Point-contact stiffness of each sphere, N/m.
    pub stiffness_n_m: f64,
    /// Coulomb friction of the pads (static = dynamic), dimensionless.
    pub friction: f64,
}

impl Default for FingerPads {
    fn default() -> Self {
        FingerPads {
            protrusion_m: 1e-3,
            sphere_radius_m: 2e-3,
            columns: 3,
            rows: 3,
            inset_m: 2.5e-3,
            stiffness_n_m: 5e4,
            friction: 1.0,
        }
    }
}

/// Physics, control and divergence settings of one simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationOptions {
    /// The discrete plant's step (SAP), s: 1e-3 or 2e-3.
    pub time_step_s: f64,
    /// The control period at which the desired joint state is updated, s.
    pub control_dt_s: f64,
    /// How long the arm holds its last configuration after the trajectory, s (placement stability).
    pub settle_s: f64,
    /// The squeeze force of each finger while the gripper command is `Close`, N.
    pub grasp_force_n: f64,
    /// Drake's contact model.
    pub contact_model: ContactModel,
    /// SAP's near-rigid threshold (dimensionless; 0 leaves near-rigid contact unregularised).
    pub sap_near_rigid_threshold: f64,
    /// A speed above this (any joint or body) means the simulation diverged, m/s or rad/s.
    pub max_speed: f64,
    /// A point-contact penetration deeper than this means the simulation diverged, m.
    pub max_penetration_m: f64,
    /// A width command wider than the fingers' opening by more than this ends a force grasp, m.
    pub grasp_release_margin_m: f64,
    /// Speed of each finger under width commands, m/s.
    pub finger_speed_m_s: f64,
    /// Damping given to the assets' articulated joints that declare less, N s/m or N m s/rad.
    pub joint_damping: f64,
    /// Proportional gains of the arm's joint-space PD control, N m/rad, `panda_joint1..7`.
    pub arm_kp: [f64; 7],
    /// Derivative gains of the arm's joint-space PD control, N m s/rad, `panda_joint1..7`.
    pub arm_kd: [f64; 7],
    /// Proportional gain of each finger's PD control, N/m.
    pub finger_kp: f64,
    /// Derivative gain of each finger's PD control, N s/m.
    pub finger_kd: f64,
    /// The compliant fingertip pads (`None`: the fingers' rigid boxes only).
    pub finger_pads: Option<FingerPads>,
    pub plant: PlantSettings,
}

impl Default for SimulationOptions {
    fn default() -> Self {
        SimulationOptions {
            time_step_s: 2e-3,
            control_dt_s: 4e-3,
            settle_s: 1.0,
            grasp_force_n: 25.0,
            contact_model: ContactModel::Point,
            sap_near_rigid_threshold: 0.0,
            max_speed: 50.0,
            max_penetration_m: 0.03,
            grasp_release_margin_m: 1e-3,
            finger_speed_m_s: 0.05,
            joint_damping: 2.0,
            arm_kp: [4000.0, 4000.0, 4000.0, 3000.0, 1500.0, 1000.0, 600.0],
            arm_kd: [160.0, 160.0, 140.0, 110.0, 50.0, 35.0, 20.0],
            finger_kp: 4e4,
            finger_kd: 150.0,
            finger_pads: Some(FingerPads::default()),
            plant: PlantSettings::default(),
        }
    }
}

/// One simulation: the scene file, the initial state x0 (`Layout::to_json`), the timed plan, the recording.
#[derive(Debug, Clone)]
pub struct SimulationRequest {
    pub scene: PathBuf,
    /// The layout in the `Layout::to_json` form (as in `PlanRequest::layout`).
    pub layout: serde_json::Value,
    pub trajectory: JointTrajectory,
    /// Recording rate (frames per second), the dataset rate (default 10 Hz).
    pub rate_hz: f64,
    /// Render an RGB image per frame from `camera`.
    pub render: bool,
    /// The camera to render from (`None`: the scene file's camera at its own size).
    pub camera: Option<Camera>,
    /// The camera on the hand to render from as well, each frame at its TCP pose (`None`: none).
    pub wrist_camera: Option<crate::dataset::WristCamera>,
    pub options: SimulationOptions,
}

impl SimulationRequest {
    /// A request at 10 Hz without images and with default physics.
    pub fn new(
        scene: PathBuf,
        layout: serde_json::Value,
        trajectory: JointTrajectory,
    ) -> SimulationRequest {
        SimulationRequest {
            scene,
            layout,
            trajectory,
            rate_hz: 10.0,
            render: false,
            camera: None,
            wrist_camera: None,
            options: SimulationOptions::default(),
        }
    }
}

/// The scene camera rendered at `size` x `size` pixels: the focal length is scaled so that the wider image
/// side keeps its field of view (the other side sees more); the principal point is centred. The background
/// photo stays the scene camera's (the bridge resamples it to this camera's intrinsics).
pub fn square_camera(camera: &Camera, size: u32) -> Camera {
    let scale = f64::from(size) / f64::from(camera.width.max(camera.height).max(1));
    Camera {
        name: camera.name.clone(),
        width: size,
        height: size,
        fx: camera.fx * scale,
        fy: camera.fy * scale,
        cx: f64::from(size) / 2.0,
        cy: f64::from(size) / 2.0,
        world_from_camera: camera.world_from_camera,
        background: camera.background.clone(),
    }
}

/// How a simulation ended.
#[derive(Debug, Clone, PartialEq)]
pub enum SimStatus {
    /// The trajectory and the settling time were simulated.
    Completed,
    /// The simulation diverged (non-finite state, a body flying off, deep penetration, a Drake failure);
    /// the frames up to then are kept.
    Diverged { reason: String },
}

/// A collision geometry in a contact: `model` is `robot` for the Panda, an entity id, or `world`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct GeometryRef {
    pub model: String,
    /// The link (Drake body) name.
    pub link: String,
    /// The collision geometry's name (the URDF `<collision name>`).
    pub geometry: String,
}

impl GeometryRef {
    /// Parses `model/link/geometry` (the geometry name may contain `/`); `None` when fewer parts.
    pub fn parse(label: &str) -> Option<GeometryRef> {
        let mut it = label.splitn(3, '/');
        let model = it.next()?.to_string();
        let link = it.next()?.to_string();
        let geometry = it.next().unwrap_or("").to_string();
        Some(GeometryRef {
            model,
            link,
            geometry,
        })
    }

    /// Whether this is a geometry of the Panda.
    pub fn is_robot(&self) -> bool {
        self.model == "robot"
    }
}

/// A pair of geometries in contact at some step since the previous frame, with the largest normal force.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// The robot's geometry when the robot is involved.
    pub a: GeometryRef,
    pub b: GeometryRef,
    /// The largest normal force over the steps since the previous frame, N.
    pub max_normal_force_n: f64,
}

/// The simulated state at one recording time.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutFrame {
    /// Time since the start of the trajectory, s.
    pub time_s: f64,
    /// Arm joint positions (rad) and velocities (rad/s), `panda_joint1..7`.
    pub q: [f64; 7],
    pub qd: [f64; 7],
    /// Each finger's position (m, 0 = closed, [`crate::robot::FINGERS_OPEN_M`] = open).
    pub finger_positions_m: [f64; 2],
    /// The command of the trajectory sample at (or last before) this time.
    pub gripper: GripperCommand,
    /// Whether the gripper's force grasp is on: from a `Close` command through narrower width commands
    /// (the object in the way) until a wider command releases it.
    pub grasping: bool,
    /// The segment of that sample (`None` past the end of the trajectory).
    pub segment: Option<SegmentKind>,
    /// The TCP frame `panda_hand_tcp`.
    pub world_from_tcp: Isometry3<f64>,
    /// Every present entity's root link.
    pub world_from_entity: BTreeMap<String, Isometry3<f64>>,
    /// Articulated joint positions by entity, then joint (m or rad).
    pub joint_positions: BTreeMap<String, BTreeMap<String, f64>>,
    /// Contacts since the previous frame.
    pub contacts: Vec<Contact>,
    pub image: Option<RgbImage>,
    /// The wrist camera's image, when the request has a wrist camera and renders.
    pub wrist_image: Option<RgbImage>,
}

impl RolloutFrame {
    /// The distance between the fingers, m.
    pub fn gripper_width_m(&self) -> f64 {
        self.finger_positions_m[0] + self.finger_positions_m[1]
    }

    /// The TCP position.
    pub fn tcp_point(&self) -> Point3<f64> {
        Point3::from(self.world_from_tcp.translation.vector)
    }

    /// Whether the robot touched any geometry of `entity` (optionally only of `link`).
    pub fn robot_touches(&self, entity: &str, link: Option<&str>) -> bool {
        self.contacts
            .iter()
            .any(|c| c.a.is_robot() && c.b.model == entity && link.is_none_or(|l| c.b.link == l))
    }
}

/// The result of one simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    pub status: SimStatus,
    /// Recording rate, frames per second.
    pub rate_hz: f64,
    /// The plant's step, s.
    pub time_step_s: f64,
    /// Simulated time (trajectory plus settling, less when diverged), s.
    pub sim_time_s: f64,
    /// Wall-clock time of the simulation call (building the plant the first time included), s.
    pub wall_time_s: f64,
    /// When the trajectory ended (the settling phase follows), s.
    pub trajectory_end_s: f64,
    pub frames: Vec<RolloutFrame>,
}

impl Rollout {
    /// The rollout's first frames, up to simulated time `end_s` (its frame at or before `end_s` included;
    /// at least the first frame); the simulated time is cut there too.
    pub fn until(&self, end_s: f64) -> Rollout {
        let n = self.frames.partition_point(|f| f.time_s <= end_s).max(1);
        let frames: Vec<RolloutFrame> = self.frames.iter().take(n).cloned().collect();
        Rollout {
            status: self.status.clone(),
            rate_hz: self.rate_hz,
            time_step_s: self.time_step_s,
            sim_time_s: frames.last().map_or(0.0, |f| f.time_s).min(self.sim_time_s),
            wall_time_s: self.wall_time_s,
            trajectory_end_s: self.trajectory_end_s,
            frames,
        }
    }

    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_time_s > 0.0 {
            self.sim_time_s / self.wall_time_s
        } else {
            f64::INFINITY
        }
    }

    /// The last frame, if any.
    pub fn last(&self) -> Option<&RolloutFrame> {
        self.frames.last()
    }
}
