//! Correspondence files.
//!
//! * Willson's point file: one point a line, `xw yw zw Xf Yf` (world mm, image pixels),
//!   separated by white space. Blank lines and lines starting with `#` are skipped.
//! * Split files: a world file with `xw yw` (then `zw = 0`) or `xw yw zw` a line, and an image
//!   file with `Xf Yf` a line, matched line by line (the layout of many published sets).
//!
//! Every number must parse and be finite; errors name the file and the 1-based line.

use std::path::Path;

use super::{CalibrateError, Correspondence};

/// Reads a Willson point file (`xw yw zw Xf Yf` per line).
pub fn read_willson(path: &Path) -> Result<Vec<Correspondence>, CalibrateError> {
    parse_willson(&read(path)?, path)
}

/// Parses the text of a Willson point file; `file` names it in errors.
pub fn parse_willson(text: &str, file: &Path) -> Result<Vec<Correspondence>, CalibrateError> {
    rows(text, file, &[5])?
        .into_iter()
        .map(|(_, v)| {
            Ok(Correspondence {
                world: [v[0], v[1], v[2]],
                image: [v[3], v[4]],
            })
        })
        .collect()
}

/// Reads a world file (`xw yw` or `xw yw zw` per line) and an image file (`Xf Yf` per line)
/// and pairs them line by line (data lines, after skipping blank and comment lines).
pub fn read_split(world: &Path, image: &Path) -> Result<Vec<Correspondence>, CalibrateError> {
    let w = rows(&read(world)?, world, &[2, 3])?;
    let i = rows(&read(image)?, image, &[2])?;
    if w.len() != i.len() {
        return Err(CalibrateError::Format {
            file: image.to_path_buf(),
            message: format!(
                "{} image points, but {} has {} world points",
                i.len(),
                world.display(),
                w.len()
            ),
        });
    }
    Ok(w.into_iter()
        .zip(i)
        .map(|((_, w), (_, i))| Correspondence {
            world: [w[0], w[1], w.get(2).copied().unwrap_or(0.0)],
            image: [i[0], i[1]],
        })
        .collect())
}

/// Writes correspondences as a Willson point file.
pub fn write_willson(path: &Path, points: &[Correspondence]) -> Result<(), CalibrateError> {
    let mut s = String::new();
    for p in points {
        s += &format!(
            "{:.10e} {:.10e} {:.10e} {:.10e} {:.10e}\n",
            p.world[0], p.world[1], p.world[2], p.image[0], p.image[1]
        );
    }
    std::fs::write(path, s).map_err(|source| CalibrateError::Write {
        file: path.to_path_buf(),
        source,
    })
}

fn read(path: &Path) -> Result<String, CalibrateError> {
    std::fs::read_to_string(path).map_err(|source| CalibrateError::Read {
        file: path.to_path_buf(),
        source,
    })
}

/// The data lines of `text` as numbers: `(line number, values)`, each with one of the
/// `counts` allowed numbers of fields.
fn rows(
    text: &str,
    file: &Path,
    counts: &[usize],
) -> Result<Vec<(usize, Vec<f64>)>, CalibrateError> {
    let mut out = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let t = raw.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let err = |message: String| CalibrateError::Parse {
            file: file.to_path_buf(),
            line,
            message,
        };
        let fields: Vec<&str> = t.split_whitespace().collect();
        if !counts.contains(&fields.len()) {
            let want = counts
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" or ");
            return Err(err(format!(
                "expected {want} numbers, found {} fields in \"{t}\"",
                fields.len()
            )));
        }
        let mut values = Vec::with_capacity(fields.len());
        for (k, f) in fields.iter().enumerate() {
            let v: f64 = f
                .parse()
                .map_err(|_| err(format!("field {}: \"{f}\" is not a number", k + 1)))?;
            if !v.is_finite() {
                return Err(err(format!(
                    "field {}: \"{f}\" is not a finite number",
                    k + 1
                )));
            }
            values.push(v);
        }
        out.push((line, values));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_names_bad_lines() {
        let f = Path::new("pts.dat");
        let ok = parse_willson("# comment\n1 2 0 3 4\n\n 5 6 7 8 9 \n", f).unwrap();
        assert_eq!(ok.len(), 2);
        assert_eq!(ok[1].world, [5.0, 6.0, 7.0]);
        assert_eq!(ok[1].image, [8.0, 9.0]);
        let e = parse_willson("1 2 0 3 4\n1 2 0 nan 4\n", f)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "pts.dat:2: field 4: \"nan\" is not a finite number");
        let e = parse_willson("1 2 0 3 4\n\n1 2 x 3 4\n", f)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "pts.dat:3: field 3: \"x\" is not a number");
        let e = parse_willson("1 2 0 3\n", f).unwrap_err().to_string();
        assert!(
            e.starts_with("pts.dat:1: expected 5 numbers, found 4 fields"),
            "{e}"
        );
    }

    #[test]
    fn split_files_pair_up() {
        let d = tempfile::tempdir().unwrap();
        let w = d.path().join("w.txt");
        let i = d.path().join("i.txt");
        std::fs::write(&w, "0 0\n1 0 5\n").unwrap();
        std::fs::write(&i, "10 20\n30 40\n").unwrap();
        let p = read_split(&w, &i).unwrap();
        assert_eq!(p[0].world, [0.0, 0.0, 0.0]);
        assert_eq!(p[1].world, [1.0, 0.0, 5.0]);
        assert_eq!(p[1].image, [30.0, 40.0]);
        std::fs::write(&i, "10 20\n# note\n30 NaN\n").unwrap();
        let e = read_split(&w, &i).unwrap_err().to_string();
        assert_eq!(
            e,
            format!("{}:3: field 2: \"NaN\" is not a finite number", i.display())
        );
        std::fs::write(&w, "0 0\n1 zero 5\n").unwrap();
        let e = read_split(&w, &i).unwrap_err().to_string();
        assert_eq!(
            e,
            format!("{}:2: field 2: \"zero\" is not a number", w.display())
        );
        std::fs::write(&w, "0 0\n1 0 5\n").unwrap();
        std::fs::write(&i, "10 20\n").unwrap();
        let e = read_split(&w, &i).unwrap_err().to_string();
        assert!(
            e.contains("1 image points, but") && e.contains("has 2 world points"),
            "{e}"
        );
    }
}
