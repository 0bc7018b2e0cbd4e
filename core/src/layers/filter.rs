//! The temporal filter: per-cell log-odds over the kernel's maps, the active layer
//! (second paper, section 3.1 `M_active`; the OctoMap update of its reference 19).
//!
//! Each cell holds a saturating `i8` log-odds in units of `1/`[`SCALE`]. A frame's map adds
//! `hit` where the cell is occupied and `miss` where it is free, clamped to
//! `clamp_min..=clamp_max`; an unknown cell is left as it is. A cell that has never been seen
//! holds [`NEVER_SEEN`], below any clamp, so unknown stays distinct from free: the filtered map
//! says [`Cell::Unknown`] there, [`Cell::Occupied`] above `threshold`, [`Cell::Free`] otherwise.

use crate::map::{Cell, OccupancyMap};

/// Log-odds units per natural-log unit: a stored value `v` is `ln(p / (1 - p)) = v / SCALE`.
pub const SCALE: f32 = 32.0;

/// The value of a cell that no frame has seen yet.
pub const NEVER_SEEN: i8 = i8::MIN;

/// Why a filter cannot be built or updated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FilterError {
    /// A probability is not in `(0, 1)`, or the clamps and threshold are out of order, or a
    /// log-odds value does not fit the `i8` range above [`NEVER_SEEN`].
    BadParams,
    /// Storage or a map has the wrong number of cells.
    Size {
        /// Cells expected.
        expected: usize,
        /// Cells given.
        got: usize,
    },
}

impl core::fmt::Display for FilterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            FilterError::BadParams => write!(
                f,
                "filter parameters out of range (probabilities in (0, 1), clamp_min < threshold < clamp_max)"
            ),
            FilterError::Size { expected, got } => {
                write!(f, "filter has {expected} cells, {got} given")
            }
        }
    }
}

impl core::error::Error for FilterError {}

/// Log-odds update parameters, in units of `1/`[`SCALE`] (OctoMap's model).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FilterParams {
    /// Added when the frame says occupied (positive).
    pub hit: i8,
    /// Added when the frame says free (negative).
    pub miss: i8,
    /// Lowest value a seen cell can hold.
    pub clamp_min: i8,
    /// Highest value.
    pub clamp_max: i8,
    /// A cell above this is occupied.
    pub threshold: i8,
}

impl FilterParams {
    /// OctoMap's defaults: hit 0.7, miss 0.4, clamps 0.12 / 0.97, threshold 0.5.
    pub const OCTOMAP: FilterParams = FilterParams {
        hit: 27,
        miss: -13,
        clamp_min: -64,
        clamp_max: 111,
        threshold: 0,
    };

    /// The default for freespace maps: hit 0.7, miss 0.2, clamps 0.12 / 0.9, threshold 0.5.
    /// A free cell is a pixel seeing the floor itself, stronger evidence than a range
    /// sensor's pass-through, so a moving person's trail is released after two frames instead
    /// of OctoMap's nine (the "ghost obstacle" complaint); a new obstacle is occupied after
    /// three frames of evidence.
    pub const FREESPACE: FilterParams = FilterParams {
        hit: 27,
        miss: -44,
        clamp_min: -64,
        clamp_max: 70,
        threshold: 0,
    };

    /// Parameters from probabilities: `hit`, `miss`, the clamps and the threshold, each in
    /// `(0, 1)`, converted to log-odds and rounded.
    pub fn from_probabilities(
        hit: f32,
        miss: f32,
        clamp_min: f32,
        clamp_max: f32,
        threshold: f32,
    ) -> Result<FilterParams, FilterError> {
        let lo = |p: f32| -> Result<i8, FilterError> {
            if !(p > 0.0 && p < 1.0) {
                return Err(FilterError::BadParams);
            }
            let v = libm::roundf(libm::logf(p / (1.0 - p)) * SCALE);
            if v > i8::MAX as f32 || v <= NEVER_SEEN as f32 {
                return Err(FilterError::BadParams);
            }
            Ok(v as i8)
        };
        let p = FilterParams {
            hit: lo(hit)?,
            miss: lo(miss)?,
            clamp_min: lo(clamp_min)?,
            clamp_max: lo(clamp_max)?,
            threshold: lo(threshold)?,
        };
        p.check().map(|()| p)
    }

