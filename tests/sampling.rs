//! Integration tests of the samplers on procedural meshes: a hollow cup on a table, strategies rim and
//! body, top-down and side cones, table clearance, pre-grasp clearance, placements.

use knowdemo::geometry::Aabb;
use knowdemo::sampling::filter::slab;
use knowdemo::sampling::shapes::{closed_box, hollow_cup, CupShape};
use knowdemo::sampling::{
    filter_grasps, AntipodalParams, AntipodalSampler, ApproachCone, ApproachRule,
    ContactConstraint, Footprint, Grasp, GraspFilter, GripperModel, MeshObstacle, Obb, Obstacle,
    OrientationRule, PlacementRegion, PlacementSampler, RejectReason, YawRule,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const CUP: CupShape = CupShape {
    outer_radius_m: 0.036,
    height_m: 0.10,
    wall_m: 0.004,
    bottom_m: 0.006,
    segments: 64,
};

fn world_from_cup() -> Isometry3<f64> {
    Isometry3::translation(0.5, 0.1, 0.0)
}

/// The table under the cup: top at z = 0, 1 m thick.
fn table() -> Obstacle {
    slab((-1.0, 2.0), (-1.0, 1.0), 0.0, 1.0)
}

fn cup_grasps(seed: u64, n: usize) -> (AntipodalSampler, Vec<Grasp>) {
    let mesh = hollow_cup(&CUP);
    let sampler =
        AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default()).unwrap();
    let (grasps, stats) = sampler.sample(&mut ChaCha8Rng::seed_from_u64(seed), n);
    assert!(stats.accepted > 0, "{stats}");
    (sampler, grasps)
}

fn cup_aabb() -> Aabb {
    hollow_cup(&CUP).aabb().unwrap()
}

fn radius(p: &Point3<f64>) -> f64 {
    p.x.hypot(p.y)
}

/// Polygon radius varies between r cos(pi / n) and r.
fn on_radius(p: &Point3<f64>, r: f64) -> bool {
    let rr = radius(p);
    rr <= r + 1e-9 && rr >= r * (std::f64::consts::PI / f64::from(CUP.segments)).cos() - 1e-9
}

fn assert_antipodal(g: &Grasp, mu: f64) {
    let axis = (g.contacts[1] - g.contacts[0]).normalize();
    let cos_mu = mu.atan().cos();
    assert!(axis.dot(&-g.normals[0].into_inner()) >= cos_mu - 1e-12);
    assert!(axis.dot(&g.normals[1].into_inner()) >= cos_mu - 1e-12);
    // The two outward normals are opposed (angle between n1 and -n2 at most 2 atan(mu)).
    assert!(g.normals[0].dot(&-g.normals[1].into_inner()) >= (2.0 * mu.atan()).cos() - 1e-12);
    assert!(g.width_m > 0.0 && g.width_m <= 0.075);
    assert!(((g.contacts[1] - g.contacts[0]).norm() - g.width_m).abs() < 1e-9);
}

#[test]
fn cup_grasps_are_antipodal_and_within_the_aperture() {
    let (_, grasps) = cup_grasps(1, 2000);
    assert!(grasps.len() > 1000, "{}", grasps.len());
    for g in &grasps {
        assert_antipodal(g, 0.5);
    }
}

#[test]
fn rim_grasps_straddle_the_wall_within_the_rim_band_from_above() {
    let (sampler, grasps) = cup_grasps(2, 4000);
    let obstacles = [table()];
    let cone = ApproachRule::TopDown {
        half_angle_rad: 0.5,
    }
    .resolve(&world_from_cup())
    .unwrap();
    let filter = GraspFilter::new(*sampler.gripper())
        .with_contact(ContactConstraint::cup_rim(
            &cup_aabb(),
            0.012,
            1.5 * CUP.wall_m,
        ))
        .with_cone(cone)
        .with_obstacles(&obstacles);
    let (rim, stats) = filter_grasps(&grasps, &world_from_cup(), &filter);
    assert!(rim.len() >= 10, "{stats}");
    assert!(stats.rejected_for(RejectReason::Region) > 0);
    assert!(stats.rejected_for(RejectReason::ApproachCone) > 0);
    for g in &rim {
        assert_antipodal(g, 0.5);
        assert!(
            g.contacts.iter().all(|p| p.z >= 0.088 && p.z <= 0.1),
            "{:?}",
            g.contacts
        );
        let inner = g
            .contacts
            .iter()
            .filter(|p| on_radius(p, CUP.inner_radius_m()))
            .count();
        let outer = g
            .contacts
            .iter()
            .filter(|p| on_radius(p, CUP.outer_radius_m))
            .count();
        assert_eq!((inner, outer), (1, 1), "{:?}", g.contacts);
        assert!(g.width_m >= 0.0039 && g.width_m <= 0.0045, "{}", g.width_m);
        assert!(cone.admits(&g.approach_world(&world_from_cup())));
    }
}

