//! The knowledge's final goals as monitors and a candidate's claimed execution labels, on the bundled
//! tasks (pure Rust: resolution and candidates need no Python).

use std::path::PathBuf;

use knowdemo::attempt::{generate_candidates, CandidateConfig, CandidateRun};
use knowdemo::knowledge::Knowledge;
use knowdemo::plan::request::PlanRequest;
use knowdemo::scene::SceneIndex;
use knowdemo::validate::{goals_for_request, labels_for_request, Goal};

fn run(task: &str, budget: usize, seed: u64) -> (Knowledge, SceneIndex, CandidateRun) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("models/tasks")
        .join(task);
    let k = Knowledge::load(&dir.join("knowledge.json")).unwrap();
    let s = SceneIndex::load(&dir.join("scene.json")).unwrap();
    let config = CandidateConfig {
        budget,
        seed,
        ..CandidateConfig::default()
    };
    let r = generate_candidates(&k, &s, &config).unwrap();
    (k, s, r)
}

fn requests(r: &CandidateRun) -> Vec<&PlanRequest> {
    r.candidates().map(|(_, c)| &c.request).collect()
}

#[test]
fn cup_in_drawer_goals_are_containment_upright_release_and_clearance() {
    let (k, s, r) = run("cup_in_drawer", 3, 1);
    let req = requests(&r)[0];
    let goals = goals_for_request(&k, &r.grounding, &s, req);
    assert!(
        goals.contains(&Goal::Contained {
            object: "cup".into(),
            entity: "cabinet".into(),
            volume_part: "interior".into()
        }),
        "{goals:#?}"
    );
    assert!(goals.iter().any(|g| matches!(g, Goal::Upright { object, tolerance_rad } if object == "cup" && (*tolerance_rad - 0.26).abs() < 1e-12)), "{goals:#?}");
    assert!(goals.contains(&Goal::Released {
        object: "cup".into()
    }));
    assert!(
        goals.contains(&Goal::GripperClear {
            entity: "cabinet".into(),
            part: "interior".into(),
            distance_m: 0.03
        }),
        "{goals:#?}"
    );
}

#[test]
fn drawer_storage_final_goal_is_the_closed_drawer_not_the_opened_one() {
    let (k, s, r) = run("drawer_storage", 4, 1);
    let req = requests(&r)[0];
    let goals = goals_for_request(&k, &r.grounding, &s, req);
    let joints: Vec<&Goal> = goals
        .iter()
        .filter(|g| matches!(g, Goal::JointRange { .. }))
        .collect();
    assert_eq!(joints.len(), 1, "{goals:#?}");
    let Goal::JointRange {
        entity,
        joint,
        min,
        max,
    } = joints[0]
    else {
        unreachable!()
    };
    assert_eq!(
        (entity.as_str(), joint.as_str()),
        ("cabinet", "drawer_joint")
    );
    assert!(max.is_some(), "closed has an upper bound: {goals:#?}");
    assert!(min.is_none_or(|m| m <= 0.0), "{goals:#?}");
    assert!(goals
        .iter()
        .any(|g| matches!(g, Goal::Contained { object, .. } if object == "banana")));
}

#[test]
fn two_fruit_goals_follow_the_candidates_plate_choice() {
    let (k, s, r) = run("two_fruit_placement", 12, 3);
    let reqs = requests(&r);
    assert!(!reqs.is_empty());
    let mut plates = std::collections::BTreeSet::new();
    for req in reqs {
        let goals = goals_for_request(&k, &r.grounding, &s, req);
        let chosen = req.labels["destination.place_banana"]
            .split('/')
            .next()
            .unwrap()
            .to_string();
        plates.insert(chosen.clone());
        assert!(
            goals.contains(&Goal::OnSupport {
                object: "banana".into(),
                entity: chosen.clone(),
                part: "surface".into()
            }),
            "{chosen}: {goals:#?}"
        );
        assert!(goals
            .iter()
            .any(|g| matches!(g, Goal::OnSupport { object, .. } if object == "orange")));
        assert!(goals.iter().any(
            |g| matches!(g, Goal::GripperClearOf { entity, distance_m } if entity == "banana" && (*distance_m - 0.02).abs() < 1e-12)
        ), "{goals:#?}");
    }
    assert!(!plates.is_empty());
}

#[test]
fn labels_follow_the_candidates_order_and_contacts() {
    let (_, _, r) = run("drawer_storage", 8, 2);
    let mut modes = std::collections::BTreeSet::new();
    for req in requests(&r) {
        let labels = labels_for_request(req);
        let order: Vec<&str> = labels.subtasks.iter().map(|s| s.subtask.as_str()).collect();
        assert_eq!(order.join(","), req.labels["order"]);
        for s in &labels.subtasks {
            let contact = &req.labels[&format!("contact.{}", s.subtask)];
            assert!(contact.starts_with(&format!("{}/{}", s.contact_part, s.interaction_mode)));
            assert_eq!(
                s.grasp_strategy.is_none(),
                s.interaction_mode == "surface_push"
            );
            assert!(
                s.target_entities.contains(&"cabinet".to_string())
                    || s.target_entities.contains(&"banana".to_string())
            );
        }
        modes.insert(labels.mode().id());
    }
    // both closures (handle and panel) are drawn over 8 attempts
    assert!(modes.len() >= 2, "{modes:#?}");
}