    fn check(&self) -> Result<(), FilterError> {
        let ok = self.hit > 0
            && self.miss < 0
            && self.clamp_min > NEVER_SEEN
            && self.clamp_min < self.threshold
            && self.threshold < self.clamp_max;
        if ok {
            Ok(())
        } else {
            Err(FilterError::BadParams)
        }
    }
}

impl Default for FilterParams {
    fn default() -> Self {
        FilterParams::FREESPACE
    }
}

/// Per-cell log-odds over caller storage (one `i8` per cell): the active layer.
#[derive(Debug, Clone)]
pub struct TemporalFilter<S> {
    params: FilterParams,
    log_odds: S,
    /// Bumped by every change of `log_odds` outside [`super::active::ActiveUpdate`], which
    /// skips cells only while it is the last to have changed them.
    generation: u32,
}

/// The log-odds of one cell after one frame saying `c` (a [`Cell`] byte; other values are
/// unknown), with `hit` added for occupied (0: occupied counts as unknown).
#[inline(always)]
pub(crate) fn step_cell(l: i8, c: u8, p: &FilterParams, hit: i8) -> i8 {
    let d = if c == Cell::Free as u8 {
        p.miss
    } else if c == Cell::Occupied as u8 {
        hit
    } else {
        0
    };
    let base = if l == NEVER_SEEN { 0 } else { l };
    let v = base.saturating_add(d).clamp(p.clamp_min, p.clamp_max);
    if d == 0 {
        l
    } else {
        v
    }
}

/// The filtered state of a cell holding log-odds `v`, as a [`Cell`] byte.
#[inline(always)]
pub(crate) fn state_of(v: i8, threshold: i8) -> u8 {
    if v == NEVER_SEEN {
        Cell::Unknown as u8
    } else if v > threshold {
        Cell::Occupied as u8
    } else {
        Cell::Free as u8
    }
}

