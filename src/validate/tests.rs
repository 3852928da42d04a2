//! Unit tests of the monitors and label verification on synthetic rollouts over the Cup-in-Drawer scene.

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::labels::verify_labels;
use super::monitor::{
    evaluate, goal_conditions, grasp_windows, joint_fraction, ArticulationFailure, Check,
    ClearanceFailure, Condition, Failure, Goal, MonitorOptions, PlacementFailure, PredicateFailure,
};
use super::rollout::{Contact, GeometryRef, Rollout, RolloutFrame, SimStatus};
use crate::dataset::{ExecutionLabels, SubtaskLabel};
use crate::plan::trajectory::GripperCommand;
use crate::scene::SceneIndex;

fn index() -> SceneIndex {
    let scene =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tasks/cup_in_drawer/scene.json");
    SceneIndex::load(&scene).expect("scene loads")
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn contact(model: &str, link: &str, geometry: &str) -> Contact {
    Contact {
        a: GeometryRef::parse("robot/panda_leftfinger/Box_3").expect("label"),
        b: GeometryRef {
            model: model.into(),
            link: link.into(),
            geometry: geometry.into(),
        },
        max_normal_force_n: 30.0,
    }
}

/// 30 frames at 10 Hz: grasp on for frames 5..15, the cup carried with the TCP (plus `slip` m per frame
/// along x while held), then left where it was released.
fn rollout(index: &SceneIndex, slip: f64, touch_after_release: bool) -> Rollout {
    rollout_touching(index, slip, touch_after_release.then_some(25))
}

/// As [`rollout`], the robot touching the cup again at frame `touch` (the release is at frame 15).
fn rollout_touching(index: &SceneIndex, slip: f64, touch: Option<usize>) -> Rollout {
    let layout = index.nominal_layout();
    let cup0 = layout.world_from_entity["cup"];
    let mut frames = Vec::new();
    let mut cup = cup0;
    for k in 0..30usize {
        let t = k as f64 * 0.1;
        let grasping = (5..15).contains(&k);
        let tcp = if k < 5 {
            at(0.4, 0.0, 0.5)
        } else if k < 15 {
            cup0 * at(0.0, 0.0, 0.08) * at(0.0, 0.01 * (k - 5) as f64, 0.0)
        } else {
            at(0.4, 0.0, 0.6)
        };
        if grasping {
            cup = tcp * at(0.0, 0.0, -0.08) * at(slip * (k - 5) as f64, 0.0, 0.0);
        }
        let mut contacts = Vec::new();
        if grasping || touch == Some(k) {
            contacts.push(contact("cup", "cup", "cup_wall_1"));
        }
        let mut world_from_entity = layout.world_from_entity.clone();
        world_from_entity.insert("cup".into(), cup);
        frames.push(RolloutFrame {
            time_s: t,
            q: [0.0; 7],
            qd: [0.0; 7],
            finger_positions_m: if grasping { [0.002; 2] } else { [0.04; 2] },
            gripper: if grasping {
                GripperCommand::Close
            } else {
                GripperCommand::Open
            },
            grasping,
            segment: None,
            world_from_tcp: tcp,
            world_from_entity,
            joint_positions: layout.joint_positions.clone(),
            contacts,
            image: None,
            wrist_image: None,
        });
    }
    Rollout {
        status: SimStatus::Completed,
        rate_hz: 10.0,
        time_step_s: 2e-3,
        sim_time_s: 2.9,
        wall_time_s: 1.0,
        trajectory_end_s: 1.9,
        frames,
    }
}

fn transport_conditions() -> Vec<Condition> {
    vec![
        Condition {
            subtask: "move".into(),
            check: Check::GraspHeld {
                object: "cup".into(),
                grasp: 0,
            },
        },
        Condition {
            subtask: "move".into(),
            check: Check::ReleasedAfter {
                object: "cup".into(),
                grasp: 0,
            },
        },
        Condition {
            subtask: "move".into(),
            check: Check::Withdrawn {
                object: "cup".into(),
            },
        },
    ]
}

fn predicates(index: &SceneIndex, r: &Rollout, c: &[Condition]) -> Vec<(String, String)> {
    evaluate(index, r, c, &MonitorOptions::default())
        .failures
        .into_iter()
        .map(|f| (f.subtask, f.predicate.key().to_string()))
        .collect()
}

#[test]
fn grasp_windows_follow_the_grasp_flag() {
    let index = index();
    assert_eq!(grasp_windows(&rollout(&index, 0.0, false)), vec![(5, 15)]);
}

#[test]
fn a_held_released_withdrawn_transport_passes() {
    let index = index();
    let r = rollout(&index, 0.0, false);
    assert_eq!(
        predicates(&index, &r, &transport_conditions()),
        Vec::<(String, String)>::new()
    );
}

/// The failures' report lines: `subtask: predicate: detail`, the detail with the measured values.
fn reports(index: &SceneIndex, r: &Rollout, c: &[Condition]) -> Vec<String> {
    evaluate(index, r, c, &MonitorOptions::default())
        .failures
        .iter()
        .map(ToString::to_string)
        .collect()
}

#[test]
fn failures_report_what_was_measured() {
    let index = index();
    assert_eq!(
        // 6 mm per frame relative to the TCP from the settled frame at 1.0 s: 18 mm at 1.3 s, 24 at 1.4 s
        reports(&index, &rollout(&index, 0.006, false), &transport_conditions()),
        ["move: grasp_held: cup moved 24.0 mm / 0.00 rad relative to the gripper (limits 15.0 mm / 0.25 rad), beyond them from t = 1.30 s, worst at t = 1.40 s"]
    );
    assert_eq!(
        reports(&index, &rollout(&index, 0.0, true), &transport_conditions()),
        ["move: released: the robot touches cup at t = 2.50 s, after the release at 1.50 s"]
    );
    // details of the other families, value for value
    let cases: [(Failure, &str); 5] = [
        (
            ClearanceFailure::TooClose {
                entity: "cabinet".into(),
                part: Some("handle".into()),
                distance_m: 0.012,
                required_m: 0.03,
            }
            .into(),
            "the TCP ends 12.0 mm from cabinet/handle (needs > 30.0 mm)",
        ),
        (
            ArticulationFailure::OutOfRange {
                entity: "cabinet".into(),
                joint: "drawer".into(),
                q: 0.2,
                min: None,
                max: Some(0.1),
            }
            .into(),
            "cabinet/drawer ends at 0.2000, required in [-, 0.1000]",
        ),
        (
            PlacementFailure::OutsideSupport {
                object: "cup".into(),
                at: nalgebra::Point3::new(0.1, 0.2, 0.3),
                support: vec!["cabinet".into(), "table".into()],
            }
            .into(),
            "cup at (0.100, 0.200, 0.300) is in no region of cabinet, table",
        ),
        (
            Failure::EntityAbsent {
                entity: "cup".into(),
                time_s: 3.0,
            },
            "cup is not in the rollout (t = 3.00 s)",
        ),
        (
            crate::validate::LabelFailure::OnlyBefore {
                entity: "cabinet".into(),
                time_s: 1.0,
                previous: "open".into(),
                previous_s: 2.5,
            }
            .into(),
            "the robot touched cabinet at t = 1.00 s, only before open's first contact at 2.50 s",
        ),
    ];
    for (failure, detail) in cases {
        assert_eq!(failure.to_string(), detail);
    }
}

#[test]
fn slip_and_late_contact_fail_their_predicates() {
    let index = index();
    // 5 mm per frame relative to the TCP: 20 mm over the checked window (after the 0.5 s settling)
    let r = rollout(&index, 0.005, false);
    assert_eq!(
        predicates(&index, &r, &transport_conditions()),
        vec![("move".to_string(), "grasp_held".to_string())]
    );
    let r = rollout(&index, 0.0, true);
    assert_eq!(
        predicates(&index, &r, &transport_conditions()),
        vec![("move".to_string(), "released".to_string())]
    );
    // A touch while the gripper opens (0.5 s after the release) is part of the release; from 0.8 s on,
    // the hand withdrawing, it is not.
    let settle = MonitorOptions::default().release_settle_s;
    assert!((settle - 0.8).abs() < 1e-12);
    let r = rollout_touching(&index, 0.0, Some(20));
    assert!(predicates(&index, &r, &transport_conditions()).is_empty());
    let r = rollout_touching(&index, 0.0, Some(23));
    assert_eq!(
        predicates(&index, &r, &transport_conditions()),
        vec![("move".to_string(), "released".to_string())]
    );
}

#[test]
fn a_diverged_rollout_is_not_accepted() {
    let index = index();
    let mut r = rollout(&index, 0.0, false);
    r.status = SimStatus::Diverged {
        reason: "non-finite state".into(),
    };
    let v = evaluate(
        &index,
        &r,
        &transport_conditions(),
        &MonitorOptions::default(),
    );
    assert!(!v.accepted);
    assert_eq!(v.counts().get("simulation/completed"), Some(&1));
    assert_eq!(
        v.failures[0].to_string(),
        "simulation: completed: non-finite state"
    );
    // Without frames nothing else can be checked.
    r.frames.clear();
    let v = evaluate(
        &index,
        &r,
        &transport_conditions(),
        &MonitorOptions::default(),
    );
    let keys: Vec<String> = v.failures.iter().map(PredicateFailure::key).collect();
    assert_eq!(keys, ["simulation/completed", "simulation/completed"]);
    assert_eq!(
        v.failures[1].to_string(),
        "simulation: completed: no frames were recorded"
    );
}

#[test]
fn goals_check_joint_state_support_and_clearance() {
    let index = index();
    let r = rollout(&index, 0.0, false);
    let q = r.frames[0].joint_positions["cabinet"]["drawer_joint"];
    let ok = goal_conditions(&[
        Goal::JointState {
            entity: "cabinet".into(),
            joint: "drawer_joint".into(),
            target: q,
            tolerance: 0.01,
        },
        Goal::Released {
            object: "cup".into(),
        },
        Goal::GripperClear {
            entity: "cup".into(),
            part: "body".into(),
            distance_m: 0.03,
        },
    ]);
    assert_eq!(predicates(&index, &r, &ok), Vec::<(String, String)>::new());
    let bad = goal_conditions(&[
        Goal::JointState {
            entity: "cabinet".into(),
            joint: "drawer_joint".into(),
            target: q + 0.1,
            tolerance: 0.01,
        },
        Goal::Contained {
            object: "cup".into(),
            entity: "cabinet".into(),
            volume_part: "interior".into(),
        },
        Goal::GripperClear {
            entity: "cup".into(),
            part: "body".into(),
            distance_m: 1.0,
        },
    ]);
    assert_eq!(
        predicates(&index, &r, &bad),
        vec![
            ("final_goal".to_string(), "joint_state".to_string()),
            ("final_goal".to_string(), "contained".to_string()),
            ("final_goal".to_string(), "gripper_clear".to_string()),
        ]
    );
    let f = joint_fraction(&index, "cabinet", "drawer_joint", q).expect("limits");
    assert!(f > 0.0 && f <= 1.0, "{f}");
}

#[test]
fn a_push_touching_the_handle_is_not_a_panel_push() {
    let index = index();
    let mut r = rollout(&index, 0.0, false);
    r.frames[3]
        .contacts
        .push(contact("cabinet", "drawer", "drawer_front"));
    let label = |part: &str, mode: &str| ExecutionLabels {
        subtasks: vec![SubtaskLabel {
            subtask: "close".into(),
            target_entities: vec!["cabinet".into()],
            contact_part: part.into(),
            interaction_mode: mode.into(),
            grasp_strategy: None,
        }],
    };
    assert!(verify_labels(&index, &label("front_panel", "surface_push"), &r).is_empty());
    let failures = verify_labels(&index, &label("handle", "grasped_articulation"), &r);
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].predicate.key(), "label_contact_part");
    r.frames[4]
        .contacts
        .push(contact("cabinet", "drawer", "handle_bar"));
    let failures = verify_labels(&index, &label("front_panel", "surface_push"), &r);
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].predicate.key(), "label_interaction_mode");
    assert!(verify_labels(&index, &label("handle", "grasped_articulation"), &r).is_empty());
}

