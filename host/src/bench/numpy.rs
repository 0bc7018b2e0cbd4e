//! The numpy + OpenCV way of computing the same map, timed by `python3` on the same LUT and
//! frames: per camera `free[L_I[cv2.absdiff(live, bg) <= tau]] = 1` (equations 4 and 5 as
//! array operations), on one core (`cv2.setNumThreads(1)`).
//!
//! The LUT's `L_I`, the backgrounds and the live frames are written as `.npy` files (format
//! version 1.0: a magic string, a header dictionary, the raw little-endian array) with the
//! script beside them, into a temporary folder. The script's free cells are checked against
//! the fast kernel's on the same LUT, so that the figure is of the same computation.
//!
//! May use [`freespace_core`] and [`freespace_luts`]; prints nothing.

use anyhow::{bail, Context, Result};
use freespace_luts::Lut;
use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// What the script measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct NumpyFigure {
    /// Seconds per map, the median of batches.
    pub seconds_per_map: f64,
    /// Maps computed while timing.
    pub maps: u64,
    /// The numpy and OpenCV versions, as the script printed them.
    pub versions: String,
    /// Per frame set, the cells the script found free (indices below the sentinel).
    #[serde(skip)]
    pub free: Vec<Vec<u32>>,
}

/// The timing script: loads the arrays, checks the first map of each frame set into
/// `free<s>.npy`, then times maps over the sets round-robin in batches and prints one line
/// `seconds_per_map maps numpy_version opencv_version`.
const SCRIPT: &str = r#"import json, sys, time
import numpy as np
import cv2

cv2.setNumThreads(1)
d = sys.argv[1]
meta = json.load(open(d + "/meta.json"))
n, sets, cells, budget = meta["cameras"], meta["sets"], meta["cells"], meta["budget_s"]
tau = meta["tau"]
lut = [np.load("%s/lut%d.npy" % (d, c)) for c in range(n)]
bg = [np.load("%s/bg%d.npy" % (d, c)) for c in range(n)]
live = [[np.load("%s/live%d_%d.npy" % (d, s, c)) for c in range(n)] for s in range(sets)]
free = np.zeros(cells + 1, np.uint8)

def one(s):
    free[:] = 0
    for c in range(n):
        free[lut[c][cv2.absdiff(live[s][c], bg[c]) <= tau[c]]] = 1

for s in range(sets):
    one(s)
    np.save("%s/free%d.npy" % (d, s), np.flatnonzero(free[:cells]).astype(np.uint32))

batches, maps, i = [], 0, 0
end = time.perf_counter() + budget
while time.perf_counter() < end or len(batches) < 3:
    t = time.perf_counter()
    for _ in range(4):
        one(i % sets)
        i += 1
    batches.append((time.perf_counter() - t) / 4)
    maps += 4
