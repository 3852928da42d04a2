//! A readable, deterministic summary of validated knowledge (what `knowdemo check` prints): objects, subtasks
//! and dependencies, inferred precedence vs observed order, conditions, references, variations, and which
//! records are video evidence and which commonsense deductions.

use std::fmt::Write;

use super::query::describe_binding;
use super::types::{
    ActionType, Atom, JointState, Knowledge, Phase, PoseRequirement, PropertyValue, Provenance,
    Subtask,
};

/// At most this many admissible orders are listed.
const ORDER_LIMIT: usize = 24;

fn prov(p: &Provenance) -> String {
    match p {
        Provenance::Video {
            start_s,
            end_s,
            frames,
            note,
        } => {
            let mut t = format!("[video {start_s:.2}-{end_s:.2} s");
            if !frames.is_empty() {
                let f: Vec<String> = frames.iter().map(u64::to_string).collect();
                t.push_str(&format!(", frames {}", f.join(",")));
            }
            if let Some(n) = note {
                t.push_str(&format!(": {n}"));
            }
            t.push(']');
            t
        }
        Provenance::Deduction { rationale } => format!("[deduction: {rationale}]"),
    }
}

fn atom(s: &Subtask, a: &Atom) -> String {
    let args: Vec<String> = a
        .args
        .iter()
        .map(|r| match s.roles.get(r) {
            Some(b) => describe_binding(b),
            None => r.clone(),
        })
        .collect();
    let mut params = Vec::new();
    if let Some(r) = a.relation {
        params.push(super::query::relation_name(r).to_string());
    }
    if let Some(j) = &a.joint {
        let mut t = match j.state {
            JointState::Open => "open".to_string(),
            JointState::Closed => "closed".to_string(),
        };
        match (j.min, j.max) {
            (Some(lo), Some(hi)) => t.push_str(&format!(" in [{lo}, {hi}]")),
            (Some(lo), None) => t.push_str(&format!(" >= {lo}")),
            (None, Some(hi)) => t.push_str(&format!(" <= {hi}")),
            (None, None) => {}
        }
        params.push(t);
    }
    if let Some(o) = &a.orientation {
        params.push(format!("upright within {:.3} rad", o.tolerance_rad));
    }
    if let Some(c) = a.clearance_m {
        params.push(format!(">= {c} m"));
    }
    if params.is_empty() {
        format!("{}({})", a.predicate.name(), args.join(", "))
    } else {
        format!(
            "{}({}; {})",
            a.predicate.name(),
            args.join(", "),
            params.join(", ")
        )
    }
}

fn property(v: &PropertyValue) -> String {
    match v {
        PropertyValue::Flag(b) => b.to_string(),
        PropertyValue::Number(x) => x.to_string(),
        PropertyValue::Text(t) => t.clone(),
    }
}

/// The summary text, ending with a newline.
pub fn summary(k: &Knowledge) -> String {
    let mut o = String::new();
    // Writing to a String cannot fail; the results are ignored.
    let _ = write_summary(k, &mut o);
    o
}

