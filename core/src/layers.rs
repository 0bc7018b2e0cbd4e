//! The long-term map: what the per-frame occupancy map becomes over time.
//!
//! The source paper computes one binary map per frame and names, as future work (section 6),
//! tracking footprints in map space, backgrounds that adapt to lighting and to objects taking
//! up permanent residence, and a 2.5-D extension. The second paper ("A Consistent and Long-term
//! Mapping Approach for Navigation", section 3.1) keeps a map in three layers: temporary movable
//! cuboids `M_temp`, an active local layer `M_active` and an inactive long-term layer
//! `M_inactive` stored for later use. This module builds those on top of the kernel, each part
//! `no_std`, allocation-free, over caller storage or fixed capacities, reporting overflow in its
//! result and never panicking:
//!
//! - [`blocks`]: the layers' cells, each a block of kernel cells merged by a share rule;
//! - [`background`]: the per-camera background, blended in slowly where the pixel sees the
//!   background (selective running average), re-learned after a sudden global change;
//! - [`filter`]: per-cell log-odds over the kernel's maps, the active layer;
//! - [`active`]: the filter, the static layer and the obstacle mask in one pass over the
//!   cells, skipping words of 64 cells that cannot change;
//! - [`statics`]: the static long-term layer (cells occupied longer than a configurable time),
//!   saveable and loadable;
//! - [`obstacles`]: connected components of occupied cells as obstacle records;
//! - [`obstacle_map`]: the obstacle cells of one instant from the floor map and the maps of
//!   planes above it (shadows and flat things drop out, legs are bridged), and the dilation it
//!   uses;
//! - [`height`]: the height of an obstacle from maps of several horizontal planes (2.5-D);
//! - [`tracking`]: obstacles tracked in map space with stable ids, the temporary layer.
//!
//! # One frame, in order
//!
//! 1. The kernel ([`crate::kernel::compute`]) gives the frame's map. A camera that is
//!    re-learning its background is not trusted: the kernel is given
//!    [`background::fill_distrusted`] as its background, so none of its pixels says "free".
//! 2. Each camera's [`background::AdaptiveBackground::update`] with its live image, after the
//!    kernel has read it (its rows are then in the cache). A camera whose light switched in
//!    this frame is distrusted at once, and the map is made again without its free evidence.
//! 3. [`blocks::Blocks::reduce`] merges the kernel's cells into the layers' cells (4 x 4
//!    kernel cells of 12.5 mm into one of 50 mm in the paper's configuration; one for one
//!    when the kernel's cells are that wide already).
//! 4. [`filter::TemporalFilter::update`] turns it into the active layer; while any camera is
//!    re-learning, [`filter::TemporalFilter::update_free_only`] instead (a camera that cannot
//!    say "free" makes every cell it sees look occupied, so occupied evidence is withheld).
//! 5. [`statics::StaticLayer::update`] with the active layer (skipped while re-learning).
//!    [`active::ActiveUpdate::update`] does 4 and 5 in one pass, with the same result.
//! 6. [`obstacles::ObstacleSet::extract`] on the frame's layer map, leaving out static cells
//!    ([`obstacles::ObstacleSet::extract_mask`] on [`active::ActiveUpdate::obstacle_mask`]
//!    is the same): obstacles answer "what is there now", without the filter's lag.
//! 7. [`tracking::Tracker::update`] with the obstacles ([`tracking::Tracker::coast`] while
//!    re-learning).
//! 8. [`height::estimate`] for the obstacles whose confirmed tracks want a height
//!    ([`tracking::Tracker::wants_height`]: at once, then every few frames), with the plane
//!    LUTs; [`tracking::Tracker::set_height`] hands it to the track.

pub mod active;
pub mod background;
pub mod blocks;
pub mod filter;
pub mod height;
pub mod obstacle_map;
pub mod obstacles;
pub mod statics;
pub mod tracking;

/// The random sequences of the layers' tests: xorshift64 (shifts 13, 7, 17) from `seed`
/// (not zero).
#[cfg(test)]
pub(crate) fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}
