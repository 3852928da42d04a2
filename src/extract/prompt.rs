//! The chat requests `knowdemo extract` sends: a system message with the task and the knowledge format's
//! rules (the "K = (O, S, C, R, A)" and "The checks" sections of docs/knowledge-format.md), a user message
//! with the scene index, the track files, the motion evidence and the sampled frames (each image part
//! preceded by its frame index and time), and `response_format` = the answer schema
//! ([`super::answer::response_schema`]) as a strict `json_schema`. A re-query appends the previous answer
//! and a user message with the errors found and the frames of a denser clip.

use serde::Serialize;
use serde_json::{json, Value};

use super::answer::{AmbiguousSpan, AMBIGUOUS_FIELD};
use super::VideoFrame;
use crate::motion::evidence::Evidence;
use crate::scene::SceneIndex;

/// The knowledge format document the rules are taken from.
const FORMAT_DOC: &str = include_str!("../../docs/knowledge-format.md");

/// The name of the answer schema in `response_format`.
pub const SCHEMA_NAME: &str = "knowdemo_knowledge";

/// The rules of the knowledge format shown to the model: the document from its "K = (O, S, C, R, A)"
/// section up to the pose-track section (the whole document if those headings are missing).
pub fn format_rules() -> &'static str {
    let start = FORMAT_DOC.find("## K = (O, S, C, R, A)").unwrap_or(0);
    let end = FORMAT_DOC
        .find("## Pose tracks")
        .filter(|&e| e > start)
        .unwrap_or(FORMAT_DOC.len());
    FORMAT_DOC.get(start..end).unwrap_or(FORMAT_DOC)
}

/// A track file as the prompt lists it: the path the knowledge must reference it by.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackListing {
    pub id: String,
    pub object: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// Relative to the task folder (`motion/<name>.json`).
    pub file: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// The video as the prompt describes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VideoListing {
    pub file: String,
    pub fps: f64,
    pub duration_s: f64,
    pub last_frame: u64,
    pub width: u32,
    pub height: u32,
}

/// The scene index as the prompt shows it: entities with their type, description, joints and parts
/// (with their regions), and the scene's description.
pub fn scene_listing(scene: &SceneIndex) -> Value {
    let entities: Vec<Value> = scene
        .entities()
        .iter()
        .map(|e| {
            let joints: Vec<Value> = e
                .asset
                .movable_joints()
                .map(|j| {
                    json!({
                        "name": j.name,
                        "kind": j.kind,
                        "limits": j.limits.map(|l| [l.lower, l.upper]),
                        "nominal": e.nominal_joints.get(&j.name),
                    })
                })
                .collect();
            let parts: Vec<Value> = e
                .asset
                .parts
                .values()
                .map(|p| {
                    json!({
                        "name": p.name,
                        "parent": p.parent,
                        "joint": e.asset.moving_joint(&p.link).map(|j| j.name.clone()),
                        "region": p.region.as_ref().map(|r| r.kind.as_str()),
                    })
                })
                .collect();
            let t = e.nominal_pose.translation.vector;
            json!({
                "id": e.id,
                "type": e.object_type(),
                "description": e.asset.description,
                "fixed": e.fixed,
                "distractor": e.distractor,
                "xyz": [t.x, t.y, t.z],
                "joints": joints,
                "parts": parts,
            })
        })
        .collect();
    json!({"task": scene.task, "description": scene.description, "entities": entities})
}

fn system_text() -> String {
    format!(
        "You extract manipulation knowledge from a human demonstration video for a robot data generator. \
Answer with one JSON document in the knowledge format (`knowdemo.knowledge/1`) that the response schema \
describes; it is checked by the same checker as `knowdemo check`, and any error is sent back to you.\n\n\
Rules:\n\
- Object ids are the scene's entity ids; part names and joint names are the scene's (listed below).\n\
- Times are seconds of the video; frame indices are the video's (shown with each image). Give every record \
seen in the video a provenance `{{\"kind\": \"video\", \"start_s\", \"end_s\", \"frames\"}}` from the frames \
you saw, and records you deduce `{{\"kind\": \"deduction\", \"rationale\"}}`.\n\
- `references.tracks` lists the given track files exactly (id, object, part, file); `references.motions` \
link subtasks to the relative motion in the evidence (moving and relative_to are track ids, the clip inside \
both tracks).\n\
- Use the motion evidence (relative motion spans and contact candidates computed from the pose tracks) for \
subtask intervals, contacts and events.\n\
- Where the frames do not settle a contact or a subtask boundary, list the span in `{AMBIGUOUS_FIELD}` \
(`{{\"start_s\", \"end_s\", \"reason\"}}`): you will be shown a denser clip of it. Leave it empty otherwise.\n\n\
The knowledge format:\n\n{}",
        format_rules()
    )
}