#[test]
fn body_grasps_straddle_the_whole_cup_from_the_side() {
    let (sampler, grasps) = cup_grasps(3, 4000);
    let obstacles = [table()];
    let cone = ApproachRule::Side {
        half_angle_rad: 0.4,
    }
    .resolve(&world_from_cup())
    .unwrap();
    let filter = GraspFilter::new(*sampler.gripper())
        .with_contact(ContactConstraint::cup_body(&cup_aabb(), 0.012, 0.002))
        .with_cone(cone)
        .with_obstacles(&obstacles);
    let (body, stats) = filter_grasps(&grasps, &world_from_cup(), &filter);
    assert!(body.len() >= 10, "{stats}");
    for g in &body {
        assert_antipodal(g, 0.5);
        assert!(
            g.contacts.iter().all(|p| on_radius(p, CUP.outer_radius_m)),
            "{:?}",
            g.contacts
        );
        assert!(g.contacts.iter().all(|p| p.z <= 0.088));
        // The fingers close across the cavity: the midpoint is inside the inner wall.
        let mid = nalgebra::center(&g.contacts[0], &g.contacts[1]);
        assert!(radius(&mid) < CUP.inner_radius_m());
        assert!(g.width_m > 0.06, "{}", g.width_m);
        let u = g.approach_world(&world_from_cup());
        assert!(cone.admits(&u));
        assert!(u.z.abs() < 0.4f64.sin() + 1e-9);
    }
}

#[test]
fn top_down_and_side_cones_exclude_each_other() {
    let (sampler, grasps) = cup_grasps(4, 3000);
    let top = ApproachCone::from_gravity(0.5).unwrap();
    let side = ApproachRule::Side {
        half_angle_rad: 0.5,
    }
    .resolve(&world_from_cup())
    .unwrap();
    let base = GraspFilter::new(*sampler.gripper());
    let (top_kept, top_stats) =
        filter_grasps(&grasps, &world_from_cup(), &base.clone().with_cone(top));
    let (side_kept, side_stats) = filter_grasps(&grasps, &world_from_cup(), &base.with_cone(side));
    assert!(!top_kept.is_empty() && !side_kept.is_empty());
    // Side grasps are rejected by the top-down cone and vice versa.
    assert!(side_kept
        .iter()
        .all(|g| !top.admits(&g.approach_world(&world_from_cup()))));
    assert!(top_kept
        .iter()
        .all(|g| !side.admits(&g.approach_world(&world_from_cup()))));
    assert_eq!(
        top_stats.rejected_for(RejectReason::ApproachCone) + top_kept.len() as u64,
        grasps.len() as u64
    );
    assert!(side_stats.rejected_for(RejectReason::ApproachCone) > side_kept.len() as u64);
}

#[test]
fn clearance_rejects_exactly_the_grasps_whose_gripper_enters_the_table() {
    let (sampler, grasps) = cup_grasps(5, 3000);
    let obstacles = [table()];
    let filter = GraspFilter {
        check_pregrasp: false,
        ..GraspFilter::new(*sampler.gripper()).with_obstacles(&obstacles)
    };
    let mut below = 0;
    for g in &grasps {
        let world_from_tcp = world_from_cup() * g.object_from_gripper;
        let lowest = sampler
            .gripper()
            .boxes_at(&world_from_tcp, g.width_m)
            .iter()
            .flat_map(|b| b.corners())
            .map(|c| c.z)
            .fold(f64::INFINITY, f64::min);
        let verdict = filter.check(g, &world_from_cup());
        if lowest < -1e-9 {
            below += 1;
            assert_eq!(
                verdict,
                Some(RejectReason::Collision),
                "lowest corner {lowest}"
            );
        } else if lowest > 1e-9 {
            assert_eq!(verdict, None, "lowest corner {lowest}");
        }
    }
    assert!(
        below > 50 && below < grasps.len() - 50,
        "{below} of {}",
        grasps.len()
    );
}

