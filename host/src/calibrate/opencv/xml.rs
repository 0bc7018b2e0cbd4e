//! The XML form of `cv::FileStorage`: an `<opencv_storage>` root whose children are scalars,
//! whitespace-separated numbers, `_` sequence items, nested elements or
//! `type_id="opencv-matrix"` elements.

use std::path::Path;

use super::{matrix_from_fields, numbers, scalar, Node, Storage, ValueError};
use crate::calibrate::CalibrateError;

/// Parses the XML form; `file` names it in errors.
pub(super) fn parse_xml(text: &str, file: &Path) -> Result<Storage, CalibrateError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| CalibrateError::Format {
        file: file.to_path_buf(),
        message: format!("not well-formed XML: {e}"),
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "opencv_storage" {
        return Err(CalibrateError::Format {
            file: file.to_path_buf(),
            message: format!(
                "root element is <{}>, expected <opencv_storage>",
                root.tag_name().name()
            ),
        });
    }
    let line_of = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row as usize;
    let mut entries = Vec::new();
    for c in root.children().filter(|c| c.is_element()) {
        let line = line_of(c);
        let node = node_of(c).map_err(|e| CalibrateError::Parse {
            file: file.to_path_buf(),
            line,
            message: format!("<{}>: {e}", c.tag_name().name()),
        })?;
        entries.push((c.tag_name().name().to_string(), node, line));
    }
    Ok(Storage {
        file: file.to_path_buf(),
        entries,
    })
}

/// The value of an element: a matrix, a sequence of `_` items, a map of its children, numbers
/// or a scalar.
fn node_of(n: roxmltree::Node) -> Result<Node, ValueError> {
    let children: Vec<_> = n.children().filter(|c| c.is_element()).collect();
    if n.attribute("type_id") == Some("opencv-matrix") {
        let fields: Vec<(String, Node)> = children
            .iter()
            .map(|c| {
                let t = c.text().unwrap_or("").trim();
                let v = if c.tag_name().name() == "data" || c.tag_name().name() == "dt" {
                    Node::Text(t.to_string())
                } else {
                    scalar(t)
                };
                (c.tag_name().name().to_string(), v)
            })
            .collect();
        return matrix_from_fields(&fields).map(Node::Matrix);
    }
    if !children.is_empty() {
        // `_` elements are sequence items.
        if children.iter().all(|c| c.tag_name().name() == "_") {
            return children
                .iter()
                .map(|c| node_of(*c))
                .collect::<Result<_, _>>()
                .map(Node::Seq);
        }
        return children
            .iter()
            .map(|c| Ok((c.tag_name().name().to_string(), node_of(*c)?)))
            .collect::<Result<_, ValueError>>()
            .map(Node::Map);
    }
    let t = n.text().unwrap_or("").trim();
    let words: Vec<&str> = t.split_whitespace().collect();
    if words.len() > 1 {
        if let Ok(v) = numbers(t) {
            return Ok(Node::Seq(v.into_iter().map(Node::Number).collect()));
        }
        return Ok(Node::Seq(words.into_iter().map(scalar).collect()));
    }
    Ok(scalar(t))
}
