//! A source map for JSON text: the byte span of every value by its JSON path (`$.subtasks[2].roles.target`),
//! so that errors found on the typed value can name a line and column, and serde errors (which carry a line and
//! column) can name the JSON path. [`deserialize_at`] reads one record of a document as a serde type and
//! places its error (path, position, a "did you mean" for a near miss of a known name); the knowledge and
//! scene readers both read their records through it.

use std::collections::HashMap;

use serde::de::DeserializeOwned;

/// The deepest nesting of arrays and objects a document may have: the deepest serde_json reads, so that
/// a document the map scans is one serde can read, and a deeper one is serde's error, not a stack overflow.
pub const MAX_DEPTH: usize = 127;

/// Spans of the values of one JSON document. Lookups by path are hashed and lookups by position are a
/// binary search, so placing every record's error of a document stays linear in its size.
#[derive(Debug, Clone, Default)]
pub struct SourceMap {
    /// (JSON path, byte start, byte end exclusive, index of the enclosing value) of every value, sorted by
    /// start (an enclosing value starts before the values inside it).
    spans: Vec<(String, usize, usize, Option<usize>)>,
    /// The index in `spans` of every path.
    by_path: HashMap<String, usize>,
    /// Whether the document nests deeper than [`MAX_DEPTH`] (the map then stops at the first such value).
    too_deep: bool,
    /// The JSON paths of keys given a second time in the same object, in document order.
    duplicates: Vec<String>,
    /// Byte offsets at which lines start.
    line_starts: Vec<usize>,
}

impl SourceMap {
    /// Scans `text`. On text that is not valid JSON the map is partial (spans up to the first problem).
    pub fn new(text: &str) -> SourceMap {
        let mut line_starts = vec![0];
        line_starts.extend(
            text.bytes()
                .enumerate()
                .filter(|(_, b)| *b == b'\n')
                .map(|(i, _)| i + 1),
        );
        let mut scanner = Scanner {
            bytes: text.as_bytes(),
            pos: 0,
            depth: 0,
            too_deep: false,
            spans: Vec::new(),
            duplicates: Vec::new(),
        };
        let mut path = String::from("$");
        // A failed scan leaves the spans found so far, which is all a partial map needs.
        let _ = scanner.value(&mut path, None);
        // A failed scan leaves values it never closed (the ones it failed inside, and so all their
        // enclosing values): only closed values are kept.
        let mut renumbered = Vec::with_capacity(scanner.spans.len());
        let mut next = 0;
        for s in &scanner.spans {
            renumbered.push((s.2 != OPEN).then_some(next));
            next += usize::from(s.2 != OPEN);
        }
        let spans: Vec<(String, usize, usize, Option<usize>)> = scanner
            .spans
            .into_iter()
            .filter(|s| s.2 != OPEN)
            .map(|(p, s, e, parent)| {
                let parent = parent.and_then(|q| renumbered.get(q).copied().flatten());
                (p, s, e, parent)
            })
            .collect();
        // A key given twice has two values at one path: the first is the one found.
        let mut by_path = HashMap::with_capacity(spans.len());
        for (i, s) in spans.iter().enumerate() {
            by_path.entry(s.0.clone()).or_insert(i);
        }
        SourceMap {
            spans,
            by_path,
            too_deep: scanner.too_deep,
            duplicates: scanner.duplicates,
            line_starts,
        }
    }

    /// Whether the document nests arrays and objects deeper than [`MAX_DEPTH`].
    pub fn too_deep(&self) -> bool {
        self.too_deep
    }

    /// The JSON paths of keys given twice in the same object (`$.entities[0].pose`), in document order.
    /// serde_json keeps the last of two equal keys in a map without a word, so readers reject them here.
    pub fn duplicates(&self) -> &[String] {
        &self.duplicates
    }

    /// The byte span of the value at `path`.
    pub fn span(&self, path: &str) -> Option<(usize, usize)> {
        let (_, start, end, _) = self.spans.get(*self.by_path.get(path)?)?;
        Some((*start, *end))
    }

    /// The 1-based line and column of the value at `path`, or of its nearest existing ancestor (a missing
    /// field is reported at the object that should hold it).
    pub fn position(&self, path: &str) -> Option<(usize, usize)> {
        let mut p = path;
        loop {
            if let Some((start, _)) = self.span(p) {
                return Some(self.line_col(start));
            }
            let cut = p.rfind(['.', '['])?;
            p = p.get(..cut)?;
        }
    }

