//! The Tsai XML calibration file (the schema of the PETS 2009 and EPFL calibrations): reading,
//! validating and writing it.

use std::fmt::Write as _;
use std::path::Path;

use freespace_core::camera::{CameraParams, Sensor, TsaiParams};

use super::{file_stem, read_text, validate, write_text, CalibError};

/// The content of a Tsai XML calibration: the camera's name, its parameters and the image
/// size from `<Geometry>`.
#[derive(Debug, Clone, PartialEq)]
pub struct TsaiXml {
    /// The `name` attribute of `<Camera>` (the file stem when the attribute is absent).
    pub name: String,
    /// The Tsai parameters.
    pub params: TsaiParams,
    /// Image width in pixels (`<Geometry width>`).
    pub width: u32,
    /// Image height in pixels (`<Geometry height>`).
    pub height: u32,
}

/// Reads and validates a Tsai XML calibration file.
pub fn read_tsai_xml(path: &Path) -> Result<TsaiXml, CalibError> {
    parse_tsai_xml(&read_text(path)?, path)
}

/// Parses and validates the text of a Tsai XML calibration; `file` names it in errors and
/// gives the default camera name (its stem) when `<Camera>` has no `name` attribute.
///
/// Unknown elements and attributes are ignored; each of `<Geometry>`, `<Intrinsic>` and
/// `<Extrinsic>` must appear exactly once, with all of its attributes.
pub fn parse_tsai_xml(text: &str, file: &Path) -> Result<TsaiXml, CalibError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| CalibError::Xml {
        file: file.to_path_buf(),
        message: e.to_string(),
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "Camera" {
        return Err(CalibError::WrongRoot {
            file: file.to_path_buf(),
            found: root.tag_name().name().to_string(),
        });
    }
    let x = XmlReader { file };
    let geometry = x.child(root, "Geometry")?;
    let intrinsic = x.child(root, "Intrinsic")?;
    let extrinsic = x.child(root, "Extrinsic")?;

    let width = x.size(geometry, "Geometry", "width")?;
    let height = x.size(geometry, "Geometry", "height")?;
    let g = |a| x.number(geometry, "Geometry", a);
    let sensor = Sensor {
        ncx: g("ncx")?,
        nfx: g("nfx")?,
        dx: g("dx")?,
        dy: g("dy")?,
        dpx: g("dpx")?,
        dpy: g("dpy")?,
    };
    let i = |a| x.number(intrinsic, "Intrinsic", a);
    let e = |a| x.number(extrinsic, "Extrinsic", a);
    let params = TsaiParams {
        sensor,
        f: i("focal")?,
        kappa1: i("kappa1")?,
        cx: i("cx")?,
        cy: i("cy")?,
        sx: i("sx")?,
        tx: e("tx")?,
        ty: e("ty")?,
        tz: e("tz")?,
        rx: e("rx")?,
        ry: e("ry")?,
        rz: e("rz")?,
    };
    validate(CameraParams::Tsai(params), file)?;
    let name = root
        .attribute("name")
        .map(str::to_string)
        .unwrap_or_else(|| file_stem(file));
    Ok(TsaiXml {
        name,
        params,
        width,
        height,
    })
}

/// The Tsai XML text for a calibration (the schema [`parse_tsai_xml`] reads). Numbers are
/// written in the shortest form that reads back to the same `f64`, so a round trip is exact.
pub fn tsai_xml_string(xml: &TsaiXml) -> String {
    let p = &xml.params;
    let s = &p.sensor;
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(out, "<Camera name=\"{}\">", escape_attr(&xml.name));
    let _ = writeln!(
        out,
        "\t<Geometry width=\"{}\" height=\"{}\" ncx=\"{:e}\" nfx=\"{:e}\" dx=\"{:e}\" dy=\"{:e}\" dpx=\"{:e}\" dpy=\"{:e}\"/>",
        xml.width, xml.height, s.ncx, s.nfx, s.dx, s.dy, s.dpx, s.dpy
    );
    let _ = writeln!(
        out,
        "\t<Intrinsic focal=\"{:e}\" kappa1=\"{:e}\" cx=\"{:e}\" cy=\"{:e}\" sx=\"{:e}\"/>",
        p.f, p.kappa1, p.cx, p.cy, p.sx
    );
    let _ = writeln!(
        out,
        "\t<Extrinsic tx=\"{:e}\" ty=\"{:e}\" tz=\"{:e}\" rx=\"{:e}\" ry=\"{:e}\" rz=\"{:e}\"/>",
        p.tx, p.ty, p.tz, p.rx, p.ry, p.rz
    );
    out.push_str("</Camera>\n");
    out
}

/// Writes a Tsai XML calibration file (see [`tsai_xml_string`]).
pub fn write_tsai_xml(path: &Path, xml: &TsaiXml) -> Result<(), CalibError> {
    write_text(path, &tsai_xml_string(xml))
}

fn escape_attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c => out.push(c),
        }
    }
    out
}

/// Attribute access with errors that name the file, element and attribute.
struct XmlReader<'f> {
    file: &'f Path,
}

impl XmlReader<'_> {
    fn child<'a, 'i>(
        &self,
        parent: roxmltree::Node<'a, 'i>,
        element: &'static str,
    ) -> Result<roxmltree::Node<'a, 'i>, CalibError> {
        let mut found = parent
            .children()
            .filter(|n| n.is_element() && n.tag_name().name() == element);
        let first = found.next().ok_or_else(|| CalibError::MissingElement {
            file: self.file.to_path_buf(),
            element,
        })?;
        let more = found.count();
        if more > 0 {
            return Err(CalibError::DuplicateElement {
                file: self.file.to_path_buf(),
                element,
                count: more + 1,
            });
        }
        Ok(first)
    }

    fn text<'a>(
        &self,
        node: roxmltree::Node<'a, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<&'a str, CalibError> {
        node.attribute(attribute)
            .ok_or_else(|| CalibError::MissingAttribute {
                file: self.file.to_path_buf(),
                element,
                attribute,
            })
    }

    fn bad(
        &self,
        element: &'static str,
        attribute: &'static str,
        expected: &'static str,
        found: &str,
    ) -> CalibError {
        CalibError::BadValue {
            file: self.file.to_path_buf(),
            element,
            attribute,
            expected,
            found: found.to_string(),
        }
    }

    fn number(
        &self,
        node: roxmltree::Node<'_, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<f64, CalibError> {
        let text = self.text(node, element, attribute)?;
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| self.bad(element, attribute, "a number", text))?;
        if !v.is_finite() {
            return Err(self.bad(element, attribute, "a finite number", text));
        }
        Ok(v)
    }

    /// An image dimension: a positive integer, also accepted in float notation ("7.68e+02")
    /// when its value is integral.
    fn size(
        &self,
        node: roxmltree::Node<'_, '_>,
        element: &'static str,
        attribute: &'static str,
    ) -> Result<u32, CalibError> {
        const EXPECTED: &str = "a positive integer";
        let text = self.text(node, element, attribute)?;
        let t = text.trim();
        if let Ok(v) = t.parse::<u32>() {
            return if v > 0 {
                Ok(v)
            } else {
                Err(self.bad(element, attribute, EXPECTED, text))
            };
        }
        match t.parse::<f64>() {
            Ok(v) if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 => Ok(v as u32),
            _ => Err(self.bad(element, attribute, EXPECTED, text)),
        }
    }
}
