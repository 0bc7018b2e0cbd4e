//! `freespace soak`: the streaming kernel and the long-term layers on a replay of rendered
//! demo frames for many frames; prints the allocations during the loop (counted by this
//! binary's global allocator), the peak memory and the per-frame time's median and maximum.

use super::out::outln;
use anyhow::Result;
use freespace_host::bench::soak::{self, SoakOptions};
use freespace_host::setup::site::Site;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// Allocations of the whole process so far (every thread).
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

/// The binary's allocator: the system's, counting allocations for `freespace soak`.
struct Counting;

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Arguments of `freespace soak`.
#[derive(clap::Args)]
pub struct Args {
    /// The site file [default: the bundled demo site].
    site: Option<PathBuf>,
    /// Map frames to run.
    #[arg(long, default_value_t = 1_000_000)]
    frames: u64,
    /// Distinct rendered frames, replayed in turn.
    #[arg(long, default_value_t = 20)]
    distinct: u32,
    /// Print the figures as one JSON document on stdout (the text goes to stderr).
    #[arg(long)]
    json: bool,
}

/// Runs the soak and prints its figures.
pub fn run(a: Args) -> Result<()> {
    let path = a
        .site
        .unwrap_or_else(freespace_host::sim::demo::default_site);
    let site = Site::load(&path)?;
    eprintln!(
        "soak: {} frames of the streaming kernel and the long-term layers on {} ({} distinct rendered frames)",
        a.frames,
        path.display(),
        a.distinct
    );
    let opts = SoakOptions {
        frames: a.frames,
        distinct: a.distinct,
    };
    let r = soak::run(&site, opts, &|| ALLOCATIONS.load(Ordering::Relaxed))?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&r)?)?;
        return Ok(());
    }
    outln!("frames: {}", r.frames)?;
    outln!("allocations during the loop: {}", r.allocations)?;
    match r.peak_kib {
        Some(k) => outln!("peak memory (VmHWM): {k} KiB")?,
        None => outln!("peak memory: not known on this system")?,
    }
    outln!(
        "per-frame time: median {:.1} us, max {:.1} us",
        r.median_us,
        r.max_us
    )?;
    outln!("tracks at the end: {}", r.tracks)?;
    Ok(())
}
