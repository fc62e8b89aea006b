//! `soak.png`.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use anyhow::anyhow;

use super::Sample;
use super::verdict::{median, tenths};
use crate::figure::{FONT, register_font};

/// Draw `soak.png`: RSS per process, steps/s, step latency and eval lag over time.
pub fn plot(samples: &[Sample], png: &Path) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(png, (1600, 1000)).into_drawing_area();
    draw(root, samples).map_err(|e| anyhow!("drawing {}: {e}", png.display()))
}

type Series<'a> = Vec<(&'a str, RGBColor, Box<dyn Fn(&Sample) -> f64 + 'a>)>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, samples: &[Sample]) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(60);
    let style = TextStyle::from((FONT, 26).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    let steps = samples.last().map_or(0, |s| s.step);
    title.draw(&Text::new(format!("Soak: {steps} stream steps"), (800, 32), style)).map_err(e)?;
    let minutes = |s: &Sample| s.t_s / 60.0;
    let t_max = samples.last().map_or(1.0, minutes).max(1e-3);
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    let green = RGBColor(44, 160, 44);
    // steps/s scaled by the gauge's time relative to the first tenth's: what a steady machine would do.
    let gauge_ref = median(tenths(samples).0.iter().map(|s| s.gauge_cpu_us));
    let mut rates: Series = vec![("steps/s", blue, Box::new(|s: &Sample| s.steps_per_s))];
    if gauge_ref > 0.0 {
        let steady = move |s: &Sample| s.steps_per_s * s.gauge_cpu_us / gauge_ref;
        rates.push(("on a steady machine (× gauge / first tenth's)", orange, Box::new(steady)));
    }
    let panels: [(&str, Series); 4] = [
        (
            "resident memory (MiB)",
            vec![
                ("sim-proc", blue, Box::new(|s: &Sample| s.sim_rss_mib)),
                ("learner-proc", orange, Box::new(|s: &Sample| s.learner_rss_mib)),
                ("eval-proc", green, Box::new(|s: &Sample| s.eval_rss_mib)),
            ],
        ),
        ("stream steps/s", rates),
        (
            "step handling time (µs)",
            vec![
                ("p50", blue, Box::new(|s: &Sample| s.step_p50_us)),
                ("p99", orange, Box::new(|s: &Sample| s.step_p99_us)),
            ],
        ),
        ("eval lag (thousand steps)", vec![("lag", blue, Box::new(|s: &Sample| s.eval_lag_steps as f64 / 1e3))]),
    ];
    for (i, ((desc, series), area)) in panels.iter().zip(body.split_evenly((2, 2))).enumerate() {
        let values = || series.iter().flat_map(|(_, _, f)| samples.iter().map(f));
        let y_max = values().fold(0.0, f64::max).max(1e-3) * 1.15;
        let mut chart = ChartBuilder::on(&area);
        chart.margin(16).x_label_area_size(56).y_label_area_size(90);
        if i == 2 {
            // Latency spans milliseconds of contention to a few hundred µs: log scale.
            let y_min = values().fold(f64::INFINITY, f64::min).max(1.0) * 0.8;
            let y_max = y_max.max(y_min * 10.0);
            let mut chart = chart.build_cartesian_2d(0.0..t_max, (y_min..y_max).log_scale()).map_err(e)?;
            draw_panel(&mut chart, desc, series, samples).map_err(e)?;
        } else {
            let mut chart = chart.build_cartesian_2d(0.0..t_max, 0.0..y_max).map_err(e)?;
            draw_panel(&mut chart, desc, series, samples).map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Mesh, one thin line per series (a thick polyline's joins spike at the sawtooth of a dense series),
/// legend.
fn draw_panel<'a, DB: DrawingBackend + 'a, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    desc: &str,
    series: &Series,
    samples: &[Sample],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc("time (minutes)")
        .y_desc(desc)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 20))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (name, color, f) in series {
        let color = *color;
        chart
            .draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s / 60.0, f(s))), color.stroke_width(1)))?
            .label(name.to_string())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FONT, 17))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
}
