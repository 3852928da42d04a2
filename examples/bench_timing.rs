//! Benchmark of time parameterisation: toppra (through the bridge, with the checker and any slow-down) per
//! 50-waypoint path, and ruckig per 7-DoF rest-to-rest segment (calculate only, and calculate + sample at
//! 10 ms + check). Prints figures; asserts nothing about speed.
//!
//! Run: `scripts/bench-timing` (or `cargo run --release --example bench_timing -- [paths] [segments]`).

use std::time::Instant;

use knowdemo::backend::TimingBackend;
use knowdemo::plan::limits::{JointLimits, JointVector};
use knowdemo::plan::timing::{
    parameterize_toppra, ruckig_rest_to_rest, RuckigOptions, ToppraOptions,
};
use knowdemo::robot::ARM_DOF;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rsruckig::prelude::{InputParameter, Ruckig, ThrowErrorHandler, Trajectory};

fn random_config(rng: &mut ChaCha8Rng, limits: &JointLimits, fraction: f64) -> JointVector {
    let mut q = [0.0; ARM_DOF];
    for (j, v) in q.iter_mut().enumerate() {
        let mid = 0.5 * (limits.position_min[j] + limits.position_max[j]);
        let half = 0.5 * (limits.position_max[j] - limits.position_min[j]);
        *v = mid + fraction * half * rng.random_range(-1.0..1.0);
    }
    q
}

/// A smooth 50-waypoint path: two sinusoids per joint within 60 % of each half-range.
fn smooth_path(rng: &mut ChaCha8Rng, n: usize, limits: &JointLimits) -> Vec<JointVector> {
    let params: Vec<[f64; 4]> = (0..ARM_DOF)
        .map(|_| {
            [
                rng.random_range(0.3..1.2),
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(1.5..2.5),
                rng.random_range(0.0..std::f64::consts::TAU),
            ]
        })
        .collect();
    (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            let mut q = [0.0; ARM_DOF];
            for (j, v) in q.iter_mut().enumerate() {
                let mid = 0.5 * (limits.position_min[j] + limits.position_max[j]);
                let half = 0.5 * (limits.position_max[j] - limits.position_min[j]);
                let [f1, p1, f2, p2] = params[j];
                let wave = 0.7 * (std::f64::consts::TAU * f1 * s + p1).sin()
                    + 0.3 * (std::f64::consts::TAU * f2 * s + p2).sin();
                *v = mid + 0.6 * half * wave;
            }
            q
        })
        .collect()
}

fn stats(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let at = |p: f64| {
        v.get(((v.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    format!(
        "mean {mean:.3}, median {:.3}, p90 {:.3}, max {:.3}",
        at(0.5),
        at(0.9),
        at(1.0)
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let paths: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(20);
    let segments: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2000);
    let limits = JointLimits::panda();

    let t0 = Instant::now();
    let backend = TimingBackend::connect().map_err(|e| e.to_string())?;
    // Warm-up: imports toppra and scipy.
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    parameterize_toppra(
        &backend,
        &smooth_path(&mut rng, 50, &limits),
        &limits,
        &ToppraOptions::default(),
    )?;
    println!(
        "bridge start + toppra import + first path: {:.0} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );

    for gridpoints in [None, Some(100)] {
        let options = ToppraOptions {
            gridpoints,
            ..ToppraOptions::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut ms, mut py_ms, mut calls, mut scales, mut durations, mut failed) =
            (vec![], vec![], 0, vec![], vec![], 0);
        for _ in 0..paths {
            let path = smooth_path(&mut rng, 50, &limits);
            let start = Instant::now();
            let result = parameterize_toppra(&backend, &path, &limits, &options);
            ms.push(start.elapsed().as_secs_f64() * 1e3);
            match result {
                Ok(timed) => {
                    calls += timed.solver_calls;
                    py_ms.push(timed.solver_s * 1e3);
                    scales.push(timed.time_scale);
                    durations.push(timed.trajectory.duration_s());
                }
                Err(e) => {
                    failed += 1;
                    eprintln!("toppra failed: {e}");
                }
            }
        }
        let grid = gridpoints.map_or("toppra's proposal".to_string(), |g| format!("{g} even"));
        println!(
            "toppra, 50 waypoints, grid {grid}: {paths} paths, {failed} failed, {:.2} toppra calls/path\n  ms/path (call + check + slow-down): {}\n  of which inside Python (toppra + sampling): {}\n  time_scale: {}\n  trajectory duration s: {}",
            calls as f64 / paths.max(1) as f64,
            stats(ms),
            stats(py_ms),
            stats(scales),
            stats(durations),
        );
    }

    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let pairs: Vec<(JointVector, JointVector)> = (0..segments)
        .map(|_| {
            (
                random_config(&mut rng, &limits, 0.8),
                random_config(&mut rng, &limits, 0.8),
            )
        })
        .collect();
    let mut otg = Ruckig::<ARM_DOF, ThrowErrorHandler>::new(None, 0.01);
    let mut traj = Trajectory::<ARM_DOF>::new(None);
    let start = Instant::now();
    let mut total_duration = 0.0;
    for (a, b) in &pairs {
        let mut input = InputParameter::<ARM_DOF>::new(None);
        for j in 0..ARM_DOF {
            input.current_position[j] = a[j];
            input.target_position[j] = b[j];
            input.max_velocity[j] = limits.velocity[j];
            input.max_acceleration[j] = limits.acceleration[j];
            input.max_jerk[j] = limits.jerk[j];
        }
        otg.calculate(&input, &mut traj)?;
        total_duration += traj.get_duration();
    }
    let calc_us = start.elapsed().as_secs_f64() * 1e6 / segments.max(1) as f64;
    let start = Instant::now();
    let mut samples = 0;
    for (a, b) in &pairs {
        samples += ruckig_rest_to_rest(a, b, &limits, &RuckigOptions::default())?.len();
    }
    let full_us = start.elapsed().as_secs_f64() * 1e6 / segments.max(1) as f64;
    println!(
        "ruckig, 7 DoF rest-to-rest, {segments} random segments (mean duration {:.3} s, {:.0} samples at 10 ms):\n  calculate: {calc_us:.2} us/segment\n  segment (calculate with position limits + sample + check): {full_us:.2} us/segment",
        total_duration / segments.max(1) as f64,
        samples as f64 / segments.max(1) as f64,
    );
    Ok(())
}
