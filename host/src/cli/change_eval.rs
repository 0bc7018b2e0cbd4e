//! `freespace change-eval`: the change tests measured on a hand-labelled CDnet sequence.

use super::progress::bar;
use anyhow::{bail, Context, Result};
use freespace_core::difference::ShadowBand;
use freespace_host::change::{self, Options};
use freespace_host::{reference_data, CheckFailed};
use std::path::PathBuf;

/// Arguments of `freespace change-eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The CDnet sequence folder (input/, groundtruth/, temporalROI.txt) [default: the shared
    /// data set cdnet-highway-subset beside the checkout, or in $FREESPACE_SHARED/data; skipped
    /// with a message when absent].
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Print the figures as one JSON document on stdout (the table goes to stderr).
    #[arg(long)]
    json: bool,
    /// Draw recall against shadow pixels detected (static pixels when no pixel is labelled
    /// shadow), per test and threshold, into this PNG.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// The thresholds whose rows the table prints (every threshold 0-254 is measured).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "5,10,15,20,25,30,40,50,60"
    )]
    taus: Vec<u8>,
    /// Make the background of the first N background-learning frames only [default: all].
    #[arg(long, value_name = "N")]
    background_frames: Option<usize>,
    /// The colour test's weight of the chroma difference against the luma difference.
    #[arg(long, default_value = "1.0")]
    chroma_weight: f64,
    /// The shadow test's darkest shadow, as a ratio of live to background luma.
    #[arg(long, default_value = "0.40")]
    shadow_alpha: f64,
    /// The shadow test's lightest shadow, as a ratio of live to background luma (below 1).
    #[arg(long, default_value = "0.90")]
    shadow_beta: f64,
    /// The shadow test's tolerance on the chromaticity, in chroma levels.
    #[arg(long, default_value_t = change::SHADOW_BAND.chroma)]
    shadow_chroma: u8,
}

/// A ratio in 256ths, for the shadow band.
fn in_256ths(name: &str, x: f64) -> Result<u8> {
    if !(0.0..1.0).contains(&x) {
        bail!("--{name}: a ratio in [0, 1) (got {x})");
    }
    Ok((x * 256.0).round().min(255.0) as u8)
}

/// Runs the evaluation and prints its table, the headline, and the JSON when asked.
pub fn run(a: Args) -> Result<()> {
    let json = a.json;
    let say = |text: &str| {
        if json {
            eprint!("{text}");
        } else {
            print!("{text}");
        }
    };
    let dir = match a.data {
        Some(d) => d,
        None => {
            let d = reference_data::root().join("data").join(change::DATA_SET);
            if !d.is_dir() {
                let why = format!(
                    "the shared data set {} is not at {} (set FREESPACE_SHARED to its root, or \
                     give --data)",
                    change::DATA_SET,
                    d.display()
                );
                eprintln!("skipping: {why}");
                if json {
                    println!("{}", serde_json::json!({ "skipped": why }));
                }
                return Ok(());
            }
            d
        }
    };
    if !(0.0..=15.0).contains(&a.chroma_weight) {
        bail!(
            "--chroma-weight: between 0 and 15 (got {})",
            a.chroma_weight
        );
    }
    let opts = Options {
        background_frames: a.background_frames,
        chroma_weight: (a.chroma_weight * 16.0).round() as u8,
        band: ShadowBand {
            alpha: in_256ths("shadow-alpha", a.shadow_alpha)?,
            beta: in_256ths("shadow-beta", a.shadow_beta)?,
            chroma: a.shadow_chroma,
        },
    };
    let pb = bar(0, "frames");
    let eval = change::run(&dir, &opts, &pb)?;
    pb.finish_and_clear();
    say(&eval.to_text(&a.taus));
    if let Some(path) = &a.plot {
        change::plot::plot(&eval, path)?;
        say(&format!("wrote {}\n", path.display()));
    }
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&eval).context("cannot write the figures as JSON")?
        );
    }
    match &eval.headline {
        Some(h) if !h.met => Err(CheckFailed(if h.shadow_pixels == 0 {
            "no pixel of the scored frames is labelled shadow: the shadow test's target cannot \
             be measured on this sequence"
                .to_string()
        } else {
            format!(
                "the shadow test detects {} of the luminance test's shadow pixels at its recall, \
                 the target is at most {:.2}",
                h.ratio
                    .map_or("more".to_string(), |q| format!("{q:.2} times")),
                h.target_ratio
            )
        })
        .into()),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn defaults_are_the_librarys_shadow_band_and_chroma_weight() {
        let a = Cli::parse_from(["change-eval"]).args;
        let band = ShadowBand {
            alpha: in_256ths("shadow-alpha", a.shadow_alpha).unwrap(),
            beta: in_256ths("shadow-beta", a.shadow_beta).unwrap(),
            chroma: a.shadow_chroma,
        };
        assert_eq!(band, change::SHADOW_BAND);
        assert_eq!(
            (a.chroma_weight * 16.0).round() as u8,
            Options::default().chroma_weight
        );
        assert!(in_256ths("shadow-beta", 1.0).is_err());
    }
}
