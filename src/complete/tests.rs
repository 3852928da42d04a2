//! Completion of the bundled tasks (pure Rust: the scene index and the knowledge, no Python).

use std::path::PathBuf;

use nalgebra::{Isometry3, Vector3};

use super::*;
use crate::knowledge::{InteractionMode, Phase, Provenance};
use crate::scene::{Region, RegionKind, Shape};

const TASKS: [&str; 5] = [
    "drawer_storage",
    "two_fruit_placement",
    "close_microwave",
    "cup_in_drawer",
    "cup_to_cabinet",
];

fn task(name: &str) -> (Knowledge, SceneIndex) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("models/tasks")
        .join(name);
    let k = Knowledge::load(&dir.join("knowledge.json")).expect("knowledge loads");
    let index = SceneIndex::load(&dir.join("scene.json")).expect("scene loads");
    (k, index)
}

fn rejected<'a>(
    c: &'a Completion,
    subject: &str,
    candidate: &str,
) -> Option<(&'static str, &'a str)> {
    c.findings.iter().find_map(|f| match &f.verdict {
        Verdict::Rejected { rule, why } if f.subject == subject && f.candidate == candidate => {
            Some((*rule, why.as_str()))
        }
        _ => None,
    })
}

fn admitted(c: &Completion, subject: &str, candidate: &str) -> bool {
    c.findings.iter().any(|f| {
        f.subject == subject
            && f.candidate == candidate
            && matches!(f.verdict, Verdict::Admitted { .. })
    })
}

#[test]
fn completion_from_the_references_contains_every_hand_written_alternative() {
    for name in TASKS {
        let (k, index) = task(name);
        let c = complete(&without_variations(&k), &index).expect("completes");
        let done = &c.knowledge;
        for v in &k.variations.contacts {
            for a in &v.alternatives {
                let found = done
                    .alternatives(&v.subtask, &v.role)
                    .into_iter()
                    .any(|d| d.part == a.part && d.mode == a.mode && d.strategy == a.strategy);
                assert!(
                    found,
                    "{name}: {}.{} {}/{} missing from the completion:\n{}",
                    v.subtask,
                    v.role,
                    a.part,
                    a.mode.name(),
                    explain_text(&c)
                );
            }
        }
        for g in &k.variations.order_freedom {
            for (i, a) in g.subtasks.iter().enumerate() {
                for b in g.subtasks.iter().skip(i + 1) {
                    assert!(done.is_order_free(a, b), "{name}: {a} <-> {b} not freed");
                }
            }
        }
        for e in &k.variations.entity_choice {
            assert!(
                done.variations
                    .entity_choice
                    .iter()
                    .any(|d| d.object == e.object),
                "{name}: no entity choice of {}",
                e.object
            );
        }
        // Every derived record is a deduction with a rationale.
        for v in &done.variations.contacts {
            for a in &v.alternatives {
                assert!(
                    matches!(&a.provenance, Provenance::Deduction { rationale } if !rationale.is_empty())
                );
            }
        }
        // Deterministic: the same inputs give the same bytes.
        let again = complete(&without_variations(&k), &index).expect("completes");
        assert_eq!(
            c.knowledge.to_json_pretty().unwrap(),
            again.knowledge.to_json_pretty().unwrap()
        );
    }
}

