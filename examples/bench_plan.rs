//! Benchmark of complete-task planning on the bundled tasks: per task, complete-task plans / candidates,
//! per-candidate planning time (median, p95), collision checks and checks per second of collision time,
//! and the share of planning time spent inside Python (the bridge's call statistics). Prints figures;
//! asserts nothing about speed.
//!
//! Run: `scripts/bench-plan [candidates=10] [seed=0] [task ...]` (default tasks: all five bundled ones).

use std::path::Path;
use std::time::Instant;

use knowdemo::attempt::{generate_candidates, run_items, CandidateConfig};
use knowdemo::backend::planning::DrakeTaskBackend;
use knowdemo::knowledge::{Knowledge, KNOWLEDGE_FILE};
use knowdemo::plan::limits::JointLimits;
use knowdemo::plan::run::{plan_run, RunSettings};
use knowdemo::plan::task::TaskPlanOptions;

use knowdemo::scene::SceneIndex;

const TASKS: [&str; 5] = [
    "cup_in_drawer",
    "cup_to_cabinet",
    "drawer_storage",
    "two_fruit_placement",
    "close_microwave",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let candidates: usize = args.first().map(|s| s.parse()).transpose()?.unwrap_or(10);
    let seed: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let tasks: Vec<String> = if args.len() > 2 {
        args[2..].to_vec()
    } else {
        TASKS.iter().map(|t| t.to_string()).collect()
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/tasks");
    let mut backend = DrakeTaskBackend::start()?;
    let bridge = backend.backend().bridge();
    let limits = JointLimits::panda();
    let options = TaskPlanOptions::default();
    let settings = RunSettings {
        limits: &limits,
        options: &options,
        seed,
        out: None,
    };
    println!("planning benchmark: {candidates} candidates per task, seed {seed} (one process, guidance on)");
    println!(
        "{:<20} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>9}",
        "task", "complete", "median s", "p95 s", "checks", "checks/s", "python", "wall s"
    );
    for task in &tasks {
        let dir = root.join(task);
        let knowledge = Knowledge::load(&dir.join(KNOWLEDGE_FILE))?;
        let index = SceneIndex::load(&dir.join("scene.json"))?;
        let config = CandidateConfig {
            budget: candidates,
            seed,
            guidance: true,
            reference_only: false,
        };
        let run = generate_candidates(&knowledge, &index, &config)?;
        let items = run_items(&run);
        bridge.reset_stats();
        let t = Instant::now();
        let (summary, _) = plan_run(&mut backend, task, &items, &settings, |_, _, _| {})?;
        let wall = t.elapsed().as_secs_f64();
        let python = bridge.python_seconds();
        let collision_s = summary.time_s.get("collision").copied().unwrap_or(0.0);
        let rate = if collision_s > 0.0 {
            summary.collision_checks as f64 / collision_s
        } else {
            0.0
        };
        let fmt = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_else(|| "-".into());
        println!(
            "{:<20} {:>9} {:>9} {:>9} {:>10} {:>10.0} {:>8.1}% {:>9.1}",
            task,
            format!("{}/{}", summary.complete_plans, summary.candidates),
            fmt(summary.planning_median_s),
            fmt(summary.planning_p95_s),
            summary.collision_checks,
            rate,
            100.0 * python / wall.max(1e-9),
            wall
        );
        let mut calls: Vec<_> = bridge.stats().into_iter().collect();
        calls.sort_by(|a, b| b.1.total_s.total_cmp(&a.1.total_s));
        let top: Vec<String> = calls
            .iter()
            .take(4)
            .map(|(n, s)| format!("{n} {:.1}s/{}", s.total_s, s.calls))
            .collect();
        println!("    python by call: {}", top.join(", "));
        if !summary.failures.is_empty() {
            let f: Vec<String> = summary
                .failures
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            println!("    failures: {}", f.join(", "));
        }
    }
    Ok(())
}