#[test]
fn geometry_labels_parse() {
    let g = GeometryRef::parse("cabinet/drawer/handle_bar").expect("three parts");
    assert_eq!(
        (g.model.as_str(), g.link.as_str(), g.geometry.as_str()),
        ("cabinet", "drawer", "handle_bar")
    );
    assert!(!g.is_robot());
    assert!(GeometryRef::parse("robot").is_none());
}

#[test]
fn a_placement_carried_away_by_its_support_is_measured_once_settled() {
    let index = index();
    let mut r = rollout(&index, 0.0, false);
    let placed = r.frames[15].world_from_entity["cup"];
    // the support (a drawer closing) carries the placed cup 0.2 m from frame 24 on (after it settled)
    for f in r.frames.iter_mut().skip(24) {
        f.world_from_entity
            .insert("cup".into(), at(0.2, 0.0, 0.0) * placed);
    }
    let check = |moves_later: Option<usize>| {
        vec![Condition {
            subtask: "move".into(),
            check: Check::PlacedStable {
                object: "cup".into(),
                world_from_object_goal: placed,
                support: vec![],
                support_moves_later: moves_later,
            },
        }]
    };
    assert_eq!(
        predicates(&index, &r, &check(None)),
        vec![("move".to_string(), "placed_stable".to_string())]
    );
    assert!(predicates(&index, &r, &check(Some(0))).is_empty());
}

