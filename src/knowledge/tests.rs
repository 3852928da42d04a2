//! Unit tests of the checks and accessors on the bundled tasks and on crafted mutations of them.

use std::path::Path;

use super::*;

const DRAWER: &str = include_str!("../../models/tasks/drawer_storage/knowledge.json");
const FRUIT: &str = include_str!("../../models/tasks/two_fruit_placement/knowledge.json");
const CUP_IN: &str = include_str!("../../models/tasks/cup_in_drawer/knowledge.json");

fn drawer() -> Knowledge {
    Knowledge::from_json_str(DRAWER, Path::new("drawer.json")).unwrap()
}

/// The (path, problem text) pairs of a mutated knowledge.
fn errors_of(k: Knowledge) -> Vec<(String, String)> {
    match validate(k) {
        Ok(_) => vec![],
        Err(e) => {
            e.0.into_iter()
                .map(|e| (e.path, e.problem.to_string()))
                .collect()
        }
    }
}

fn has(errors: &[(String, String)], path: &str, text: &str) -> bool {
    errors.iter().any(|(p, m)| p == path && m.contains(text))
}

#[test]
fn bundled_tasks_are_valid_and_round_trip() {
    for (name, text) in [("drawer", DRAWER), ("fruit", FRUIT), ("cup_in", CUP_IN)] {
        let k = Knowledge::from_json_str(text, Path::new(name)).unwrap();
        let again =
            Knowledge::from_json_str(&k.to_json_pretty().unwrap(), Path::new(name)).unwrap();
        assert_eq!(again, k, "{name}");
    }
}

#[test]
fn inferred_precedence_differs_from_observed_order() {
    let k = drawer();
    let edges: Vec<(String, String)> = k
        .inferred_precedence()
        .into_iter()
        .map(|p| (p.before, p.after))
        .collect();
    assert_eq!(
        edges,
        vec![
            ("open_drawer".to_string(), "insert_banana".to_string()),
            ("insert_banana".to_string(), "close_drawer".to_string()),
        ]
    );
    // Two-fruit: no precedence, the observed order is one of two admissible orders.
    let f = Knowledge::from_json_str(FRUIT, Path::new("fruit")).unwrap();
    assert!(f.inferred_precedence().is_empty());
    assert_eq!(f.observed_order(), ["place_banana", "place_orange"]);
    assert!(f.is_order_free("place_orange", "place_banana"));
    assert_eq!(
        f.admissible_orders(10),
        vec![
            vec!["place_banana".to_string(), "place_orange".to_string()],
            vec!["place_orange".to_string(), "place_banana".to_string()],
        ]
    );
    // Without the order-freedom record, the observed order is kept.
    let mut g = f.clone();
    g.variations.order_freedom.clear();
    assert_eq!(g.admissible_orders(10).len(), 1);
}

#[test]
fn accessors_serve_resolution() {
    let k = drawer();
    assert_eq!(
        k.role("close_drawer", "drawer"),
        Some(&RoleBinding {
            object: "cabinet".into(),
            part: Some("drawer".into())
        })
    );
    let alts: Vec<(&str, InteractionMode, Option<GraspStrategy>)> = k
        .alternatives("close_drawer", "drawer")
        .into_iter()
        .map(|a| (a.part.as_str(), a.mode, a.strategy))
        .collect();
    assert_eq!(
        alts,
        vec![
            (
                "handle",
                InteractionMode::GraspedArticulation,
                Some(GraspStrategy::Handle)
            ),
            ("front_panel", InteractionMode::SurfacePush, None),
        ]
    );
    assert_eq!(
        k.conditions_of("close_drawer", Some(Phase::Before)).count(),
        2
    );
    assert_eq!(k.conditions_of("close_drawer", None).count(), 5);
    assert_eq!(
        k.approach_hints("insert_banana", GraspStrategy::Body).len(),
        1
    );
    assert!(k
        .approach_hints("insert_banana", GraspStrategy::Rim)
        .is_empty());
    assert!(k
        .part("cabinet", "drawer")
        .and_then(|p| p.joint.as_ref())
        .is_some());
    assert_eq!(k.motions_of("open_drawer").count(), 1);
    assert_eq!(k.contact_references_of("close_drawer").count(), 1);
    let c = Knowledge::from_json_str(CUP_IN, Path::new("cup")).unwrap();
    let hint = c.approach_hints("place_cup_in_drawer", GraspStrategy::Rim);
    assert_eq!(hint.len(), 1);
    assert_eq!(hint[0].rule, ApproachRule::TopDown);
    assert!(!hint[0].provenance.is_video());
}

