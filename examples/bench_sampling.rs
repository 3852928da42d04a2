//! Benchmark of the geometric samplers on the procedural cup (single thread): raw antipodal samples per
//! second, and filtered grasp candidates per second (sampling + filtering) for three filters: table
//! clearance only, `body` + `side`, `rim` + `top_down`. Also placements per second on a plate.
//!
//! Times are this thread's CPU time (so rates are per core even when other processes share the machine).
//! Run with `scripts/bench-sampling [surface_samples] [repetitions]` (release mode).

use std::time::Instant;

/// A stopwatch over this thread's CPU time (Linux `/proc/thread-self/schedstat`, nanoseconds on the CPU),
/// so that the figures are per core even on a loaded machine; wall time where that file is missing.
struct Clock {
    wall: Instant,
    cpu_ns: Option<u64>,
}

fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

impl Clock {
    fn start() -> Clock {
        Clock {
            wall: Instant::now(),
            cpu_ns: thread_cpu_ns(),
        }
    }

    /// Seconds on the CPU since `start` (wall seconds if CPU time is unavailable).
    fn seconds(&self) -> f64 {
        match (self.cpu_ns, thread_cpu_ns()) {
            (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
            _ => self.wall.elapsed().as_secs_f64(),
        }
    }
}

use knowdemo::geometry::Aabb;
use knowdemo::sampling::filter::slab;
use knowdemo::sampling::shapes::{hollow_cup, CupShape};
use knowdemo::sampling::{
    filter_grasps, AntipodalParams, AntipodalSampler, ApproachRule, ContactConstraint, Footprint,
    GraspFilter, GripperModel, Obb, OrientationRule, PlacementRegion, PlacementSampler,
    SamplingStats, YawRule,
};
use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20_000);
    let reps: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(5);

    let shape = CupShape::default();
    let mesh = hollow_cup(&shape);
    let t = Instant::now();
    let sampler =
        match AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default()) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("bench_sampling: {e}");
                std::process::exit(1);
            }
        };
    let build_s = t.elapsed().as_secs_f64();
    let params = sampler.params();
    println!(
        "cup: r {:.3} m, h {:.3} m, wall {:.3} m, {} triangles; BVH built in {:.3} ms",
        shape.outer_radius_m,
        shape.height_m,
        shape.wall_m,
        mesh.triangles.len(),
        build_s * 1e3
    );
    println!(
        "params: mu {}, axis perturbation {} rad, {} rotations per pair, object self-check {}; {} surface \
         samples x {} repetitions, best run reported (thread CPU time)",
        params.friction_coefficient,
        params.axis_perturbation_rad,
        params.rotations,
        params.check_object_collision,
        n,
        reps
    );

    // Raw sampling.
    let mut best = f64::INFINITY;
    let mut raw = (Vec::new(), SamplingStats::default());
    for r in 0..reps {
        let mut rng = ChaCha8Rng::seed_from_u64(r as u64);
        let t = Clock::start();
        raw = sampler.sample(&mut rng, n);
        best = best.min(t.seconds());
    }
    println!(
        "raw: {:.0} surface samples/s, {:.0} grasp candidates/s ({} candidates from {} samples)",
        n as f64 / best,
        raw.0.len() as f64 / best,
        raw.0.len(),
        n
    );
    println!("     {}", raw.1);

    let world_from_cup = Isometry3::translation(0.5, 0.1, 0.0);
    let obstacles = [slab((-1.0, 2.0), (-1.0, 1.0), 0.0, 0.05)];
    let aabb = mesh.aabb().unwrap_or(Aabb {
        min: nalgebra::Point3::origin(),
        max: nalgebra::Point3::origin(),
    });
    let gripper = *sampler.gripper();
    let side = ApproachRule::Side {
        half_angle_rad: 0.5,
    }
    .resolve(&world_from_cup);
    let top = ApproachRule::TopDown {
        half_angle_rad: 0.5,
    }
    .resolve(&world_from_cup);
    let (Ok(side), Ok(top)) = (side, top) else {
        eprintln!("bench_sampling: cones failed to resolve");
        std::process::exit(1);
    };
    let scenarios: Vec<(&str, GraspFilter)> = vec![
        (
            "table clearance only",
            GraspFilter::new(gripper).with_obstacles(&obstacles),
        ),
        (
            "body + side + table",
            GraspFilter::new(gripper)
                .with_contact(ContactConstraint::cup_body(&aabb, 0.012, 0.002))
                .with_cone(side)
                .with_obstacles(&obstacles),
        ),
        (
            "rim + top_down + table",
            GraspFilter::new(gripper)
                .with_contact(ContactConstraint::cup_rim(&aabb, 0.012, 1.5 * shape.wall_m))
                .with_cone(top)
                .with_obstacles(&obstacles),
        ),
    ];
    for (name, filter) in &scenarios {
        let mut best = f64::INFINITY;
        let mut out = (Vec::new(), SamplingStats::default());
        for r in 0..reps {
            let mut rng = ChaCha8Rng::seed_from_u64(r as u64);
            let t = Clock::start();
            let (grasps, _) = sampler.sample(&mut rng, n);
            out = filter_grasps(&grasps, &world_from_cup, filter);
            best = best.min(t.seconds());
        }
        println!(
            "{name}: {:.0} filtered grasp candidates/s per core (sample + filter_grasps; {} kept of {} in \
             {:.1} ms)",
            out.0.len() as f64 / best,
            out.0.len(),
            out.1.samples,
            best * 1e3
        );
        println!("     {}", out.1);
        let mut best = f64::INFINITY;
        let mut out = (Vec::new(), SamplingStats::default());
        for r in 0..reps {
            let mut rng = ChaCha8Rng::seed_from_u64(r as u64);
            let t = Clock::start();
            out = sampler.sample_filtered(&mut rng, n, &world_from_cup, filter);
            best = best.min(t.seconds());
        }
        println!(
            "{name}, filter inside the sampler (sample_filtered): {:.0} filtered grasp candidates/s per core \
             ({} kept in {:.1} ms)",
            out.0.len() as f64 / best,
            out.0.len(),
            best * 1e3
        );
        println!("     {}", out.1);
    }

    // Placements of the cup on a plate with one obstacle.
    let region =
        PlacementRegion::rectangle(Isometry3::translation(0.4, -0.2, 0.02), 0.12, 0.08, 0.01);
    let footprint = Footprint::from_mesh(&mesh);
    let Ok(placer) =
        PlacementSampler::new(region, &footprint, OrientationRule::upright(YawRule::Free))
    else {
        eprintln!("bench_sampling: bad placement region");
        std::process::exit(1);
    };
    let orange = Obb::new(
        &Isometry3::translation(0.46, -0.2, 0.06),
        Vector3::new(0.04, 0.04, 0.04),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let calls = 20_000;
    let mut found = 0;
    let mut stats = SamplingStats::default();
    let t = Clock::start();
    for _ in 0..calls {
        let (p, s) = placer.sample(&[orange], &mut rng, 100);
        found += usize::from(p.is_some());
        stats.merge(&s);
    }
    let el = t.seconds();
    println!(
        "placement: {:.0} placements/s ({found} of {calls} calls), {:.0} attempts/s",
        found as f64 / el,
        stats.samples as f64 / el
    );
    println!("     {stats}");
}
