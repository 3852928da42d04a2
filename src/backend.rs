//! The backend adapter: the only module that talks to `knowdemo-ffi`. Domain modules hand it plain requests
//! (joint arrays, poses, ids) and get plain results back.

pub mod scene;
