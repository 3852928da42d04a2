//! Gives the `knowdemo` binary and tests the same libpython rpath as `knowdemo-ffi` (link arguments do not
//! propagate from a library to its dependents).

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_KNOWDEMO_PYTHON_LIBDIR");
    if let Ok(libdir) = std::env::var("DEP_KNOWDEMO_PYTHON_LIBDIR") {
        if !libdir.is_empty() {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{libdir}");
        }
    }
}