fn frame_parts(frames: &[VideoFrame]) -> Vec<Value> {
    let mut parts = Vec::with_capacity(frames.len() * 2);
    for f in frames {
        parts
            .push(json!({"type": "text", "text": format!("frame {} at {:.3} s:", f.index, f.t_s)}));
        parts.push(json!({"type": "image_url", "image_url": {"url": f.data_url}}));
    }
    parts
}

/// Everything the first request shows the model.
#[derive(Debug, Clone)]
pub struct PromptInput<'a> {
    pub scene: &'a SceneIndex,
    pub instruction: Option<&'a str>,
    pub video: &'a VideoListing,
    pub tracks: &'a [TrackListing],
    pub evidence: &'a Evidence,
    pub frames: &'a [VideoFrame],
}

/// The first chat completions request.
pub fn first_request(model: &str, input: &PromptInput<'_>) -> Value {
    let mut text = format!(
        "Video: {}\n\nScene index:\n{}\n\nPose track files (reference them by these paths):\n{}\n\n\
Motion evidence from the tracks:\n{}\n\n{} frames follow, sampled from the video.",
        pretty(input.video),
        pretty(&scene_listing(input.scene)),
        pretty(&input.tracks),
        pretty(input.evidence),
        input.frames.len()
    );
    if let Some(i) = input.instruction {
        text = format!("Task instruction: {i}\n\n{text}");
    }
    let mut content = vec![json!({"type": "text", "text": text})];
    content.extend(frame_parts(input.frames));
    json!({
        "model": model,
        "temperature": 0,
        "messages": [
            {"role": "system", "content": system_text()},
            {"role": "user", "content": content},
        ],
        "response_format": {
            "type": "json_schema",
            "json_schema": {"name": SCHEMA_NAME, "strict": true, "schema": super::answer::response_schema()},
        },
    })
}

/// The next request after `previous`: its messages, the answer given, and a user message with the errors
/// found in it, the ambiguous spans it listed, and the frames of a denser clip.
pub fn requery(
    previous: &Value,
    answer: &str,
    errors: &[String],
    ambiguous: &[AmbiguousSpan],
    dense: &[VideoFrame],
) -> Value {
    let mut next = previous.clone();
    let mut text = String::new();
    if errors.is_empty() {
        text.push_str("Your answer passed the checks.\n");
    } else {
        text.push_str(&format!(
            "Your answer has {} error(s); fix every one and answer with the whole corrected document:\n",
            errors.len()
        ));
        for e in errors {
            text.push_str(&format!("- {e}\n"));
        }
    }
    for s in ambiguous {
        text.push_str(&format!(
            "You marked [{:.3}, {:.3}] s ambiguous ({}).\n",
            s.start_s, s.end_s, s.reason
        ));
    }
    if !dense.is_empty() {
        text.push_str(&format!(
            "{} frames of a denser clip of the spans concerned follow; settle the spans and answer with an empty `{AMBIGUOUS_FIELD}` unless they are still ambiguous.",
            dense.len()
        ));
    }
    let mut content = vec![json!({"type": "text", "text": text})];
    content.extend(frame_parts(dense));
    if let Some(messages) = next.get_mut("messages").and_then(Value::as_array_mut) {
        messages.push(json!({"role": "assistant", "content": answer}));
        messages.push(json!({"role": "user", "content": content}));
    }
    next
}

/// Pretty JSON of a value for the prompt text.
fn pretty<T: Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rules_are_the_format_sections() {
        let r = format_rules();
        assert!(r.starts_with("## K = (O, S, C, R, A)"), "{}", &r[..40]);
        assert!(r.contains("## The checks") && !r.contains("## Pose tracks"));
    }

    #[test]
    fn a_requery_keeps_the_conversation_and_adds_the_errors_and_frames() {
        let first = json!({"model": "m", "messages": [{"role": "user", "content": "x"}]});
        let frame = VideoFrame {
            index: 7,
            t_s: 0.25,
            data_url: "data:image/jpeg;base64,AA==".into(),
        };
        let next = requery(&first, "{}", &["$.task: missing".into()], &[], &[frame]);
        let m = next["messages"].as_array().unwrap();
        assert_eq!(m.len(), 3);
        assert_eq!(m[1]["role"], "assistant");
        let parts = m[2]["content"].as_array().unwrap();
        assert!(parts[0]["text"]
            .as_str()
            .unwrap()
            .contains("- $.task: missing"));
        assert_eq!(parts[1]["text"], "frame 7 at 0.250 s:");
        assert_eq!(parts[2]["image_url"]["url"], "data:image/jpeg;base64,AA==");
    }
}