#[test]
fn argument_kinds_and_parameters_are_typed() {
    let mut k = drawer();
    // joint_state on a whole object, containment with a relation, joint_state without its joint.
    k.conditions[0].holds.args = vec!["object".into()];
    k.conditions[0].subtask = "insert_banana".into();
    k.conditions[1].holds.relation = Some(SpatialRelation::On);
    k.conditions[6].holds.joint = None;
    let e = errors_of(k);
    assert!(
        has(
            &e,
            "$.conditions[0].holds.args[0]",
            "must be a role bound to a part with a joint"
        ),
        "{e:?}"
    );
    assert!(has(
        &e,
        "$.conditions[1].holds.relation",
        "does not take the parameter `relation`"
    ));
    assert!(has(
        &e,
        "$.conditions[6].holds.joint",
        "requires the parameter `joint`"
    ));
}

#[test]
fn modes_and_strategies_suit_actions_and_parts() {
    let mut k = drawer();
    k.variations.contacts[2].alternatives[0].strategy = Some(GraspStrategy::Rim);
    k.variations.contacts[2].alternatives[1].strategy = Some(GraspStrategy::Handle);
    k.references.contacts[1].mode = InteractionMode::SurfacePush;
    let e = errors_of(k);
    assert!(
        has(
            &e,
            "$.variations.contacts[2].alternatives[0].strategy",
            "strategy `rim` places contacts on the part `rim`"
        ),
        "{e:?}"
    );
    assert!(has(
        &e,
        "$.variations.contacts[2].alternatives[1].strategy",
        "does not grasp"
    ));
    assert!(has(
        &e,
        "$.references.contacts[1].mode",
        "not supported for a `transport` action"
    ));
}

#[test]
fn order_records_must_agree_with_precedence() {
    let mut k = drawer();
    k.references.observed_order.subtasks.swap(0, 1);
    k.variations.order_freedom.push(OrderFreedom {
        id: "wrong".into(),
        subtasks: vec!["open_drawer".into(), "close_drawer".into()],
        provenance: Provenance::Deduction {
            rationale: "mistaken".into(),
        },
    });
    let e = errors_of(k);
    assert!(
        has(
            &e,
            "$.references.observed_order.subtasks[0]",
            "\"open_drawer\" must precede \"insert_banana\""
        ),
        "{e:?}"
    );
    assert!(has(
        &e,
        "$.variations.order_freedom[0].subtasks",
        "declared free in order, but precedence orders them"
    ));
}

#[test]
fn inferred_cycles_are_reported_even_without_explicit_dependencies() {
    let mut k = drawer();
    // open_drawer now requires the drawer closed with the banana inside, which close_drawer produces.
    k.conditions.push(Condition {
        id: "loop".into(),
        subtask: "open_drawer".into(),
        phase: Phase::Before,
        holds: k.subtasks[2].goal[0].clone(),
        provenance: Provenance::Deduction {
            rationale: "mistaken".into(),
        },
    });
    let e = errors_of(k);
    assert!(
        e.iter().any(|(_, m)| m
            .contains("cycle: open_drawer -> insert_banana -> close_drawer -> open_drawer")),
        "{e:?}"
    );
}

