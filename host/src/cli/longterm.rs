//! `freespace longterm`: the long-term map on rendered sequences.

pub use freespace_host::longterm::LongtermArgs as Args;

/// Runs the long-term scenarios and prints their figures.
pub fn run(a: Args) -> anyhow::Result<()> {
    freespace_host::longterm::run(&a)
}