#[test]
fn an_overhang_blocks_the_top_down_pregrasp_but_not_side_grasps() {
    // A shelf 0.25-0.30 m above the table over the cup (an extended drawer): rim grasps from above fit under
    // it, but the hand cannot come down from 0.1 m above them.
    let (sampler, grasps) = cup_grasps(6, 4000);
    let shelf = Obstacle::aabb(&Aabb {
        min: Point3::new(0.3, -0.2, 0.25),
        max: Point3::new(0.8, 0.4, 0.30),
    });
    let open = [table()];
    let covered = [table(), shelf];
    let rim = ContactConstraint::cup_rim(&cup_aabb(), 0.012, 1.5 * CUP.wall_m);
    let top = ApproachCone::from_gravity(0.3).unwrap();
    let f = GraspFilter::new(*sampler.gripper())
        .with_contact(rim)
        .with_cone(top);
    let (free, _) = filter_grasps(&grasps, &world_from_cup(), &f.clone().with_obstacles(&open));
    let (blocked, stats) = filter_grasps(&grasps, &world_from_cup(), &f.with_obstacles(&covered));
    assert!(!free.is_empty());
    assert!(blocked.is_empty(), "{stats}");
    assert!(
        stats.rejected_for(RejectReason::PregraspCollision) > 0,
        "{stats}"
    );
    let side = ApproachRule::Side {
        half_angle_rad: 0.4,
    }
    .resolve(&world_from_cup())
    .unwrap();
    let body = ContactConstraint::cup_body(&cup_aabb(), 0.012, 0.002);
    let f = GraspFilter::new(*sampler.gripper())
        .with_contact(body)
        .with_cone(side)
        .with_obstacles(&covered);
    let (side_ok, stats) = filter_grasps(&grasps, &world_from_cup(), &f);
    assert!(!side_ok.is_empty(), "{stats}");
}

#[test]
fn a_mesh_obstacle_rejects_the_same_grasps_as_the_equal_box_obstacle() {
    // A box-shaped neighbour 1 cm from the cup, given once as an oriented box and once as a closed mesh.
    let (sampler, grasps) = cup_grasps(12, 2000);
    let half = Vector3::new(0.03, 0.02, 0.06);
    let world_from_neighbour = Isometry3::from_parts(
        Translation3::new(0.5, 0.1 + 0.036 + 0.01 + 0.02, 0.06),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2),
    );
    let as_box = [Obstacle::Box(Obb::new(&world_from_neighbour, half))];
    let as_mesh = [Obstacle::Mesh(std::sync::Arc::new(MeshObstacle::new(
        &closed_box(half),
        world_from_neighbour,
        true,
    )))];
    let f = GraspFilter::new(*sampler.gripper());
    let (kept_box, stats_box) = filter_grasps(
        &grasps,
        &world_from_cup(),
        &f.clone().with_obstacles(&as_box),
    );
    let (kept_mesh, stats_mesh) =
        filter_grasps(&grasps, &world_from_cup(), &f.with_obstacles(&as_mesh));
    assert!(
        stats_box.rejected_for(RejectReason::Collision) > 50,
        "{stats_box}"
    );
    assert!(!kept_box.is_empty());
    assert_eq!(stats_box, stats_mesh);
    assert_eq!(kept_box, kept_mesh);
}

#[test]
fn handle_region_keeps_contacts_inside_the_box() {
    let mesh = closed_box(Vector3::new(0.01, 0.03, 0.06));
    let sampler =
        AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default()).unwrap();
    let (grasps, _) = sampler.sample(&mut ChaCha8Rng::seed_from_u64(7), 1000);
    let handle = Obb::from_aabb(&Aabb {
        min: Point3::new(-0.02, -0.04, 0.02),
        max: Point3::new(0.02, 0.04, 0.05),
    });
    let f = GraspFilter::new(*sampler.gripper()).with_contact(ContactConstraint::handle(handle));
    let (kept, stats) = filter_grasps(&grasps, &Isometry3::identity(), &f);
    assert!(!kept.is_empty() && stats.rejected_for(RejectReason::Region) > 0);
    assert!(kept
        .iter()
        .all(|g| g.contacts.iter().all(|p| p.z >= 0.02 && p.z <= 0.05)));
    // The narrow (2 cm) pair of faces dominates: both faces are within the aperture.
    assert!(kept.iter().any(|g| (g.width_m - 0.02).abs() < 0.002));
}

