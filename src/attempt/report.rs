//! The text form of a candidate run: [`resolution_text`] (bindings, ambiguity, sampling conditions,
//! alternatives with approach rules, orders, combinations; the golden files hold this) and
//! [`attempts_text`] (per attempt: the combination, the grasp poses, placements and waypoint counts, or the
//! rejection; then the counts by stage and reason).

use std::fmt::Write as _;

use nalgebra::Isometry3;

use super::run::{CandidateRun, Outcome};
use crate::operators::waypoints::WaypointSource;
use crate::sampling::ApproachRule;

fn pose(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let (r, pi, y) = p.rotation.euler_angles();
    format!(
        "xyz [{:.3}, {:.3}, {:.3}] rpy [{:.3}, {:.3}, {:.3}]",
        t.x, t.y, t.z, r, pi, y
    )
}

fn rule(r: &ApproachRule) -> String {
    match r {
        ApproachRule::TopDown { half_angle_rad } => format!("top_down (alpha {half_angle_rad:.2})"),
        ApproachRule::Side { half_angle_rad } => format!("side (alpha {half_angle_rad:.2})"),
        ApproachRule::PartFrame {
            axis,
            half_angle_rad,
        } => format!(
            "part_frame [{:.2}, {:.2}, {:.2}] (alpha {half_angle_rad:.2})",
            axis.x, axis.y, axis.z
        ),
        ApproachRule::SurfaceNormal {
            normal,
            half_angle_rad,
        } => format!(
            "surface_normal against [{:.2}, {:.2}, {:.2}] (alpha {half_angle_rad:.2})",
            normal.x, normal.y, normal.z
        ),
    }
}

/// Bindings, conditions, alternatives, orders and combinations of a run (no sampled values).
pub fn resolution_text(run: &CandidateRun) -> String {
    let mut s = String::new();
    let c = &run.config;
    let _ = writeln!(
        s,
        "task {} (guidance {}, reference_only {})",
        run.task,
        if c.guidance { "on" } else { "off" },
        c.reference_only
    );
    let _ = writeln!(s, "objects:");
    for o in run.grounding.objects.values() {
        let _ = writeln!(s, "  {}", o.designator);
        let rule = if o.entity_choice {
            "entity choice: every match kept as an alternative"
        } else if o.is_ambiguous() {
            "ambiguous: closest to the robot, then id"
        } else {
            "unique"
        };
        let _ = writeln!(s, "    matches [{}] ({rule})", o.candidates.join(", "));
        if let Some(t) = &o.type_synonym {
            let _ = writeln!(s, "    type via synonym: {t}");
        }
        for (k, v) in &o.part_synonyms {
            let _ = writeln!(s, "    part {k} via synonym: {v}");
        }
        if !o.unverified.is_empty() {
            let _ = writeln!(s, "    unverified properties: {}", o.unverified.join(", "));
        }
        for (e, why) in &o.rejected {
            let _ = writeln!(s, "    rejected {e}: {why}");
        }
    }
    let _ = writeln!(s, "bindings beta(r) = (entity, region):");
    for r in run.grounding.roles.values() {
        let joint = r
            .joint
            .as_ref()
            .map(|j| format!(" joint {j}"))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "  {}.{} -> {}{joint}",
            r.subtask,
            r.role,
            r.binding.label()
        );
    }
    let _ = writeln!(s, "placement conditions:");
    for p in &run.placements {
        let refs: Vec<String> = p.references.iter().map(|b| b.entity.clone()).collect();
        let mut extra = Vec::new();
        if let Some(v) = &p.volume_part {
            extra.push(format!("inside {v}"));
        }
        if let Some(h) = p.max_height_m {
            extra.push(format!("height <= {h:.3} m"));
        }
        if let Some(u) = p.upright_tolerance_rad {
            extra.push(format!("upright within {u:.2} rad"));
        }
        if p.stable {
            extra.push("stable".into());
        }
        if let Some(z) = p.support_height_m {
            extra.push(format!("support height {z:.3} m"));
        }
        if let Some(c) = p.clearance_m {
            extra.push(format!("gripper clearance {c:.3} m after release"));
        }
        let _ = writeln!(
            s,
            "  {}: {} {} -> support {} on [{}], margin {:.3} m; {}",
            p.subtask,
            crate::knowledge::relation_name(p.relation),
            p.reference_role,
            p.support_part,
            refs.join(", "),
            p.margin_m,
            extra.join(", ")
        );
    }
    let _ = writeln!(s, "alternatives xi = (part, mode, strategy):");
    for p in &run.choice_points {
        let _ = writeln!(
            s,
            "  {}.{} ({}){}",
            p.subtask,
            p.role,
            p.entity,
            if p.drawn {
                " [drawn per candidate]"
            } else {
                ""
            }
        );
        for a in &p.alternatives {
            let _ = writeln!(
                s,
                "    {}{}{}",
                a.label(),
                if a.demonstrated {
                    " [demonstrated]"
                } else {
                    ""
                },
                if a.position_varies {
                    " [contact position varies]"
                } else {
                    ""
                }
            );
            for ap in &a.approaches {
                let _ = writeln!(s, "      approach {}: {}", rule(&ap.rule), ap.why);
            }
        }
        for n in &p.notes {
            let _ = writeln!(s, "    note: {n}");
        }
    }
    let _ = writeln!(s, "topological orders of S:");
    for o in &run.topological_orders {
        let _ = writeln!(s, "  {}", o.join(" > "));
    }
    let _ = writeln!(s, "admissible orders (after symbolic propagation):");
    for o in &run.admissible_orders {
        let _ = writeln!(s, "  {}", o.join(" > "));
    }
    let _ = writeln!(s, "final goals: {}", run.final_goals.join(", "));
    let _ = writeln!(s, "combinations ({}):", run.combinations.len());
    for c in &run.combinations {
        let _ = writeln!(s, "  [{}] {}", c.index, c.label);
    }
    if !run.screened_out.is_empty() {
        let _ = writeln!(s, "screened out:");
        for x in &run.screened_out {
            let _ = writeln!(s, "  {}: {}", x.label, x.reason);
        }
    }
    s
}

