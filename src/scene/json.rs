//! Reading a JSON input file (a scene file or a parts sidecar) into serde records: a lenient parse that turns
//! the non-JSON tokens `NaN` and `Infinity` into markers (so that a NaN is reported at its field, not as a
//! syntax error), duplicate keys rejected, and every record read on its own through the knowledge reader's
//! placement ([`crate::knowledge::deserialize_at`]: the field's JSON path, a "did you mean" for a near miss)
//! so that one bad record does not hide the problems of the others. Issue paths are JSON paths without the
//! leading `$.` (`entities[2].pose.xyz[1]`).

use std::fmt;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::de::{DeserializeOwned, IgnoredAny};
use serde::{Deserialize, Deserializer};

use super::error::{Issue, SceneError};
use crate::knowledge::{deserialize_at, SourceMap};

/// The parsed marker of a non-finite token (a NUL cannot appear unescaped in JSON text, so no real string
/// collides with it by accident).
const NONFINITE: &str = "\u{0}nonfinite:";
/// The same marker as written into the patched JSON text.
const NONFINITE_ESCAPED: &str = "\\u0000nonfinite:";

/// One JSON input file: its text (non-finite tokens marked) and the text's source map.
pub(crate) struct Document {
    file: PathBuf,
    text: String,
    map: SourceMap,
}

impl Document {
    /// Reads and parses `file`.
    ///
    /// Errors: [`SceneError::Io`], [`SceneError::Syntax`] (also for nesting deeper than serde_json's limit),
    /// [`SceneError::Invalid`] listing every duplicate key.
    pub(crate) fn open(file: &Path) -> Result<Document, SceneError> {
        let text = crate::fsutil::read_input(file).map_err(|source| SceneError::Io {
            file: file.to_path_buf(),
            source,
        })?;
        Document::parse(file, text)
    }

    /// Parses the text of `file` (see [`Document::open`]).
    pub(crate) fn parse(file: &Path, text: String) -> Result<Document, SceneError> {
        let text = match serde_json::from_str::<IgnoredAny>(&text) {
            Ok(_) => text,
            Err(first) => {
                let patched = mark_nonfinite(&text);
                if patched == text || serde_json::from_str::<IgnoredAny>(&patched).is_err() {
                    return Err(SceneError::Syntax {
                        file: file.to_path_buf(),
                        line: first.line(),
                        column: first.column(),
                        message: first.to_string(),
                    });
                }
                patched
            }
        };
        let map = SourceMap::new(&text);
        if !map.duplicates().is_empty() {
            let issues = map
                .duplicates()
                .iter()
                .map(|p| {
                    Issue::new(
                        issue_path(p),
                        "duplicate key (given more than once in the same object)",
                    )
                })
                .collect();
            return Err(SceneError::Invalid {
                file: file.to_path_buf(),
                issues,
            });
        }
        Ok(Document {
            file: file.to_path_buf(),
            text,
            map,
        })
    }

    /// The file read.
    pub(crate) fn file(&self) -> &Path {
        &self.file
    }

    /// The value at `path` (a JSON path from `$`) as a `T`: `None` when there is none, or when it is not a
    /// `T` (then an issue at the innermost field).
    pub(crate) fn read<T: DeserializeOwned>(
        &self,
        path: &str,
        issues: &mut Vec<Issue>,
    ) -> Option<T> {
        match deserialize_at::<T>(&self.text, &self.map, path) {
            Ok(v) => v,
            Err(e) => {
                issues.push(Issue::new(issue_path(&e.path), e.message));
                None
            }
        }
    }

    /// [`Document::read`] of a record of the file's schema, at its place `path`.
    pub(crate) fn record<T: DeserializeOwned>(
        &self,
        _: &Record<T>,
        path: &str,
        issues: &mut Vec<Issue>,
    ) -> Option<T> {
        self.read(path, issues)
    }

    /// [`Document::read`] without an issue (for values whose problems are reported otherwise).
    pub(crate) fn peek<T: DeserializeOwned>(&self, path: &str) -> Option<T> {
        deserialize_at::<T>(&self.text, &self.map, path)
            .ok()
            .flatten()
    }
}

/// A JSON path from `$` as issues name it (`$.entities[2].pose` -> `entities[2].pose`).
pub(crate) fn issue_path(path: &str) -> String {
    let p = path.strip_prefix('$').unwrap_or(path);
    p.strip_prefix('.').unwrap_or(p).to_string()
}

fn mark_nonfinite(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escape = false;
    let mut rest = text;
    let mut prev: Option<char> = None;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            if escape {
                escape = false;
            } else if c == '\\' {
                escape = true;
            } else if c == '"' {
                in_string = false;
            }
            rest = &rest[c.len_utf8()..];
            prev = Some(c);
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        let boundary = prev.is_none_or(|p| !p.is_alphanumeric());
        let token = ["-Infinity", "Infinity", "-NaN", "NaN"]
            .into_iter()
            .find(|t| boundary && rest.starts_with(t));
        if let Some(t) = token {
            out.push('"');
            out.push_str(NONFINITE_ESCAPED);
            out.push_str(t);
            out.push('"');
            rest = &rest[t.len()..];
            prev = t.chars().last();
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
        prev = Some(c);
    }
    out
}

/// A record read on its own, after the object that holds it ([`Document::read`] at its path): in the
/// holder it only stands for "a value is here".
pub(crate) struct Record<T>(PhantomData<T>);

impl<'de, T> Deserialize<'de> for Record<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        IgnoredAny::deserialize(d)?;
        Ok(Record(PhantomData))
    }
}

/// A finite number; `NaN`, `Infinity` and `-Infinity` are errors at their field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Finite(pub f64);

