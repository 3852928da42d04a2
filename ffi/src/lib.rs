//! `knowdemo-ffi`: the only crate of knowdemo that links pyo3.
//!
//! It starts the embedded CPython on the project's venv (`<root>/.venv`, or `$VIRTUAL_ENV` when set), and
//! every call into Python goes through one choke point, [`Bridge::call`], which times the call, honours
//! Ctrl-C and maps Python exceptions (with type, message and traceback) to [`BridgeError`]. A Drake assertion
//! arrives as `SystemExit`: it becomes an error, never the end of the process.
//!
//! The typed, batched calls live in [`kinematics`] (forward kinematics, Jacobians, IK), [`collision`]
//! (self and world collision, minimum distance) and [`json`] (structured requests for planning, simulation
//! and rendering). Arrays cross as numpy `float64` arrays whose shape and dtype are checked on the way back.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use numpy::PyArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyModule;

pub mod collision;
pub mod json;
pub mod kinematics;
pub mod planning;

pub use pyo3;

/// The project root the crate was built in (holds `.venv`, `python_bridge` and `models`).
pub const PROJECT_ROOT: &str = env!("KNOWDEMO_ROOT");
/// The `major.minor` Python version the crate was linked against.
pub const PYTHON_VERSION: &str = env!("KNOWDEMO_PY_VERSION");

/// What can go wrong at the Rust/Python boundary.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The venv directory or its interpreter is missing.
    #[error("no Python venv at {path}: {hint}")]
    VenvMissing { path: PathBuf, hint: String },
    /// The venv was made with another Python than the one this binary links.
    #[error(
        "the venv at {path} is Python {found}, but knowdemo was built for Python {expected}; \
         remove it and run scripts/setup"
    )]
    WrongPython {
        path: PathBuf,
        found: String,
        expected: String,
    },
    /// The interpreter could not be initialised.
    #[error("could not start the embedded Python on {path}: {message}")]
    Init { path: PathBuf, message: String },
    /// The bridge package or a dependency cannot be imported.
    #[error("cannot import {module} in the venv {venv}: {message}\n  fix: run scripts/setup")]
    Import {
        module: String,
        venv: PathBuf,
        message: String,
    },
    /// A Python exception inside a call.
    #[error("{call}: Python raised {py_type}: {message}\n{traceback}")]
    Python {
        call: String,
        py_type: String,
        message: String,
        traceback: String,
    },
    /// The user pressed Ctrl-C.
    #[error("interrupted (Ctrl-C)")]
    Interrupted,
    /// An array that came back from Python has the wrong shape or dtype.
    #[error("{call}: expected {expected}, got {got}")]
    Shape {
        call: String,
        expected: String,
        got: String,
    },
    /// An argument handed to the bridge is inconsistent (for example a flat array not divisible by 7).
    #[error("{call}: {message}")]
    Argument { call: String, message: String },
}

impl BridgeError {
    /// The Python exception type, when the error came from a Python exception.
    pub fn python_type(&self) -> Option<&str> {
        match self {
            BridgeError::Python { py_type, .. } => Some(py_type),
            _ => None,
        }
    }

    /// A short reason, fit for counting failures by kind (`python:RuntimeError`, `interrupted`, ...).
    pub fn reason(&self) -> String {
        match self {
            BridgeError::Python { py_type, .. } => format!("python:{py_type}"),
            BridgeError::Interrupted => "interrupted".into(),
            BridgeError::Shape { .. } => "bridge:shape".into(),
            BridgeError::Argument { .. } => "bridge:argument".into(),
            BridgeError::VenvMissing { .. }
            | BridgeError::WrongPython { .. }
            | BridgeError::Init { .. }
            | BridgeError::Import { .. } => "bridge:environment".into(),
        }
    }
}

/// Count and total time of the calls of one name.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct CallStat {
    pub calls: u64,
    pub total_s: f64,
}

/// Where the interpreter runs from.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Environment {
    pub venv: PathBuf,
    pub python: PathBuf,
    pub bridge_dir: PathBuf,
    pub python_version: String,
}

