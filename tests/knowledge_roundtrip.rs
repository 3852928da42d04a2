//! Property test: a random valid K = (O, S, C, R, A) passes the structural checks and round-trips through the
//! file format (write, read, validate) unchanged.

use std::collections::BTreeMap;
use std::path::Path;

use knowdemo::knowledge::*;
use proptest::prelude::*;

fn prov(pick: u16, text: &str, start_s: f64, end_s: f64) -> Provenance {
    if pick % 2 == 0 {
        Provenance::Video {
            start_s,
            end_s,
            frames: if pick % 4 == 0 {
                vec![(start_s * 30.0) as u64]
            } else {
                vec![]
            },
            note: (pick % 3 == 0).then(|| text.to_string()),
        }
    } else {
        Provenance::Deduction {
            rationale: format!("because {text}"),
        }
    }
}

fn atom(predicate: Predicate, args: &[&str]) -> Atom {
    Atom {
        predicate,
        args: args.iter().map(|s| s.to_string()).collect(),
        relation: None,
        joint: None,
        orientation: None,
        clearance_m: None,
    }
}

fn binding(object: &str, part: Option<&str>) -> RoleBinding {
    RoleBinding {
        object: object.into(),
        part: part.map(str::to_string),
    }
}

/// Builds a valid knowledge from random picks: a cabinet plus cups, transport and close subtasks in observed
/// order, preconditions only on states produced earlier (so precedence agrees with the observed order).
fn build(n_things: usize, n_sub: usize, picks: Vec<u16>, text: String) -> Knowledge {
    let mut it = picks.into_iter().cycle();
    let mut pick = move || it.next().unwrap_or(0);
    let duration_s = n_sub as f64 * 2.0 + 1.0;
    let mut objects = vec![ObjectRecord {
        id: "cabinet".into(),
        designator: ObjectDesignator {
            object_type: "drawer_cabinet".into(),
            properties: BTreeMap::from([
                ("articulated".to_string(), PropertyValue::Flag(true)),
                ("label".to_string(), PropertyValue::Text(text.clone())),
            ]),
            parts: ["drawer", "handle", "front_panel", "interior"]
                .iter()
                .map(|n| PartDesignator {
                    name: n.to_string(),
                    properties: BTreeMap::new(),
                    joint: (*n == "drawer").then(|| JointDesignator {
                        name: "drawer_joint".into(),
                        kind: JointKind::Prismatic,
                    }),
                })
                .collect(),
        },
        provenance: prov(pick(), &text, 0.0, duration_s),
    }];
    for i in 0..n_things {
        objects.push(ObjectRecord {
            id: format!("cup{i}"),
            designator: ObjectDesignator {
                object_type: "cup".into(),
                properties: BTreeMap::from([(
                    "height".to_string(),
                    PropertyValue::Number(f64::from(pick() % 64) / 8.0),
                )]),
                parts: ["rim", "body"]
                    .iter()
                    .map(|n| PartDesignator {
                        name: n.to_string(),
                        properties: BTreeMap::new(),
                        joint: None,
                    })
                    .collect(),
            },
            provenance: prov(pick(), &text, 0.0, duration_s),
        });
    }
    let mut subtasks = Vec::new();
    let mut conditions = Vec::new();
    let mut contacts = Vec::new();
    let mut produced: Vec<(usize, Atom, BTreeMap<String, RoleBinding>)> = Vec::new();
    for j in 0..n_sub {
        let start_s = j as f64 * 2.0 + 0.5;
        let end_s = start_s + 1.5;
        let id = format!("s{j}");
        let transport = pick() % 3 != 0;
        let (roles, action, goal) = if transport {
            let cup = format!("cup{}", pick() as usize % n_things);
            let roles = BTreeMap::from([
                ("object".to_string(), binding(&cup, None)),
                (
                    "container".to_string(),
                    binding("cabinet", Some("interior")),
                ),
            ]);
            let action = ActionDesignator {
                action: ActionType::Transport,
                object: "object".into(),
                destination: Some(LocationDesignator {
                    relation: SpatialRelation::In,
                    reference: "container".into(),
                    pose: vec![
                        PoseRequirement::Upright {
                            tolerance_rad: 0.25,
                        },
                        PoseRequirement::WithinRegion {
                            role: "container".into(),
                        },
                        PoseRequirement::Stable,
                    ],
                }),
                resolve: vec![ExecutionParameter::GraspStrategy],
            };
            let mut clear = atom(Predicate::GripperClearance, &["gripper", "container"]);
            clear.clearance_m = Some(0.03125);
            let goal = vec![
                atom(Predicate::Containment, &["object", "container"]),
                atom(Predicate::Release, &["object"]),
                clear,
            ];
            (roles, action, goal)
        } else {
            let roles =
                BTreeMap::from([("drawer".to_string(), binding("cabinet", Some("drawer")))]);
            let action = ActionDesignator {
                action: ActionType::Close,
                object: "drawer".into(),
                destination: None,
                resolve: vec![],
            };
            let mut closed = atom(Predicate::JointState, &["drawer"]);
            closed.joint = Some(JointRequirement {
                state: JointState::Closed,
                min: None,
                max: Some(0.0078125),
            });
            (roles, action, vec![closed])
        };
        // A precondition on a state an earlier subtask produced, expressed with this subtask's roles.
        if pick() % 2 == 0 {
            if let Some((_, a, their_roles)) = produced.get(pick() as usize % produced.len().max(1))
            {
                let mine: Option<Vec<String>> = a
                    .args
                    .iter()
                    .map(|r| {
                        if r == GRIPPER_ROLE {
                            return Some(r.clone());
                        }
                        let b = their_roles.get(r)?;
                        roles.iter().find(|(_, v)| *v == b).map(|(k, _)| k.clone())
                    })
                    .collect();
                if let Some(args) = mine {
                    conditions.push(Condition {
                        id: format!("pre{j}"),
                        subtask: id.clone(),
                        phase: Phase::Before,
                        holds: Atom { args, ..a.clone() },
                        provenance: prov(pick(), &text, start_s, start_s),
                    });
                }
            }
        }
        for g in &goal {
            produced.push((j, g.clone(), roles.clone()));
        }
        conditions.push(Condition {
            id: format!("post{j}"),
            subtask: id.clone(),
            phase: if pick() % 2 == 0 {
                Phase::After
            } else {
                Phase::During
            },
            holds: goal[0].clone(),
            provenance: prov(pick(), &text, end_s, end_s),
        });
        contacts.push(if transport {
            ContactVariation {
                id: format!("v{j}"),
                subtask: id.clone(),
                role: "object".into(),
                alternatives: vec![
                    AlternativeSpec {
                        part: "rim".into(),
                        mode: InteractionMode::GraspTransport,
                        strategy: Some(GraspStrategy::Rim),
                        position_varies: false,
                        provenance: prov(pick(), &text, start_s, end_s),
                    },
                    AlternativeSpec {
                        part: "body".into(),
                        mode: InteractionMode::GraspTransport,
                        strategy: Some(GraspStrategy::Body),
                        position_varies: pick() % 2 == 0,
                        provenance: prov(pick(), &text, start_s, end_s),
                    },
                ],
                approach: vec![ApproachHint {
                    rule: if pick() % 2 == 0 {
                        ApproachRule::TopDown
                    } else {
                        ApproachRule::Side
                    },
                    half_angle_rad: 0.5,
                    strategies: vec![GraspStrategy::Rim],
                    reason: text.clone(),
                    provenance: prov(pick(), &text, start_s, end_s),
                }],
                provenance: prov(pick(), &text, start_s, end_s),
            }
        } else {
            ContactVariation {
                id: format!("v{j}"),
                subtask: id.clone(),
                role: "drawer".into(),
                alternatives: vec![
                    AlternativeSpec {
                        part: "handle".into(),
                        mode: InteractionMode::GraspedArticulation,
                        strategy: Some(GraspStrategy::Handle),
                        position_varies: false,
                        provenance: prov(pick(), &text, start_s, end_s),
                    },
                    AlternativeSpec {
                        part: "front_panel".into(),
                        mode: InteractionMode::SurfacePush,
                        strategy: None,
                        position_varies: true,
                        provenance: prov(pick(), &text, start_s, end_s),
                    },
                ],
                approach: vec![],
                provenance: prov(pick(), &text, start_s, end_s),
            }
        });
        subtasks.push(Subtask {
            id,
            description: text.clone(),
            interval: Interval {
                start_s,
                end_s,
                start_frame: (start_s * 30.0) as u64,
                end_frame: (end_s * 30.0) as u64,
            },
            roles,
            action,
            initial: vec![],
            goal,
            events: vec![Event {
                kind: EventKind::Contact,
                role: if transport { "object" } else { "drawer" }.into(),
                time_s: start_s + 0.5,
                frame: ((start_s + 0.5) * 30.0) as u64,
            }],
            supporting_frames: vec![(start_s * 30.0) as u64 + 1],
            depends_on: if j > 0 && pick() % 4 == 0 {
                vec![format!("s{}", j - 1)]
            } else {
                vec![]
            },
            provenance: prov(pick(), &text, start_s, end_s),
        });
    }
    let observed: Vec<String> = subtasks.iter().map(|s| s.id.clone()).collect();
    let unconstrained = conditions.iter().all(|c| c.phase != Phase::Before)
        && subtasks.iter().all(|s| s.depends_on.is_empty());
    let order_freedom = if unconstrained && n_sub >= 2 {
        vec![OrderFreedom {
            id: "free".into(),
            subtasks: observed.clone(),
            provenance: prov(pick(), &text, 0.0, duration_s),
        }]
    } else {
        vec![]
    };
    let mut k = Knowledge {
        format: FORMAT.into(),
        task: "random".into(),
        instruction: format!("do it {text}"),
        source: SourceVideo {
            video: "v.mp4".into(),
            fps: 30.0,
            duration_s,
            camera: (pick() % 2 == 0).then(|| text.clone()),
        },
        objects,
        subtasks,
        conditions,
        references: References {
            observed_order: ObservedOrder {
                subtasks: observed,
                provenance: prov(pick(), &text, 0.0, duration_s),
            },
            contacts: vec![],
            tracks: vec![TrackRecord {
                id: "t".into(),
                object: "cup0".into(),
                part: None,
                file: "motion/t.json".into(),
                provenance: prov(pick(), &text, 0.0, duration_s),
            }],
            motions: vec![],
        },
        variations: Variations {
            contacts,
            order_freedom,
            entity_choice: vec![EntityChoice {
                id: "any_cup".into(),
                object: "cup0".into(),
                provenance: prov(pick(), &text, 0.0, duration_s),
            }],
        },
    };
    // Keep only preconditions that no later subtask also produces (that would order it after this one).
    let keep: Vec<bool> = k
        .conditions
        .iter()
        .map(|c| {
            let (Some(j), Some(s)) = (k.subtask_index(&c.subtask), k.subtask(&c.subtask)) else {
                return false;
            };
            if c.phase != Phase::Before {
                return true;
            }
            let Some(key) = s.state_key(&c.holds) else {
                return false;
            };
            !k.subtasks
                .iter()
                .skip(j + 1)
                .any(|later| k.effects_of(later).contains(&key))
        })
        .collect();
    let mut flags = keep.into_iter();
    k.conditions.retain(|_| flags.next().unwrap_or(false));
    k
}

