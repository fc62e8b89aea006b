//! Drawing the learning curves in the style of the paper's Fig. 3, into a PNG and an SVG.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Panel, RowKey};
use crate::figure::{FONT, register_font};
use crate::metrics::Measure;

/// Colour of a row: fixed per method so a method looks the same in every panel and report.
fn row_color(row: &RowKey) -> RGBColor {
    const PALETTE: [RGBColor; 10] = [
        RGBColor(140, 86, 75),   // Adam: brown
        RGBColor(255, 127, 14),  // ObGD: orange
        RGBColor(31, 119, 180),  // AdaptiveObGD: blue
        RGBColor(44, 160, 44),   // + CBP: green
        RGBColor(214, 39, 40),   // + LN: red
        RGBColor(148, 103, 189), // PPO (no warm start): purple
        RGBColor(227, 119, 194), // PPO: pink
        RGBColor(188, 189, 34),  // olive
        RGBColor(23, 190, 207),  // cyan
        RGBColor(127, 127, 127), // grey
    ];
    PALETTE[row.rank.min(PALETTE.len() - 1)]
}

/// Bottom of the success-rate axis: a little room below 0 so that a curve at 0 is not hidden under the
/// x axis.
const Y_MIN: f64 = -0.025;

/// Pixel size of the figure: panels of 760×540 side by side (at most three a row), a title strip and a
/// legend strip.
fn figure_size(panels: usize, legend_lines: u32) -> (u32, u32, usize) {
    let cols = panels.clamp(1, 3);
    let rows = panels.div_ceil(3).max(1);
    (cols as u32 * 760, 70 + rows as u32 * 540 + legend_h(legend_lines), cols)
}

fn legend_h(lines: u32) -> u32 {
    20 + 40 * lines
}

/// Legend entries laid out in lines no wider than `width`: (line, x offset, row).
fn legend_layout(labels: &[(String, RGBColor)], width: u32, text_w: &dyn Fn(&str) -> u32) -> Vec<(u32, i32, usize)> {
    let mut out = Vec::new();
    let (mut line, mut used) = (0u32, 0u32);
    let mut lines: Vec<Vec<(usize, u32)>> = vec![vec![]];
    for (i, (label, _)) in labels.iter().enumerate() {
        let w = 50 + text_w(label) + 40;
        if used + w > width.saturating_sub(40) && used > 0 {
            line += 1;
            used = 0;
            lines.push(vec![]);
        }
        lines[line as usize].push((i, w));
        used += w;
    }
    for (l, entries) in lines.iter().enumerate() {
        let total: u32 = entries.iter().map(|(_, w)| w).sum();
        let mut x = (width.saturating_sub(total) / 2) as i32;
        for &(i, w) in entries {
            out.push((l as u32, x, i));
            x += w as i32;
        }
    }
    out
}

const LEGEND_FONT_SIZE: f64 = 21.0;

/// Width of a legend label in pixels (the bundled font's metrics, the same for every backend).
fn legend_text_width(text: &str) -> u32 {
    (FONT, LEGEND_FONT_SIZE).into_font().box_size(text).map_or(200, |s| s.0)
}

/// The legend: every curve's row once, in table order, with its colour. A method has one colour; further
/// rows of the same method (two experiments of it) get darker shades of it.
fn legend_entries(panels: &[Panel]) -> Vec<(RowKey, RGBColor)> {
    let rows: BTreeSet<&RowKey> = panels.iter().flat_map(|p| p.curves.iter().map(|c| &c.row)).collect();
    let mut labels: Vec<(RowKey, RGBColor)> = Vec::new();
    for row in rows {
        let k = labels.iter().filter(|(r, _)| r.rank == row.rank).count() as f64;
        let RGBColor(r, g, b) = row_color(row);
        let f = 1.0 - 0.7 * (1.0 - 0.6f64.powf(k));
        let shade = |c: u8| (c as f64 * f).round() as u8;
        labels.push((row.clone(), RGBColor(shade(r), shade(g), shade(b))));
    }
    labels
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel], cols: usize) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the curves: {e}");
    root.fill(&WHITE).map_err(e)?;
    let (w, h) = root.dim_in_pixel();
    let labels = legend_entries(panels);
    let color_of = |row: &RowKey| labels.iter().find(|(r, _)| r == row).map_or(BLACK, |(_, c)| *c);
    let named: Vec<(String, RGBColor)> = labels.iter().map(|(r, c)| (r.label.clone(), *c)).collect();
    let layout = legend_layout(&named, w, &legend_text_width);
    let lines = layout.iter().map(|(l, _, _)| l + 1).max().unwrap_or(1);
    let (title, rest) = root.split_vertically(70);
    let (body, legend) = rest.split_vertically(h - 70 - legend_h(lines));
    draw_title(&root, &title, panels).map_err(e)?;
    let rows = panels.len().div_ceil(cols).max(1);
    for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
        draw_panel(&area, panel, &color_of).map_err(e)?;
    }
    draw_legend(&legend, &layout, &named).map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

fn centered(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).pos(Pos::new(HPos::Center, VPos::Center))
}