/// The embedded interpreter. One per process, started on first use by [`Bridge::get`].
pub struct Bridge {
    env: Environment,
    stats: Mutex<BTreeMap<&'static str, CallStat>>,
}

static BRIDGE: OnceLock<Result<Bridge, String>> = OnceLock::new();
static INIT_ERROR: Mutex<Option<BridgeError>> = Mutex::new(None);

/// The venv the bridge will use: `$VIRTUAL_ENV` when set, otherwise `<root>/.venv`.
pub fn venv_path() -> PathBuf {
    match std::env::var_os("VIRTUAL_ENV") {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => Path::new(PROJECT_ROOT).join(".venv"),
    }
}

fn venv_version(venv: &Path) -> Option<String> {
    let cfg = std::fs::read_to_string(venv.join("pyvenv.cfg")).ok()?;
    cfg.lines().find_map(|line| {
        let (key, value) = line.split_once('=')?;
        let key = key.trim();
        (key == "version" || key == "version_info").then(|| value.trim().to_string())
    })
}

fn check_venv(venv: &Path) -> Result<PathBuf, BridgeError> {
    if !venv.is_dir() {
        return Err(BridgeError::VenvMissing {
            path: venv.to_path_buf(),
            hint: "run scripts/setup (or `make setup`) to create it, or point VIRTUAL_ENV at one"
                .into(),
        });
    }
    let python = venv.join("bin").join("python");
    if !python.exists() {
        return Err(BridgeError::VenvMissing {
            path: venv.to_path_buf(),
            hint: format!(
                "{} is missing: the venv is broken; remove it and run scripts/setup",
                python.display()
            ),
        });
    }
    let Some(found) = venv_version(venv) else {
        return Err(BridgeError::VenvMissing {
            path: venv.to_path_buf(),
            hint: "pyvenv.cfg is missing or has no version: the venv is broken; remove it and run scripts/setup"
                .into(),
        });
    };
    let major_minor: String = found.split('.').take(2).collect::<Vec<_>>().join(".");
    if major_minor != PYTHON_VERSION {
        return Err(BridgeError::WrongPython {
            path: venv.to_path_buf(),
            found,
            expected: PYTHON_VERSION.into(),
        });
    }
    Ok(python)
}

/// The process-wide lock of [`Bridge::call`], held by the outermost call of a thread.
static CALL_LOCK: Mutex<()> = Mutex::new(());

thread_local! {
    /// How deep this thread is in [`Bridge::call`] (nested calls do not take the lock again).
    static CALL_DEPTH: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// A held [`CALL_LOCK`] (or nothing, inside a nested call); releases it when dropped.
struct CallLock(Option<std::sync::MutexGuard<'static, ()>>);

impl CallLock {
    fn take() -> CallLock {
        let outermost = CALL_DEPTH.with(|d| {
            let depth = d.get();
            d.set(depth + 1);
            depth == 0
        });
        // A poisoned lock only means another thread panicked inside a call; the lock itself is fine.
        CallLock(outermost.then(|| CALL_LOCK.lock().unwrap_or_else(|e| e.into_inner())))
    }
}

impl Drop for CallLock {
    fn drop(&mut self) {
        self.0.take();
        CALL_DEPTH.with(|d| d.set(d.get().saturating_sub(1)));
    }
}

/// Initialises CPython with `program_name = <venv>/bin/python` so that `sys.prefix` is the venv and its
/// `.pth` files (cmeel's, which makes Pinocchio importable) are processed, then releases the GIL.
#[allow(unsafe_code, reason = "CPython's PyConfig initialisation API")]
fn init_interpreter(python: &Path) -> Result<(), String> {
    use pyo3::ffi;
    let program = CString::new(python.as_os_str().as_encoded_bytes()).map_err(|e| e.to_string())?;
    // SAFETY: the PyConfig API is used as CPython documents: init, set, initialise, clear; all before any
    // other Python call, on this thread.
    unsafe {
        if ffi::Py_IsInitialized() != 0 {
            return Ok(());
        }
        let mut config = std::mem::MaybeUninit::<ffi::PyConfig>::uninit();
        ffi::PyConfig_InitPythonConfig(config.as_mut_ptr());
        let mut config = config.assume_init();
        let status =
            ffi::PyConfig_SetBytesString(&mut config, &mut config.program_name, program.as_ptr());
        if ffi::PyStatus_Exception(status) != 0 {
            ffi::PyConfig_Clear(&mut config);
            return Err(status_message(&status));
        }
        let status = ffi::Py_InitializeFromConfig(&config);
        ffi::PyConfig_Clear(&mut config);
        if ffi::PyStatus_Exception(status) != 0 {
            return Err(status_message(&status));
        }
        // Release the GIL so that `Python::attach` works from here on.
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether the user pressed Ctrl-C since the bridge started. Long runs check this between work items, so
/// that an interrupt is honoured even when the `KeyboardInterrupt` it raised was reported as some other
/// failure of the call it interrupted.
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst)
}

#[allow(
    unsafe_code,
    reason = "a signal handler calling async-signal-safe C functions"
)]
extern "C" fn on_sigint(signum: libc::c_int) {
    if INTERRUPTED.swap(true, std::sync::atomic::Ordering::SeqCst) {
        // A second Ctrl-C: stop now. Files are written atomically, so nothing half-written stays.
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(130) };
    }
    // SAFETY: PyErr_SetInterruptEx is async-signal-safe (CPython documents it for signal handlers); it
    // makes the interpreter raise KeyboardInterrupt at its next check, as Python's own handler would.
    unsafe {
        pyo3::ffi::PyErr_SetInterruptEx(signum);
    }
}

