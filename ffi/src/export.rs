//! Dataset export: drives the streaming writers of `knowdemo_bridge.export` (LeRobot v3.0/v2.1, robomimic
//! HDF5) from Rust. A writer is opened with a JSON dataset description, takes one episode at a time as
//! numpy arrays built from Rust slices (no JSON for the per-frame data), and is finished or aborted.

use std::path::{Path, PathBuf};

use numpy::PyArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{import_bridge_module, Bridge, BridgeError, CallError};

/// The Python module the calls land in.
const MODULE: &str = "export.embedded";

/// The row-major data of one array, in the dtype it crosses as.
#[derive(Debug, Clone, Copy)]
pub enum ArrayData<'a> {
    /// `float32`.
    F32(&'a [f32]),
    /// `float64`.
    F64(&'a [f64]),
    /// `uint8` (images).
    U8(&'a [u8]),
    /// `int64`.
    I64(&'a [i64]),
    /// `bool`.
    Bool(&'a [bool]),
}

impl ArrayData<'_> {
    fn len(&self) -> usize {
        match self {
            ArrayData::F32(d) => d.len(),
            ArrayData::F64(d) => d.len(),
            ArrayData::U8(d) => d.len(),
            ArrayData::I64(d) => d.len(),
            ArrayData::Bool(d) => d.len(),
        }
    }
}

/// One array of an episode: its place in the episode dict (nested keys joined by `/`, e.g.
/// `observation.state`, `obs/robot0_joint_pos`, `datagen_info/object_poses/cup`), shape and data.
#[derive(Debug, Clone)]
pub struct NamedArray<'a> {
    pub path: String,
    pub shape: Vec<usize>,
    pub data: ArrayData<'a>,
}

fn to_numpy<'py>(
    py: Python<'py>,
    call: &str,
    array: &NamedArray<'_>,
) -> Result<Bound<'py, PyAny>, CallError> {
    let count: usize = array.shape.iter().product();
    if count != array.data.len() {
        return Err(BridgeError::Argument {
            call: call.to_string(),
            message: format!(
                "{}: {} values for shape {:?}",
                array.path,
                array.data.len(),
                array.shape
            ),
        }
        .into());
    }
    let shape = array.shape.as_slice();
    Ok(match array.data {
        ArrayData::F32(d) => numpy::PyArray1::from_slice(py, d)
            .reshape(shape)?
            .into_any(),
        ArrayData::F64(d) => numpy::PyArray1::from_slice(py, d)
            .reshape(shape)?
            .into_any(),
        ArrayData::U8(d) => numpy::PyArray1::from_slice(py, d)
            .reshape(shape)?
            .into_any(),
        ArrayData::I64(d) => numpy::PyArray1::from_slice(py, d)
            .reshape(shape)?
            .into_any(),
        ArrayData::Bool(d) => numpy::PyArray1::from_slice(py, d)
            .reshape(shape)?
            .into_any(),
    })
}

fn json_to_py<'py>(
    py: Python<'py>,
    call: &str,
    value: &serde_json::Value,
) -> Result<Bound<'py, PyAny>, CallError> {
    let text = serde_json::to_string(value).map_err(|e| BridgeError::Argument {
        call: call.to_string(),
        message: format!("does not serialise: {e}"),
    })?;
    Ok(py
        .import("json")?
        .getattr("loads")?
        .call1((text.as_str(),))?)
}

/// An open export: a Python writer whose output is staged beside its destination until
/// [`finish`](Self::finish). Dropping it without finishing or aborting leaves the staged output behind:
/// callers abort on their own errors.
pub struct ExportWriter {
    writer: Py<PyAny>,
}

impl ExportWriter {
    /// Opens a writer: `target` is `lerobot` (with `version` `v3.0` or `v2.1`) or `robomimic`; `dataset` is
    /// the writer's dataset description (`knowdemo_bridge.export`'s docstring). Raises (as
    /// [`BridgeError::Python`]) `DestinationNotEmpty` or `InputError` from the writer.
    pub fn open(
        bridge: &Bridge,
        target: &str,
        out: &Path,
        dataset: &serde_json::Value,
        version: &str,
    ) -> Result<Self, BridgeError> {
        const CALL: &str = "export.open";
        let writer = bridge.call(CALL, |py| {
            let m = import_bridge_module(py, MODULE)?;
            let description = json_to_py(py, CALL, dataset)?;
            let out = out.to_string_lossy().into_owned();
            let w = m
                .getattr("open_writer")?
                .call1((target, out, description, version))?;
            Ok(w.unbind())
        })?;
        Ok(Self { writer })
    }

    /// Checks and writes one episode: `scalars` are its non-array entries (`task`, `split`), `arrays` its
    /// arrays by path. An error aborts the whole export (the writer removes its staged output).
    pub fn add_episode(
        &self,
        bridge: &Bridge,
        scalars: &serde_json::Value,
        arrays: &[NamedArray<'_>],
    ) -> Result<(), BridgeError> {
        const CALL: &str = "export.episode";
        bridge.call(CALL, |py| {
            let m = import_bridge_module(py, MODULE)?;
            let dict = PyDict::new(py);
            for array in arrays {
                dict.set_item(array.path.as_str(), to_numpy(py, CALL, array)?)?;
            }
            let scalars = json_to_py(py, CALL, scalars)?;
            m.getattr("add_episode")?
                .call1((self.writer.bind(py), scalars, dict))?;
            Ok(())
        })
    }

    /// Completes the files and renames the staged output to the destination; returns the destination.
    pub fn finish(self, bridge: &Bridge) -> Result<PathBuf, BridgeError> {
        const CALL: &str = "export.finish";
        bridge.call(CALL, |py| {
            let out = self.writer.bind(py).call_method0("finish")?;
            let text: String = out.str()?.extract()?;
            Ok(PathBuf::from(text))
        })
    }

    /// Drops everything written so far; the destination stays as it was.
    pub fn abort(self, bridge: &Bridge) -> Result<(), BridgeError> {
        const CALL: &str = "export.abort";
        bridge.call(CALL, |py| {
            self.writer.bind(py).call_method0("abort")?;
            Ok(())
        })
    }
}