#[test]
fn same_seed_gives_the_same_filtered_grasps() {
    let run = |seed| {
        let (sampler, grasps) = cup_grasps(seed, 1000);
        let obstacles = [table()];
        let f = GraspFilter::new(*sampler.gripper())
            .with_contact(ContactConstraint::cup_body(&cup_aabb(), 0.012, 0.002))
            .with_obstacles(&obstacles);
        filter_grasps(&grasps, &world_from_cup(), &f)
    };
    let a = run(10);
    assert!(!a.0.is_empty());
    assert_eq!(a, run(10));
    assert_ne!(a.0, run(11).0);
}

fn plate_region() -> PlacementRegion {
    let world_from_surface = Isometry3::from_parts(
        Translation3::new(0.4, -0.2, 0.02),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    PlacementRegion::rectangle(world_from_surface, 0.12, 0.08, 0.01)
}

#[test]
fn placements_lie_inside_the_region_and_rest_on_the_support() {
    let mesh = hollow_cup(&CUP);
    let region = plate_region();
    let rule = OrientationRule::upright(YawRule::Range {
        min_rad: -0.5,
        max_rad: 0.5,
    });
    let sampler = PlacementSampler::new(region, &Footprint::from_mesh(&mesh), rule).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let surface_from_world = region.world_from_surface.inverse();
    let mut spread = (f64::INFINITY, f64::NEG_INFINITY);
    for _ in 0..200 {
        let (p, stats) = sampler.sample(&[], &mut rng, 100);
        let p = p.unwrap_or_else(|| panic!("no placement: {stats}"));
        assert!(p.yaw_rad >= -0.5 && p.yaw_rad <= 0.5);
        let pts: Vec<Point3<f64>> = mesh
            .vertices
            .iter()
            .map(|v| surface_from_world * (p.world_from_object * v))
            .collect();
        for q in &pts {
            assert!(q.x.abs() <= 0.11 + 1e-9 && q.y.abs() <= 0.07 + 1e-9, "{q}");
        }
        let lowest = pts.iter().map(|q| q.z).fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 1e-9, "{lowest}");
        // Upright: the cup's axis is the surface normal.
        let up = p.world_from_object.rotation * Vector3::z();
        assert!((up - Vector3::z()).norm() < 1e-9);
        spread = (
            spread.0.min(p.surface_xy_m.x),
            spread.1.max(p.surface_xy_m.x),
        );
    }
    // Not stuck in one spot: the 72 mm cup can move about +-38 mm in x.
    assert!(spread.0 < -0.03 && spread.1 > 0.03, "{spread:?}");
    // Same seed, same placement.
    let a = sampler.sample(&[], &mut ChaCha8Rng::seed_from_u64(5), 100);
    let b = sampler.sample(&[], &mut ChaCha8Rng::seed_from_u64(5), 100);
    assert_eq!(a, b);
}

#[test]
fn placements_avoid_obstacles_and_height_limits() {
    let mesh = hollow_cup(&CUP);
    let footprint = Footprint::from_mesh(&mesh);
    let region = plate_region();
    let rule = OrientationRule::upright(YawRule::Free);
    let sampler = PlacementSampler::new(region, &footprint, rule).unwrap();
    // An orange-sized box on the +x half of the plate.
    let orange = Obb::new(
        &(region.world_from_surface * Isometry3::translation(0.06, 0.0, 0.04)),
        Vector3::new(0.04, 0.04, 0.04),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut overlaps = 0;
    for _ in 0..100 {
        let (p, stats) = sampler.sample(&[orange], &mut rng, 200);
        let p = p.unwrap_or_else(|| panic!("no placement: {stats}"));
        assert!(!sampler.placed_box(&p).overlaps(&orange));
        overlaps += stats.rejected_for(RejectReason::Overlap);
        // The cup ends up on the -x side.
        assert!(p.surface_xy_m.x < 0.0);
    }
    assert!(overlaps > 0);
    // A drawer 8 cm high cannot take a 10 cm cup.
    let drawer = PlacementRegion {
        max_height_m: Some(0.08),
        ..plate_region()
    };
    let sampler = PlacementSampler::new(drawer, &footprint, rule).unwrap();
    let (p, stats) = sampler.sample(&[], &mut rng, 20);
    assert!(p.is_none());
    assert_eq!(stats.rejected_for(RejectReason::TooTall), 20);
}