/// Replaces Python's SIGINT handler with one that also records the interrupt for [`interrupted`].
#[allow(unsafe_code, reason = "sigaction")]
fn install_interrupt_handler() {
    // SAFETY: a plain sigaction with an async-signal-safe handler, installed once after initialisation.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_sigint as extern "C" fn(libc::c_int) as usize;
        libc::sigemptyset(&mut action.sa_mask);
        action.sa_flags = libc::SA_RESTART;
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
    }
}

#[allow(unsafe_code, reason = "reading CPython's C status message")]
fn status_message(status: &pyo3::ffi::PyStatus) -> String {
    if status.err_msg.is_null() {
        return "unknown initialisation error".into();
    }
    // SAFETY: err_msg is a NUL-terminated static C string when set.
    unsafe { std::ffi::CStr::from_ptr(status.err_msg) }
        .to_string_lossy()
        .into_owned()
}

impl Bridge {
    /// The process's bridge, started on the first call. Errors (missing venv, wrong Python, missing
    /// packages) are returned on every call, with how to fix them.
    pub fn get() -> Result<&'static Bridge, BridgeError> {
        let result = BRIDGE.get_or_init(|| match Bridge::start() {
            Ok(b) => Ok(b),
            Err(e) => {
                let text = e.to_string();
                if let Ok(mut slot) = INIT_ERROR.lock() {
                    *slot = Some(e);
                }
                Err(text)
            }
        });
        match result {
            Ok(b) => Ok(b),
            Err(text) => Err(INIT_ERROR
                .lock()
                .ok()
                .and_then(|mut slot| slot.take())
                .unwrap_or_else(|| BridgeError::Init {
                    path: venv_path(),
                    message: text.clone(),
                })),
        }
    }

    fn start() -> Result<Bridge, BridgeError> {
        let venv = venv_path();
        let python = check_venv(&venv)?;
        init_interpreter(&python).map_err(|message| BridgeError::Init {
            path: venv.clone(),
            message,
        })?;
        install_interrupt_handler();
        let bridge_dir = Path::new(PROJECT_ROOT).join("python_bridge");
        let env = Environment {
            venv: venv.clone(),
            python,
            bridge_dir: bridge_dir.clone(),
            python_version: String::new(),
        };
        let mut bridge = Bridge {
            env,
            stats: Mutex::new(BTreeMap::new()),
        };
        let version = Python::attach(|py| -> Result<String, BridgeError> {
            let sys = py
                .import("sys")
                .map_err(|e| python_error(py, "startup", e))?;
            let path = sys
                .getattr("path")
                .map_err(|e| python_error(py, "startup", e))?;
            path.call_method1("insert", (0, bridge_dir.to_string_lossy().as_ref()))
                .map_err(|e| python_error(py, "startup", e))?;
            let version: String = sys
                .getattr("version")
                .and_then(|v| v.extract())
                .map_err(|e| python_error(py, "startup", e))?;
            py.import("knowdemo_bridge")
                .map_err(|e| BridgeError::Import {
                    module: "knowdemo_bridge".into(),
                    venv: venv.clone(),
                    message: python_error(py, "import", e).to_string(),
                })?;
            Ok(version
                .split_whitespace()
                .next()
                .unwrap_or_default()
                .to_string())
        })?;
        bridge.env.python_version = version;
        Ok(bridge)
    }

    /// Where the interpreter runs from.
    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// The one choke point for every call into Python. `name` labels the call in the statistics and in
    /// errors; `f` runs with the GIL held. Checks for Ctrl-C before the call and maps every exception
    /// (`SystemExit` and `KeyboardInterrupt` included) to a [`BridgeError`].
    ///
    /// Calls from different threads run one at a time (a process-wide lock, taken before the GIL and
    /// re-entrant on one thread): pydrake releases the GIL inside long native calls (a simulation's
    /// `AdvanceTo`), and native Drake/VTK work from two threads at once crashed a test binary (SIGSEGV)
    /// whose tests simulate and render in parallel.
    pub fn call<R>(
        &self,
        name: &'static str,
        f: impl for<'py> FnOnce(Python<'py>) -> Result<R, CallError>,
    ) -> Result<R, BridgeError> {
        let _serial = CallLock::take();
        Python::attach(|py| {
            if let Err(e) = py.check_signals() {
                return Err(python_error(py, name, e));
            }
            let start = Instant::now();
            let result = f(py);
            self.record(name, start.elapsed());
            result.map_err(|e| match e {
                CallError::Py(e) => python_error(py, name, e),
                CallError::Bridge(b) => b,
            })
        })
    }

    fn record(&self, name: &'static str, elapsed: Duration) {
        if let Ok(mut stats) = self.stats.lock() {
            let s = stats.entry(name).or_default();
            s.calls += 1;
            s.total_s += elapsed.as_secs_f64();
        }
    }

    /// Calls and time per call name since start (or the last [`Bridge::reset_stats`]).
    pub fn stats(&self) -> BTreeMap<&'static str, CallStat> {
        self.stats.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Total seconds spent inside Python since start (or the last reset).
    pub fn python_seconds(&self) -> f64 {
        self.stats().values().map(|s| s.total_s).sum()
    }

    /// Clears the call statistics.
    pub fn reset_stats(&self) {
        if let Ok(mut stats) = self.stats.lock() {
            stats.clear();
        }
    }

    /// An empty call through the choke point (for measuring the boundary's overhead).
    pub fn noop(&self) -> Result<(), BridgeError> {
        self.call("noop", |_py| Ok(()))
    }
}

