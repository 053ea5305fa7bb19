//! PNG figures: line charts with a band for the spread over seeds, and scatter panels,
//! drawn with plotters into an RGB buffer and encoded with `png`. Text uses egui's
//! bundled Ubuntu Light font, so no system font is needed.

use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The paper's models in one fixed colour each, so every figure agrees.
pub fn model_color(name: &str) -> RGBColor {
    match name {
        "ppo" => RGBColor(31, 119, 180),
        "ppo-cma" => RGBColor(148, 103, 189),
        "bc" => RGBColor(140, 86, 75),
        "gail" => RGBColor(44, 160, 44),
        "iadrl" => RGBColor(255, 127, 14),
        "ppo-cma-gail" => RGBColor(214, 39, 40),
        _ => RGBColor(100, 100, 100),
    }
}

/// One curve: a mean and, optionally, a band (low, high) around it.
#[derive(Clone, Debug)]
pub struct Curve {
    pub label: String,
    pub color: RGBColor,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub band: Option<(Vec<f64>, Vec<f64>)>,
}

/// Points of one colour (the toy's sampled actions).
#[derive(Clone, Debug)]
pub struct Dots {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// One chart of a figure.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Plot log10(y) and label the ticks with y (values ≤ 0 are drawn at the floor).
    pub log_y: bool,
    pub curves: Vec<Curve>,
    pub dots: Vec<Dots>,
    /// Fixed ranges (default: the data's).
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

/// The smallest value a log-scale panel shows.
const LOG_FLOOR: f64 = 1e-2;

fn register_fonts() {
    static FONTS: Once = Once::new();
    FONTS.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            plotters::style::register_font("sans-serif", style, epaint_default_fonts::UBUNTU_LIGHT)
                .unwrap_or_else(|_| panic!("the bundled Ubuntu Light font parses"));
        }
    });
}

/// Draws `panels` side by side in a `width` × `height` PNG at `path`.
pub fn write_png(path: &Path, width: u32, height: u32, panels: &[Panel]) -> Result<(), String> {
    register_fonts();
    let mut pixels = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        let err = |e: DrawingAreaErrorKind<_>| format!("{}: cannot draw: {e}", path.display());
        root.fill(&WHITE).map_err(err)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (panel, area) in panels.iter().zip(&areas) {
            draw_panel(panel, area).map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    encode_png(path, width, height, &pixels)
}

fn encode_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| format!("cannot write {}: {e}", path.display());
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| fail(&e))?;
    writer.write_image_data(rgb).map_err(|e| fail(&e))?;
    writer.finish().map_err(|e| fail(&e))
}

/// A value as the panel plots it.
fn plotted(panel: &Panel, y: f64) -> f64 {
    if panel.log_y {
        y.max(LOG_FLOOR).log10()
    } else {
        y
    }
}