batches.sort()
print(batches[len(batches) // 2], maps, np.__version__, cv2.__version__)
"#;

/// Writes `data` (row-major, `shape`) as a `.npy` file of dtype `descr` (`"|u1"`, `"<u4"`).
fn write_npy(path: &Path, descr: &str, shape: &[usize], data: &[u8]) -> Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + header length (2) + header, padded with spaces to a multiple
    // of 64 and ended by a newline.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&u16::try_from(header.len())?.to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(data)?;
    f.flush()?;
    Ok(())
}

/// Reads back a 1-D `<u4` `.npy` file written by numpy.
fn read_u32_npy(path: &Path) -> Result<Vec<u32>> {
    let bytes = std::fs::read(path)?;
    let (Some(magic), Some(len)) = (bytes.get(..8), bytes.get(8..10)) else {
        bail!("{} is not a .npy file", path.display());
    };
    if !magic.starts_with(b"\x93NUMPY") {
        bail!("{} is not a .npy file", path.display());
    }
    let start = 10 + u16::from_le_bytes([len[0], len[1]]) as usize;
    let header = std::str::from_utf8(bytes.get(10..start).unwrap_or(&[]))?;
    if !header.contains("'<u4'") {
        bail!(
            "{}: expected little-endian u32, header {header}",
            path.display()
        );
    }
    Ok(bytes
        .get(start..)
        .unwrap_or(&[])
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// The interpreters tried, in order: the one on the path, then the distribution's (where
/// `apt-get install python3-numpy python3-opencv` puts the modules).
const PYTHONS: [&str; 2] = ["python3", "/usr/bin/python3"];

/// The first of [`PYTHONS`] that imports numpy and OpenCV, or an error saying what each
/// lacked.
fn find_python() -> Result<&'static str> {
    let mut why = Vec::new();
    for p in PYTHONS {
        match Command::new(p).args(["-c", "import numpy, cv2"]).output() {
            Ok(o) if o.status.success() => return Ok(p),
            Ok(o) => {
                let err = String::from_utf8_lossy(&o.stderr);
                why.push(format!(
                    "{p}: {}",
                    err.lines().last().unwrap_or("failed").trim()
                ));
            }
            Err(e) => why.push(format!("{p}: {e}")),
        }
    }
    bail!(
        "no python3 with numpy and OpenCV ({}); `apt-get install python3-numpy python3-opencv` provides them",
        why.join("; ")
    )
}

/// Runs the numpy + OpenCV map on `lut` (its `L_I`, the centres' cells) over the frame sets
/// `sets` and backgrounds `bg` for about `budget`, with the first of [`PYTHONS`] that has
/// numpy and OpenCV. `Err` says why it could not run (no such interpreter, a failing script), which the benchmark prints as its reason
/// for skipping the figure.
pub fn measure(
    lut: &Lut<'_>,
    sets: &[Vec<&[u8]>],
    bg: &[&[u8]],
    budget: Duration,
) -> Result<NumpyFigure> {
    let dir = tempfile::tempdir()?;
    let d = dir.path();
    let n = lut.camera_count();
    let mut tau = Vec::with_capacity(n);
    for (c, cam) in lut.cameras().enumerate() {
        let shape = [cam.height as usize, cam.width as usize];
        let cells: Vec<u8> = lut
            .image_cells(c)
            .context("a camera without cells")?
            .flat_map(u32::to_le_bytes)
            .collect();
        write_npy(&d.join(format!("lut{c}.npy")), "<u4", &shape, &cells)?;
        let b = bg.get(c).context("a background per camera")?;
        write_npy(&d.join(format!("bg{c}.npy")), "|u1", &shape, b)?;
        for (s, set) in sets.iter().enumerate() {
            let l = set.get(c).context("a live frame per camera")?;
            write_npy(&d.join(format!("live{s}_{c}.npy")), "|u1", &shape, l)?;
        }
        tau.push(cam.threshold);
    }
    let meta = serde_json::json!({
        "cameras": n,
        "sets": sets.len(),
        "cells": lut.cell_count(),
        "budget_s": budget.as_secs_f64(),
        "tau": tau,
    });
    std::fs::write(d.join("meta.json"), meta.to_string())?;
    std::fs::write(d.join("bench.py"), SCRIPT)?;
    let python = find_python()?;
    let out = Command::new(python)
        .arg(d.join("bench.py"))
        .arg(d)
        .output()
        .context("python3 could not be started")?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .last()
            .unwrap_or("no message")
            .trim()
            .to_string();
        bail!("python3 failed: {last}");
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let words: Vec<&str> = text.split_whitespace().collect();
    let (Some(secs), Some(maps)) = (
        words.first().and_then(|w| w.parse::<f64>().ok()),
        words.get(1).and_then(|w| w.parse::<u64>().ok()),
    ) else {
        bail!("the script printed {text:?}, not its timing");
    };
    let free = (0..sets.len())
        .map(|s| read_u32_npy(&d.join(format!("free{s}.npy"))))
        .collect::<Result<_>>()?;
    Ok(NumpyFigure {
        seconds_per_map: secs,
        maps,
        versions: format!(
            "numpy {}, OpenCV {}",
            words.get(2).unwrap_or(&"?"),
            words.get(3).unwrap_or(&"?")
        ),
        free,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_padded_to_64_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write_npy(&p, "<u4", &[2, 3], &[0u8; 24]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert_eq!(bytes.len(), 10 + header_len + 24);
        assert_eq!(bytes[10 + header_len - 1], b'\n');
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        assert!(header.starts_with("{'descr': '<u4', 'fortran_order': False, 'shape': (2, 3), }"));
    }

    #[test]
    fn npy_round_trip_of_a_vector() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.npy");
        let v = [7u32, 0, u32::MAX, 42];
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        write_npy(&p, "<u4", &[4], &bytes).unwrap();
        assert_eq!(read_u32_npy(&p).unwrap(), v);
    }
}
