//! The model's answer: the response schema it is constrained to, the answer text split into the knowledge
//! document and the spans it marks ambiguous, and the extract-specific checks of its provenance (video
//! spans and frames inside the video).

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The optional top-level property of the answer that lists the spans the model could not settle.
pub const AMBIGUOUS_FIELD: &str = "ambiguous_spans";

/// A span of the video the model marks ambiguous (a contact or a subtask boundary it could not settle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmbiguousSpan {
    /// Seconds of the video.
    pub start_s: f64,
    /// Seconds of the video (>= `start_s`).
    pub end_s: f64,
    /// What is ambiguous in it.
    pub reason: String,
}

/// An answer that cannot be used at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnswerError {
    #[error("the answer is not JSON ({message}); it begins {excerpt:?}")]
    NotJson { message: String, excerpt: String },
    #[error(
        "the answer is JSON but not an object (found {found}); expected the knowledge document"
    )]
    NotObject { found: String },
    #[error(
        "$.{AMBIGUOUS_FIELD}: {message}; expected a list of {{\"start_s\", \"end_s\", \"reason\"}}"
    )]
    BadAmbiguous { message: String },
}

/// The schema of the answer: the knowledge file's schema (`knowdemo schema`) with the optional
/// [`AMBIGUOUS_FIELD`] list added to its top-level properties.
pub fn response_schema() -> Value {
    let mut schema = crate::knowledge::schema();
    if let Some(props) = schema.get_mut("properties").and_then(Value::as_object_mut) {
        props.insert(
            AMBIGUOUS_FIELD.into(),
            serde_json::json!({
                "description": "Spans of the video that are ambiguous (a contact or a subtask boundary that the frames shown do not settle); they are re-examined on a denser clip and removed before the knowledge is checked.",
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "start_s": {"type": "number"},
                        "end_s": {"type": "number"},
                        "reason": {"type": "string"}
                    },
                    "required": ["start_s", "end_s", "reason"],
                    "additionalProperties": false
                }
            }),
        );
    }
    schema
}

/// The text of a chat answer without a Markdown code fence around it (some servers add one).
fn unfenced(content: &str) -> &str {
    let t = content.trim();
    let Some(rest) = t.strip_prefix("```") else {
        return t;
    };
    let rest = rest.strip_prefix("json").unwrap_or(rest);
    rest.strip_suffix("```").unwrap_or(rest).trim()
}

/// Splits the answer text into the knowledge document (without [`AMBIGUOUS_FIELD`]) and the ambiguous
/// spans.
///
/// Errors: [`AnswerError`] when the text is not a JSON object or the spans are malformed.
pub fn split(content: &str) -> Result<(Value, Vec<AmbiguousSpan>), AnswerError> {
    let text = unfenced(content);
    let mut value: Value = serde_json::from_str(text).map_err(|e| AnswerError::NotJson {
        message: e.to_string(),
        excerpt: text.chars().take(80).collect(),
    })?;
    let Some(obj) = value.as_object_mut() else {
        return Err(AnswerError::NotObject {
            found: match &value {
                Value::Array(_) => "an array".into(),
                Value::String(_) => "a string".into(),
                other => other.to_string(),
            },
        });
    };
    let spans = match obj.remove(AMBIGUOUS_FIELD) {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => {
            let spans: Vec<AmbiguousSpan> =
                serde_json::from_value(v).map_err(|e| AnswerError::BadAmbiguous {
                    message: e.to_string(),
                })?;
            if let Some(s) = spans
                .iter()
                .find(|s| !(s.start_s.is_finite() && s.end_s.is_finite() && s.start_s <= s.end_s))
            {
                return Err(AnswerError::BadAmbiguous {
                    message: format!("[{}, {}] s is not a time span", s.start_s, s.end_s),
                });
            }
            spans
        }
    };
    Ok((value, spans))
}

/// Video provenance that does not fit the video: a `{"kind": "video"}` record whose `start_s`/`end_s`
/// leave `[0, duration_s]` (by more than `tolerance_s`) or whose `frames` exceed `last_frame`. Each
/// problem as `"$.path: what is wrong"`.
pub fn provenance_problems(
    knowledge: &Value,
    duration_s: f64,
    last_frame: u64,
    tolerance_s: f64,
) -> Vec<String> {
    let mut out = Vec::new();
    walk(knowledge, "$", &mut |path, obj| {
        if obj.get("kind").and_then(Value::as_str) != Some("video") {
            return;
        }
        for key in ["start_s", "end_s"] {
            if let Some(t) = obj.get(key).and_then(Value::as_f64) {
                if t < -tolerance_s || t > duration_s + tolerance_s {
                    out.push(format!(
                        "{path}.{key}: {t} s lies outside the video [0, {duration_s}] s"
                    ));
                }
            }
        }
        if let Some(frames) = obj.get("frames").and_then(Value::as_array) {
            for (i, f) in frames.iter().enumerate() {
                if f.as_u64().is_some_and(|f| f > last_frame) {
                    out.push(format!(
                            "{path}.frames[{i}]: frame {f} does not exist (the video's last frame is {last_frame})"
                        ));
                }
            }
        }
    });
    out
}

