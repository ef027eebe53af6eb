//! The curves plot (`--plot OUT.png`): rho_e(t) and rho_p(t) per region with +-1 std bands,
//! knots marked, the observed t-range shaded. Drawn with plotters into a buffer, saved with the
//! image crate (plotters' own encoder would pull a second image crate).
use crate::error::OutputError;
use crate::fit::FitState;
use crate::objective::curve;
use crate::photo::save_atomic;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");

/// Registers the embedded DejaVu Sans as "sans-serif" (plotters panics on text without one).
pub fn register_font() -> Result<(), OutputError> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(OutputError::Font)
    }
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Writes the curves plot.
pub fn write_plot(state: &FitState, path: &std::path::Path) -> Result<(), OutputError> {
    register_font()?;
    let (w, h) = (1000u32, 480u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, _) = root.split_vertically(h - 24);
        let panels = top.split_evenly((1, 2));
        for (pi, (panel, title)) in panels
            .iter()
            .zip(["eumelanin rho_e(t)", "pheomelanin rho_p(t)"])
            .enumerate()
        {
            let ymax = state
                .regions
                .iter()
                .flat_map(|r| {
                    let (v, s) = if pi == 0 {
                        (&r.rho_e, &r.std_e)
                    } else {
                        (&r.rho_p, &r.std_p)
                    };
                    v.iter().zip(s).map(|(a, b)| (a + b.min(0.3)).min(1.0))
                })
                .fold(0.05f64, f64::max)
                * 1.1;
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0f64..1.0f64, 0.0f64..ymax.min(1.0))?;
            chart
                .configure_mesh()
                .x_desc("t (root 0 -> tip 1)")
                .y_desc("rho")
                .label_style(("sans-serif", 13))
                .draw()?;
            for (r, reg) in state.regions.iter().enumerate() {
                let col = COLOURS[r % COLOURS.len()];
                let (v, s) = if pi == 0 {
                    (&reg.rho_e, &reg.std_e)
                } else {
                    (&reg.rho_p, &reg.std_p)
                };
                let n = 101;
                let ts: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
                let lo: Vec<f64> = v.iter().zip(s).map(|(a, b)| (a - b).max(0.0)).collect();
                let hi: Vec<f64> = v.iter().zip(s).map(|(a, b)| (a + b).min(1.0)).collect();
                let mut band: Vec<(f64, f64)> = ts.iter().map(|&t| (t, curve(&hi, t))).collect();
                band.extend(ts.iter().rev().map(|&t| (t, curve(&lo, t))));
                chart.draw_series(std::iter::once(Polygon::new(band, col.mix(0.18))))?;
                // Observed t-range: a thick line along the bottom.
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(reg.t_min, ymax * 0.01), (reg.t_max, ymax * 0.01)],
                    col.stroke_width(5),
                )))?;
                chart
                    .draw_series(LineSeries::new(
                        ts.iter().map(|&t| (t, curve(v, t))),
                        col.stroke_width(2),
                    ))?
                    .label(reg.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                    });
                let kts = reg.knots_t.clone();
                chart.draw_series(
                    kts.iter()
                        .zip(v.iter())
                        .map(|(&t, &y)| Circle::new((t, y), 4, col.filled())),
                )?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()?;
        }
        root.draw(&Text::new(
            "bands: +-1 std (Gauss-Newton); dots: knots; bar at the bottom: observed t-range",
            (12, h as i32 - 16),
            ("sans-serif", 12).into_font().color(&BLACK),
        ))?;
        root.present()?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or(OutputError::Buffer("plot"))?;
    save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )
}