    /// The innermost path whose value contains the 1-based `line`/`column` (as serde_json reports them).
    pub fn path_at(&self, line: usize, column: usize) -> Option<&str> {
        let line_start = *self.line_starts.get(line.checked_sub(1)?)?;
        let offset = line_start + column.saturating_sub(1);
        // The last value starting at or before the offset, or the nearest value enclosing it.
        let mut at = self.spans.partition_point(|s| s.1 <= offset).checked_sub(1);
        while let Some(i) = at {
            let (path, _, end, parent) = self.spans.get(i)?;
            if offset <= *end {
                return Some(path.as_str());
            }
            at = *parent;
        }
        None
    }

    /// 1-based line and column of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let line = self.line_starts.partition_point(|s| *s <= offset);
        let start = line
            .checked_sub(1)
            .and_then(|i| self.line_starts.get(i))
            .copied()
            .unwrap_or(0);
        (line.max(1), offset - start + 1)
    }
}

/// The end of a value the scan has not closed.
const OPEN: usize = usize::MAX;

struct Scanner<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// Arrays and objects open around the current position.
    depth: usize,
    too_deep: bool,
    /// In document order of their starts; ends are [`OPEN`] until the value is closed.
    spans: Vec<(String, usize, usize, Option<usize>)>,
    duplicates: Vec<String>,
}

impl Scanner<'_> {
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }

    fn skip_ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\n' | b'\r' | b'\t')) {
            self.pos += 1;
        }
    }

    fn value(&mut self, path: &mut String, parent: Option<usize>) -> Option<()> {
        self.skip_ws();
        let start = self.pos;
        let first = self.peek()?;
        let me = self.spans.len();
        if matches!(first, b'{' | b'[') {
            if self.depth >= MAX_DEPTH {
                self.too_deep = true;
                return None;
            }
            self.depth += 1;
        }
        self.spans.push((path.clone(), start, OPEN, parent));
        match first {
            b'{' => {
                self.pos += 1;
                self.skip_ws();
                if self.peek()? == b'}' {
                    self.pos += 1;
                } else {
                    let mut keys = std::collections::BTreeSet::new();
                    loop {
                        self.skip_ws();
                        let key = self.string()?;
                        self.skip_ws();
                        if self.peek()? != b':' {
                            return None;
                        }
                        self.pos += 1;
                        let len = path.len();
                        push_key(path, &key);
                        if !keys.insert(key) {
                            self.duplicates.push(path.clone());
                        }
                        self.value(path, Some(me))?;
                        path.truncate(len);
                        self.skip_ws();
                        match self.peek()? {
                            b',' => self.pos += 1,
                            b'}' => {
                                self.pos += 1;
                                break;
                            }
                            _ => return None,
                        }
                    }
                }
            }
            b'[' => {
                self.pos += 1;
                self.skip_ws();
                if self.peek()? == b']' {
                    self.pos += 1;
                } else {
                    let mut index = 0usize;
                    loop {
                        let len = path.len();
                        path.push_str(&format!("[{index}]"));
                        self.value(path, Some(me))?;
                        path.truncate(len);
                        index += 1;
                        self.skip_ws();
                        match self.peek()? {
                            b',' => self.pos += 1,
                            b']' => {
                                self.pos += 1;
                                break;
                            }
                            _ => return None,
                        }
                    }
                }
            }
            b'"' => {
                self.string()?;
            }
            _ => {
                while matches!(self.peek(), Some(b) if !matches!(b, b',' | b'}' | b']' | b' ' | b'\n' | b'\r' | b'\t'))
                {
                    self.pos += 1;
                }
                if self.pos == start {
                    return None;
                }
            }
        }
        if matches!(first, b'{' | b'[') {
            self.depth -= 1;
        }
        if let Some(span) = self.spans.get_mut(me) {
            span.2 = self.pos;
        }
        Some(())
    }

    /// Reads a string literal and returns its raw content (escapes kept, which is enough for key names).
    fn string(&mut self) -> Option<String> {
        if self.peek()? != b'"' {
            return None;
        }
        self.pos += 1;
        let start = self.pos;
        loop {
            match self.peek()? {
                b'\\' => self.pos += 2,
                b'"' => break,
                _ => self.pos += 1,
            }
        }
        let raw = self.bytes.get(start..self.pos)?;
        self.pos += 1;
        Some(String::from_utf8_lossy(raw).into_owned())
    }
}