fn write_summary(k: &Knowledge, o: &mut String) -> std::fmt::Result {
    writeln!(o, "task: {}", k.task)?;
    writeln!(o, "instruction: {:?}", k.instruction)?;
    writeln!(
        o,
        "source: {} ({} fps, {:.2} s)",
        k.source.video, k.source.fps, k.source.duration_s
    )?;
    let (video, deduction) = k.evidence_counts();
    writeln!(
        o,
        "records: {video} video evidence, {deduction} commonsense deductions"
    )?;

    writeln!(o, "\nobjects (O): {}", k.objects.len())?;
    for ob in &k.objects {
        let d = &ob.designator;
        let props: Vec<String> = d
            .properties
            .iter()
            .map(|(n, v)| format!("{n}={}", property(v)))
            .collect();
        let parts: Vec<String> = d
            .parts
            .iter()
            .map(|p| match &p.joint {
                Some(j) => format!(
                    "{} (joint {}, {})",
                    p.name,
                    j.name,
                    format!("{:?}", j.kind).to_lowercase()
                ),
                None => p.name.clone(),
            })
            .collect();
        writeln!(
            o,
            "  {}: {}{} {}",
            ob.id,
            d.object_type,
            if props.is_empty() {
                String::new()
            } else {
                format!(" [{}]", props.join(", "))
            },
            prov(&ob.provenance)
        )?;
        if !parts.is_empty() {
            writeln!(o, "    parts: {}", parts.join(", "))?;
        }
    }

    writeln!(o, "\nsubtasks (S): {}", k.subtasks.len())?;
    for s in &k.subtasks {
        let iv = &s.interval;
        writeln!(
            o,
            "  {}: {} [{:.2}-{:.2} s, frames {}-{}] {}",
            s.id,
            s.description,
            iv.start_s,
            iv.end_s,
            iv.start_frame,
            iv.end_frame,
            prov(&s.provenance)
        )?;
        let roles: Vec<String> = s
            .roles
            .iter()
            .map(|(r, b)| format!("{r}={}", describe_binding(b)))
            .collect();
        writeln!(o, "    roles: {}", roles.join(", "))?;
        let a = &s.action;
        let mut action = format!(
            "{}({})",
            match a.action {
                ActionType::Transport => "transport",
                ActionType::Open => "open",
                ActionType::Close => "close",
            },
            a.object
        );
        if let Some(d) = &a.destination {
            action.push_str(&format!(
                " -> {} {}",
                super::query::relation_name(d.relation),
                d.reference
            ));
            for p in &d.pose {
                action.push_str(&match p {
                    PoseRequirement::Upright { tolerance_rad } => {
                        format!(", upright within {tolerance_rad:.3} rad")
                    }
                    PoseRequirement::WithinRegion { role } => format!(", within region {role}"),
                    PoseRequirement::Stable => ", stable".to_string(),
                });
            }
        }
        if !a.resolve.is_empty() {
            let r: Vec<String> = a
                .resolve
                .iter()
                .map(|p| {
                    serde_json::to_value(p)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default()
                })
                .collect();
            action.push_str(&format!("; resolve in target: {}", r.join(", ")));
        }
        writeln!(o, "    action: {action}")?;
        for rel in &s.initial {
            writeln!(o, "    initial: {}", atom(s, rel))?;
        }
        for rel in &s.goal {
            writeln!(o, "    goal: {}", atom(s, rel))?;
        }
        for e in &s.events {
            writeln!(
                o,
                "    event: {} {} at {:.2} s (frame {})",
                format!("{:?}", e.kind).to_lowercase(),
                e.role,
                e.time_s,
                e.frame
            )?;
        }
        if !s.supporting_frames.is_empty() {
            let f: Vec<String> = s.supporting_frames.iter().map(u64::to_string).collect();
            writeln!(o, "    supporting frames: {}", f.join(", "))?;
        }
        writeln!(
            o,
            "    depends on: {}",
            if s.depends_on.is_empty() {
                "-".to_string()
            } else {
                s.depends_on.join(", ")
            }
        )?;
    }

    writeln!(
        o,
        "\ninferred precedence (S, from effects and preconditions):"
    )?;
    let prec = k.inferred_precedence();
    if prec.is_empty() {
        writeln!(o, "  (none)")?;
    }
    for p in &prec {
        writeln!(
            o,
            "  {} -> {} (produces {})",
            p.before,
            p.after,
            p.states.join(", ")
        )?;
    }
    writeln!(
        o,
        "observed order (R): {} {}",
        k.observed_order().join(", "),
        prov(&k.references.observed_order.provenance)
    )?;
    let orders = k.admissible_orders(ORDER_LIMIT);
    writeln!(
        o,
        "admissible orders: {}{}",
        orders.len(),
        if orders.len() >= ORDER_LIMIT {
            " (listing stops here)"
        } else {
            ""
        }
    )?;
    for ord in &orders {
        writeln!(o, "  {}", ord.join(", "))?;
    }

    writeln!(o, "\nconditions (C): {}", k.conditions.len())?;
    for phase in [Phase::Before, Phase::During, Phase::After] {
        for c in k.conditions.iter().filter(|c| c.phase == phase) {
            let text = match k.subtask(&c.subtask) {
                Some(s) => atom(s, &c.holds),
                None => c.holds.predicate.name().to_string(),
            };
            writeln!(
                o,
                "  {} {} {}: {} {}",
                c.id,
                format!("{phase:?}").to_lowercase(),
                c.subtask,
                text,
                prov(&c.provenance)
            )?;
        }
    }

    let r = &k.references;
    writeln!(
        o,
        "\nreferences (R): {} contacts, {} tracks, {} motions",
        r.contacts.len(),
        r.tracks.len(),
        r.motions.len()
    )?;
    for c in &r.contacts {
        let obj = k
            .role(&c.subtask, &c.role)
            .map(|b| b.object.clone())
            .unwrap_or_else(|| c.role.clone());
        writeln!(
            o,
            "  contact {}: {} {}.{} by {}{} {}",
            c.id,
            c.subtask,
            obj,
            c.part,
            c.mode.name(),
            c.strategy
                .map(|h| format!(" ({} grasp)", h.name()))
                .unwrap_or_default(),
            prov(&c.provenance)
        )?;
    }
    for t in &r.tracks {
        writeln!(
            o,
            "  track {}: {}{} in {} {}",
            t.id,
            t.object,
            t.part.as_ref().map(|p| format!(".{p}")).unwrap_or_default(),
            t.file,
            prov(&t.provenance)
        )?;
    }
    for m in &r.motions {
        writeln!(
            o,
            "  motion {}: {} {} relative to {} over {:.2}-{:.2} s {}",
            m.id,
            m.subtask,
            m.moving,
            m.relative_to,
            m.start_s,
            m.end_s,
            prov(&m.provenance)
        )?;
    }

    let v = &k.variations;
    writeln!(o, "\nvariations (A):")?;
    for c in &v.contacts {
        writeln!(
            o,
            "  {}: {} role {} {}",
            c.id,
            c.subtask,
            c.role,
            prov(&c.provenance)
        )?;
        for a in &c.alternatives {
            writeln!(
                o,
                "    alternative: part {}, mode {}, strategy {}{} {}",
                a.part,
                a.mode.name(),
                a.strategy.map(|h| h.name()).unwrap_or("none"),
                if a.position_varies {
                    ", contact position varies within the part"
                } else {
                    ""
                },
                prov(&a.provenance)
            )?;
        }
        for h in &c.approach {
            let which: Vec<&str> = h.strategies.iter().map(|s| s.name()).collect();
            writeln!(
                o,
                "    approach: {} within {:.3} rad for {} ({}) {}",
                h.rule.name(),
                h.half_angle_rad,
                if which.is_empty() {
                    "all strategies".to_string()
                } else {
                    which.join(", ")
                },
                h.reason,
                prov(&h.provenance)
            )?;
        }
    }
    for g in &v.order_freedom {
        writeln!(
            o,
            "  order freedom {}: {} in any order {}",
            g.id,
            g.subtasks.join(", "),
            prov(&g.provenance)
        )?;
    }
    for e in &v.entity_choice {
        writeln!(
            o,
            "  entity choice {}: any scene entity matching {} may be bound (not an execution mode) {}",
            e.id,
            e.object,
            prov(&e.provenance)
        )?;
    }
    Ok(())
}
