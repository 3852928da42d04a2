//! The manipulation knowledge K = (O, S, C, R, A): CRAM-style designators, subtasks, conditions, references,
//! variations; the JSON file format (`knowledge.json`, schema from [`schema`]) and the structural checks.
//!
//! Reading a file ([`Knowledge::load`]) parses it (syntax errors with file:line:column), checks that every
//! critical field is resolved, checks the shape of every record, then runs [`validate`]: all errors are
//! returned at once, each naming the file, the JSON path and what was expected. A file with any error is not
//! used: later stages only ever see a validated [`Knowledge`].

mod check;
mod error;
mod locate;
mod parse;
mod query;
mod summary;
#[cfg(test)]
mod tests;
mod types;

use std::path::Path;

pub use error::{KnowledgeError, KnowledgeErrors, Problem};
pub use locate::{closest, deserialize_at, push_key, PlacedError, SourceMap};
pub use query::{describe_binding, relation_name, Precedence, ResolvedArg, RoleRef, StateKey};
pub use summary::summary;
pub use types::*;

/// The file name of the knowledge in a task folder.
pub const KNOWLEDGE_FILE: &str = "knowledge.json";

/// Runs the structural checks on knowledge built in memory (errors name the file `<memory>`); returns the
/// knowledge unchanged when valid, or every error.
pub fn validate(knowledge: Knowledge) -> Result<Knowledge, KnowledgeErrors> {
    validate_in(knowledge, Path::new("<memory>"), &SourceMap::default())
}

/// Runs the structural checks, placing errors in `file` with the positions of `map`.
pub fn validate_in(
    knowledge: Knowledge,
    file: &Path,
    map: &SourceMap,
) -> Result<Knowledge, KnowledgeErrors> {
    let problems = check::check(&knowledge);
    if problems.is_empty() {
        return Ok(knowledge);
    }
    Err(KnowledgeErrors(
        problems
            .into_iter()
            .map(|(path, problem)| KnowledgeError {
                file: file.to_path_buf(),
                position: map.position(&path),
                path,
                problem,
            })
            .collect(),
    ))
}

impl Knowledge {
    /// Reads and validates a knowledge file.
    ///
    /// Errors: every problem of the file (unreadable, malformed JSON, unresolved critical fields, wrong shapes,
    /// failed structural checks), each with the file, position and JSON path.
    pub fn load(path: &Path) -> Result<Knowledge, KnowledgeErrors> {
        let text = crate::fsutil::read_input(path).map_err(|e| {
            KnowledgeErrors(vec![KnowledgeError {
                file: path.to_path_buf(),
                position: None,
                path: "$".into(),
                problem: Problem::Io(e.to_string()),
            }])
        })?;
        Knowledge::from_json_str(&text, path)
    }

    /// Parses and validates the text of a knowledge file; `file` only names it in errors.
    pub fn from_json_str(text: &str, file: &Path) -> Result<Knowledge, KnowledgeErrors> {
        match Knowledge::parse_and_check(text, file) {
            (Some(k), errors) if errors.is_empty() => Ok(k),
            (_, errors) => Err(KnowledgeErrors(errors)),
        }
    }

    /// Parses and checks, returning the parsed knowledge (when its shape is right) together with every
    /// error; for tools that report on further files (tracks) even when the knowledge has errors. The
    /// knowledge is valid only when the error list is empty.
    pub fn parse_and_check(text: &str, file: &Path) -> (Option<Knowledge>, Vec<KnowledgeError>) {
        let (knowledge, map, mut errors) = parse::parse(text, file);
        let Some(k) = knowledge else {
            return (None, errors);
        };
        if let Err(e) = validate_in(k.clone(), file, &map) {
            errors.extend(e.0);
        }
        (Some(k), errors)
    }

    /// The file form (pretty JSON, fields in declaration order, maps sorted).
    ///
    /// Errors: a non-finite number (JSON has no NaN or infinity; serde_json would write `null`, which would
    /// not read back), detected by reading the text back.
    pub fn to_json_pretty(&self) -> Result<String, serde_json::Error> {
        let text = serde_json::to_string_pretty(self)?;
        serde_json::from_str::<Knowledge>(&text)?;
        Ok(text)
    }
}

/// The JSON Schema (draft 2020-12) of the knowledge file, generated from the types.
pub fn schema() -> serde_json::Value {
    let schema = schemars::schema_for!(Knowledge);
    schema.to_value()
}