/// The cabinet turned 45 degrees further about z in every frame: the drawer is measured in its own frame,
/// not by the world box around it (which reaches past the TCP at this angle).
#[test]
fn a_turned_drawer_is_measured_in_its_own_frame() {
    let index = index();
    let mut r = rollout(&index, 0.0, false);
    let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_4);
    for f in &mut r.frames {
        let c = f.world_from_entity["cabinet"];
        f.world_from_entity.insert(
            "cabinet".into(),
            Isometry3::from_parts(c.translation, turn * c.rotation),
        );
    }
    let layout = super::monitor::layout_at(r.frames.last().expect("frames"), None);
    let link = index
        .part("cabinet", "drawer")
        .expect("drawer")
        .part
        .link
        .clone();
    let world_from_link = index
        .world_from_link(&layout, "cabinet", &link)
        .expect("link");
    let mut local = crate::geometry::TriMesh {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    for m in index
        .part_collision_meshes(&layout, "cabinet", "drawer")
        .expect("pieces")
    {
        local.append(&m.transformed(&world_from_link.inverse()));
    }
    let b = local.aabb().expect("drawer box");
    // A TCP `d` beyond the middle of the drawer's +x face, in the drawer's frame.
    let tcp_beyond = |d: f64| {
        let c = b.center();
        world_from_link * at(b.max.x + d, c.y, c.z)
    };
    let clear = |d: f64| {
        let mut r = r.clone();
        r.frames.last_mut().expect("frames").world_from_tcp = tcp_beyond(d);
        let goals = goal_conditions(&[Goal::GripperClear {
            entity: "cabinet".into(),
            part: "drawer".into(),
            distance_m: 0.03,
        }]);
        reports(&index, &r, &goals)
    };
    assert_eq!(clear(0.06), Vec::<String>::new());
    assert_eq!(
        clear(0.02),
        vec![
            "final_goal: gripper_clear: the TCP ends 20.0 mm from cabinet/drawer (needs > 30.0 mm)"
        ]
    );
    // The cup at the turned interior's centre is contained; 2 cm beyond the middle of a side (still inside
    // the world box around the turned interior) it is not.
    let interior = index
        .world_region(&layout, "cabinet", "interior")
        .expect("interior");
    let offset = index
        .entity_center(&layout, "cup")
        .expect("cup")
        .expect("pieces")
        - layout.world_from_entity["cup"].translation.vector;
    let half = match interior.shape {
        crate::scene::Shape::Box { size } => size / 2.0,
        other => panic!("the interior is a {}", other.name()),
    };
    let contained = |local: nalgebra::Point3<f64>| {
        let mut r = r.clone();
        let last = r.frames.last_mut().expect("frames");
        let cup = last.world_from_entity["cup"];
        let goal = interior.world_from_region * local - offset.coords;
        last.world_from_entity.insert(
            "cup".into(),
            Isometry3::from_parts(Translation3::from(goal.coords), cup.rotation),
        );
        let goals = goal_conditions(&[Goal::Contained {
            object: "cup".into(),
            entity: "cabinet".into(),
            volume_part: "interior".into(),
        }]);
        predicates(&index, &r, &goals)
    };
    assert_eq!(
        contained(nalgebra::Point3::origin()),
        Vec::<(String, String)>::new()
    );
    let corner = nalgebra::Point3::new(half.x + 0.02, 0.0, 0.0);
    assert!(
        interior
            .aabb()
            .contains(&(interior.world_from_region * corner)),
        "the test point lies in the world box of the turned interior"
    );
    assert_eq!(
        contained(corner),
        vec![("final_goal".to_string(), "contained".to_string())]
    );
}