/// Per-attempt lines and the rejection counts.
pub fn attempts_text(run: &CandidateRun) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "attempts (budget {}, seed {}):",
        run.config.budget, run.config.seed
    );
    for a in &run.attempts {
        let _ = write!(s, "  #{} combination [{}]: ", a.index, a.combination);
        for d in &a.drawn {
            let _ = write!(s, "drew {} approach {}; ", d.alternative, d.approach);
        }
        match &a.outcome {
            Outcome::Rejected(r) => {
                let _ = writeln!(
                    s,
                    "rejected at {} ({}){}: {}",
                    r.stage().name(),
                    r.code(),
                    r.subtask
                        .as_ref()
                        .map(|t| format!(" in {t}"))
                        .unwrap_or_default(),
                    r.reason
                );
            }
            Outcome::Candidate(c) => {
                let _ = writeln!(s, "candidate, {} steps", c.request.steps.len());
                for st in &c.steps {
                    let _ = writeln!(
                        s,
                        "      {}: {} approach {}, {} waypoints{}",
                        st.subtask,
                        st.alternative,
                        st.approach,
                        st.waypoints,
                        match &st.waypoint_source {
                            Some(WaypointSource::Reference { motion }) =>
                                format!(" (reference {motion})"),
                            Some(WaypointSource::Straight { reason }) =>
                                format!(" (straight: {reason})"),
                            None => String::new(),
                        }
                    );
                    if let Some(g) = &st.grasp {
                        let _ = writeln!(
                            s,
                            "        grasp world_from_gripper {} width {:.3} m, {:.2} rad from the cone axis ({} admissible)",
                            pose(&g.world_from_gripper),
                            g.grasp.width_m,
                            g.approach_angle_rad,
                            g.admissible
                        );
                    }
                    if let (Some(d), Some(p)) = (&st.destination, &st.world_from_object_goal) {
                        let _ = writeln!(s, "        placement on {d}: {}", pose(p));
                    }
                    if let (Some(c), Some((q0, q1))) = (&st.contact_in_part, st.joint) {
                        let _ = writeln!(
                            s,
                            "        contact [{:.3}, {:.3}, {:.3}] in the part, joint {q0:.3} -> {q1:.3}",
                            c.x, c.y, c.z
                        );
                    }
                }
            }
        }
        for n in &a.notes {
            let _ = writeln!(s, "      note: {n}");
        }
    }
    let n = run.candidates().count();
    let _ = writeln!(s, "candidates: {n} of {} attempts", run.attempts.len());
    for (stage, codes) in &run.rejections {
        for (code, k) in codes {
            let _ = writeln!(s, "  rejected at {stage} ({code}): {k}");
        }
    }
    let _ = writeln!(s, "grasp sampling: {}", run.grasp_sampling);
    s
}
