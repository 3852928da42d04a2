//! A source map for JSON text: the byte span of every value by its JSON path (`$.subtasks[2].roles.target`),
//! so that errors found on the typed value can name a line and column, and serde errors (which carry a line and
//! column) can name the JSON path.

/// Spans of the values of one JSON document, in document order.
#[derive(Debug, Clone, Default)]
pub struct SourceMap {
    /// (JSON path, byte start, byte end exclusive) of every value.
    spans: Vec<(String, usize, usize)>,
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
            spans: Vec::new(),
        };
        let mut path = String::from("$");
        // A failed scan leaves the spans found so far, which is all a partial map needs.
        let _ = scanner.value(&mut path);
        SourceMap {
            spans: scanner.spans,
            line_starts,
        }
    }

    /// The byte span of the value at `path`.
    pub fn span(&self, path: &str) -> Option<(usize, usize)> {
        self.spans
            .iter()
            .find(|(p, _, _)| p == path)
            .map(|(_, s, e)| (*s, *e))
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
        self.spans
            .iter()
            .filter(|(_, s, e)| *s <= offset && offset <= *e)
            .max_by_key(|(_, s, _)| *s)
            .map(|(p, _, _)| p.as_str())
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

struct Scanner<'a> {
    bytes: &'a [u8],
    pos: usize,
    spans: Vec<(String, usize, usize)>,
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

    fn value(&mut self, path: &mut String) -> Option<()> {
        self.skip_ws();
        let start = self.pos;
        match self.peek()? {
            b'{' => {
                self.pos += 1;
                self.skip_ws();
                if self.peek()? == b'}' {
                    self.pos += 1;
                } else {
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
                        self.value(path)?;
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
                        self.value(path)?;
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
        self.spans.push((path.clone(), start, self.pos));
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
    fn path_at_finds_innermost_value() {
        let map = SourceMap::new(TEXT);
        assert_eq!(map.path_at(2, 19), Some("$.a[1].b"));
        assert_eq!(map.path_at(2, 9), Some("$.a[0]"));
        assert_eq!(map.path_at(1, 1), Some("$"));
    }
}