/// A serde error placed in its document.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlacedError {
    /// The JSON path of the innermost value at the error's position; for an unknown or duplicate field,
    /// the field itself (`$.entities[2].poze`).
    pub path: String,
    /// 1-based line and column in the document.
    pub position: (usize, usize),
    /// serde's message without its position, with `; did you mean `name`?` for a near miss of a known name.
    pub message: String,
}

/// Reads the value at `path` of `text` (whose map is `map`) as a `T`: `Ok(None)` when there is no value at
/// `path`, the placed error when it is not a `T`.
pub fn deserialize_at<T: DeserializeOwned>(
    text: &str,
    map: &SourceMap,
    path: &str,
) -> Result<Option<T>, PlacedError> {
    let Some((start, end)) = map.span(path) else {
        return Ok(None);
    };
    let Some(slice) = text.get(start..end) else {
        return Ok(None);
    };
    serde_json::from_str::<T>(slice).map(Some).map_err(|e| {
        place(
            map,
            &e,
            start + offset_in(slice, e.line(), e.column()),
            path,
        )
    })
}

/// Places a serde error found at byte `offset` of the document; `fallback` is the path when no value
/// contains the offset.
pub fn place(map: &SourceMap, e: &serde_json::Error, offset: usize, fallback: &str) -> PlacedError {
    let position = map.line_col(offset);
    let mut path = map
        .path_at(position.0, position.1)
        .unwrap_or(fallback)
        .to_string();
    let mut message = strip_position(&e.to_string());
    let named = |prefix: &str| {
        message
            .strip_prefix(prefix)
            .and_then(|rest| rest.split('`').next())
            .map(str::to_string)
    };
    // serde reports an unknown or repeated field at its key, which is no value: name the field.
    if let Some(field) = named("unknown field `").or_else(|| named("duplicate field `")) {
        push_key(&mut path, &field);
    }
    if let Some(suggestion) = did_you_mean(&message) {
        message.push_str(&format!("; did you mean `{suggestion}`?"));
    }
    PlacedError {
        path,
        position,
        message,
    }
}

/// For serde's "unknown field `x`, expected one of `a`, `b`" (or "unknown variant ..."), the known name
/// nearest to `x` when it is a near miss ([`closest`]).
pub fn did_you_mean(message: &str) -> Option<&str> {
    let rest = message
        .strip_prefix("unknown field `")
        .or_else(|| message.strip_prefix("unknown variant `"))?;
    let (name, expected) = rest.split_once('`')?;
    let known = expected.split('`').skip(1).step_by(2);
    closest(name, known)
}

/// The candidate nearest to `name` (edit distance) when it is a near miss: at most a third of the longer
/// name's characters differ (at least one). `None` for an exact match or nothing near.
pub fn closest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (strsim::levenshtein(name, c), c))
        .filter(|(d, c)| *d <= (name.chars().count().max(c.chars().count()) / 3).max(1))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Byte offset of a 1-based line/column inside `text`.
pub fn offset_in(text: &str, line: usize, column: usize) -> usize {
    let mut offset = 0;
    for (i, l) in text.split_inclusive('\n').enumerate() {
        if i + 1 == line {
            return (offset + column.saturating_sub(1)).min(text.len());
        }
        offset += l.len();
    }
    text.len()
}

/// serde_json appends " at line L column C"; the error carries the position separately.
pub fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message.get(..i).unwrap_or(message).to_string(),
        None => message.to_string(),
    }
}