/// One line when it fits (two or more panels); a title and a subtitle on a single panel's width.
fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> DrawResult<DB> {
    let w = root.dim_in_pixel().0;
    let has = |m| panels.iter().any(|p| p.column.measure == m);
    let head = match (has(Measure::Success), has(Measure::Return)) {
        (_, false) => "Success rate over the stream",
        (false, true) => "Return over the stream",
        (true, true) => "Success rate and return over the stream",
    };
    let tail = "mean ± std over seeds (dashed line: the change)";
    let one_line = format!("{head}: {tail}");
    let title_font = (FONT, 27).into_font();
    if root.estimate_text_size(&one_line, &title_font.into()).is_ok_and(|s| s.0 + 40 <= w) {
        title.draw(&Text::new(one_line, (w as i32 / 2, 36), centered(27)))?;
    } else {
        title.draw(&Text::new(head, (w as i32 / 2, 22), centered(27)))?;
        title.draw(&Text::new(tail, (w as i32 / 2, 53), centered(21)))?;
    }
    Ok(())
}

/// One panel: its axes, a band of ± std and a line of the mean per curve, and the change.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    color_of: &dyn Fn(&RowKey) -> RGBColor,
) -> DrawResult<DB> {
    let x_max = panel.curves.iter().flat_map(|c| c.points.last().map(|p| p.0)).max().unwrap_or(1).max(1) as f64 / 1e6;
    let caption = match panel.boundary {
        Some(b) => format!("{} (change at step {})", panel.column.label(), human_steps(b)),
        None => panel.column.label(),
    };
    // Success rates on [0, 1] (a little room below 0, labels above 1); returns on their own range,
    // with room above for the labels.
    let (y_lo, y_hi, label_y) = match panel.column.measure {
        Measure::Success => (Y_MIN, 1.1, 1.05),
        Measure::Return => return_range(panel),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 25))
        .margin_left(14)
        .margin_right(28)
        .margin_top(8)
        .margin_bottom(8)
        .x_label_area_size(64)
        .y_label_area_size(76)
        .build_cartesian_2d(0f64..x_max, y_lo..y_hi)?;
    let x_fmt = |v: &f64| if x_max < 0.1 { format!("{:.0}k", v * 1e3) } else { format!("{v:.2}") };
    let x_desc = if x_max < 0.1 { "stream step (thousands)" } else { "stream step (millions)" };
    let span = y_hi - y_lo;
    let y_fmt = |v: &f64| match panel.column.measure {
        Measure::Success if (-1e-9..=1.0 + 1e-9).contains(v) => format!("{v:.1}"),
        Measure::Success => String::new(),
        Measure::Return if span >= 50.0 => format!("{v:.0}"),
        Measure::Return if span >= 5.0 => format!("{v:.1}"),
        Measure::Return => format!("{v:.2}"),
    };
    let y_desc = match panel.column.measure {
        Measure::Success => "success rate",
        Measure::Return => "mean return",
    };
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 21))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    for c in &panel.curves {
        let color = color_of(&c.row);
        let x = |s: u64| s as f64 / 1e6;
        // A success rate's band stays within [0, 1]; a return's is not bounded.
        let (lo, hi) = match panel.column.measure {
            Measure::Success => (0.0, 1.0),
            Measure::Return => (f64::NEG_INFINITY, f64::INFINITY),
        };
        let upper = c.points.iter().map(|p| (x(p.0), (p.1 + p.2).min(hi)));
        let lower = c.points.iter().rev().map(|p| (x(p.0), (p.1 - p.2).max(lo)));
        let band: Vec<(f64, f64)> = upper.chain(lower).collect();
        chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.16))))?;
        chart.draw_series(LineSeries::new(c.points.iter().map(|p| (x(p.0), p.1)), color.stroke_width(3)))?;
    }
    if let Some(b) = panel.boundary {
        let bx = b as f64 / 1e6;
        let style = ShapeStyle::from(&BLACK.mix(0.65)).stroke_width(2);
        chart.draw_series(DashedLineSeries::new(vec![(bx, y_lo), (bx, y_hi)], 9, 6, style))?;
        // Above y = 1 (above every return's band), where no curve or band can be, so the labels never
        // cover data.
        let grey = BLACK.mix(0.75);
        let label = |pos| TextStyle::from((FONT, 18).into_font()).color(&grey).pos(Pos::new(pos, VPos::Center));
        chart.draw_series([
            Text::new("warm start  ", (bx, label_y), label(HPos::Right)),
            Text::new("  adaptation", (bx, label_y), label(HPos::Left)),
        ])?;
    }
    Ok(())
}

/// The legend strip: each entry's line and label at the place [`legend_layout`] gave it.
fn draw_legend<DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    layout: &[(u32, i32, usize)],
    named: &[(String, RGBColor)],
) -> DrawResult<DB> {
    let legend_font = (FONT, LEGEND_FONT_SIZE).into_font();
    let legend_text = TextStyle::from(legend_font).pos(Pos::new(HPos::Left, VPos::Center));
    for &(line, x, i) in layout {
        let y = 30 + 40 * line as i32;
        let (label, color) = &named[i];
        legend.draw(&PathElement::new(vec![(x, y), (x + 40, y)], color.stroke_width(4)))?;
        legend.draw(&Text::new(label.clone(), (x + 50, y), legend_text.clone()))?;
    }
    Ok(())
}

