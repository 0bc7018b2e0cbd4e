//! The YAML form of `cv::FileStorage`: indentation-structured `key: value` lines, flow and
//! block sequences, nested maps and `!!opencv-matrix` blocks, with errors naming the line.

use std::path::Path;

use super::{matrix_from_fields, scalar, Node, Storage};
use crate::calibrate::CalibrateError;

/// One YAML line: indentation, content without comment, 1-based number.
struct Line<'a> {
    indent: usize,
    text: &'a str,
    number: usize,
}

fn strip_comment(s: &str) -> &str {
    let mut quote = None;
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') if i == 0 || s[..i].ends_with([' ', '\t']) => return &s[..i],
            _ => {}
        }
    }
    s
}

struct Yaml<'a> {
    lines: Vec<Line<'a>>,
    pos: usize,
    file: &'a Path,
}

impl<'a> Yaml<'a> {
    fn err(&self, line: usize, message: impl Into<String>) -> CalibrateError {
        CalibrateError::Parse {
            file: self.file.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// A map whose keys sit at exactly `indent`.
    fn map(&mut self, indent: usize) -> Result<Vec<(String, Node, usize)>, CalibrateError> {
        let mut out = Vec::new();
        while let Some(l) = self.lines.get(self.pos) {
            if l.indent < indent {
                break;
            }
            let (number, text, li) = (l.number, l.text, l.indent);
            if li > indent {
                return Err(self.err(number, "unexpected indentation"));
            }
            let Some((key, rest)) = split_key(text) else {
                return Err(self.err(number, format!("expected \"key: value\", found \"{text}\"")));
            };
            self.pos += 1;
            let value = self.value(rest, indent, number)?;
            out.push((key.to_string(), value, number));
        }
        Ok(out)
    }

    /// The value after `key:` on line `number` whose key sits at `indent`.
    fn value(&mut self, rest: &str, indent: usize, number: usize) -> Result<Node, CalibrateError> {
        let rest = rest.trim();
        let (tag, rest) = match rest.strip_prefix("!!") {
            Some(r) => {
                let (t, r) = r.split_once(char::is_whitespace).unwrap_or((r, ""));
                (Some(t), r.trim())
            }
            None => (None, rest),
        };
        let node = if rest.starts_with('[') {
            self.flow(rest, number, indent)?
        } else if rest.is_empty() {
            self.nested(indent, number)?
        } else {
            scalar(rest)
        };
        match tag {
            Some("opencv-matrix") => self.to_matrix(node, number),
            _ => Ok(node),
        }
    }

    /// A block under a key: a sequence (`- ` lines) or a map, more indented (a sequence may
    /// also sit at the key's own indentation).
    fn nested(&mut self, indent: usize, number: usize) -> Result<Node, CalibrateError> {
        let Some(next) = self.lines.get(self.pos) else {
            return Ok(Node::Text(String::new()));
        };
        let is_item = next.text == "-" || next.text.starts_with("- ");
        if is_item && next.indent >= indent {
            let at = next.indent;
            let mut items = Vec::new();
            while let Some(l) = self.lines.get(self.pos) {
                if l.indent != at || !(l.text == "-" || l.text.starts_with("- ")) {
                    break;
                }
                let (n, item) = (l.number, l.text[1..].trim());
                self.pos += 1;
                items.push(if item.starts_with('[') {
                    self.flow(item, n, at)?
                } else {
                    scalar(item)
                });
            }
            return Ok(Node::Seq(items));
        }
        if next.indent > indent {
            let at = next.indent;
            let m = self.map(at)?;
            return Ok(Node::Map(m.into_iter().map(|(k, v, _)| (k, v)).collect()));
        }
        let _ = number;
        Ok(Node::Text(String::new()))
    }

    /// A flow sequence starting on line `number` (its key at `indent`), possibly continued on
    /// following, more indented lines.
    fn flow(&mut self, first: &str, number: usize, indent: usize) -> Result<Node, CalibrateError> {
        let mut text = first.to_string();
        while !text.trim_end().ends_with(']') {
            let Some(l) = self.lines.get(self.pos).filter(|l| l.indent > indent) else {
                return Err(self.err(number, "unterminated sequence: no closing ']'"));
            };
            text.push(' ');
            text.push_str(l.text);
            self.pos += 1;
        }
        let inner = text.trim().trim_start_matches('[').trim_end_matches(']');
        Ok(Node::Seq(
            inner
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(scalar)
                .collect(),
        ))
    }

    fn to_matrix(&self, node: Node, number: usize) -> Result<Node, CalibrateError> {
        let Node::Map(m) = node else {
            return Err(self.err(number, "opencv-matrix without rows, cols, dt and data"));
        };
        matrix_from_fields(&m)
            .map(Node::Matrix)
            .map_err(|e| self.err(number, e.to_string()))
    }
}

fn split_key(text: &str) -> Option<(&str, &str)> {
    let (k, r) = text.split_once(':')?;
    // "key:value" is not YAML; "key: value" or "key:" is.
    if !(r.is_empty() || r.starts_with([' ', '\t'])) {
        return None;
    }
    let k = k.trim().trim_matches('"');
    (!k.is_empty() && !k.contains(' ')).then_some((k, r))
}

/// Parses the YAML form; `file` names it in errors.
pub(super) fn parse_yaml(text: &str, file: &Path) -> Result<Storage, CalibrateError> {
    let mut lines = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let t = strip_comment(raw).trim_end();
        let body = t.trim_start();
        if body.is_empty() || body.starts_with('%') || body == "---" || body == "..." {
            continue;
        }
        if raw.contains('\t') && raw.trim_start().len() < raw.len() && raw.starts_with('\t') {
            return Err(CalibrateError::Parse {
                file: file.to_path_buf(),
                line: i + 1,
                message: "tab used for indentation".into(),
            });
        }
        lines.push(Line {
            indent: t.len() - body.len(),
            text: body,
            number: i + 1,
        });
    }
    let indent = lines.first().map_or(0, |l| l.indent);
    let mut y = Yaml {
        lines,
        pos: 0,
        file,
    };
    let entries = y.map(indent)?;
    if let Some(l) = y.lines.get(y.pos) {
        return Err(y.err(l.number, "unexpected line (indentation)"));
    }
    Ok(Storage {
        file: file.to_path_buf(),
        entries,
    })
}
