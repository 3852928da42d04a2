//! Errors of the knowledge file: each names the file, the line and column when known, the JSON path and what
//! was expected. [`KnowledgeErrors`] collects every error of one file so that they are reported at once.

use std::fmt;
use std::path::PathBuf;

/// What is wrong at one place of a knowledge file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Problem {
    #[error("cannot read the file: {0}")]
    Io(String),
    #[error("malformed JSON: {0}")]
    Syntax(String),
    #[error("{0}")]
    Shape(String),
    #[error("missing critical field `{field}` (expected {expected}); generation cannot proceed while it is unresolved")]
    MissingCriticalField {
        field: String,
        expected: &'static str,
    },
    #[error("unsupported format {found:?}; expected {expected:?}")]
    Format {
        found: String,
        expected: &'static str,
    },
    #[error("empty {what}; expected a non-empty value")]
    Empty { what: &'static str },
    #[error("duplicate {kind} id {id:?}; ids must be unique")]
    DuplicateId { kind: &'static str, id: String },
    #[error("unknown object {object:?}; expected one of {known}")]
    UnknownObject { object: String, known: String },
    #[error("object {object:?} has no part {part:?}; expected one of {known}")]
    UnknownPart {
        object: String,
        part: String,
        known: String,
    },
    #[error("unknown role {role:?} in subtask {subtask:?}; expected one of {known}")]
    UnknownRole {
        subtask: String,
        role: String,
        known: String,
    },
    #[error("the role name `gripper` is reserved for the gripper and cannot be bound")]
    ReservedRole,
    #[error("unknown subtask {subtask:?}; expected one of {known}")]
    UnknownSubtask { subtask: String, known: String },
    #[error("unknown track {track:?}; expected one of {known}")]
    UnknownTrack { track: String, known: String },
    #[error("subtask {subtask:?} depends on itself")]
    SelfDependency { subtask: String },
    #[error("subtask dependencies form a cycle: {}", cycle.join(" -> "))]
    Cycle { cycle: Vec<String> },
    #[error("predicate `{predicate}` takes {expected} argument(s) ({signature}), found {found}")]
    WrongArity {
        predicate: &'static str,
        expected: usize,
        signature: String,
        found: usize,
    },
    #[error(
        "argument `{arg}` of `{predicate}` must be {expected}; role {role:?} is bound to {found}"
    )]
    WrongArgumentKind {
        predicate: &'static str,
        arg: &'static str,
        role: String,
        expected: &'static str,
        found: String,
    },
    #[error("predicate `{predicate}` requires the parameter `{param}`")]
    MissingParameter {
        predicate: &'static str,
        param: &'static str,
    },
    #[error("predicate `{predicate}` does not take the parameter `{param}`")]
    UnexpectedParameter {
        predicate: &'static str,
        param: &'static str,
    },
    #[error("mode `{mode}` is not supported for a `{action}` action; expected one of {expected}")]
    UnsupportedMode {
        mode: &'static str,
        action: String,
        expected: String,
    },
    #[error("{0}")]
    Strategy(String),
    #[error("{0}")]
    Action(String),
    #[error("{0}")]
    Time(String),
    #[error("{0}")]
    Order(String),
    #[error("{0}")]
    Motion(String),
}

/// One error of a knowledge file.
#[derive(Debug, Clone, PartialEq)]
pub struct KnowledgeError {
    /// The file the error is in.
    pub file: PathBuf,
    /// 1-based line and column, when the place exists in the text.
    pub position: Option<(usize, usize)>,
    /// The JSON path (`$` is the document), e.g. `$.subtasks[2].roles.target`.
    pub path: String,
    pub problem: Problem,
}

impl fmt::Display for KnowledgeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((line, column)) = self.position {
            write!(f, ":{line}:{column}")?;
        }
        write!(f, ": {}: {}", self.path, self.problem)
    }
}

impl std::error::Error for KnowledgeError {}

/// Every error found in one knowledge file (never empty when returned as an error).
#[derive(Debug, Clone, PartialEq)]
pub struct KnowledgeErrors(pub Vec<KnowledgeError>);

impl KnowledgeErrors {
    /// The errors, in the order they were found.
    pub fn errors(&self) -> &[KnowledgeError] {
        &self.0
    }
}

impl fmt::Display for KnowledgeErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.0.len();
        writeln!(
            f,
            "{n} error{} in the knowledge:",
            if n == 1 { "" } else { "s" }
        )?;
        for (i, e) in self.0.iter().enumerate() {
            if i + 1 < n {
                writeln!(f, "  {e}")?;
            } else {
                write!(f, "  {e}")?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for KnowledgeErrors {}
