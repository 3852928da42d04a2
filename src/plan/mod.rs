//! Waypoints, planning requests, trajectory checks and time parameterisation.

pub mod freespace;
pub mod request;
