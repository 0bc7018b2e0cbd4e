//! The threshold sweep (the paper's figure 14): maps per second of every variant and
//! decomposition against the threshold `tau`, and its plot, labelled with the bundled DejaVu
//! Sans font (`host/assets/DejaVuSans.ttf`, licence beside it).
//!
//! May use the benchmark's other files.

use super::config::{generate_lut, make_site, Config};
use super::frames::{make_frames, views};
use super::team::{with_team, Decomposition};
use super::timing::time_per_call;
use crate::progress::Progress;
use anyhow::Result;
use freespace_core::kernel::{compute, FrameSet, Variant};
use freespace_core::map::OccupancyMap;
use freespace_luts::Lut;
use std::path::Path;
use std::time::Duration;

/// The font of the plot's labels: DejaVu Sans (Bitstream Vera licence,
/// `host/assets/DejaVuSans.LICENSE`).
pub(crate) static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The bundled font could not be read as a font (a broken build, never the user's input).
#[derive(Debug, thiserror::Error)]
#[error("the bundled font DejaVuSans.ttf does not load")]
pub struct FontError;

/// Maps per second against the threshold (paper, figure 14) for configuration (a).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TauSweep {
    /// Thresholds.
    pub tau: Vec<u8>,
    /// Per series name, maps per second at each threshold.
    pub series: Vec<(String, Vec<f64>)>,
}

impl TauSweep {
    /// The sweep as a table: a row of thresholds, then a row per series.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "    {:<20} {}\n",
            "tau",
            self.tau
                .iter()
                .map(|t| format!("{t:>7}"))
                .collect::<String>()
        );
        for (name, ys) in &self.series {
            s += &format!(
                "    {name:<20} {}\n",
                ys.iter().map(|y| format!("{y:>7.0}")).collect::<String>()
            );
        }
        s
    }
}

/// Runs the sweep of figure 14 on configuration `cfg`; `progress` sees each threshold as a
/// named step.
pub fn tau_sweep(
    cfg: &Config,
    budget: Duration,
    threads: usize,
    progress: &dyn Progress,
) -> Result<TauSweep> {
    let dir = tempfile::tempdir()?;
    let (site, scene) = make_site(cfg, dir.path())?;
    let (enc, _) = generate_lut(&site)?;
    let lut = Lut::parse(&enc.bytes)?;
    let fr = make_frames(cfg, &site, &scene, 2);
    let (bg, sets) = views(&fr);
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;
    let taus: Vec<u8> = (1..=10).map(|i| i * 5).collect();
    let mut series: Vec<(String, Vec<f64>)> = Variant::ALL
        .iter()
        .map(|v| (v.name().to_string(), vec![]))
        .chain(
            Decomposition::ALL
                .iter()
                .map(|d| (format!("{} x{threads}", d.name()), vec![])),
        )
        .collect();
    for &tau in &taus {
        progress.set_message(&format!("tau {tau}"));
        let thr = vec![tau; lut.camera_count()];
        let frame_sets: Vec<FrameSet<'_>> = sets
            .iter()
            .map(|l| FrameSet::new(&lut, l, &bg).and_then(|f| f.with_thresholds(&thr)))
            .collect::<Result<_, _>>()?;
        for (k, v) in Variant::ALL.into_iter().enumerate() {
            let mut i = 0;
            let t = time_per_call(budget, || {
                compute(&frame_sets[i % 2], v, &mut map).ok();
                i += 1;
            });
            series[k].1.push(1.0 / t);
        }
        for (k, d) in Decomposition::ALL.into_iter().enumerate() {
            let t = with_team(threads, &frame_sets, |team| {
                let mut i = 0;
                time_per_call(budget, || {
                    team.compute(i % 2, d, &mut map).ok();
                    i += 1;
                })
            });
            series[Variant::ALL.len() + k].1.push(1.0 / t);
        }
        progress.advance(1);
    }
    Ok(TauSweep { tau: taus, series })
}

/// Draws the sweep as a PNG (the paper's figure 14: maps per second against threshold).
pub fn plot_sweep(sweep: &TauSweep, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| FontError)?;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let ymax = sweep
        .series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .fold(0.0, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .caption(
            "maps per second against threshold tau (config a)",
            ("sans-serif", 20),
        )
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..55f64, 0f64..ymax)?;
    chart
        .configure_mesh()
        .x_desc("threshold tau")
        .y_desc("maps per second")
        .draw()?;
    for (i, (name, ys)) in sweep.series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> = sweep
            .tau
            .iter()
            .map(|&t| t as f64)
            .zip(ys.iter().copied())
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_has_labels_from_the_bundled_font() {
        let sweep = TauSweep {
            tau: vec![5, 10, 15],
            series: vec![
                ("fast".into(), vec![900.0, 1000.0, 1100.0]),
                ("image-level x2".into(), vec![1500.0, 1700.0, 1800.0]),
            ],
        };
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("tau.png");
        plot_sweep(&sweep, &png).unwrap();
        let img = image::open(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (900, 560));
        // The caption's row band: text draws dark pixels above the plot area.
        let dark_in_caption = (0..40)
            .flat_map(|y| (0..900).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
            .count();
        assert!(
            dark_in_caption > 50,
            "{dark_in_caption} dark pixels in the caption band"
        );
        let lines = sweep.to_text();
        assert!(
            lines.contains("image-level x2") && lines.contains("1800"),
            "{lines}"
        );
    }
}