/// 30 frames at 10 Hz of a grasped drawer closure: the grasp on (and the hand on the handle's bar) for
/// frames 5..25, the drawer joint going from 0.2 to 0 over frames 8..20 (staying at 0.2 unless
/// `joint_moves`), the TCP riding on the drawer link at its handle, plus `slip` m per frame along x.
fn grasped_closure(index: &SceneIndex, slip: f64, joint_moves: bool) -> Rollout {
    let mut r = rollout(index, 0.0, false);
    let link = index
        .part("cabinet", "handle")
        .expect("handle")
        .part
        .link
        .clone();
    for (k, f) in r.frames.iter_mut().enumerate() {
        let s = ((k as f64 - 8.0) / 12.0).clamp(0.0, 1.0);
        let q = if joint_moves { 0.2 * (1.0 - s) } else { 0.2 };
        f.joint_positions
            .get_mut("cabinet")
            .expect("cabinet joints")
            .insert("drawer_joint".into(), q);
        let layout = super::monitor::layout_at(f, None);
        let world_from_link = index
            .world_from_link(&layout, "cabinet", &link)
            .expect("link");
        f.grasping = (5..25).contains(&k);
        f.world_from_tcp = world_from_link * at(0.2 + slip * k as f64, 0.0, 0.22);
        f.contacts = if f.grasping {
            vec![contact("cabinet", "drawer", "handle_bar")]
        } else {
            Vec::new()
        };
    }
    r
}

