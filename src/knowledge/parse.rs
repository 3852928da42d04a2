//! Reading a knowledge file: JSON syntax (file:line:column), then critical fields, then the shape of every
//! record separately so that all shape errors of a file are reported at once, each with its JSON path.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::{KnowledgeError, Problem};
use super::locate::{deserialize_at, place, push_key, strip_position, SourceMap};
use super::types::{
    Condition, ContactReference, ContactVariation, EntityChoice, Knowledge, MotionReference,
    ObjectRecord, ObservedOrder, OrderFreedom, SourceVideo, Subtask, TrackRecord,
};

/// Critical fields: (pattern, [(field, what is expected)]). A pattern is a JSON path where `[*]` matches
/// every array element and `.*` every object member. A field that is absent or `null` is unresolved.
const CRITICAL: &[(&str, &[(&str, &str)])] = &[
    (
        "$",
        &[
            ("format", "the format tag \"knowdemo.knowledge/1\""),
            ("task", "the task name"),
            ("instruction", "the task instruction"),
            ("source", "the source video"),
            ("objects", "the objects O"),
            ("subtasks", "the subtasks S"),
            ("conditions", "the conditions C"),
            ("references", "the references R"),
            ("variations", "the variations A"),
        ],
    ),
    (
        "$.objects[*]",
        &[
            ("id", "an object id"),
            ("designator", "an object designator"),
            ("provenance", "video evidence or a deduction"),
        ],
    ),
    ("$.objects[*].designator", &[("type", "an object type")]),
    (
        "$.subtasks[*]",
        &[
            ("id", "a subtask id"),
            ("interval", "the video interval"),
            ("roles", "the object roles"),
            ("action", "an action designator"),
            ("goal", "the goal relations"),
            ("provenance", "video evidence or a deduction"),
        ],
    ),
    (
        "$.subtasks[*].action",
        &[("type", "an action type"), ("object", "the role acted on")],
    ),
    ("$.subtasks[*].roles.*", &[("object", "an object id")]),
    (
        "$.conditions[*]",
        &[
            ("id", "a condition id"),
            ("subtask", "a subtask id"),
            ("phase", "before, during or after"),
            ("holds", "the predicate that must hold"),
            ("provenance", "video evidence or a deduction"),
        ],
    ),
    (
        "$.conditions[*].holds",
        &[("predicate", "a predicate"), ("args", "role arguments")],
    ),
    (
        "$.references",
        &[("observed_order", "the observed subtask order")],
    ),
    (
        "$.references.observed_order",
        &[("subtasks", "the subtask ids in observed order")],
    ),
    (
        "$.references.tracks[*]",
        &[
            ("id", "a track id"),
            ("object", "an object id"),
            ("file", "the track file"),
        ],
    ),
    (
        "$.references.motions[*]",
        &[
            ("id", "a motion id"),
            ("subtask", "a subtask id"),
            ("moving", "a track id"),
            ("relative_to", "a track id"),
        ],
    ),
    (
        "$.variations.contacts[*]",
        &[
            ("id", "a variation id"),
            ("subtask", "a subtask id"),
            ("role", "a role"),
            ("alternatives", "candidate alternatives"),
        ],
    ),
    (
        "$.variations.contacts[*].alternatives[*]",
        &[("part", "a contact part"), ("mode", "an interaction mode")],
    ),
];

const TOP_LEVEL: &[&str] = &[
    "format",
    "task",
    "instruction",
    "source",
    "objects",
    "subtasks",
    "conditions",
    "references",
    "variations",
];

