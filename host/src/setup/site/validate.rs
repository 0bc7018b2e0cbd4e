//! The range and consistency checks of a site file's values: the grid, the number of cameras,
//! each camera's name, size and threshold, and the mask polygons. Each check names the field
//! it rejects; `parse` turns that into a [`SiteError::Invalid`] naming the site file.

use std::path::Path;

use freespace_core::map::Grid;

use super::{SiteCamera, SiteError, DEFAULT_THRESHOLD, MAX_CAMERAS};

/// A value that failed its check: which field, and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Bad {
    /// The field, e.g. `[grid] cell_size` or `camera "cam0" threshold`.
    pub field: String,
    /// What is wrong and what was expected.
    pub reason: String,
}

impl Bad {
    pub(super) fn new(field: impl Into<String>, reason: impl Into<String>) -> Bad {
        Bad {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The error of the site file `file`.
    pub fn at(self, file: &Path) -> SiteError {
        SiteError::Invalid {
            file: file.to_path_buf(),
            field: self.field,
            reason: self.reason,
        }
    }
}

/// The field `key` of the camera named `name`, as errors name it.
pub(super) fn camera_field(name: &str, key: &str) -> String {
    format!("camera \"{name}\" {key}")
}

/// Finite origin, finite positive cell size, at least one column and row, under 2^31 cells.
pub(super) fn grid(grid: &Grid) -> Result<(), Bad> {
    let field = |key: &str| format!("[grid] {key}");
    for (key, v) in [("origin_x", grid.origin_x), ("origin_y", grid.origin_y)] {
        if !v.is_finite() {
            return Err(Bad::new(
                field(key),
                format!("must be a finite number, found {v}"),
            ));
        }
    }
    if !(grid.cell_size.is_finite() && grid.cell_size > 0.0) {
        return Err(Bad::new(
            field("cell_size"),
            format!(
                "must be a finite number greater than 0, found {}",
                grid.cell_size
            ),
        ));
    }
    for (key, v) in [("cols", grid.cols), ("rows", grid.rows)] {
        if v == 0 {
            return Err(Bad::new(field(key), "must be greater than 0, found 0"));
        }
    }
    let cells = u64::from(grid.cols) * u64::from(grid.rows);
    if cells >= 1 << 31 {
        return Err(Bad::new(
            field("cols * rows"),
            format!("must be less than 2^31 cells, found {cells}"),
        ));
    }
    Ok(())
}

/// One to [`MAX_CAMERAS`] cameras.
pub(super) fn camera_count(count: usize) -> Result<(), Bad> {
    if count == 0 {
        return Err(Bad::new("[[camera]]", "at least one camera is required"));
    }
    if count > MAX_CAMERAS {
        return Err(Bad::new(
            "[[camera]]",
            format!("at most {MAX_CAMERAS} cameras are supported, found {count}"),
        ));
    }
    Ok(())
}

/// The name of camera `index` (0-based): not empty, not that of an `earlier` camera.
pub(super) fn camera_name(name: &str, index: usize, earlier: &[SiteCamera]) -> Result<(), Bad> {
    let number = index + 1;
    if name.trim().is_empty() {
        return Err(Bad::new(
            format!("camera #{number} name"),
            "must not be empty",
        ));
    }
    if let Some(first) = earlier.iter().position(|c| c.name == name) {
        return Err(Bad::new(
            camera_field(name, "name"),
            format!(
                "duplicate camera name (camera #{number} repeats camera #{})",
                first + 1
            ),
        ));
    }
    Ok(())
}

/// Width and height above zero.
pub(super) fn image_size(name: &str, width: u32, height: u32) -> Result<(), Bad> {
    for (key, v) in [("width", width), ("height", height)] {
        if v == 0 {
            return Err(Bad::new(
                camera_field(name, key),
                "must be greater than 0, found 0",
            ));
        }
    }
    Ok(())
}

/// The threshold as given (read wide, so that an out-of-range value gets this message rather
/// than serde's), or [`DEFAULT_THRESHOLD`].
pub(super) fn threshold(name: &str, threshold: Option<i64>) -> Result<u8, Bad> {
    match threshold {
        None => Ok(DEFAULT_THRESHOLD),
        Some(t) => u8::try_from(t).map_err(|_| {
            Bad::new(
                camera_field(name, "threshold"),
                format!("must be in 0..=255, found {t}"),
            )
        }),
    }
}

/// Checks the mask polygons of camera `name` (at least 3 points each, every point two finite
/// numbers) and returns them as `[x, y]` points.
pub(super) fn polygons(name: &str, polygons: &[Vec<Vec<f64>>]) -> Result<Vec<Vec<[f64; 2]>>, Bad> {
    let mut out = Vec::with_capacity(polygons.len());
    for (i, poly) in polygons.iter().enumerate() {
        let which = format!("mask polygon #{}", i + 1);
        if poly.len() < 3 {
            return Err(Bad::new(
                camera_field(name, &which),
                format!("must have at least 3 points, found {}", poly.len()),
            ));
        }
        let mut points = Vec::with_capacity(poly.len());
        for (k, p) in poly.iter().enumerate() {
            let field = camera_field(name, &format!("{which} point #{}", k + 1));
            let &[x, y] = p.as_slice() else {
                return Err(Bad::new(
                    field,
                    format!("expected [x, y], found {} numbers", p.len()),
                ));
            };
            if !(x.is_finite() && y.is_finite()) {
                return Err(Bad::new(
                    field,
                    format!("expected finite numbers, found [{x}, {y}]"),
                ));
            }
            points.push([x, y]);
        }
        out.push(points);
    }
    Ok(out)
}