/// An error inside a call closure: a Python exception, or a conversion problem found on the Rust side.
#[derive(Debug)]
pub enum CallError {
    Py(PyErr),
    Bridge(BridgeError),
}

impl From<PyErr> for CallError {
    fn from(e: PyErr) -> Self {
        CallError::Py(e)
    }
}

impl From<BridgeError> for CallError {
    fn from(e: BridgeError) -> Self {
        CallError::Bridge(e)
    }
}

/// Imports `knowdemo_bridge.<module>` (cached by Python's import system).
pub fn import_bridge_module<'py>(py: Python<'py>, module: &str) -> PyResult<Bound<'py, PyModule>> {
    py.import(format!("knowdemo_bridge.{module}").as_str())
}

/// Maps a Python exception to a [`BridgeError`], formatting the traceback with the `traceback` module
/// (never CPython's printer, which exits the process on `SystemExit`).
fn python_error(py: Python<'_>, call: &str, err: PyErr) -> BridgeError {
    let py_type = err
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "<unknown>".into());
    if py_type == "KeyboardInterrupt" {
        return BridgeError::Interrupted;
    }
    let value = err.value(py);
    let message = value
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "<unprintable>".into());
    let tb = err.traceback(py);
    let traceback = py
        .import("traceback")
        .and_then(|m| {
            m.getattr("format_exception")?
                .call1((err.get_type(py), value, tb))
        })
        .and_then(|lines| lines.extract::<Vec<String>>())
        .map(|lines| lines.concat())
        .unwrap_or_default();
    BridgeError::Python {
        call: call.to_string(),
        py_type,
        message,
        traceback,
    }
}