fn handle_held() -> Vec<Condition> {
    vec![Condition {
        subtask: "close".into(),
        check: Check::HandleHeld {
            entity: "cabinet".into(),
            joint: "drawer_joint".into(),
            grasp: 0,
            joint_start: 0.2,
            joint_goal: 0.0,
        },
    }]
}

#[test]
fn a_grasped_articulation_holds_its_handle_while_the_joint_moves() {
    let index = index();
    let held = grasped_closure(&index, 0.0, true);
    assert!(predicates(&index, &held, &handle_held()).is_empty());
    // The hand slides along the drawer (3 mm a frame): the handle was not held.
    let slid = grasped_closure(&index, 0.003, true);
    let failures = reports(&index, &slid, &handle_held());
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(
        failures[0].contains("close: grasp_held") && failures[0].contains("cabinet/drawer"),
        "{failures:?}"
    );
    // Held, but the joint stayed where it was: a touch, not an articulation.
    let still = grasped_closure(&index, 0.0, false);
    let failures = reports(&index, &still, &handle_held());
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert!(
        failures[0].contains("moved 0.0000 while the handle was held"),
        "{failures:?}"
    );
    // No grasp at all.
    let mut open = grasped_closure(&index, 0.0, true);
    for f in &mut open.frames {
        f.grasping = false;
    }
    assert_eq!(
        predicates(&index, &open, &handle_held()),
        vec![("close".to_string(), "grasp_held".to_string())]
    );
}

