//! Errors of the scene index: problems found in scene files and assets (each naming the file and the field,
//! as a JSON path or a URDF element), and failed queries.

use std::fmt;
use std::path::PathBuf;

/// One problem in an input file: where (a JSON path such as `entities[2].pose.xyz[1]`, or a URDF element
/// such as `joint[drawer_joint].limit`) and what.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Issue {
    pub path: String,
    pub message: String,
}

impl Issue {
    pub(crate) fn new(path: impl Into<String>, message: impl Into<String>) -> Issue {
        Issue {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

fn list(issues: &[Issue]) -> String {
    issues.iter().map(|i| format!("\n  {i}")).collect()
}

/// Errors loading a scene file or an asset. Every variant names the file; [`SceneError::Invalid`] lists every
/// problem found at once.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file cannot be read.
    #[error("cannot read {file}: {source}")]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    /// The file is not JSON (or not XML, for a URDF).
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// The file parses but some fields are wrong.
    #[error("{file}: {} problem(s):{}", issues.len(), list(issues))]
    Invalid { file: PathBuf, issues: Vec<Issue> },
}

impl SceneError {
    /// The file the error is about.
    pub fn file(&self) -> &std::path::Path {
        match self {
            SceneError::Io { file, .. }
            | SceneError::Syntax { file, .. }
            | SceneError::Invalid { file, .. } => file,
        }
    }

    /// The problems listed (empty for I/O and syntax errors).
    pub fn issues(&self) -> &[Issue] {
        match self {
            SceneError::Invalid { issues, .. } => issues,
            _ => &[],
        }
    }
}

/// Errors of index queries: names that do not exist, or a layout that lacks what the query needs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QueryError {
    #[error("no entity {entity:?} in the scene")]
    UnknownEntity { entity: String },
    #[error("entity {entity:?} has no part {part:?} (parts: {known})")]
    UnknownPart {
        entity: String,
        part: String,
        known: String,
    },
    #[error("entity {entity:?} has no link {link:?}")]
    UnknownLink { entity: String, link: String },
    #[error("entity {entity:?} is not present in this layout")]
    NotPresent { entity: String },
    #[error("the layout has no position for joint {joint:?} of entity {entity:?}")]
    MissingJoint { entity: String, joint: String },
    #[error("part {part:?} of entity {entity:?} has no region")]
    NoRegion { entity: String, part: String },
    #[error("part {part:?} of entity {entity:?} is a {kind}, not a containment volume")]
    NotAVolume {
        entity: String,
        part: String,
        kind: String,
    },
    /// The link cannot be placed: its asset's joints do not lead from it to the root.
    #[error("entity {entity:?}: {source}")]
    Tree { entity: String, source: TreeError },
}

/// Errors walking an asset's joints from a link up to its root link.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TreeError {
    #[error("no link {link:?}")]
    UnknownLink { link: String },
    #[error("link {link:?} is not connected to the root")]
    Disconnected { link: String },
    #[error("the joints above link {link:?} form a cycle")]
    Cycle { link: String },
    /// A movable joint on the way has no position.
    #[error("no position for joint {joint:?}")]
    MissingJoint { joint: String },
}

/// Errors sampling a layout (an initial state x0) from a scene's variation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LayoutError {
    /// Every attempt placed two entities in collision.
    #[error(
        "no collision-free layout for seed {seed} in {attempts} attempts (last overlap: {last_overlap}); \
         narrow the variation ranges or raise variation.max_attempts"
    )]
    Exhausted {
        seed: u64,
        attempts: usize,
        last_overlap: String,
    },
    /// A variation range that cannot be sampled (empty, non-finite or too wide); the scene loader rejects
    /// these, so only a variation built in memory can hold one.
    #[error("variation {what} of {entity:?}: cannot sample the range [{lower}, {upper}]")]
    BadRange {
        entity: String,
        what: String,
        lower: f64,
        upper: f64,
    },
}