fn walk(v: &Value, path: &str, f: &mut impl FnMut(&str, &serde_json::Map<String, Value>)) {
    match v {
        Value::Object(obj) => {
            f(path, obj);
            for (k, x) in obj {
                walk(x, &format!("{path}.{k}"), f);
            }
        }
        Value::Array(items) => {
            for (i, x) in items.iter().enumerate() {
                walk(x, &format!("{path}[{i}]"), f);
            }
        }
        _ => {}
    }
}

/// The time span an error is about, from the answer: for an error naming `$.subtasks[i]` the subtask's
/// interval, for `$.references.motions[i]` the motion's clip, otherwise the `start_s`/`end_s` of the
/// deepest record on the error's path that has them (a provenance).
pub fn span_of_error(knowledge: &Value, error: &str) -> Option<(f64, f64)> {
    let start = error.find("$.")?;
    let path: String = error
        .get(start + 2..)?
        .chars()
        .take_while(|c| !c.is_whitespace() && *c != ':')
        .collect();
    let mut node = knowledge;
    let mut best = None;
    'steps: for step in path.split('.') {
        let (key, indices) = step.split_at(step.find('[').unwrap_or(step.len()));
        let Some(next) = node.get(key) else { break };
        node = next;
        best = record_span(node).or(best);
        for idx in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            let Some(next) = idx.parse::<usize>().ok().and_then(|i| node.get(i)) else {
                break 'steps;
            };
            node = next;
            best = record_span(node).or(best);
        }
    }
    best
}

fn record_span(v: &Value) -> Option<(f64, f64)> {
    let pair = |o: &Value| Some((o.get("start_s")?.as_f64()?, o.get("end_s")?.as_f64()?));
    pair(v)
        .or_else(|| v.get("interval").and_then(pair))
        .or_else(|| v.get("provenance").and_then(pair))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_split_into_knowledge_and_ambiguous_spans() {
        let (k, spans) = split(
            "```json\n{\"task\": \"t\", \"ambiguous_spans\": [{\"start_s\": 1, \"end_s\": 2, \"reason\": \"contact\"}]}\n```",
        )
        .unwrap();
        assert_eq!(k, serde_json::json!({"task": "t"}));
        assert_eq!(spans.len(), 1);
        assert_eq!(spans[0].reason, "contact");
        assert!(matches!(
            split("Sure! Here it is"),
            Err(AnswerError::NotJson { .. })
        ));
        assert!(matches!(split("[1]"), Err(AnswerError::NotObject { .. })));
        let bad =
            split("{\"ambiguous_spans\": [{\"start_s\": 3, \"end_s\": 2, \"reason\": \"x\"}]}");
        assert!(
            matches!(bad, Err(AnswerError::BadAmbiguous { .. })),
            "{bad:?}"
        );
    }

    #[test]
    fn the_response_schema_is_the_knowledge_schema_plus_the_spans() {
        let s = response_schema();
        let k = crate::knowledge::schema();
        assert_eq!(s.get("$defs"), k.get("$defs"));
        assert!(s["properties"][AMBIGUOUS_FIELD].is_object());
        let required = s["required"].as_array().unwrap();
        assert!(!required.iter().any(|r| r == AMBIGUOUS_FIELD));
    }

    #[test]
    fn provenance_outside_the_video_and_error_spans_are_found() {
        let k = serde_json::json!({
            "subtasks": [{"interval": {"start_s": 1.0, "end_s": 3.0},
                          "provenance": {"kind": "video", "start_s": 1.0, "end_s": 12.0, "frames": [30, 400]}}],
            "objects": [{"provenance": {"kind": "deduction", "start_s": 50.0}}]
        });
        let p = provenance_problems(&k, 8.0, 240, 0.05);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!(
            p[0].starts_with("$.subtasks[0].provenance.end_s: 12 s lies outside"),
            "{p:?}"
        );
        assert!(
            p[1].contains("frames[1]: frame 400 does not exist"),
            "{p:?}"
        );
        let e = "knowledge.json:3:4: $.subtasks[0].goal[1].args[0]: unknown role";
        assert_eq!(span_of_error(&k, e), Some((1.0, 3.0)));
        assert_eq!(span_of_error(&k, "$.task: missing"), None);
    }
}
