//! `freespace preview`: the site check pictures.

pub use freespace_host::setup::preview::PreviewArgs as Args;

/// Draws the site check pictures.
pub fn run(a: Args) -> anyhow::Result<()> {
    freespace_host::setup::preview::run(&a, &mut |l| println!("{l}")).map(|_| ())
}
