//! The complete-task planner's backend: Drake's collision checker over the scene
//! (`knowdemo_bridge.planning`), Pinocchio IK and FK, and toppra, all through the bridge.

use nalgebra::Isometry3;

use super::{pose7, Backend, BackendError, TimingBackend};
use crate::plan::freespace::ArmQ;
use crate::plan::request::PlanRequest;
use crate::plan::task::{TaskBackend, WorldState};
use crate::plan::timing::{SolverFailure, ToppraRequest, ToppraResponse, ToppraSolver};

const TCP: &str = "panda_hand_tcp";

/// [`TaskBackend`] on the real stack. One planning world per scene file is kept open in Python and reused
/// for every candidate (a new layout only moves bodies).
pub struct DrakeTaskBackend {
    backend: Backend,
    timing: TimingBackend,
    world: Option<u64>,
}

impl DrakeTaskBackend {
    /// Starts the bridge.
    pub fn start() -> Result<DrakeTaskBackend, BackendError> {
        let backend = Backend::start()?;
        let timing = TimingBackend::connect().map_err(|f| BackendError {
            source: knowdemo_ffi::BridgeError::Init {
                path: knowdemo_ffi::venv_path(),
                message: f.message,
            },
        })?;
        Ok(DrakeTaskBackend {
            backend,
            timing,
            world: None,
        })
    }

    /// The general backend.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    fn world(&self) -> Result<u64, BackendError> {
        self.world.ok_or_else(|| BackendError {
            source: knowdemo_ffi::BridgeError::Argument {
                call: "planning".into(),
                message: "no planning world is open".into(),
            },
        })
    }
}

impl ToppraSolver for DrakeTaskBackend {
    fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
        self.timing.toppra(request)
    }
}

impl TaskBackend for DrakeTaskBackend {
    type Error = BackendError;

    fn open(&mut self, request: &PlanRequest) -> Result<(), BackendError> {
        let out = self.backend.call_json(
            "planning.open_world",
            "planning",
            "open_world",
            &serde_json::json!({"scene": request.scene, "layout": request.layout}),
        )?;
        self.world = out["world"].as_u64();
        self.world()?;
        Ok(())
    }

    fn set_state(&mut self, state: &WorldState) -> Result<(), BackendError> {
        let world = self.world()?;
        let poses: serde_json::Map<String, serde_json::Value> = state
            .poses
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::json!(pose7(v))))
            .collect();
        let attached = state.attached.as_ref().map(
            |(entity, pose)| serde_json::json!({"entity": entity, "hand_from_object": pose7(pose)}),
        );
        self.backend.call_json(
            "planning.set_state",
            "planning",
            "set_state",
            &serde_json::json!({
                "world": world,
                "joints": state.joints,
                "poses": poses,
                "fingers": state.fingers_m,
                "attached": attached,
                "allowed": state.allowed,
                "touching": state.touching,
                "padding": state.padding_m,
            }),
        )?;
        Ok(())
    }

    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, BackendError> {
        let world = self.world()?;
        let flat: Vec<f64> = qs.iter().flatten().copied().collect();
        Ok(knowdemo_ffi::planning::check(
            self.backend.bridge(),
            world,
            &flat,
            None,
        )?)
    }

    fn free_moving(
        &mut self,
        qs: &[ArmQ],
        joint: &str,
        values: &[f64],
    ) -> Result<Vec<bool>, BackendError> {
        let world = self.world()?;
        let flat: Vec<f64> = qs.iter().flatten().copied().collect();
        let names = [joint.to_string()];
        Ok(knowdemo_ffi::planning::check(
            self.backend.bridge(),
            world,
            &flat,
            Some((&names, values)),
        )?)
    }

    fn tcp(&mut self, qs: &[ArmQ]) -> Result<Vec<Isometry3<f64>>, BackendError> {
        Ok(self
            .backend
            .fk(&[TCP], qs)?
            .into_iter()
            .filter_map(|p| p.first().copied())
            .collect())
    }

    fn ik_sequence(
        &mut self,
        targets: &[Isometry3<f64>],
        seed: &ArmQ,
    ) -> Result<Vec<(ArmQ, bool)>, BackendError> {
        let t: Vec<[f64; 16]> = targets.iter().map(super::row_major_from_isometry).collect();
        let sol = knowdemo_ffi::kinematics::ik_sequence(self.backend.bridge(), TCP, &t, seed)?;
        Ok(sol
            .q
            .iter()
            .zip(sol.solved)
            .map(|(q, ok)| (std::array::from_fn(|i| q[i]), ok))
            .collect())
    }

    fn path_clear(
        &mut self,
        path: &[ArmQ],
        max_step_m: f64,
    ) -> Result<(bool, usize, Option<ArmQ>), BackendError> {
        let world = self.world()?;
        let flat: Vec<f64> = path.iter().flatten().copied().collect();
        let r = knowdemo_ffi::planning::path_clear(
            self.backend.bridge(),
            world,
            &flat,
            max_step_m,
            &crate::plan::freespace::SWEEP_RADII_M,
        )?;
        Ok((r.free, r.evaluations, r.colliding))
    }

    fn min_clearance(
        &mut self,
        qs: &[ArmQ],
        influence_m: f64,
    ) -> Result<Option<f64>, BackendError> {
        if qs.is_empty() {
            return Ok(None);
        }
        let world = self.world()?;
        let out = self.backend.call_json(
            "planning.min_clearance",
            "planning",
            "min_clearance",
            &serde_json::json!({"world": world, "q": qs, "influence": influence_m}),
        )?;
        Ok(out["min_clearance_m"].as_f64())
    }

    fn is_interrupt(error: &BackendError) -> bool {
        error.is_interrupt()
    }

    fn explain(&mut self, q: &ArmQ) -> Option<String> {
        let world = self.world?;
        let out = self
            .backend
            .call_json(
                "planning.colliding",
                "planning",
                "colliding",
                &serde_json::json!({"world": world, "q": q}),
            )
            .ok()?;
        let pairs: Vec<String> = out["pairs"]
            .as_array()?
            .iter()
            .filter_map(|p| Some(format!("{} x {}", p.get(0)?.as_str()?, p.get(1)?.as_str()?)))
            .collect();
        Some(pairs.join(", "))
    }

    fn ik_seeds(
        &mut self,
        target: &Isometry3<f64>,
        seeds: &[ArmQ],
    ) -> Result<Vec<(ArmQ, bool)>, BackendError> {
        let targets = vec![*target; seeds.len()];
        self.backend.ik(TCP, &targets, seeds)
    }

    /// Stops a stalled solve early (`knowdemo_ffi::kinematics::ik_stop_stalled`).
    fn project_ik(
        &mut self,
        target: &Isometry3<f64>,
        seed: &ArmQ,
    ) -> Result<Option<ArmQ>, BackendError> {
        let t = [super::row_major_from_isometry(target)];
        let sol =
            knowdemo_ffi::kinematics::ik_stop_stalled(self.backend.bridge(), TCP, &t, seed, 7)?;
        Ok(sol
            .q
            .first()
            .zip(sol.solved.first())
            .and_then(|(q, ok)| ok.then(|| std::array::from_fn(|i| q[i]))))
    }
}
