//! Bridge benchmark: empty-call overhead, batched FK through the bridge vs the same work in pure Python,
//! IK solves/s, collision checks/s. Run with `scripts/bench-bridge` (release build).

use std::time::Instant;

use knowdemo::backend::{Backend, Shape, WorldObject};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let backend = Backend::start()?;
    let bridge = backend.bridge();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let qs: Vec<[f64; 7]> = (0..20_000)
        .map(|_| std::array::from_fn(|i| HOME[i] + rng.random_range(-0.5..0.5)))
        .collect();
    backend.fk(&["panda_hand_tcp"], &qs[..10])?; // warm up imports

    let n_empty = 100_000;
    let t = Instant::now();
    for _ in 0..n_empty {
        bridge.noop()?;
    }
    let empty_us = t.elapsed().as_secs_f64() / n_empty as f64 * 1e6;

    // Best of five for both sides: the machine is shared, and the best run is the least disturbed.
    let mut fk_bridge: f64 = 0.0;
    let mut fk_raw: f64 = 0.0;
    let flat: Vec<f64> = qs.iter().flatten().copied().collect();
    for _ in 0..5 {
        let t = Instant::now();
        backend.fk(&["panda_hand_tcp"], &qs)?;
        fk_bridge = fk_bridge.max(qs.len() as f64 / t.elapsed().as_secs_f64());
        let t = Instant::now();
        knowdemo_ffi::kinematics::fk(bridge, &["panda_hand_tcp"], &flat, 7)?;
        fk_raw = fk_raw.max(qs.len() as f64 / t.elapsed().as_secs_f64());
    }

    // The same work in pure Python, timed inside the interpreter (no Rust in the loop).
    let py = backend.call_json(
        "bench.fk_python",
        "bench",
        "fk_pure_python",
        &serde_json::json!({"q": qs.iter().map(|q| q.to_vec()).collect::<Vec<_>>()}),
    )?;
    let fk_python = py["configs_per_s"].as_f64().unwrap_or(f64::NAN);
    let fk_python = fk_python.max(
        backend.call_json(
            "bench.fk_python",
            "bench",
            "fk_pure_python",
            &serde_json::json!({"q": qs.iter().map(|q| q.to_vec()).collect::<Vec<_>>(), "repeat": 5}),
        )?["configs_per_s"]
            .as_f64()
            .unwrap_or(f64::NAN),
    );

    let targets: Vec<_> = backend
        .fk(&["panda_hand_tcp"], &qs[..200])?
        .into_iter()
        .map(|p| p[0])
        .collect();
    let t = Instant::now();
    let sols = backend.ik("panda_hand_tcp", &targets, &vec![HOME; targets.len()])?;
    let ik_rate = targets.len() as f64 / t.elapsed().as_secs_f64();
    let ik_solved = sols.iter().filter(|s| s.1).count();

    backend.set_world(&[WorldObject {
        name: "table".into(),
        shape: Shape::Box {
            size: [2.0, 2.0, 0.1],
        },
        pose: [0.0, 0.0, -0.051, 1.0, 0.0, 0.0, 0.0],
    }])?;
    let t = Instant::now();
    backend.in_collision(&qs[..5000])?;
    let coll_rate = 5000.0 / t.elapsed().as_secs_f64();

    println!("| measure | value |");
    println!("|---|---|");
    println!("| empty call through the choke point | {empty_us:.3} us |");
    println!("| batched FK through the bridge, raw 4x4 (20,000 configs) | {fk_raw:.0} configs/s |");
    println!("| batched FK through the bridge, as Isometry3 | {fk_bridge:.0} configs/s |");
    println!("| the same FK in pure Python | {fk_python:.0} configs/s |");
    println!(
        "| bridge (Isometry3) / pure Python | {:.1}% |",
        fk_bridge / fk_python * 100.0
    );
    println!(
        "| DLS pose IK from home (200 targets) | {ik_rate:.0} solves/s ({ik_solved}/200 solved) |"
    );
    println!("| self + table collision checks (5,000 configs) | {coll_rate:.0} checks/s |");
    Ok(())
}
