//! Fuzzes the pose-track parser: any input gives a track or errors, never a panic.
#![no_main]

use std::path::Path;

use knowdemo::motion::PoseTrack;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(track) = PoseTrack::from_json_str(text, Path::new("fuzz.json")) {
        let (a, b) = track.camera_from_object.time_range();
        let _ = track.camera_from_object.at(0.5 * (a + b));
    }
});