#[test]
fn completion_keeps_what_is_written_and_adds_no_duplicates() {
    for name in TASKS {
        let (k, index) = task(name);
        let c = complete(&k, &index).expect("completes");
        let v = &c.knowledge.variations;
        assert_eq!(
            v.contacts[..k.variations.contacts.len()],
            k.variations.contacts[..]
        );
        assert_eq!(
            v.order_freedom[..k.variations.order_freedom.len()],
            k.variations.order_freedom[..]
        );
        assert_eq!(
            v.entity_choice[..k.variations.entity_choice.len()],
            k.variations.entity_choice[..]
        );
        let (_, rest) = c
            .knowledge
            .variations
            .contacts
            .split_at(k.variations.contacts.len());
        for d in rest {
            for a in &d.alternatives {
                let dup = k
                    .alternatives(&d.subtask, &d.role)
                    .into_iter()
                    .any(|e| e.part == a.part && e.mode == a.mode && e.strategy == a.strategy);
                assert!(!dup, "{name}: {}/{} duplicated", a.part, a.mode.name());
            }
        }
        // The rest of the knowledge is untouched.
        assert_eq!(c.knowledge.objects, k.objects);
        assert_eq!(c.knowledge.subtasks, k.subtasks);
        assert_eq!(c.knowledge.conditions, k.conditions);
        assert_eq!(c.knowledge.references, k.references);
    }
}

#[test]
fn articulation_contacts_follow_the_joint_motion_and_the_operators() {
    let (k, index) = task("drawer_storage");
    let c = complete(&without_variations(&k), &index).unwrap();
    // Closing: the handle grasp, the front-panel push and the push with the closed hand on the handle.
    assert!(admitted(
        &c,
        "close_drawer.drawer",
        "handle/grasped_articulation/handle"
    ));
    assert!(admitted(
        &c,
        "close_drawer.drawer",
        "front_panel/surface_push"
    ));
    assert!(admitted(&c, "close_drawer.drawer", "handle/surface_push"));
    let push = c
        .knowledge
        .alternatives("close_drawer", "drawer")
        .into_iter()
        .find(|a| a.part == "handle" && a.mode == InteractionMode::SurfacePush)
        .expect("the handle push is derived");
    assert_eq!(push.strategy, None, "a push grasps nothing");
    assert!(!push.position_varies, "one contact: the bar's outer face");
    // Opening: pushing the handle would close the drawer too.
    assert_eq!(
        rejected(&c, "open_drawer.drawer", "handle/surface_push").map(|r| r.0),
        Some("push direction")
    );
    // Opening: a push on the front panel would close the drawer.
    let (rule, why) = rejected(&c, "open_drawer.drawer", "front_panel/surface_push").unwrap();
    assert_eq!(rule, "push direction");
    assert!(why.contains("closes"), "{why}");
    assert!(admitted(
        &c,
        "open_drawer.drawer",
        "handle/grasped_articulation/handle"
    ));
    // Parts the joint does not move, and parts with no contact patch.
    assert_eq!(
        rejected(&c, "open_drawer.drawer", "top_surface").map(|r| r.0),
        Some("does not move with the joint")
    );
    assert_eq!(
        rejected(&c, "open_drawer.drawer", "interior").map(|r| r.0),
        Some("no contact patch")
    );
    // A face offers no grasp.
    assert_eq!(
        rejected(
            &c,
            "close_drawer.drawer",
            "front_panel/grasped_articulation"
        )
        .map(|r| r.0),
        Some("no grasp geometry")
    );

    let (k, index) = task("close_microwave");
    let c = complete(&without_variations(&k), &index).unwrap();
    assert!(admitted(&c, "close_door.door", "door_panel/surface_push"));
    // The handle's grasp-and-swing is admitted; a closed-hand push on the swinging handle has no operator.
    assert!(admitted(
        &c,
        "close_door.door",
        "handle/grasped_articulation/handle"
    ));
    let (rule, why) = rejected(&c, "close_door.door", "handle/surface_push").unwrap();
    assert_eq!(rule, "no operator");
    assert!(why.contains("revolute"), "{why}");
}

