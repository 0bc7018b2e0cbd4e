//! The evaluation's picture: per test, the share of moving pixels detected against the share
//! of shadow pixels detected as changed, one point per threshold, with the headline's
//! operating points marked. When no pixel is labelled shadow, the share of static pixels
//! detected takes its place (on a log axis: it spans several decades), and the axis says so.
//! Labels in the bundled DejaVu Sans font of the benchmark's plot.
//! May use `plotters` and the figures of [`super::figures`].

use super::figures::Row;
use super::Evaluation;
use crate::bench::{FontError, FONT};
use std::path::{Path, PathBuf};

/// Why the plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The bundled font did not load.
    #[error(transparent)]
    Font(#[from] FontError),
    /// Drawing or writing the picture failed.
    #[error("{path}: cannot draw or write the plot")]
    Draw {
        /// The picture file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Draws the curves of `eval` as a PNG at `path`.
pub fn plot(eval: &Evaluation, path: &Path) -> Result<(), PlotError> {
    use plotters::prelude::*;
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| FontError)?;
    let draw = |source: Box<dyn std::error::Error + Send + Sync>| PlotError::Draw {
        path: path.into(),
        source,
    };
    let root = BitMapBackend::new(path, (900, 640)).into_drawing_area();
    let shadows = eval.pixels.shadow > 0;
    let x_of = |r: &Row| {
        if shadows {
            r.shadow_detected
        } else {
            r.static_detected.max(MIN_SHARE)
        }
    };
    let result = (|| -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        root.fill(&WHITE)?;
        let (caption, x_desc) = if shadows {
            (
                "moving pixels detected against shadow pixels detected, per threshold",
                "share of shadow pixels detected as changed",
            )
        } else {
            (
                "moving pixels detected against static pixels detected, per threshold",
                "share of static pixels detected as changed (no pixel is labelled shadow)",
            )
        };
        let builder = || {
            let mut b = ChartBuilder::on(&root);
            b.margin(15)
                .caption(caption, ("sans-serif", 20))
                .x_label_area_size(45)
                .y_label_area_size(60);
            b
        };
        if shadows {
            let mut chart = builder().build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
            draw_curves(&mut chart, eval, x_desc, &x_of)?;
        } else {
            let x = (MIN_SHARE..1f64).log_scale();
            let mut chart = builder().build_cartesian_2d(x, 0f64..1f64)?;
            draw_curves(&mut chart, eval, x_desc, &x_of)?;
        }
        root.present()?;
        Ok(())
    })();
    result.map_err(draw)
}

/// The smallest share the log axis shows; smaller shares are drawn on it.
const MIN_SHARE: f64 = 1e-5;

/// The curves, operating points and legend of `eval` on `chart`.
fn draw_curves<'a, DB, X>(
    chart: &mut plotters::chart::ChartContext<
        'a,
        DB,
        plotters::coord::cartesian::Cartesian2d<X, plotters::coord::types::RangedCoordf64>,
    >,
    eval: &Evaluation,
    x_desc: &str,
    x_of: &dyn Fn(&Row) -> f64,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>>
where
    DB: plotters::prelude::DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    use plotters::prelude::*;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("share of moving pixels detected (recall)")
        .draw()?;
    for (i, t) in eval.tests.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> = t.rows.iter().map(|r| (x_of(r), r.recall)).collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(format!(
                "{} (best F {:.3} at tau {})",
                t.name, t.best.f_measure, t.best.tau
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        let best = (x_of(&t.best), t.best.recall);
        chart.draw_series([Circle::new(best, 5, color.filled())])?;
    }
    if let Some(h) = &eval.headline {
        let mut marks = vec![(x_of(&h.luminance), h.luminance.recall)];
        marks.extend(h.shadow.map(|r| (x_of(&r), r.recall)));
        chart.draw_series(
            marks
                .into_iter()
                .map(|p| Cross::new(p, 8, BLACK.stroke_width(2))),
        )?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}