/// Parses `text` (the contents of `file`) into a [`Knowledge`] without the semantic checks. Returns the source
/// map too, so that later checks can place their errors.
pub fn parse(text: &str, file: &Path) -> (Option<Knowledge>, SourceMap, Vec<KnowledgeError>) {
    let map = SourceMap::new(text);
    let err = |path: String, position: Option<(usize, usize)>, problem: Problem| KnowledgeError {
        file: file.to_path_buf(),
        position,
        path,
        problem,
    };
    let value: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            let (line, column) = (e.line(), e.column());
            let path = map.path_at(line, column).unwrap_or("$").to_string();
            let e = err(
                path,
                Some((line, column)),
                Problem::Syntax(strip_position(&e.to_string())),
            );
            return (None, map, vec![e]);
        }
    };

    let mut errors = Vec::new();
    let Value::Object(top) = &value else {
        errors.push(err(
            "$".into(),
            Some((1, 1)),
            Problem::Shape("expected a JSON object at the top level".into()),
        ));
        return (None, map, errors);
    };
    for key in top.keys() {
        if !TOP_LEVEL.contains(&key.as_str()) {
            let mut path = String::from("$");
            push_key(&mut path, key);
            errors.push(err(
                path.clone(),
                map.position(&path),
                Problem::Shape(format!(
                    "unknown field `{key}`, expected one of {}",
                    TOP_LEVEL.join(", ")
                )),
            ));
        }
    }

    // Critical fields.
    let mut critical_paths = Vec::new();
    for (pattern, fields) in CRITICAL {
        for (path, node) in select(&value, pattern) {
            let Value::Object(obj) = node else { continue };
            for (field, expected) in *fields {
                if obj.get(*field).is_none_or(Value::is_null) {
                    let mut p = path.clone();
                    push_key(&mut p, field);
                    critical_paths.push((path.clone(), (*field).to_string()));
                    errors.push(err(
                        p.clone(),
                        map.position(&p),
                        Problem::MissingCriticalField {
                            field: (*field).to_string(),
                            expected,
                        },
                    ));
                }
            }
        }
    }

    // The shape of every record, separately.
    let mut shape = ShapeCheck {
        text,
        map: &map,
        file,
        errors: Vec::new(),
    };
    shape.one::<SourceVideo>("$.source");
    shape.each::<ObjectRecord>(&value, "$.objects");
    shape.each::<Subtask>(&value, "$.subtasks");
    shape.each::<Condition>(&value, "$.conditions");
    shape.one::<ObservedOrder>("$.references.observed_order");
    shape.each::<ContactReference>(&value, "$.references.contacts");
    shape.each::<TrackRecord>(&value, "$.references.tracks");
    shape.each::<MotionReference>(&value, "$.references.motions");
    shape.each::<ContactVariation>(&value, "$.variations.contacts");
    shape.each::<OrderFreedom>(&value, "$.variations.order_freedom");
    shape.each::<EntityChoice>(&value, "$.variations.entity_choice");
    // Records already reported for an unresolved critical field are not reported twice.
    let shape_errors = shape.errors;
    errors.extend(shape_errors.into_iter().filter(|e| {
        let Problem::Shape(m) = &e.problem else {
            return true;
        };
        !critical_paths.iter().any(|(parent, field)| {
            let mut at = parent.clone();
            push_key(&mut at, field);
            // The null value of an unresolved field, or serde's report of the same missing field.
            e.path == at
                || (*m == format!("missing field `{field}`")
                    && (e.path.starts_with(parent.as_str()) || parent.starts_with(e.path.as_str())))
        })
    }));

    if !errors.is_empty() {
        return (None, map, errors);
    }
    // Every record has the right shape: the whole document now deserializes (anything left, e.g. a wrong
    // top-level scalar or an unknown field of `references`, is reported here).
    match serde_json::from_str::<Knowledge>(text) {
        Ok(k) => (Some(k), map, errors),
        Err(e) => {
            let offset = super::locate::offset_in(text, e.line(), e.column());
            let placed = place(&map, &e, offset, "$");
            errors.push(err(
                placed.path,
                Some(placed.position),
                Problem::Shape(placed.message),
            ));
            (None, map, errors)
        }
    }
}

struct ShapeCheck<'a> {
    text: &'a str,
    map: &'a SourceMap,
    file: &'a Path,
    errors: Vec<KnowledgeError>,
}

impl ShapeCheck<'_> {
    fn one<T: DeserializeOwned>(&mut self, path: &str) {
        let slice = self.map.span(path).and_then(|(s, e)| self.text.get(s..e));
        if slice == Some("null") {
            return;
        }
        if let Err(e) = deserialize_at::<T>(self.text, self.map, path) {
            self.errors.push(KnowledgeError {
                file: self.file.to_path_buf(),
                position: Some(e.position),
                path: e.path,
                problem: Problem::Shape(e.message),
            });
        }
    }

    fn each<T: DeserializeOwned>(&mut self, value: &Value, path: &str) {
        let pointer = path.trim_start_matches('$').replace('.', "/");
        match value.pointer(&pointer) {
            Some(Value::Array(items)) => {
                for i in 0..items.len() {
                    self.one::<T>(&format!("{path}[{i}]"));
                }
            }
            Some(Value::Null) | None => {}
            Some(_) => self.errors.push(KnowledgeError {
                file: self.file.to_path_buf(),
                position: self.map.position(path),
                path: path.to_string(),
                problem: Problem::Shape("expected an array".into()),
            }),
        }
    }
}

