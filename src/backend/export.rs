//! Dataset export through the bridge: the streaming writers of `knowdemo_bridge.export` (LeRobot v3.0 and
//! v2.1, robomimic HDF5), fed one episode at a time with arrays that cross as numpy arrays.

use std::path::{Path, PathBuf};

pub use knowdemo_ffi::export::{ArrayData, NamedArray};

use super::{Backend, BackendError};

/// An open export (see [`Backend::open_export`]). Finish or abort it: dropping it leaves the writer's
/// staged output (a hidden sibling of the destination) behind.
pub struct ExportWriter {
    inner: knowdemo_ffi::export::ExportWriter,
    backend: Backend,
}

impl Backend {
    /// Opens a `target` writer (`lerobot` with `version` `v3.0`/`v2.1`, or `robomimic`) for `out` with the
    /// writer's `dataset` description.
    pub fn open_export(
        &self,
        target: &str,
        out: &Path,
        dataset: &serde_json::Value,
        version: &str,
    ) -> Result<ExportWriter, BackendError> {
        let inner =
            knowdemo_ffi::export::ExportWriter::open(self.bridge, target, out, dataset, version)?;
        Ok(ExportWriter {
            inner,
            backend: *self,
        })
    }
}

impl ExportWriter {
    /// Writes one episode: its non-array entries and its arrays by path. On error the export is aborted.
    pub fn add_episode(
        &self,
        scalars: &serde_json::Value,
        arrays: &[NamedArray<'_>],
    ) -> Result<(), BackendError> {
        Ok(self
            .inner
            .add_episode(self.backend.bridge, scalars, arrays)?)
    }

    /// Completes the export and moves it to its destination; returns the destination.
    pub fn finish(self) -> Result<PathBuf, BackendError> {
        Ok(self.inner.finish(self.backend.bridge)?)
    }

    /// Drops the staged output.
    pub fn abort(self) -> Result<(), BackendError> {
        Ok(self.inner.abort(self.backend.bridge)?)
    }
}
