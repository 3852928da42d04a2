//! Reading JSON input with JSON paths in every error: a lenient parse that turns the non-JSON tokens `NaN`
//! and `Infinity` into markers (so a NaN is reported at its field, not as a syntax error), and typed field
//! readers that record [`Issue`]s instead of stopping at the first problem.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

use super::error::{Issue, SceneError};

/// The parsed marker of a non-finite token (a NUL cannot appear unescaped in JSON text, so no real string
/// collides with it by accident).
const NONFINITE: &str = "\u{0}nonfinite:";
/// The same marker as written into the patched JSON text.
const NONFINITE_ESCAPED: &str = "\\u0000nonfinite:";

/// Parses JSON text; `NaN`, `Infinity` and `-Infinity` outside strings become marker strings that
/// [`number`] reports as "not a finite number" at their JSON path.
pub(crate) fn parse(file: &Path, text: &str) -> Result<Value, SceneError> {
    match serde_json::from_str(text) {
        Ok(v) => Ok(v),
        Err(first) => {
            let patched = mark_nonfinite(text);
            if patched != text {
                if let Ok(v) = serde_json::from_str(&patched) {
                    return Ok(v);
                }
            }
            Err(SceneError::Syntax {
                file: file.to_path_buf(),
                line: first.line(),
                column: first.column(),
                message: first.to_string(),
            })
        }
    }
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

/// Joins a JSON path and a key (`entities[2]` + `pose` = `entities[2].pose`).
pub(crate) fn key(path: &str, k: &str) -> String {
    if path.is_empty() {
        k.to_string()
    } else {
        format!("{path}.{k}")
    }
}

/// Joins a JSON path and an index.
pub(crate) fn index(path: &str, i: usize) -> String {
    format!("{path}[{i}]")
}

/// A finite number at `path`, or an issue.
pub(crate) fn number(v: &Value, path: &str, issues: &mut Vec<Issue>) -> Option<f64> {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(x) if x.is_finite() => Some(x),
            _ => {
                issues.push(Issue::new(path, format!("{n} is not a finite number")));
                None
            }
        },
        Value::String(s) if s.starts_with(NONFINITE) => {
            let token = s.trim_start_matches(NONFINITE);
            issues.push(Issue::new(path, format!("{token} is not a finite number")));
            None
        }
        other => {
            issues.push(Issue::new(
                path,
                format!("expected a number, found {}", kind(other)),
            ));
            None
        }
    }
}

/// A short name of a JSON value's kind, for messages.
pub(crate) fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(s) if s.starts_with(NONFINITE) => "a non-finite number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// A required field of an object; records an issue when missing.
pub(crate) fn field<'a>(
    obj: &'a Value,
    path: &str,
    name: &str,
    issues: &mut Vec<Issue>,
) -> Option<&'a Value> {
    match obj.get(name) {
        Some(v) => Some(v),
        None => {
            issues.push(Issue::new(key(path, name), "missing"));
            None
        }
    }
}

/// A required string field.
pub(crate) fn string(
    obj: &Value,
    path: &str,
    name: &str,
    issues: &mut Vec<Issue>,
) -> Option<String> {
    let v = field(obj, path, name, issues)?;
    match v.as_str() {
        Some(s) if !s.is_empty() => Some(s.to_string()),
        Some(_) => {
            issues.push(Issue::new(key(path, name), "must not be empty"));
            None
        }
        None => {
            issues.push(Issue::new(
                key(path, name),
                format!("expected a string, found {}", kind(v)),
            ));
            None
        }
    }
}

/// An optional boolean field (default when absent).
pub(crate) fn boolean(
    obj: &Value,
    path: &str,
    name: &str,
    default: bool,
    issues: &mut Vec<Issue>,
) -> bool {
    match obj.get(name) {
        None => default,
        Some(Value::Bool(b)) => *b,
        Some(v) => {
            issues.push(Issue::new(
                key(path, name),
                format!("expected true or false, found {}", kind(v)),
            ));
            default
        }
    }
}