impl<S: AsRef<[i8]> + AsMut<[i8]>> TemporalFilter<S> {
    /// A filter over `storage` (one byte per map cell, `cells` of them), every cell never seen.
    pub fn new(cells: usize, params: FilterParams, mut storage: S) -> Result<Self, FilterError> {
        params.check()?;
        let got = storage.as_ref().len();
        if got != cells {
            return Err(FilterError::Size {
                expected: cells,
                got,
            });
        }
        storage.as_mut().fill(NEVER_SEEN);
        Ok(TemporalFilter {
            params,
            log_odds: storage,
            generation: 0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> FilterParams {
        self.params
    }

    /// The log-odds per cell ([`NEVER_SEEN`] for cells never seen).
    pub fn log_odds(&self) -> &[i8] {
        self.log_odds.as_ref()
    }

    pub(crate) fn generation(&self) -> u32 {
        self.generation
    }

    /// The log-odds for [`super::active::ActiveUpdate`], without bumping the generation.
    pub(crate) fn log_odds_quiet(&mut self) -> &mut [i8] {
        self.log_odds.as_mut()
    }

    /// Adds the frame `map` to every cell and writes the filtered states into `out` (both of
    /// the filter's cell count). One branch-free pass over the cells.
    pub fn update<M, O>(
        &mut self,
        map: &OccupancyMap<M>,
        out: &mut OccupancyMap<O>,
    ) -> Result<(), FilterError>
    where
        M: AsRef<[u8]> + AsMut<[u8]>,
        O: AsRef<[u8]> + AsMut<[u8]>,
    {
        let p = self.params;
        self.apply(map, out, p.hit)
    }

    /// Like [`TemporalFilter::update`] but only free evidence counts (occupied cells of `map`
    /// are treated as unknown): for frames in which some camera cannot give free evidence.
    pub fn update_free_only<M, O>(
        &mut self,
        map: &OccupancyMap<M>,
        out: &mut OccupancyMap<O>,
    ) -> Result<(), FilterError>
    where
        M: AsRef<[u8]> + AsMut<[u8]>,
        O: AsRef<[u8]> + AsMut<[u8]>,
    {
        self.apply(map, out, 0)
    }

    fn apply<M, O>(
        &mut self,
        map: &OccupancyMap<M>,
        out: &mut OccupancyMap<O>,
        hit: i8,
    ) -> Result<(), FilterError>
    where
        M: AsRef<[u8]> + AsMut<[u8]>,
        O: AsRef<[u8]> + AsMut<[u8]>,
    {
        let n = self.log_odds.as_ref().len();
        for got in [map.cell_count(), out.cell_count()] {
            if got != n {
                return Err(FilterError::Size { expected: n, got });
            }
        }
        self.generation = self.generation.wrapping_add(1);
        let p = self.params;
        let cells = map.as_bytes();
        let lo = self.log_odds.as_mut();
        let dst = out.cells_mut();
        for ((l, &c), o) in lo.iter_mut().zip(cells).zip(dst.iter_mut()) {
            let v = step_cell(*l, c, &p, hit);
            *l = v;
            *o = state_of(v, p.threshold);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec;

    use crate::testcase::row_map as map;

    #[test]
    fn octomap_defaults_from_probabilities() {
        let p = FilterParams::from_probabilities(0.7, 0.4, 0.12, 0.97, 0.5).unwrap();
        assert_eq!(p, FilterParams::OCTOMAP);
        let p = FilterParams::from_probabilities(0.7, 0.2, 0.12, 0.9, 0.5).unwrap();
        assert_eq!(p, FilterParams::FREESPACE);
        assert_eq!(
            FilterParams::from_probabilities(0.7, 0.4, 0.6, 0.97, 0.5),
            Err(FilterError::BadParams)
        );
        assert_eq!(
            FilterParams::from_probabilities(1.0, 0.4, 0.1, 0.97, 0.5),
            Err(FilterError::BadParams)
        );
    }

    #[test]
    fn hit_miss_clamp_and_unknown() {
        let mut f = TemporalFilter::new(3, FilterParams::FREESPACE, vec![0i8; 3]).unwrap();
        let mut out = map(&[2, 2, 2]);
        // Cell 0 occupied, cell 1 free, cell 2 never seen.
        let frame = map(&[1, 0, 2]);
        f.update(&frame, &mut out).unwrap();
        assert_eq!(f.log_odds(), &[27, -44, NEVER_SEEN]);
        // One hit is not enough to cross the threshold from the 0.5 prior? 27 > 0: occupied.
        assert_eq!(out.as_bytes(), &[1, 0, 2]);
        for _ in 0..10 {
            f.update(&frame, &mut out).unwrap();
        }
        assert_eq!(f.log_odds(), &[70, -64, NEVER_SEEN]);
        // Released after two free frames from saturation.
        let free = map(&[0, 2, 2]);
        f.update(&free, &mut out).unwrap();
        assert_eq!(out.as_bytes(), &[1, 0, 2]);
        f.update(&free, &mut out).unwrap();
        assert_eq!(out.as_bytes(), &[0, 0, 2], "unknown keeps the last state");
        // From the free clamp, three hits make it occupied.
        let occ = map(&[1, 1, 2]);
        let mut states = vec![];
        for _ in 0..3 {
            f.update(&occ, &mut out).unwrap();
            states.push(out.as_bytes()[1]);
        }
        assert_eq!(states, [0, 0, 1]);
    }

    #[test]
    fn free_only_ignores_occupied() {
        let mut f = TemporalFilter::new(2, FilterParams::FREESPACE, vec![0i8; 2]).unwrap();
        let mut out = map(&[2, 2]);
        f.update_free_only(&map(&[1, 0]), &mut out).unwrap();
        assert_eq!(f.log_odds(), &[NEVER_SEEN, -44]);
        assert_eq!(out.as_bytes(), &[2, 0]);
    }

    #[test]
    fn sizes_checked() {
        assert_eq!(
            TemporalFilter::new(3, FilterParams::OCTOMAP, vec![0i8; 2]).unwrap_err(),
            FilterError::Size {
                expected: 3,
                got: 2
            }
        );
        let mut f = TemporalFilter::new(3, FilterParams::OCTOMAP, vec![0i8; 3]).unwrap();
        let mut out = map(&[2, 2, 2]);
        assert!(f.update(&map(&[1, 0]), &mut out).is_err());
    }
}
