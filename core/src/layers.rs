//! The long-term map: what the per-frame occupancy map becomes over time (issue 7).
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
//! - [`background`]: the per-camera background, blended in slowly where the pixel sees the
//!   background (selective running average), re-learned after a sudden global change;
//! - [`filter`]: per-cell log-odds over the kernel's maps, the active layer;
//! - [`active`]: the filter, the static layer and the obstacle mask in one pass over the
//!   cells, skipping words of 64 cells that cannot change;
//! - [`statics`]: the static long-term layer (cells occupied longer than a configurable time),
//!   saveable and loadable;
//! - [`obstacles`]: connected components of occupied cells as obstacle records;
//! - [`height`]: the height of an obstacle from maps of several horizontal planes (2.5-D);
//! - [`tracking`]: obstacles tracked in map space with stable ids, the temporary layer.
//!
//! # One frame, in order
//!
//! 1. Each camera's [`background::AdaptiveBackground::update`] with its live image; a camera
//!    that is re-learning is not trusted: the kernel is given
//!    [`background::fill_distrusted`] as its background, so none of its pixels says "free".
//! 2. The kernel ([`crate::kernel::compute`]) gives the frame's map.
//! 3. [`filter::TemporalFilter::update`] turns it into the active layer; while any camera is
//!    re-learning, [`filter::TemporalFilter::update_free_only`] instead (a camera that cannot
//!    say "free" makes every cell it sees look occupied, so occupied evidence is withheld).
//! 4. [`statics::StaticLayer::update`] with the active layer (skipped while re-learning).
//!    [`active::ActiveUpdate::update`] does 3 and 4 in one pass, with the same result.
//! 5. [`obstacles::ObstacleSet::extract`] on the frame's map, leaving out static cells
//!    ([`obstacles::ObstacleSet::extract_mask`] on [`active::ActiveUpdate::obstacle_mask`]
//!    is the same): obstacles answer "what is there now", without the filter's lag.
//! 6. [`height::estimate`] per obstacle, with the plane LUTs.
//! 7. [`tracking::Tracker::update`] with the obstacles ([`tracking::Tracker::coast`] while
//!    re-learning).

pub mod active;
pub mod background;
pub mod blocks;
pub mod filter;
pub mod height;
pub mod obstacles;
pub mod statics;
pub mod tracking;
