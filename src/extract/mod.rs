//! From a human video to a task's knowledge through a vision-language model (`knowdemo extract`): the
//! prompt built from the scene index, the motion evidence and the knowledge format's rules ([`prompt`]),
//! an OpenAI-compatible chat-completions client with timeouts and retries ([`client`]), and the model's
//! answer split into the knowledge and the spans it marks ambiguous ([`answer`]).
//!
//! The answer schema is the knowledge file's JSON Schema (what `knowdemo schema` prints) with one more
//! optional top-level property, [`answer::AMBIGUOUS_FIELD`]: the spans of the video the model could not
//! settle (a contact or a subtask boundary), which `extract` re-examines on a denser clip and strips before
//! the knowledge is checked and written.

pub mod answer;
pub mod client;
pub mod prompt;

pub use crate::backend::track::VideoFrame;