fn knowledge() -> impl Strategy<Value = Knowledge> {
    (
        1usize..4,
        1usize..5,
        proptest::collection::vec(any::<u16>(), 8..64),
        "\\PC{0,16}",
    )
        .prop_map(|(n_things, n_sub, picks, text)| build(n_things, n_sub, picks, text))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn valid_knowledge_round_trips_through_the_file_format(k in knowledge()) {
        let k = match validate(k) {
            Ok(k) => k,
            Err(e) => return Err(TestCaseError::fail(format!("the generator made invalid knowledge: {e}"))),
        };
        let text = k.to_json_pretty().expect("finite numbers serialize");
        let back = Knowledge::from_json_str(&text, Path::new("random.json"))
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(&back, &k);
        // Precedence only follows the observed order, so the observed order is always admissible.
        let orders = back.admissible_orders(64);
        prop_assert_eq!(orders.first().map(Vec::as_slice), Some(back.observed_order()));
    }
}

const SEEDS: [&str; 3] = [
    include_str!("../models/tasks/drawer_storage/knowledge.json"),
    include_str!("../models/tasks/two_fruit_placement/knowledge.json"),
    include_str!("../models/tasks/cup_to_cabinet/knowledge.json"),
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// A poor man's fuzzer (the real one is in fuzz/): random edits of bundled files never panic, and every
    /// rejection comes with at least one error that names the file.
    #[test]
    fn edited_files_give_knowledge_or_errors(
        seed in 0usize..3,
        edits in proptest::collection::vec((any::<u32>(), 0u8..3, "[ -~]{0,3}"), 1..6),
    ) {
        let mut text = SEEDS[seed].to_string();
        for (at, op, s) in edits {
            let mut i = at as usize % (text.len() + 1);
            while !text.is_char_boundary(i) {
                i -= 1;
            }
            let j = (i + s.len().max(1)).min(text.len());
            let j = (j..=text.len()).find(|&j| text.is_char_boundary(j)).unwrap_or(text.len());
            match op {
                0 => text.insert_str(i, &s),
                1 => text.replace_range(i..j, ""),
                _ => text.replace_range(i..j, &s),
            }
        }
        match Knowledge::from_json_str(&text, Path::new("edited.json")) {
            Ok(k) => prop_assert!(validate(k).is_ok()),
            Err(e) => {
                prop_assert!(!e.0.is_empty());
                prop_assert!(e.to_string().contains("edited.json"));
            }
        }
    }
}
