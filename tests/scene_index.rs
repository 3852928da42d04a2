//! The scene index on the five bundled task scenes: loading, queries, layouts, regions (no Python).

use std::path::{Path, PathBuf};

use knowdemo::scene::{JointKind, Layout, RegionKind, SceneIndex};
use nalgebra::{Point3, Vector3};

const TASKS: [&str; 5] = [
    "drawer_storage",
    "two_fruit_placement",
    "close_microwave",
    "cup_in_drawer",
    "cup_to_cabinet",
];

fn scene_path(task: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models/tasks")
        .join(task)
        .join("scene.json")
}

fn load(task: &str) -> SceneIndex {
    SceneIndex::load(&scene_path(task)).unwrap_or_else(|e| panic!("{task}: {e}"))
}

#[test]
fn every_bundled_scene_loads_and_its_nominal_state_is_free_of_overlaps() {
    for task in TASKS {
        let index = load(task);
        assert_eq!(index.task, task);
        assert!(index.overlaps(index.nominal_layout()).is_empty(), "{task}");
        assert_eq!(
            index.entities_of_type("table").len(),
            1,
            "{task}: one table"
        );
        // Objects stand 0.3-0.75 m from the base; the furniture's contact patches (handles, panels) and
        // support regions are within 0.8 m.
        let l = index.nominal_layout();
        for e in index.entities().iter().filter(|e| !e.fixed) {
            let r = e.nominal_pose.translation.vector.xy().norm();
            assert!(
                (0.3..=0.75).contains(&r),
                "{task}/{}: {r:.3} m from the base",
                e.id
            );
        }
        for kind in [RegionKind::ContactPatch, RegionKind::SupportRegion] {
            for p in index
                .regions(kind)
                .iter()
                .filter(|p| p.entity.fixed && p.entity.object_type() != "table")
            {
                let c = index
                    .world_region(l, &p.entity.id, &p.part.name)
                    .unwrap()
                    .center();
                let r = c.coords.norm();
                assert!(
                    (0.25..=0.8).contains(&r),
                    "{task}/{}: {r:.3} m from the base",
                    p.label()
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_layout_and_other_seeds_vary() {
    for task in TASKS {
        let index = load(task);
        let a = index.sample_layout(7).unwrap();
        let b = index.sample_layout(7).unwrap();
        assert_eq!(a, b, "{task}");
        let layouts: Vec<Layout> = (0..20).map(|s| index.sample_layout(s).unwrap()).collect();
        assert!(
            layouts.iter().any(|l| l != &layouts[0]),
            "{task}: 20 seeds gave one layout"
        );
        for l in &layouts {
            assert!(index.overlaps(l).is_empty(), "{task} seed {:?}", l.seed);
            for (entity, joints) in &l.joint_positions {
                let e = index.entity(entity).unwrap();
                for (name, q) in joints {
                    let joint = e.asset.movable_joints().find(|j| &j.name == name).unwrap();
                    assert!(
                        joint.limits.unwrap().contains(*q, 1e-12),
                        "{task}: {entity}.{name} = {q}"
                    );
                }
            }
        }
    }
}

#[test]
fn presence_groups_choose_between_their_counts() {
    let index = load("two_fruit_placement");
    let mut plate_counts = std::collections::BTreeSet::new();
    for seed in 0..40 {
        let l = index.sample_layout(seed).unwrap();
        let plates = index
            .entities_of_type("plate")
            .iter()
            .filter(|e| l.is_present(&e.id))
            .count();
        plate_counts.insert(plates);
        let distractors = index
            .entities_where(|e| e.distractor)
            .iter()
            .filter(|e| l.is_present(&e.id))
            .count();
        assert!(
            (1..=2).contains(&distractors),
            "seed {seed}: {distractors} distractors"
        );
        assert!(l.is_present("orange") && l.is_present("banana"));
    }
    assert_eq!(plate_counts.into_iter().collect::<Vec<_>>(), vec![1, 2]);
}

#[test]
fn parts_joints_and_types_are_found_by_name() {
    let index = load("drawer_storage");
    let handles = index.find_parts("drawer_cabinet", "handle");
    assert_eq!(handles.len(), 1);
    let handle = handles[0];
    assert_eq!(handle.entity.id, "cabinet");
    let joint = handle.joint().unwrap();
    assert_eq!(
        (joint.name.as_str(), joint.kind),
        ("drawer_joint", JointKind::Prismatic)
    );
    let limits = joint.limits.unwrap();
    assert_eq!((limits.lower, limits.upper), (0.0, 0.22));
    assert!(index.joint_of_part("cabinet", "body").unwrap().is_none());
    assert_eq!(
        index
            .part("cabinet", "interior")
            .unwrap()
            .part
            .parent
            .as_deref(),
        Some("drawer")
    );
    assert!(index.part("cabinet", "lid").is_err());
    assert!(index.part("nothing", "handle").is_err());
    let names: Vec<String> = index
        .parts("cabinet")
        .unwrap()
        .iter()
        .map(|p| p.part.name.clone())
        .collect();
    assert_eq!(
        names,
        [
            "body",
            "drawer",
            "drawer_bottom",
            "front_panel",
            "handle",
            "interior",
            "top_surface"
        ]
    );
    let volumes: Vec<String> = index
        .regions(RegionKind::ContainmentVolume)
        .iter()
        .map(|r| r.label())
        .collect();
    assert_eq!(volumes, ["cabinet/interior"]);
    // The handle's collision pieces are the bar and its posts, not the whole drawer.
    let pieces = index
        .part_collision_meshes(index.nominal_layout(), "cabinet", "handle")
        .unwrap();
    assert_eq!(pieces.len(), 3);
}

#[test]
fn the_drawer_interior_moves_with_the_drawer_joint() {
    let index = load("drawer_storage");
    let closed = index.nominal_layout().clone();
    let open = closed.with_joint("cabinet", "drawer_joint", 0.2);
    let a = index
        .world_from_part(&closed, "cabinet", "interior")
        .unwrap();
    let b = index.world_from_part(&open, "cabinet", "interior").unwrap();
    // The cabinet faces the robot (yaw pi): opening moves the drawer towards the base (-x in the world).
    let d = b.translation.vector - a.translation.vector;
    assert!((d - Vector3::new(-0.2, 0.0, 0.0)).norm() < 1e-9, "{d}");
    // A point in the open drawer's exposed part is inside the interior only when the drawer is open.
    let p = b * Point3::new(0.1, 0.0, 0.0);
    assert!(index
        .point_in_volume(&open, "cabinet", "interior", &p)
        .unwrap());
    assert!(!index
        .point_in_volume(&closed, "cabinet", "interior", &p)
        .unwrap());
    assert!(index
        .point_in_volume(&open, "cabinet", "handle", &p)
        .is_err());
    // The handle faces the robot.
    let handle = index.world_from_part(&open, "cabinet", "handle").unwrap();
    let normal = handle
        * index
            .part("cabinet", "handle")
            .unwrap()
            .region()
            .unwrap()
            .normal
            .unwrap()
            .into_inner();
    assert!(normal.x < -0.99, "{normal}");
}

#[test]
fn the_microwave_door_swings_about_its_hinge() {
    let index = load("close_microwave");
    let l = index.nominal_layout();
    let closed = l.with_joint("microwave", "door_joint", 0.0);
    let door_open = index.world_from_link(l, "microwave", "door").unwrap();
    let door_closed = index.world_from_link(&closed, "microwave", "door").unwrap();
    // The hinge (the door link origin) stays put; the panel turns by the joint angle.
    assert!((door_open.translation.vector - door_closed.translation.vector).norm() < 1e-12);
    let angle = door_open.rotation.angle_to(&door_closed.rotation);
    assert!((angle - 1.2).abs() < 1e-9, "{angle}");
    let centre = index
        .world_from_part(l, "microwave", "interior")
        .unwrap()
        .translation
        .vector;
    let p = Point3::from(centre);
    let members: Vec<String> = index
        .regions_containing(l, &p, 0.0)
        .iter()
        .map(|r| r.label())
        .collect();
    assert_eq!(members, ["microwave/interior"]);
}

#[test]
fn support_regions_and_cup_regions_answer_membership() {
    let index = load("cup_in_drawer");
    let l = index.nominal_layout();
    let cup = l.world_from_entity["cup"];
    // The cup stands on the cabinet top: its base centre is on the top_surface region.
    let base = cup * Point3::origin();
    let h = index
        .height_above_support(l, "cabinet", "top_surface", &base)
        .unwrap();
    assert!(h.is_some_and(|h| h.abs() < 1e-9), "{h:?}");
    assert!(index
        .region_contains(l, "cabinet", "top_surface", &base, 1e-6)
        .unwrap());
    assert!(!index
        .region_contains(l, "table", "top", &base, 1e-3)
        .unwrap());
    let rim = cup * Point3::new(0.033, 0.0, 0.085);
    assert!(index.region_contains(l, "cup", "rim", &rim, 1e-6).unwrap());
    let inside = cup * Point3::new(0.0, 0.0, 0.05);
    assert!(index.point_in_volume(l, "cup", "cavity", &inside).unwrap());
    assert!(!index
        .region_contains(l, "cup", "body", &inside, 1e-3)
        .unwrap());
}

#[test]
fn cup_to_cabinet_puts_the_cup_under_the_drawer_overhang() {
    let index = load("cup_to_cabinet");
    for seed in 0..10 {
        let l = index.sample_layout(seed).unwrap();
        let cup = l.world_from_entity["cup"].translation.vector;
        let drawer_bottom = index
            .world_from_part(&l, "cabinet", "drawer_bottom")
            .unwrap();
        let below = drawer_bottom.inverse_transform_point(&Point3::from(cup));
        // Straight above the cup is the drawer: its bottom's footprint holds the cup's axis.
        let region = index
            .part("cabinet", "drawer_bottom")
            .unwrap()
            .region()
            .unwrap();
        assert_eq!(
            region.shape.footprint_contains(&below),
            Some(true),
            "seed {seed}"
        );
        assert!(
            below.z < -0.15,
            "the drawer bottom is {:.3} m above the cup base",
            -below.z
        );
    }
}

#[test]
fn containment_volumes_are_free_of_collision_geometry() {
    // The cavity of the cup, the drawer interior and the microwave interior stay open in the collision
    // geometry (Drake takes convex hulls, so the assets are decomposed): no piece's bounding box reaches
    // into the volume shrunk by 2 mm.
    for (task, entity, part) in [
        ("cup_in_drawer", "cup", "cavity"),
        ("cup_in_drawer", "cabinet", "interior"),
        ("close_microwave", "microwave", "interior"),
    ] {
        let index = load(task);
        let l = index.nominal_layout();
        let p = index.part(entity, part).unwrap();
        let region = p.region().unwrap();
        let world_from_region = index.world_from_part(l, entity, part).unwrap();
        let e = p.entity;
        let mut checked = 0;
        for (link_name, link) in &e.asset.links {
            let world_from_link = index.world_from_link(l, entity, link_name).unwrap();
            for c in &link.collisions {
                let in_region = c
                    .mesh
                    .transformed(&(world_from_region.inverse() * world_from_link));
                // Points of the convex piece: its vertices, their pairwise midpoints and the centroid. None
                // may be inside the volume.
                let v = &in_region.vertices;
                let centroid = Point3::from(
                    v.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / v.len() as f64,
                );
                let mut points = vec![centroid];
                for (i, a) in v.iter().enumerate() {
                    points.push(*a);
                    points.extend(v.iter().skip(i + 1).map(|b| nalgebra::center(a, b)));
                }
                for q in points {
                    assert!(
                        !region.contains_local(&q, -0.002),
                        "{task}: {entity}/{link_name}/{} reaches into {part} at {q}",
                        c.name
                    );
                }
                checked += 1;
            }
        }
        assert!(checked > 3, "{task}: {checked} pieces");
    }
}

#[test]
fn world_regions_carry_axes_normals_and_membership() {
    let index = load("cup_in_drawer");
    let l = index.nominal_layout();
    let handle = index.world_region(l, "cabinet", "handle").unwrap();
    assert_eq!(handle.kind, RegionKind::ContactPatch);
    // The cabinet faces the robot: the handle bar runs along world y, its face looks back at the base (-x).
    assert!(handle.axis.unwrap().y.abs() > 0.999);
    assert!(handle.normal.unwrap().x < -0.999);
    assert!(handle.contains(&handle.center(), 0.0));
    assert!(handle.aabb().contains(&handle.center()));
    let top = index.world_region(l, "cabinet", "top_surface").unwrap();
    assert!(top.normal.unwrap().z > 0.999, "support regions face up");
    assert!((top.center().z - 0.30).abs() < 1e-9);
    let above = top.center() + Vector3::new(0.0, 0.0, 0.01);
    assert!(!top.contains(&above, 1e-3) && top.contains(&above, 0.011));
    assert!(
        index.world_region(l, "cabinet", "body").is_err(),
        "a part without a region"
    );
}

#[test]
fn overlap_detection_separates_near_misses_and_catches_real_overlaps() {
    let index = load("two_fruit_placement");
    let l = index.nominal_layout();
    // The bottle stands beside plate_1's rim, inside the corner of the plate's bounding box but clear of it.
    let d = l.world_from_entity["bottle_1"].translation.vector
        - l.world_from_entity["plate_1"].translation.vector;
    let reach = 0.11 + 0.035; // plate radius + bottle radius
    assert!(
        d.x.abs() < reach && d.y.abs() < reach && d.xy().norm() > reach,
        "{d}"
    );
    assert!(index.overlaps(l).is_empty());
    // Moving the orange onto the banana is an overlap, reported with the pieces.
    let mut bad = l.clone();
    let banana = bad.world_from_entity["banana"];
    bad.world_from_entity.insert("orange".into(), banana);
    let found = index.overlaps(&bad);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(
        (found[0].0.as_str(), found[0].1.as_str()),
        ("orange", "banana")
    );
    assert!(
        found[0]
            .2
            .starts_with("orange/orange_hull vs banana/banana_"),
        "{}",
        found[0].2
    );
}

#[test]
fn the_bridge_tests_build_from_what_rust_sends() {
    // The scenes Rust sends the bridge for the bundled tasks and the default settings of the scene calls
    // and the simulation are the data python_bridge/tests builds from (python_bridge/tests/data/bridge/,
    // paths relative to the project), so that the bridge's tests cannot drift from what Rust sends.
    use knowdemo::backend::scene::{bridge_scene, SceneCallSettings};
    use knowdemo::backend::simulation::options_json;
    use knowdemo::validate::SimulationOptions;

    let root = std::fs::canonicalize(env!("CARGO_MANIFEST_DIR")).unwrap();
    let absolute = format!("\"{}/", root.display());
    let mut files: Vec<(String, String)> = TASKS
        .iter()
        .map(|task| {
            let scene = serde_json::to_string_pretty(&bridge_scene(&load(task))).unwrap();
            (format!("{task}.json"), scene.replace(&absolute, "\""))
        })
        .collect();
    let settings = serde_json::json!({
        "scene": SceneCallSettings::default().to_json(),
        "simulate": options_json(&SimulationOptions::default()),
    });
    files.push((
        "settings.json".into(),
        serde_json::to_string_pretty(&settings).unwrap(),
    ));
    let dir = root.join("python_bridge/tests/data/bridge");
    let update = std::env::var("KNOWDEMO_UPDATE_GOLDEN").is_ok_and(|v| v == "1");
    let mut stale = Vec::new();
    for (name, mut text) in files {
        text.push('\n');
        let path = dir.join(&name);
        assert!(
            !text.contains(&absolute),
            "{name}: every path is inside the project"
        );
        if update {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &text).unwrap();
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            stale.push(name);
        }
    }
    assert!(
        stale.is_empty(),
        "{stale:?} in {} differ from what Rust sends; regenerate with KNOWDEMO_UPDATE_GOLDEN=1 \
         cargo test --test scene_index (scripts/update-golden)",
        dir.display()
    );
}