#[test]
fn grasp_strategies_follow_the_parts_and_their_geometry() {
    let (k, index) = task("cup_in_drawer");
    let c = complete(&without_variations(&k), &index).unwrap();
    let s = "place_cup_in_drawer.object";
    assert!(admitted(&c, s, "rim/grasp_transport/rim"));
    assert!(admitted(&c, s, "body/grasp_transport/body"));
    assert!(admitted(&c, s, "rim/top_down"));
    assert!(admitted(&c, s, "body/side"), "{}", explain_text(&c));
    assert_eq!(
        rejected(&c, s, "cavity").map(|r| r.0),
        Some("no contact patch")
    );

    // A banana lies flat: no side approach for its body.
    let (k, index) = task("two_fruit_placement");
    let c = complete(&without_variations(&k), &index).unwrap();
    assert!(admitted(&c, "place_banana.object", "body/top_down"));
    assert_eq!(
        rejected(&c, "place_banana.object", "body/side").map(|r| r.0),
        Some("lies flat")
    );
    assert!(admitted(&c, "place_orange.object", "body/side"));
    // The hand-written approach hints decide where they exist.
    let c = complete(&k, &index).unwrap();
    assert!(!admitted(&c, "place_banana.object", "body/top_down"));
}

#[test]
fn a_body_wider_than_the_gripper_is_rejected_by_the_aperture_rule() {
    let region = |size: Vector3<f64>| Region {
        kind: RegionKind::ContactPatch,
        link_from_region: Isometry3::identity(),
        shape: Shape::Box { size },
        axis: None,
        normal: None,
    };
    let wide = region(Vector3::new(0.12, 0.15, 0.1));
    let narrow = region(Vector3::new(0.05, 0.15, 0.1));
    let max = crate::sampling::GripperModel::panda().max_width_m();
    assert!(
        contacts::fits_aperture(&wide, crate::operators::support::ContactShape::Solid, max)
            .is_err()
    );
    assert!(
        contacts::fits_aperture(&narrow, crate::operators::support::ContactShape::Solid, max)
            .is_ok()
    );
}

#[test]
fn order_freedom_follows_precedence_and_goal_conflicts() {
    let (k, index) = task("two_fruit_placement");
    let c = complete(&without_variations(&k), &index).unwrap();
    assert!(admitted(
        &c,
        "place_banana, place_orange",
        "place_banana <-> place_orange"
    ));
    assert!(c.knowledge.is_order_free("place_banana", "place_orange"));

    let (k, index) = task("drawer_storage");
    let c = complete(&without_variations(&k), &index).unwrap();
    let (rule, why) = rejected(
        &c,
        "open_drawer, close_drawer",
        "open_drawer <-> close_drawer",
    )
    .unwrap();
    assert_eq!(rule, "precedence");
    assert!(why.contains("insert_banana"), "{why}");
    assert!(c.knowledge.variations.order_freedom.is_empty());

    // Without the conditions that order them, opening and closing the drawer still conflict.
    let mut free = without_variations(&k);
    free.conditions.retain(|c| c.phase != Phase::Before);
    let mut findings = Vec::new();
    let groups = order::order_freedom(&free, &mut findings);
    let conflict = findings
        .iter()
        .find(|f| f.candidate == "open_drawer <-> close_drawer");
    assert!(
        matches!(
            conflict.map(|f| &f.verdict),
            Some(Verdict::Rejected {
                rule: "goal conflict",
                ..
            })
        ),
        "{findings:?}"
    );
    assert!(groups
        .iter()
        .all(|g| !(g.subtasks.contains(&"open_drawer".to_string())
            && g.subtasks.contains(&"close_drawer".to_string()))));
}

#[test]
fn entity_choice_needs_several_matching_destinations() {
    let (k, index) = task("two_fruit_placement");
    let c = complete(&without_variations(&k), &index).unwrap();
    assert!(
        admitted(&c, "plate", "any of [plate_1, plate_2]")
            || admitted(&c, "plate", "any of [plate_2, plate_1]")
    );
    let (k, index) = task("cup_to_cabinet");
    let c = complete(&without_variations(&k), &index).unwrap();
    let f = c
        .findings
        .iter()
        .find(|f| f.area == Area::Entity && f.subject == "cabinet")
        .unwrap();
    assert!(matches!(
        f.verdict,
        Verdict::Rejected {
            rule: "single entity",
            ..
        }
    ));
    assert!(c.knowledge.variations.entity_choice.is_empty());
}
