//! Zones: named polygons on the floor (the site file's `[[zone]]` tables), for which the fuser
//! publishes an occupancy state (`ON`/`OFF`) that home and building automation reads.
//!
//! ```toml
//! [[zone]]
//! name = "door"                      # letters, digits, `-` and `_` (a topic level)
//! polygon = [[0, 0], [1500, 0], [1500, 800], [0, 800]]   # mm on the floor, 3 or more corners
//! min_area_m2 = 0.04                 # occupied floor that makes the zone ON (default 0.04)
//! off_delay_s = 5.0                  # time without it before the zone turns OFF (default 5)
//! ```
//!
//! A cell belongs to a zone when its centre lies inside the polygon (even-odd rule). May use
//! `validate`'s [`Bad`].

use freespace_core::map::Grid;

use super::validate::Bad;

/// Occupied floor that turns a zone on when the site file does not say, m²: about a person's
/// footprint seen from above.
pub const DEFAULT_MIN_AREA_M2: f64 = 0.04;
/// Seconds without occupied floor before a zone turns off when the site file does not say.
pub const DEFAULT_OFF_DELAY_S: f64 = 5.0;

/// One zone of a site.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// The zone's name, unique within the site (letters, digits, `-`, `_`).
    pub name: String,
    /// Its corners on the floor, mm, in order (at least 3).
    pub polygon: Vec<[f64; 2]>,
    /// Occupied floor inside the zone that makes it occupied, m².
    pub min_area_m2: f64,
    /// Seconds the zone must stay without that much occupied floor before it turns off.
    pub off_delay_s: f64,
}

impl Zone {
    /// Whether the floor point `(x, y)` (mm) lies inside the polygon (even-odd rule: a point
    /// on an edge may fall either way).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let n = self.polygon.len();
        let mut inside = false;
        for i in 0..n {
            let [xi, yi] = self.polygon[i];
            let [xj, yj] = self.polygon[(i + n - 1) % n];
            if (yi > y) != (yj > y) && x < xi + (y - yi) * (xj - xi) / (yj - yi) {
                inside = !inside;
            }
        }
        inside
    }

    /// The cells of `grid` whose centre lies inside the zone, in increasing order.
    pub fn cells(&self, grid: &Grid) -> Vec<u32> {
        let mut out = Vec::new();
        for row in 0..grid.rows {
            for col in 0..grid.cols {
                let (x, y) = grid.cell_centre(col, row);
                if self.contains(x, y) {
                    out.push(row * grid.cols + col);
                }
            }
        }
        out
    }
}