/// Checks an array's shape against an expected one (`None` = any length on that axis).
pub fn check_shape(
    call: &str,
    got: &[usize],
    expected: &[Option<usize>],
) -> Result<(), BridgeError> {
    let ok = got.len() == expected.len()
        && got
            .iter()
            .zip(expected)
            .all(|(g, e)| e.is_none_or(|e| e == *g));
    if ok {
        Ok(())
    } else {
        let fmt = |e: &Option<usize>| e.map(|v| v.to_string()).unwrap_or_else(|| "N".into());
        Err(BridgeError::Shape {
            call: call.to_string(),
            expected: format!(
                "float64 array of shape ({})",
                expected.iter().map(fmt).collect::<Vec<_>>().join(", ")
            ),
            got: format!("shape {got:?}"),
        })
    }
}

/// Extracts a float64 numpy array of the expected shape as (shape, row-major data).
pub fn extract_f64(
    call: &str,
    obj: &Bound<'_, PyAny>,
    expected: &[Option<usize>],
) -> Result<(Vec<usize>, Vec<f64>), CallError> {
    let array = obj
        .cast::<numpy::PyArrayDyn<f64>>()
        .map_err(|_| BridgeError::Shape {
            call: call.to_string(),
            expected: "a float64 numpy array".into(),
            got: obj
                .getattr("dtype")
                .and_then(|d| d.str().map(|s| s.to_string()))
                .map(|d| format!("dtype {d}"))
                .unwrap_or_else(|_| {
                    obj.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_else(|_| "?".into())
                }),
        })?;
    let readonly = array.try_readonly().map_err(|e| BridgeError::Argument {
        call: call.to_string(),
        message: e.to_string(),
    })?;
    let view = readonly.as_array();
    let shape = view.shape().to_vec();
    check_shape(call, &shape, expected)?;
    let data = match view.as_slice() {
        Some(contiguous) => contiguous.to_vec(),
        None => view.iter().copied().collect(),
    };
    Ok((shape, data))
}

/// Extracts a bool numpy array of the expected shape.
pub fn extract_bool(
    call: &str,
    obj: &Bound<'_, PyAny>,
    expected: &[Option<usize>],
) -> Result<Vec<bool>, CallError> {
    let array = obj
        .cast::<numpy::PyArrayDyn<bool>>()
        .map_err(|_| BridgeError::Shape {
            call: call.to_string(),
            expected: "a bool numpy array".into(),
            got: "another type".into(),
        })?;
    let readonly = array.try_readonly().map_err(|e| BridgeError::Argument {
        call: call.to_string(),
        message: e.to_string(),
    })?;
    let view = readonly.as_array();
    check_shape(call, view.shape(), expected)?;
    Ok(view.iter().copied().collect())
}

/// A row-major (rows x cols) float64 numpy array built from a flat slice.
pub fn array2<'py>(
    py: Python<'py>,
    call: &str,
    data: &[f64],
    cols: usize,
) -> Result<Bound<'py, numpy::PyArray2<f64>>, CallError> {
    use numpy::PyArrayMethods;
    if cols == 0 || data.len() % cols != 0 {
        return Err(BridgeError::Argument {
            call: call.to_string(),
            message: format!("{} values are not rows of {cols}", data.len()),
        }
        .into());
    }
    let flat = numpy::PyArray1::from_slice(py, data);
    Ok(flat.reshape([data.len() / cols, cols])?)
}