#[test]
fn actions_times_and_ids_are_checked() {
    let mut k = drawer();
    k.subtasks[1].action.destination = None;
    k.subtasks[0].action.object = "missing".into();
    k.subtasks[2].interval.end_s = 20.0;
    k.subtasks[1].events[0].time_s = 1.0;
    k.objects[2].id = "banana".into();
    k.subtasks[0].roles.insert(
        GRIPPER_ROLE.into(),
        RoleBinding {
            object: "banana".into(),
            part: None,
        },
    );
    k.references.motions[0].end_s = 9.0;
    k.references.tracks[0].file = "../escape.json".into();
    k.format = "knowdemo.knowledge/0".into();
    let e = errors_of(k);
    for (path, text) in [
        (
            "$.subtasks[1].action.destination",
            "missing critical field `destination`",
        ),
        ("$.subtasks[0].action.object", "unknown role \"missing\""),
        ("$.subtasks[2].interval", "the video's length"),
        (
            "$.subtasks[1].events[0].time_s",
            "outside the subtask interval",
        ),
        ("$.objects[2].id", "duplicate object id \"banana\""),
        ("$.subtasks[0].roles.gripper", "reserved"),
        (
            "$.references.motions[0].start_s",
            "must be non-empty and lie inside subtask",
        ),
        ("$.references.tracks[0].file", "inside the task folder"),
        ("$.format", "unsupported format"),
    ] {
        assert!(has(&e, path, text), "{path}: {text}\n{e:?}");
    }
}

#[test]
fn errors_carry_file_positions() {
    let text = DRAWER.replace(
        "\"object\": \"table\", \"part\": \"top\"",
        "\"object\": \"table\", \"part\": \"leg\"",
    );
    let e = Knowledge::from_json_str(&text, Path::new("d.json")).unwrap_err();
    assert_eq!(e.0.len(), 1, "{e}");
    let shown = e.0[0].to_string();
    assert!(shown.starts_with("d.json:"), "{shown}");
    assert!(shown.contains("$.subtasks[1].roles.source.part: object \"table\" has no part \"leg\"; expected one of `top`"), "{shown}");
}

#[test]
fn shape_errors_are_collected_per_record() {
    let text = DRAWER
        .replacen("\"phase\": \"before\"", "\"phase\": \"first\"", 1)
        .replacen("\"mode\": \"grasp_transport\"", "\"mode\": \"grab\"", 1)
        .replacen(
            "\"description\": \"pull the drawer open by its handle\"",
            "\"descripton\": \"x\"",
            1,
        );
    let e = Knowledge::from_json_str(&text, Path::new("d.json")).unwrap_err();
    let paths: Vec<&str> = e.0.iter().map(|e| e.path.as_str()).collect();
    assert_eq!(e.0.len(), 3, "{e}");
    assert!(paths.contains(&"$.conditions[0].phase"), "{paths:?}");
    assert!(
        paths.contains(&"$.references.contacts[1].mode"),
        "{paths:?}"
    );
    assert!(e.to_string().contains("unknown field `descripton`"), "{e}");
}

#[test]
fn resolution_sees_roles_with_designators_and_required_parts() {
    let k = drawer();
    let refs = k.role_refs();
    assert_eq!(refs.len(), 8);
    let first = refs[0];
    assert_eq!((first.subtask, first.role), ("open_drawer", "drawer"));
    assert_eq!(first.designator.object_type, "drawer_cabinet");
    let parts: Vec<&str> = k.referenced_parts("cabinet").into_iter().collect();
    assert_eq!(parts, ["drawer", "front_panel", "handle", "interior"]);
    let banana: Vec<&str> = k.referenced_parts("banana").into_iter().collect();
    assert_eq!(banana, ["body"]);
    assert!(k.referenced_parts("nothing").is_empty());
}

#[test]
fn unsatisfiable_orders_give_no_order_quickly() {
    let mut k = drawer();
    k.subtasks[0].depends_on = vec!["close_drawer".into()];
    assert!(validate(k.clone()).is_err());
    assert!(k.admissible_orders(10).is_empty());
}
