//! Benchmark of reading and checking a knowledge file as the number of objects grows: the bundled
//! drawer-storage knowledge with 1k, 10k and 100k extra objects, valid (every object a copy of the cabinet
//! under a new id) and with one error per object (an empty type, a wrong type of field). Prints bytes,
//! time and errors per case; checking is linear when the time per MB stays flat. Asserts nothing about speed.
//!
//! Run: `scripts/bench-check` (or `cargo run --release --example bench_check -- [sizes...]`).

use std::path::Path;
use std::time::Instant;

use knowdemo::knowledge::Knowledge;
use serde_json::Value;

/// The bundled knowledge with `n` extra objects; `fault` breaks each of them.
fn knowledge_with(base: &Value, n: usize, fault: Fault) -> String {
    let mut k = base.clone();
    let template = k["objects"][0].clone();
    let Some(objects) = k["objects"].as_array_mut() else {
        return String::new();
    };
    for i in 0..n {
        let mut o = template.clone();
        o["id"] = Value::from(format!("extra_{i}"));
        match fault {
            Fault::None => {}
            Fault::EmptyType => o["designator"]["type"] = Value::from(""),
            Fault::WrongShape => o["designator"]["parts"] = Value::from(7),
        }
        objects.push(o);
    }
    serde_json::to_string_pretty(&k).unwrap_or_default()
}

#[derive(Clone, Copy, Debug)]
enum Fault {
    None,
    EmptyType,
    WrongShape,
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1_000, 10_000, 100_000]
    } else {
        sizes
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = root.join("models/tasks/drawer_storage/knowledge.json");
    let Ok(text) = std::fs::read_to_string(&file) else {
        eprintln!("cannot read {}", file.display());
        std::process::exit(1);
    };
    let Ok(base) = serde_json::from_str::<Value>(&text) else {
        eprintln!("{} is not JSON", file.display());
        std::process::exit(1);
    };
    println!(
        "{:>8}  {:<10}  {:>9}  {:>9}  {:>8}  {:>7}",
        "objects", "case", "MB", "ms", "ms/MB", "errors"
    );
    for &n in &sizes {
        for fault in [Fault::None, Fault::EmptyType, Fault::WrongShape] {
            let text = knowledge_with(&base, n, fault);
            let start = Instant::now();
            let result = Knowledge::from_json_str(&text, Path::new("bench.json"));
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let errors = result.err().map_or(0, |e| e.0.len());
            let mb = text.len() as f64 / 1e6;
            println!(
                "{n:>8}  {:<10}  {mb:>9.2}  {ms:>9.1}  {:>8.1}  {errors:>7}",
                format!("{fault:?}"),
                ms / mb
            );
        }
    }
}