/// The nodes matching a pattern such as `$.subtasks[*].roles.*`, with their concrete paths.
fn select<'v>(value: &'v Value, pattern: &str) -> Vec<(String, &'v Value)> {
    let mut current = vec![(String::from("$"), value)];
    let rest = pattern.trim_start_matches('$');
    let mut segments = Vec::new();
    for part in rest.split('.').filter(|s| !s.is_empty()) {
        if let Some(name) = part.strip_suffix("[*]") {
            segments.push(name.to_string());
            segments.push("[*]".to_string());
        } else {
            segments.push(part.to_string());
        }
    }
    for seg in segments {
        let mut next = Vec::new();
        for (path, node) in current {
            match (seg.as_str(), node) {
                ("[*]", Value::Array(items)) => {
                    for (i, item) in items.iter().enumerate() {
                        next.push((format!("{path}[{i}]"), item));
                    }
                }
                ("*", Value::Object(obj)) => {
                    for (k, v) in obj {
                        let mut p = path.clone();
                        push_key(&mut p, k);
                        next.push((p, v));
                    }
                }
                (key, Value::Object(obj)) => {
                    if let Some(v) = obj.get(key) {
                        let mut p = path.clone();
                        push_key(&mut p, key);
                        next.push((p, v));
                    }
                }
                _ => {}
            }
        }
        current = next;
    }
    current
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_expands_wildcards() {
        let v: Value =
            serde_json::from_str(r#"{"s":[{"r":{"a":{"o":1},"b":{}}},{"r":{}}]}"#).unwrap();
        let paths: Vec<String> = select(&v, "$.s[*].r.*").into_iter().map(|p| p.0).collect();
        assert_eq!(paths, vec!["$.s[0].r.a", "$.s[0].r.b"]);
    }

    #[test]
    fn syntax_errors_carry_line_and_column() {
        let (k, _, errors) = parse("{\n  \"format\": ,\n}", Path::new("k.json"));
        assert!(k.is_none());
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].position, Some((2, 13)));
        assert!(matches!(errors[0].problem, Problem::Syntax(_)));
    }

    #[test]
    fn missing_critical_fields_are_all_reported() {
        let (_, _, errors) = parse("{\"format\": null}", Path::new("k.json"));
        let missing: Vec<&str> = errors
            .iter()
            .filter(|e| matches!(e.problem, Problem::MissingCriticalField { .. }))
            .map(|e| e.path.as_str())
            .collect();
        assert_eq!(missing.len(), 9);
        assert!(missing.contains(&"$.format"));
        assert!(missing.contains(&"$.instruction"));
    }

    #[test]
    fn other_missing_fields_are_not_hidden_by_critical_ones() {
        let base =
            include_str!("../../tests/data/knowledge_bad/cyclic_dependencies/knowledge.json");
        // Subtask 0 loses its description (not critical) and its roles (critical); serde reports the
        // description first, which must survive; subtask 1's null action is reported once.
        let mut v: Value = serde_json::from_str(base).unwrap();
        let s0 = v["subtasks"][0].as_object_mut().unwrap();
        s0.remove("description");
        s0.remove("roles");
        v["subtasks"][1]["action"] = Value::Null;
        let text = serde_json::to_string_pretty(&v).unwrap();
        let (_, _, errors) = parse(&text, Path::new("k.json"));
        let shown: Vec<String> = errors
            .iter()
            .map(|e| format!("{}: {}", e.path, e.problem))
            .collect();
        assert_eq!(errors.len(), 3, "{shown:?}");
        assert!(
            shown[0].starts_with("$.subtasks[0].roles: missing critical field"),
            "{shown:?}"
        );
        assert!(
            shown[1].starts_with("$.subtasks[1].action: missing critical field"),
            "{shown:?}"
        );
        assert!(
            shown[2].starts_with("$.subtasks[0]: missing field `description`"),
            "{shown:?}"
        );
    }

    #[test]
    fn critical_fields_are_required_fields_of_the_schema() {
        let schema = crate::knowledge::schema();
        let defs = [
            ("$", None),
            ("$.objects[*]", Some("ObjectRecord")),
            ("$.objects[*].designator", Some("ObjectDesignator")),
            ("$.subtasks[*]", Some("Subtask")),
            ("$.subtasks[*].action", Some("ActionDesignator")),
            ("$.subtasks[*].roles.*", Some("RoleBinding")),
            ("$.conditions[*]", Some("Condition")),
            ("$.conditions[*].holds", Some("Atom")),
            ("$.references", Some("References")),
            ("$.references.observed_order", Some("ObservedOrder")),
            ("$.references.tracks[*]", Some("TrackRecord")),
            ("$.references.motions[*]", Some("MotionReference")),
            ("$.variations.contacts[*]", Some("ContactVariation")),
            (
                "$.variations.contacts[*].alternatives[*]",
                Some("AlternativeSpec"),
            ),
        ];
        assert_eq!(defs.len(), CRITICAL.len());
        for ((pattern, fields), (p, def)) in CRITICAL.iter().zip(defs) {
            assert_eq!(*pattern, p);
            let node = match def {
                None => &schema,
                Some(d) => &schema["$defs"][d],
            };
            let required: Vec<&str> = node["required"]
                .as_array()
                .unwrap_or_else(|| panic!("{pattern}: no required list"))
                .iter()
                .filter_map(|v| v.as_str())
                .collect();
            for (field, _) in *fields {
                assert!(
                    required.contains(field),
                    "{pattern}.{field} is not a required field"
                );
            }
        }
    }
}
