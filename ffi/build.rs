//! Links the embedded interpreter against the venv's libpython with an rpath (pyo3 adds none, and without it
//! the binary silently loads the system's libpython with another stdlib), and records the project root and the
//! Python version the crate was built for.

use std::path::PathBuf;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let root = manifest
        .parent()
        .map(PathBuf::from)
        .unwrap_or(manifest.clone());
    println!("cargo:rustc-env=KNOWDEMO_ROOT={}", root.display());
    let python = std::env::var("PYO3_PYTHON").unwrap_or_else(|_| "python3".to_string());
    let out = Command::new(&python)
        .args([
            "-c",
            "import sysconfig,sys;print(sysconfig.get_config_var('LIBDIR'));print('%d.%d'%sys.version_info[:2])",
        ])
        .output();
    match out {
        Ok(out) if out.status.success() => {
            let text = String::from_utf8_lossy(&out.stdout);
            let mut lines = text.lines();
            let libdir = lines.next().unwrap_or_default().trim().to_string();
            let version = lines.next().unwrap_or_default().trim().to_string();
            if !libdir.is_empty() {
                println!("cargo:rustc-link-arg=-Wl,-rpath,{libdir}");
                // Dependents' build scripts read this as DEP_KNOWDEMO_PYTHON_LIBDIR and add the same rpath.
                println!("cargo:libdir={libdir}");
            }
            println!("cargo:rustc-env=KNOWDEMO_PY_VERSION={version}");
        }
        _ => {
            println!(
                "cargo:warning=could not run {python} to find libpython; run scripts/setup first to create .venv"
            );
            println!("cargo:rustc-env=KNOWDEMO_PY_VERSION=3.11");
        }
    }
}