/// Appends `.key` (or `["key"]` for keys that are not plain identifiers) to a JSON path.
pub fn push_key(path: &mut String, key: &str) {
    let plain = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if plain {
        path.push('.');
        path.push_str(key);
    } else {
        path.push_str(&format!("[{key:?}]"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "{\n  \"a\": [1, {\"b\": \"x\"}],\n  \"c d\": null\n}";

    #[test]
    fn spans_and_positions_follow_paths() {
        let map = SourceMap::new(TEXT);
        assert_eq!(map.position("$.a[1].b"), Some((2, 18)));
        assert_eq!(map.position("$.a[0]"), Some((2, 9)));
        assert_eq!(map.position("$[\"c d\"]"), Some((3, 10)));
        // A missing field is reported at its parent object.
        assert_eq!(map.position("$.a[1].missing"), Some((2, 12)));
        assert_eq!(map.position("$"), Some((1, 1)));
    }

    #[test]
    fn offsets_inside_slices() {
        assert_eq!(offset_in("ab\ncd", 2, 2), 4);
        assert_eq!(offset_in("ab", 1, 1), 0);
        assert_eq!(strip_position("bad at line 3 column 4"), "bad");
    }

    #[test]
    fn duplicate_keys_are_listed_at_their_second_place() {
        let map = SourceMap::new(r#"{"a": {"b": 1, "c": 2, "b": 3}, "a": [], "d": {"b": 4}}"#);
        assert_eq!(map.duplicates(), ["$.a.b", "$.a"]);
        assert!(SourceMap::new(TEXT).duplicates().is_empty());
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Pose {
        xyz: [f64; 3],
        #[serde(default)]
        rpy: Option<[f64; 3]>,
    }

    #[test]
    fn records_are_read_in_place_and_near_misses_named() {
        let text = "{\"p\": [{\"xyz\": [0, 0, 0]},\n {\"xyz\": [0, 0, 0], \"rpz\": [1, 2, 3]}]}";
        let map = SourceMap::new(text);
        assert!(deserialize_at::<Pose>(text, &map, "$.p[0]")
            .unwrap()
            .is_some());
        assert!(deserialize_at::<Pose>(text, &map, "$.q").unwrap().is_none());
        let e = deserialize_at::<Pose>(text, &map, "$.p[1]").unwrap_err();
        assert_eq!(e.path, "$.p[1].rpz");
        assert_eq!(e.position.0, 2);
        assert!(
            e.message
                .starts_with("unknown field `rpz`, expected `xyz` or `rpy`"),
            "{}",
            e.message
        );
        assert!(
            e.message.ends_with("; did you mean `rpy`?"),
            "{}",
            e.message
        );
        let e = deserialize_at::<Pose>(text, &map, "$.p").unwrap_err();
        assert_eq!(e.path, "$.p");
    }

    #[test]
    fn only_near_misses_are_suggested() {
        let known = ["variation", "entities", "camera"];
        assert_eq!(closest("varation", known), Some("variation"));
        assert_eq!(closest("camra", known), Some("camera"));
        assert_eq!(closest("colour", known), None);
        assert_eq!(closest("camera", known), None);
        assert_eq!(
            did_you_mean("unknown variant `disk`, expected one of `box`, `disc`, `sphere`"),
            Some("disc")
        );
        assert_eq!(did_you_mean("missing field `xyz`"), None);
    }

    #[test]
    fn nesting_deeper_than_serde_allows_stops_the_scan() {
        let deep = format!("{{\"a\": {}1{}}}", "[".repeat(100_000), "]".repeat(100_000));
        let map = SourceMap::new(&deep);
        assert!(map.too_deep());
        assert_eq!(map.span("$"), None);
        assert!(serde_json::from_str::<serde_json::Value>(&deep).is_err());
        let ok = format!("{}1{}", "[".repeat(MAX_DEPTH), "]".repeat(MAX_DEPTH));
        let map = SourceMap::new(&ok);
        assert!(!map.too_deep());
        assert!(map.span("$").is_some());
        assert!(serde_json::from_str::<serde_json::Value>(&ok).is_ok());
    }

    #[test]
    fn partial_maps_keep_only_closed_values() {
        // The scan fails inside `b`: `a` and `b[0]` are closed, `b` and `$` are not.
        let map = SourceMap::new("{\"a\": 1, \"b\": [2, }");
        assert_eq!(map.span("$.a"), Some((6, 7)));
        assert_eq!(map.span("$.b[0]"), Some((15, 16)));
        assert_eq!(map.span("$.b"), None);
        assert_eq!(map.path_at(1, 18), None);
        assert_eq!(map.path_at(1, 7), Some("$.a"));
    }

    #[test]
    fn path_at_finds_innermost_value() {
        let map = SourceMap::new(TEXT);
        assert_eq!(map.path_at(2, 19), Some("$.a[1].b"));
        assert_eq!(map.path_at(2, 9), Some("$.a[0]"));
        assert_eq!(map.path_at(1, 1), Some("$"));
        // Between two members: the object holding them.
        assert_eq!(map.path_at(2, 23), Some("$.a"));
        assert_eq!(map.path_at(3, 3), Some("$"));
    }
}
