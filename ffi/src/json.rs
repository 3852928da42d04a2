//! Structured calls: a JSON request in, a JSON response out. For calls whose inputs and outputs are records
//! (scene descriptions, planning and simulation requests, renders) rather than large arrays.
//!
//! The Python function receives one `dict` (the parsed request) and returns a JSON-serialisable value; the
//! bridge converts with Python's `json` module on the Python side, so no Python object outlives the call.

use pyo3::prelude::*;

use crate::{import_bridge_module, Bridge, BridgeError, CallError};

/// Calls `knowdemo_bridge.<module>.<function>(request)` through the choke point. `name` labels the call in
/// the statistics and errors (use one name per kind of call, such as `"scene.build"`).
pub fn call(
    bridge: &Bridge,
    name: &'static str,
    module: &str,
    function: &str,
    request: &serde_json::Value,
) -> Result<serde_json::Value, BridgeError> {
    let text = serde_json::to_string(request).map_err(|e| BridgeError::Argument {
        call: name.to_string(),
        message: format!("request does not serialise: {e}"),
    })?;
    bridge.call(name, |py| {
        let json = py.import("json")?;
        let parsed = json.getattr("loads")?.call1((text.as_str(),))?;
        let module = import_bridge_module(py, module)?;
        let out = module.getattr(function)?.call1((parsed,))?;
        let dumped: String = json.getattr("dumps")?.call1((out,))?.extract()?;
        serde_json::from_str(&dumped).map_err(|e| {
            CallError::Bridge(BridgeError::Argument {
                call: name.to_string(),
                message: format!("response is not JSON: {e}"),
            })
        })
    })
}