impl<'de> Deserialize<'de> for Finite {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Finite;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number")
            }

            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Finite, E> {
                if v.is_finite() {
                    Ok(Finite(v))
                } else {
                    Err(E::custom(format!("{v} is not a finite number")))
                }
            }

            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Finite, E> {
                Ok(Finite(v as f64))
            }

            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Finite, E> {
                Ok(Finite(v as f64))
            }

            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Finite, E> {
                match v.strip_prefix(NONFINITE) {
                    Some(token) => Err(E::custom(format!("{token} is not a finite number"))),
                    None => Err(E::invalid_type(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The numbers of an array of [`Finite`]s.
pub(crate) fn values<const N: usize>(v: [Finite; N]) -> [f64; N] {
    v.map(|x| x.0)
}

/// A pose `{"xyz": [x, y, z], "rpy": [roll, pitch, yaw]}` (metres, radians; URDF's fixed-axis convention,
/// rotation = Rz(yaw) Ry(pitch) Rx(roll)). Both fields default to zero.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a pose {\"xyz\": [x, y, z], \"rpy\": [roll, pitch, yaw]}"
)]
pub(crate) struct PoseBlock {
    xyz: Option<[Finite; 3]>,
    rpy: Option<[Finite; 3]>,
}

impl PoseBlock {
    /// The pose.
    pub(crate) fn isometry(&self) -> Isometry3<f64> {
        pose_from(
            self.xyz.map(values).unwrap_or_default(),
            self.rpy.map(values).unwrap_or_default(),
        )
    }
}

/// The pose of a translation and URDF roll-pitch-yaw angles.
pub(crate) fn pose_from(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// An issue at `format` unless the file's format tag is `expected`.
pub(crate) fn check_format(found: &str, expected: &str, issues: &mut Vec<Issue>) {
    if found != expected {
        issues.push(Issue::new(
            "format",
            format!("unknown format {found:?} (expected {expected:?})"),
        ));
    }
}

/// A `[lo, hi]` range with `lo <= hi` and a finite width; an issue at `path` otherwise.
pub(crate) fn range(v: [Finite; 2], path: &str, issues: &mut Vec<Issue>) -> Option<(f64, f64)> {
    let [lo, hi] = values(v);
    if lo > hi {
        issues.push(Issue::new(
            path,
            format!("the range [{lo}, {hi}] is empty (lower > upper)"),
        ));
        return None;
    }
    if !(hi - lo).is_finite() {
        issues.push(Issue::new(
            path,
            format!("the range [{lo}, {hi}] is too wide (its width is not a finite number)"),
        ));
        return None;
    }
    Some((lo, hi))
}

/// A unit vector (normalised; an issue at `path` when zero).
pub(crate) fn direction(
    v: [Finite; 3],
    path: &str,
    issues: &mut Vec<Issue>,
) -> Option<Unit<Vector3<f64>>> {
    let u = Unit::try_new(Vector3::from(values(v)), 1e-9);
    if u.is_none() {
        issues.push(Issue::new(path, "a direction must not be zero"));
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> Result<Document, SceneError> {
        Document::parse(Path::new("s.json"), text.to_string())
    }

    #[test]
    fn nan_is_reported_at_its_field() {
        let d = doc(r#"{"a": {"xyz": [0, NaN, 1]}, "s": "NaN"}"#).unwrap();
        let mut issues = Vec::new();
        assert!(d.read::<PoseBlock>("$.a", &mut issues).is_none());
        assert_eq!(
            issues,
            vec![Issue::new("a.xyz[1]", "NaN is not a finite number")]
        );
        assert_eq!(d.peek::<String>("$.s").as_deref(), Some("NaN"));
        let d = doc(r#"{"a": {"rpy": [-Infinity, 0, 0]}}"#).unwrap();
        let mut issues = Vec::new();
        assert!(d.read::<PoseBlock>("$.a", &mut issues).is_none());
        assert_eq!(issues[0].message, "-Infinity is not a finite number");
    }

    #[test]
    fn syntax_errors_name_line_and_column() {
        let err = doc("{\n  \"a\": [1,\n}").err().unwrap().to_string();
        assert!(err.starts_with("s.json:3:"), "{err}");
    }

    #[test]
    fn duplicate_keys_are_each_an_issue() {
        let err = doc(r#"{"a": {"xyz": [0, 0, 0], "xyz": [1, 0, 0]}, "b": 1, "b": 2}"#)
            .err()
            .unwrap();
        let paths: Vec<&str> = err.issues().iter().map(|i| i.path.as_str()).collect();
        assert_eq!(paths, ["a.xyz", "b"]);
    }

    #[test]
    fn unknown_fields_name_the_field_and_the_near_miss() {
        let d = doc(r#"{"a": {"xyz": [0, 0, 0], "rpz": [0, 0, 0]}}"#).unwrap();
        let mut issues = Vec::new();
        assert!(d.read::<PoseBlock>("$.a", &mut issues).is_none());
        assert_eq!(issues[0].path, "a.rpz");
        assert!(
            issues[0].message.ends_with("did you mean `rpy`?"),
            "{}",
            issues[0].message
        );
    }

    #[test]
    fn ranges_must_be_ordered_and_of_finite_width() {
        let mut issues = Vec::new();
        assert_eq!(
            range([Finite(-1.0), Finite(1.0)], "r", &mut issues),
            Some((-1.0, 1.0))
        );
        assert!(range([Finite(1.0), Finite(-1.0)], "r", &mut issues).is_none());
        assert!(range([Finite(-1e308), Finite(1e308)], "r", &mut issues).is_none());
        assert_eq!(issues.len(), 2);
    }

    #[test]
    fn rpy_follows_urdf_convention() {
        let p = pose_from([0.0; 3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let x = p * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((x - nalgebra::Point3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }
}
