//! Fuzzes the knowledge parser and checks: any input must give a knowledge or a list of errors, never a panic;
//! accepted knowledge must round-trip through the file format.
#![no_main]

use std::path::Path;

use knowdemo::knowledge::Knowledge;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Knowledge::from_json_str(text, Path::new("fuzz.json")) {
        Ok(k) => {
            let again = k.to_json_pretty().expect("valid knowledge serializes");
            let back = Knowledge::from_json_str(&again, Path::new("fuzz.json"))
                .expect("written knowledge reads back");
            assert_eq!(back, k);
            let _ = k.admissible_orders(16);
            let _ = knowdemo::knowledge::summary(&k);
        }
        Err(errors) => assert!(!errors.0.is_empty()),
    }
});