#[test]
fn a_handle_push_touches_the_handle_and_grasps_nothing() {
    let index = index();
    let mut r = grasped_closure(&index, 0.0, true);
    let label = |mode: &str| ExecutionLabels {
        subtasks: vec![SubtaskLabel {
            subtask: "close".into(),
            target_entities: vec!["cabinet".into()],
            contact_part: "handle".into(),
            interaction_mode: mode.into(),
            grasp_strategy: (mode == "grasped_articulation").then(|| "handle".to_string()),
        }],
    };
    // The force grasp is on while the hand touches the handle: a grasp, not a push.
    assert!(verify_labels(&index, &label("grasped_articulation"), &r).is_empty());
    let failures = verify_labels(&index, &label("surface_push"), &r);
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert_eq!(failures[0].predicate.key(), "label_interaction_mode");
    assert!(
        failures[0]
            .to_string()
            .contains("grasped while touching cabinet/handle"),
        "{}",
        failures[0]
    );
    // The same contacts with the gripper shut but no force grasp: the handle push verifies.
    for f in &mut r.frames {
        f.grasping = false;
    }
    assert!(verify_labels(&index, &label("surface_push"), &r).is_empty());
    // A grasp long after the push's contact ended (a later subtask) is not the push's.
    for (k, f) in r.frames.iter_mut().enumerate() {
        if k >= 12 {
            f.contacts.clear();
        }
        f.grasping = k == 29;
        if k == 29 {
            f.contacts = vec![contact("cabinet", "drawer", "handle_bar")];
        }
    }
    assert!(verify_labels(&index, &label("surface_push"), &r).is_empty());
}

#[test]
fn a_failure_says_when_it_was_observed_and_a_rollout_cuts_there() {
    let index = index();
    let first = |r: &Rollout| {
        evaluate(
            &index,
            r,
            &transport_conditions(),
            &MonitorOptions::default(),
        )
        .failures
        .into_iter()
        .next()
        .unwrap()
    };
    // The slip grows until the release (frame 14, t = 1.4 s); it is past the 15 mm limit from frame 13
    // (18 mm from the settled frame 10), which is when it is observed.
    let slip = first(&rollout(&index, 0.006, false));
    assert_eq!(slip.failure.observed_at_s(), Some(1.3));
    // A touch after the release is observed at its own frame.
    let touch = first(&rollout_touching(&index, 0.0, Some(23)));
    assert_eq!(touch.predicate.key(), "released");
    assert_eq!(touch.failure.observed_at_s(), Some(2.3000000000000003));
    // A failure on the final state has no moment of its own.
    let r = rollout(&index, 0.0, false);
    let off = evaluate(
        &index,
        &r,
        &[Condition {
            subtask: "open".into(),
            check: Check::JointReached {
                entity: "cabinet".into(),
                joint: "drawer_joint".into(),
                target: 0.3,
                at_end: true,
            },
        }],
        &MonitorOptions::default(),
    );
    assert_eq!(off.failures.len(), 1, "{:?}", off.failures);
    assert_eq!(off.failures[0].failure.observed_at_s(), None);

    let cut = r.until(1.45);
    assert_eq!(cut.frames.len(), 15, "frames at 0.0 .. 1.4 s");
    assert_eq!(cut.frames.last().unwrap().time_s, r.frames[14].time_s);
    assert_eq!(cut.sim_time_s, r.frames[14].time_s);
    assert_eq!(cut.frames[..], r.frames[..15]);
    assert_eq!(r.until(-1.0).frames.len(), 1, "the first frame is kept");
    assert_eq!(r.until(99.0), r);
}