/// Zone `index` of the site file as read: checked and completed with the defaults.
pub(super) fn zone(
    name: String,
    polygon: Vec<Vec<f64>>,
    min_area_m2: Option<f64>,
    off_delay_s: Option<f64>,
    earlier: &[Zone],
) -> Result<Zone, Bad> {
    let field = |key: &str| format!("zone \"{name}\" {key}");
    if name.is_empty() {
        return Err(Bad::new(
            format!("zone {}", earlier.len()),
            "needs a name".to_string(),
        ));
    }
    // The name is a level of the zone's MQTT topic.
    if let Err(e) = super::check_level("zone name", &name) {
        return Err(Bad::new(field("name"), e.to_string()));
    }
    if earlier.iter().any(|z| z.name == name) {
        return Err(Bad::new(
            field("name"),
            "is used by another zone".to_string(),
        ));
    }
    if polygon.len() < 3 {
        return Err(Bad::new(
            field("polygon"),
            format!(
                "needs at least 3 corners [x, y] (mm), found {}",
                polygon.len()
            ),
        ));
    }
    let mut corners = Vec::with_capacity(polygon.len());
    for (i, p) in polygon.iter().enumerate() {
        match p.as_slice() {
            [x, y] if x.is_finite() && y.is_finite() => corners.push([*x, *y]),
            _ => {
                return Err(Bad::new(
                    field("polygon"),
                    format!("corner {i} must be [x, y] in mm (two finite numbers), found {p:?}"),
                ))
            }
        }
    }
    let min_area_m2 = min_area_m2.unwrap_or(DEFAULT_MIN_AREA_M2);
    if !(min_area_m2.is_finite() && min_area_m2 > 0.0) {
        return Err(Bad::new(
            field("min_area_m2"),
            format!("must be a finite number greater than 0, found {min_area_m2}"),
        ));
    }
    let off_delay_s = off_delay_s.unwrap_or(DEFAULT_OFF_DELAY_S);
    if !(off_delay_s.is_finite() && off_delay_s >= 0.0) {
        return Err(Bad::new(
            field("off_delay_s"),
            format!("must be a finite number of seconds, at least 0, found {off_delay_s}"),
        ));
    }
    Ok(Zone {
        name,
        polygon: corners,
        min_area_m2,
        off_delay_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(name: &str) -> Zone {
        zone(
            name.to_string(),
            vec![
                vec![0.0, 0.0],
                vec![100.0, 0.0],
                vec![100.0, 100.0],
                vec![0.0, 100.0],
            ],
            None,
            None,
            &[],
        )
        .unwrap()
    }

    #[test]
    fn cells_are_those_whose_centre_is_inside() {
        // Cells of 25 mm from (-50, -50): centres at -37.5, -12.5, 12.5, ...; inside the
        // 0..100 square are the centres 12.5, 37.5, 62.5, 87.5 on each axis.
        let grid = Grid {
            origin_x: -50.0,
            origin_y: -50.0,
            cell_size: 25.0,
            cols: 8,
            rows: 8,
        };
        let cells = square("a").cells(&grid);
        let want: Vec<u32> = (2..6)
            .flat_map(|r| (2..6).map(move |c| r * 8 + c))
            .collect();
        assert_eq!(cells, want);
    }

    #[test]
    fn a_concave_polygon_leaves_its_notch_out() {
        let z = zone(
            "l".to_string(),
            vec![
                vec![0.0, 0.0],
                vec![100.0, 0.0],
                vec![100.0, 40.0],
                vec![40.0, 40.0],
                vec![40.0, 100.0],
                vec![0.0, 100.0],
            ],
            None,
            None,
            &[],
        )
        .unwrap();
        assert!(z.contains(20.0, 80.0));
        assert!(z.contains(80.0, 20.0));
        assert!(!z.contains(80.0, 80.0));
        assert!(!z.contains(-1.0, 50.0));
    }

    #[test]
    fn bad_zones_are_named_in_the_error() {
        let poly = || vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 1.0]];
        let e = zone("a b".into(), poly(), None, None, &[]).unwrap_err();
        assert_eq!(e.field, "zone \"a b\" name");
        assert!(e.reason.contains("' ' is not allowed"), "{}", e.reason);
        // The same rule as a site name or a node id: at most 64 bytes.
        let long = "z".repeat(65);
        let e = zone(long.clone(), poly(), None, None, &[]).unwrap_err();
        assert!(e.reason.contains("65 bytes, at most 64"), "{}", e.reason);
        assert!(zone(long[..64].into(), poly(), None, None, &[]).is_ok());
        let e = zone("a".into(), poly(), None, None, &[square("a")]).unwrap_err();
        assert!(e.reason.contains("another zone"));
        let e = zone("a".into(), poly()[..2].to_vec(), None, None, &[]).unwrap_err();
        assert!(e.reason.contains("at least 3 corners"), "{}", e.reason);
        let e = zone(
            "a".into(),
            vec![vec![0.0], vec![1.0, 0.0], vec![0.0, 1.0]],
            None,
            None,
            &[],
        )
        .unwrap_err();
        assert!(e.reason.contains("corner 0"), "{}", e.reason);
        let e = zone("a".into(), poly(), Some(0.0), None, &[]).unwrap_err();
        assert_eq!(e.field, "zone \"a\" min_area_m2");
        let e = zone("a".into(), poly(), None, Some(f64::NAN), &[]).unwrap_err();
        assert_eq!(e.field, "zone \"a\" off_delay_s");
        let z = zone("a".into(), poly(), None, None, &[]).unwrap();
        assert_eq!(
            (z.min_area_m2, z.off_delay_s),
            (DEFAULT_MIN_AREA_M2, DEFAULT_OFF_DELAY_S)
        );
    }
}