/// The data's extent along both axes, padded a little; (0, 1) where there is no data.
fn extent(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for c in &panel.curves {
        xs.extend(&c.x);
        ys.extend(c.y.iter().map(|y| plotted(panel, *y)));
        if let Some((lo, hi)) = &c.band {
            ys.extend(lo.iter().chain(hi).map(|y| plotted(panel, *y)));
        }
    }
    for d in &panel.dots {
        xs.extend(d.points.iter().map(|p| p.0));
        ys.extend(d.points.iter().map(|p| plotted(panel, p.1)));
    }
    let span = |v: &[f64]| {
        let finite = v.iter().copied().filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo < 1e-9 {
            let pad = (0.05 * lo.abs()).max(0.5);
            (lo - pad, hi + pad)
        } else {
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        }
    };
    let x = panel.x_range.unwrap_or_else(|| span(&xs));
    let y = panel
        .y_range
        .map(|(lo, hi)| (plotted(panel, lo), plotted(panel, hi)))
        .unwrap_or_else(|| span(&ys));
    (x, y)
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let ((x0, x1), (mut y0, mut y1)) = extent(panel);
    // A log panel spans whole decades and puts one tick on each.
    let mut y_ticks_count = 10;
    if panel.log_y {
        (y0, y1) = (y0.floor(), y1.ceil().max(y0.floor() + 1.0));
        y_ticks_count = ((y1 - y0) as usize + 1).min(10);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let log_y = panel.log_y;
    let y_ticks = move |v: &f64| {
        if log_y {
            format_number(10f64.powf(*v))
        } else {
            format_number(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .y_labels(y_ticks_count)
        .x_label_formatter(&|v| format_number(*v))
        .y_label_formatter(&y_ticks)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    if panel.curves.iter().all(|c| c.y.is_empty()) && panel.dots.iter().all(|d| d.points.is_empty())
    {
        chart.draw_series(std::iter::once(Text::new(
            "no data: the study has no run (or no finished episode) of this model",
            (x0 + 0.04 * (x1 - x0), 0.5 * (y0 + y1)),
            ("sans-serif", 17),
        )))?;
    }
    for curve in &panel.curves {
        if let Some((lo, hi)) = &curve.band {
            let mut outline: Vec<(f64, f64)> = curve
                .x
                .iter()
                .zip(hi)
                .map(|(x, y)| (*x, plotted(panel, *y)))
                .collect();
            outline.extend(
                curve
                    .x
                    .iter()
                    .zip(lo)
                    .rev()
                    .map(|(x, y)| (*x, plotted(panel, *y))),
            );
            chart.draw_series(std::iter::once(Polygon::new(
                outline,
                curve.color.mix(0.18).filled(),
            )))?;
        }
    }
    for curve in &panel.curves {
        let color = curve.color;
        let points = curve
            .x
            .iter()
            .zip(&curve.y)
            .map(|(x, y)| (*x, plotted(panel, *y)));
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))?
            .label(&curve.label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(3)));
    }
    for dots in &panel.dots {
        let color = dots.color;
        chart
            .draw_series(
                dots.points.iter().map(|(x, y)| {
                    Circle::new((*x, plotted(panel, *y)), 2, color.mix(0.7).filled())
                }),
            )?
            .label(&dots.label)
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, color.filled()));
    }
    let labelled = panel.curves.iter().any(|c| !c.label.is_empty())
        || panel.dots.iter().any(|d| !d.label.is_empty());
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// A tick label: few digits, thousands as k.
fn format_number(v: f64) -> String {
    let a = v.abs();
    if a < 1e-9 {
        return "0".into();
    }
    if a >= 10_000.0 {
        // 19.5k stays 19.5k: ticks of a narrow range must not all read 20k.
        let k = v / 1000.0;
        if (k - k.round()).abs() < 1e-6 {
            format!("{k:.0}k")
        } else {
            format!("{k:.1}k")
        }
    } else if a >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// TensorBoard's smoothing: an exponential moving average with weight `w`, debiased at
/// the start (as TensorBoard's slider, whose default is 0.6).
pub fn smooth(values: &[f64], w: f64) -> Vec<f64> {
    let mut last = 0.0;
    let mut weight = 0.0;
    values
        .iter()
        .map(|v| {
            last = last * w + (1.0 - w) * v;
            weight = weight * w + (1.0 - w);
            last / weight
        })
        .collect()
}

/// Mean and the mean ± one standard deviation across runs, index by index, over the
/// indices every run has.
pub fn across_runs(runs: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = runs.iter().map(Vec::len).min().unwrap_or(0);
    let mut mean = Vec::with_capacity(n);
    let mut lo = Vec::with_capacity(n);
    let mut hi = Vec::with_capacity(n);
    for i in 0..n {
        let column: Vec<f64> = runs.iter().map(|r| r[i]).collect();
        let (m, s) = mean_std(&column);
        mean.push(m);
        lo.push(m - s);
        hi.push(m + s);
    }
    (mean, lo, hi)
}

/// Mean and population standard deviation (0 for fewer than two values; NaN for none).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_of_a_narrow_range_of_thousands_stay_distinct() {
        let labels: Vec<String> = [19_000.0, 19_500.0, 20_000.0, 20_500.0, 21_000.0]
            .iter()
            .map(|v| format_number(*v))
            .collect();
        assert_eq!(labels, ["19k", "19.5k", "20k", "20.5k", "21k"]);
        assert_eq!(format_number(-2_210.0), "-2210");
        assert_eq!(format_number(0.25), "0.25");
    }

    #[test]
    fn smoothing_is_debiased_and_follows_a_constant_exactly() {
        for v in smooth(&[3.0, 3.0, 3.0], 0.9) {
            assert!((v - 3.0).abs() < 1e-12, "{v}");
        }
        let s = smooth(&[0.0, 10.0], 0.5);
        // Debiased: (0.25·0 + 0.5·10) / (0.25 + 0.5).
        assert!((s[1] - 5.0 / 0.75).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn the_spread_across_runs_covers_the_common_length() {
        let (m, lo, hi) = across_runs(&[vec![1.0, 2.0, 9.0], vec![3.0, 4.0]]);
        assert_eq!(m, vec![2.0, 3.0]);
        assert_eq!(lo, vec![1.0, 2.0]);
        assert_eq!(hi, vec![3.0, 4.0]);
    }

    #[test]
    fn a_figure_is_a_png_of_the_asked_size() {
        let dir = std::env::temp_dir().join(format!("agvuav-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.png");
        let curve = Curve {
            label: "ppo".into(),
            color: model_color("ppo"),
            x: vec![0.0, 1.0, 2.0],
            y: vec![0.5, 0.0, 2.0],
            band: Some((vec![0.1, 0.0, 1.0], vec![1.0, 0.5, 3.0])),
        };
        let panel = Panel {
            title: "t".into(),
            log_y: true,
            curves: vec![curve],
            ..Panel::default()
        };
        write_png(&path, 640, 360, &[panel.clone(), panel]).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (640, 360));
        std::fs::remove_dir_all(&dir).ok();
    }
}