/// The y range of a return panel and the height of its labels: its bands' extent, 5 % below and 15 %
/// above for the warm-start/adaptation labels (a flat curve gets ± 1).
fn return_range(panel: &Panel) -> (f64, f64, f64) {
    let points = panel.curves.iter().flat_map(|c| &c.points);
    let (lo, hi) =
        points.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.1 - p.2), hi.max(p.1 + p.2)));
    let (lo, hi) = if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (0.0, 0.0) };
    let span = if hi - lo > 1e-9 { hi - lo } else { 2.0 };
    let (lo, hi) = if hi - lo > 1e-9 { (lo, hi) } else { (lo - 1.0, hi + 1.0) };
    (lo - 0.05 * span, hi + 0.15 * span, hi + 0.08 * span)
}

/// `500k`, `1.5M`.
fn human_steps(s: u64) -> String {
    if s >= 1_000_000 {
        format!("{}M", s as f64 / 1e6)
    } else if s >= 1000 {
        format!("{}k", s as f64 / 1e3)
    } else {
        s.to_string()
    }
}

/// Draw the learning curves of `panels` into a PNG and an SVG.
pub fn plot_curves(panels: &[Panel], png: &Path, svg: &Path) -> anyhow::Result<()> {
    if panels.is_empty() {
        bail!("no learning runs to plot");
    }
    register_font()?;
    // The legend's height comes from the same wrap draw_figure computes.
    let (w, _, cols) = figure_size(panels.len(), 1);
    let named: Vec<(String, RGBColor)> = legend_entries(panels).into_iter().map(|(r, c)| (r.label, c)).collect();
    let lines = legend_layout(&named, w, &legend_text_width).iter().map(|(l, _, _)| l + 1).max();
    let (w, h, _) = figure_size(panels.len(), lines.unwrap_or(1));
    draw_figure(BitMapBackend::new(png, (w, h)).into_drawing_area(), panels, cols)
        .with_context(|| format!("writing {}", png.display()))?;
    draw_figure(SVGBackend::new(svg, (w, h)).into_drawing_area(), panels, cols)
        .with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::{external, record};
    use crate::report::{Tables, panels};

    #[test]
    fn two_experiments_in_one_cell_are_told_apart() {
        let mut a = record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.5, 0.5], false);
        let mut b = record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false);
        a.cfg.experiment = "obgd-lr1".into();
        b.cfg.experiment = "obgd-lr2".into();
        let runs = [a, b];
        let t = Tables::new(&runs);
        let labels: Vec<&str> = t.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["ObGD [obgd-lr1]", "ObGD [obgd-lr2]"]);
        // The curves keep them apart too (not averaged as two seeds), each with its own colour.
        let p = panels(&runs);
        let curves: Vec<(&str, f64)> = p[0].curves.iter().map(|c| (c.row.label.as_str(), c.points[4].1)).collect();
        assert_eq!(curves, [("ObGD [obgd-lr1]", 0.5), ("ObGD [obgd-lr2]", 0.1)]);
        let legend = legend_entries(&p);
        assert_eq!(legend.len(), 2);
        assert_ne!(legend[0].1, legend[1].1);
    }

    #[test]
    fn legend_wraps_and_centres() {
        let labels: Vec<(String, RGBColor)> = (0..5).map(|i| (format!("m{i}"), RGBColor(0, 0, 0))).collect();
        let l = legend_layout(&labels, 500, &|_| 100);
        // Each entry is 190 px wide: two fit in 460 px a line.
        assert_eq!(l.iter().map(|e| e.0).collect::<Vec<_>>(), [0, 0, 1, 1, 2]);
        assert_eq!(l[0].1, (500 - 380) / 2);
        assert_eq!(l[4].1, (500 - 190) / 2);
    }

    /// A return panel is drawn on the returns' own range, beside a success panel.
    #[test]
    fn return_panels_are_drawn_on_their_own_range() {
        let runs = [
            external("obgd", 0, &[-1200.0, -1000.0, -900.0, -700.0, -500.0], false),
            record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.5, 0.5], false),
        ];
        let p = panels(&runs);
        let ret = p.iter().find(|p| p.column.measure == Measure::Return).unwrap();
        let (lo, hi, label) = return_range(ret);
        assert!(lo < -1200.0 && hi > -500.0 && label > -500.0 && label < hi, "{lo} {hi} {label}");
        let dir = std::env::temp_dir().join(format!("streamrl-plot-return-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (png, svg) = (dir.join("c.png"), dir.join("c.svg"));
        plot_curves(&p, &png, &svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("mean return") && text.contains("success rate"), "both axes");
        assert!(text.contains("Success rate and return over the stream"), "the title names both");
        assert!(std::fs::metadata(&png).unwrap().len() > 0);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
