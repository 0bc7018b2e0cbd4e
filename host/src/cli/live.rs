//! `freespace live`: capture or replay, map every frame group, serve the live page.

use anyhow::{Context, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub use freespace_host::live::LiveArgs as Args;

/// Runs the live loop until Ctrl-C (or its frame count), then prints the summary.
pub fn run(args: Args) -> Result<()> {
    let opts = args.options()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    let s = freespace_host::live::run(&opts, stop, &mut |_| {}, &mut |l| println!("{l}"))?;
    println!(
        "{} map frames ({} with every camera), {:.1} maps/s; maps in {}",
        s.frames,
        s.complete,
        s.maps_per_second,
        opts.out.join("maps").display()
    );
    if s.skipped > 0 {
        println!(
            "{} groups skipped because mapping fell behind the cameras",
            s.skipped
        );
    }
    for (c, m) in s.missed.iter().enumerate().filter(|(_, &m)| m > 0) {
        println!("camera {c} missed {m} groups");
    }
    for (c, why) in &s.lost {
        println!("camera {c} was lost: {why}");
    }
    Ok(())
}