/// A fixed-length array of finite numbers.
pub(crate) fn numbers<const N: usize>(
    v: &Value,
    path: &str,
    issues: &mut Vec<Issue>,
) -> Option<[f64; N]> {
    let Some(items) = v.as_array() else {
        issues.push(Issue::new(
            path,
            format!("expected an array of {N} numbers, found {}", kind(v)),
        ));
        return None;
    };
    if items.len() != N {
        issues.push(Issue::new(
            path,
            format!("expected {N} numbers, found {}", items.len()),
        ));
        return None;
    }
    let mut out = [0.0; N];
    let mut ok = true;
    for (i, (slot, item)) in out.iter_mut().zip(items).enumerate() {
        match number(item, &index(path, i), issues) {
            Some(x) => *slot = x,
            None => ok = false,
        }
    }
    ok.then_some(out)
}

/// A `[lo, hi]` range with `lo <= hi`.
pub(crate) fn range(v: &Value, path: &str, issues: &mut Vec<Issue>) -> Option<(f64, f64)> {
    let [lo, hi] = numbers::<2>(v, path, issues)?;
    if lo > hi {
        issues.push(Issue::new(
            path,
            format!("the range [{lo}, {hi}] is empty (lower > upper)"),
        ));
        return None;
    }
    Some((lo, hi))
}

/// A pose `{"xyz": [x, y, z], "rpy": [roll, pitch, yaw]}` (metres, radians; URDF's fixed-axis convention,
/// rotation = Rz(yaw) Ry(pitch) Rx(roll)). Both fields default to zero.
pub(crate) fn pose(v: &Value, path: &str, issues: &mut Vec<Issue>) -> Option<Isometry3<f64>> {
    if !v.is_object() {
        issues.push(Issue::new(
            path,
            format!("expected a pose {{\"xyz\", \"rpy\"}}, found {}", kind(v)),
        ));
        return None;
    }
    let xyz = match v.get("xyz") {
        Some(x) => numbers::<3>(x, &key(path, "xyz"), issues),
        None => Some([0.0; 3]),
    };
    let rpy = match v.get("rpy") {
        Some(x) => numbers::<3>(x, &key(path, "rpy"), issues),
        None => Some([0.0; 3]),
    };
    if let Some(obj) = v.as_object() {
        for k in obj.keys().filter(|k| *k != "xyz" && *k != "rpy") {
            issues.push(Issue::new(
                key(path, k),
                "unknown pose field (expected xyz and rpy)",
            ));
        }
    }
    Some(pose_from(xyz?, rpy?))
}

/// The pose of a translation and URDF roll-pitch-yaw angles.
pub(crate) fn pose_from(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// A unit vector (normalised; an issue when zero).
pub(crate) fn direction(
    v: &Value,
    path: &str,
    issues: &mut Vec<Issue>,
) -> Option<nalgebra::Unit<Vector3<f64>>> {
    let [x, y, z] = numbers::<3>(v, path, issues)?;
    let d = Vector3::new(x, y, z);
    match nalgebra::Unit::try_new(d, 1e-9) {
        Some(u) => Some(u),
        None => {
            issues.push(Issue::new(path, "a direction must not be zero"));
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_is_reported_at_its_field() {
        let v = parse(
            Path::new("s.json"),
            r#"{"a": {"xyz": [0, NaN, 1]}, "s": "NaN"}"#,
        )
        .unwrap();
        let mut issues = Vec::new();
        assert!(pose(&v["a"], "a", &mut issues).is_none());
        assert_eq!(
            issues,
            vec![Issue::new("a.xyz[1]", "NaN is not a finite number")]
        );
        assert_eq!(v["s"], "NaN");
    }

    #[test]
    fn syntax_errors_name_line_and_column() {
        let err = parse(Path::new("s.json"), "{\n  \"a\": [1,\n}")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("s.json:3:"), "{err}");
    }

    #[test]
    fn rpy_follows_urdf_convention() {
        let p = pose_from([0.0; 3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let x = p * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((x - nalgebra::Point3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }
}
