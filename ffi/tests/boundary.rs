//! The choke point against the real interpreter: exceptions (SystemExit included) become errors with type,
//! message and traceback; shapes and dtypes are checked; statistics count calls.

use knowdemo_ffi::pyo3::prelude::*;
use knowdemo_ffi::{collision, kinematics, Bridge, BridgeError, CallError};

fn bridge() -> &'static Bridge {
    match Bridge::get() {
        Ok(b) => b,
        Err(e) => panic!("the bridge must start in tests (run scripts/setup): {e}"),
    }
}

#[test]
fn interpreter_runs_on_the_project_venv() {
    let b = bridge();
    let prefix: String = b
        .call("test.prefix", |py| {
            Ok(py.import("sys")?.getattr("prefix")?.extract::<String>()?)
        })
        .unwrap();
    assert_eq!(std::path::PathBuf::from(prefix), b.environment().venv);
    // cmeel.pth was processed: pinocchio imports.
    b.call("test.import", |py| {
        Ok(py.import("pinocchio").map(|_| ())?)
    })
    .unwrap();
}

#[test]
fn system_exit_is_an_error_not_the_end_of_the_process() {
    let b = bridge();
    let err = b
        .call("test.exit", |py| {
            Ok(py.run(c"raise SystemExit(3)", None, None)?)
        })
        .unwrap_err();
    assert_eq!(err.python_type(), Some("SystemExit"));
    // Still alive and usable.
    b.noop().unwrap();
}

#[test]
fn python_exceptions_carry_type_message_and_traceback() {
    let b = bridge();
    let err = kinematics::fk(b, &["no_such_frame"], &[0.0; 7], 7).unwrap_err();
    match &err {
        BridgeError::Python {
            call,
            py_type,
            message,
            traceback,
        } => {
            assert_eq!(call, "kinematics.fk");
            assert_eq!(py_type, "ValueError");
            assert!(message.contains("no_such_frame"), "{message}");
            assert!(traceback.contains("robot.py"), "{traceback}");
        }
        other => panic!("expected a Python error, got {other:?}"),
    }
    assert_eq!(err.reason(), "python:ValueError");
}

#[test]
fn wrong_dtype_or_shape_from_python_is_a_shape_error() {
    let b = bridge();
    let err = b
        .call("test.dtype", |py| {
            let np = py.import("numpy")?;
            let arr = np
                .getattr("zeros")?
                .call1((3,))?
                .call_method1("astype", ("int64",))?;
            let _ = knowdemo_ffi::extract_f64("test.dtype", &arr, &[Some(3)])?;
            Ok::<_, CallError>(())
        })
        .unwrap_err();
    assert!(matches!(err, BridgeError::Shape { .. }), "{err:?}");
    let err = b
        .call("test.shape", |py| {
            let np = py.import("numpy")?;
            let arr = np.getattr("zeros")?.call1(((2, 3),))?;
            let _ = knowdemo_ffi::extract_f64("test.shape", &arr, &[Some(2), Some(4)])?;
            Ok::<_, CallError>(())
        })
        .unwrap_err();
    assert!(err.to_string().contains("(2, 4)"), "{err}");
}

#[test]
fn bad_arguments_are_rejected_before_python() {
    let b = bridge();
    let err = kinematics::fk(b, &["panda_hand"], &[0.0; 8], 7).unwrap_err();
    assert!(matches!(err, BridgeError::Argument { .. }), "{err:?}");
    let err = collision::check(b, &[f64::NAN; 7], 7).unwrap_err();
    assert_eq!(err.python_type(), Some("ValueError"));
}

#[test]
fn calls_are_timed_per_name() {
    let b = bridge();
    for _ in 0..3 {
        b.noop().unwrap();
    }
    let stats = b.stats();
    let noop = stats.get("noop").copied().unwrap_or_default();
    assert!(noop.calls >= 3);
    assert!(noop.total_s >= 0.0);
}

#[test]
fn calls_from_two_threads_never_overlap_even_when_python_releases_the_gil() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static INSIDE: AtomicUsize = AtomicUsize::new(0);
    static MOST: AtomicUsize = AtomicUsize::new(0);
    let b = bridge();
    let threads: Vec<_> = (0..2)
        .map(|_| {
            std::thread::spawn(move || {
                for _ in 0..5 {
                    b.call("test.overlap", |py| {
                        let now = INSIDE.fetch_add(1, Ordering::SeqCst) + 1;
                        MOST.fetch_max(now, Ordering::SeqCst);
                        // time.sleep releases the GIL, as pydrake's long native calls do.
                        py.import("time")?.call_method1("sleep", (0.02,))?;
                        // A nested call on the same thread does not wait for the lock it holds.
                        b.noop().map_err(CallError::Bridge)?;
                        INSIDE.fetch_sub(1, Ordering::SeqCst);
                        Ok(())
                    })
                    .unwrap();
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    assert_eq!(MOST.load(Ordering::SeqCst), 1);
}
