//! The bench report drawn: time against error on log axes.
use super::*;

/// Tick values 1, 2, 5 x 10^k inside [lo, hi] (a log axis spanning less than a decade would
/// otherwise get no label).
pub(super) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut v = Vec::new();
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return v;
    }
    for d in lo.log10().floor() as i32..=hi.log10().ceil() as i32 {
        for m in [1.0, 2.0, 5.0] {
            let x = m * 10f64.powi(d);
            if x >= lo && x <= hi {
                v.push(x);
            }
        }
    }
    v
}

/// The plot: one panel per side (render: mean Delta E00, fit: largest rho difference) against
/// wall seconds, both logarithmic; every setting a labelled dot, the Pareto front a line.
pub fn write_plot(rep: &BenchReport, path: &Path) -> Result<(), EvalError> {
    use plotters::prelude::*;
    melanin_fitting::plot::register_font()?;
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let (main, foot) = root.split_vertically(h - 60);
        let panels = main.split_evenly((1, 2));
        let mut crowded: Vec<String> = Vec::new();
        for (panel, side) in panels.iter().zip(["render", "fit"]) {
            // The main scene of each side (the first scene listed).
            let Some(first) = rep.rows.iter().find(|r| r.side == side) else {
                continue;
            };
            let scene = first.scene.clone();
            let rows: Vec<&Row> = rep
                .rows
                .iter()
                .filter(|r| {
                    r.side == side && r.scene == scene && !r.runs.is_empty() && r.error.is_finite()
                })
                .collect();
            if rows.is_empty() {
                continue;
            }
            let min_err = rows
                .iter()
                .map(|r| r.error)
                .filter(|&e| e > 0.0)
                .fold(f64::INFINITY, f64::min);
            let floor = if min_err.is_finite() {
                min_err / 3.0
            } else {
                1e-3
            };
            let (mut x0, mut x1) = (f64::INFINITY, 0.0f64);
            let mut y1: f64 = floor * 10.0;
            for r in &rows {
                x0 = x0.min(r.seconds);
                x1 = x1.max(r.seconds);
                y1 = y1.max(r.error);
            }
            let (x0, x1) = (x0 * 0.7, x1 * 1.5);
            let title = if side == "render" {
                format!("render ({scene}): mean Delta E00 vs reference")
            } else {
                format!("fit ({scene}): max |rho - reference|")
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 20))
                .margin(14)
                .x_label_area_size(44)
                .y_label_area_size(64)
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                    (floor..y1 * 2.0)
                        .log_scale()
                        .with_key_points(log_ticks(floor, y1 * 2.0)),
                )?;
            chart
                .configure_mesh()
                .x_desc("wall seconds (median)")
                .y_desc(if side == "render" { "Delta E00" } else { "rho" })
                .x_labels(8)
                .y_labels(8)
                .x_label_formatter(&|v| {
                    if *v >= 1.0 {
                        format!("{v:.1}")
                    } else {
                        format!("{v:.3}")
                    }
                })
                .y_label_formatter(&|v| {
                    if *v >= 1.0 {
                        format!("{v:.1}")
                    } else {
                        format!("{v:.3}")
                    }
                })
                .label_style(("sans-serif", 13))
                .draw()?;
            let mut front: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.pareto || r.reference)
                .map(|r| (r.seconds, r.error.max(floor)))
                .collect();
            front.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart.draw_series(LineSeries::new(
                front,
                RGBColor(214, 39, 40).stroke_width(2),
            ))?;
            let colour = |f: &str| match f {
                "reference" => RGBColor(0, 0, 0),
                "default" => RGBColor(214, 39, 40),
                "spp" => RGBColor(31, 119, 180),
                "table" => RGBColor(44, 160, 44),
                "terms" | "plan" => RGBColor(148, 103, 189),
                "surrogate" => RGBColor(31, 119, 180),
                "downsample" | "resolution" => RGBColor(255, 127, 14),
                _ => RGBColor(23, 190, 207),
            };
            // Labels placed greedily without overlap (points with equal time and error are
            // common: settings that change nothing measurable); a label with no free place is
            // listed under the plot instead.
            let mut placed: Vec<(i32, i32, i32, i32)> = rows
                .iter()
                .map(|r| {
                    let (x, y) = chart.backend_coord(&(r.seconds, r.error.max(floor)));
                    (x - 5, y - 5, x + 5, y + 5)
                })
                .collect();
            let mut order: Vec<&&Row> = rows.iter().collect();
            order.sort_by(|a, b| {
                (b.pareto || b.reference)
                    .cmp(&(a.pareto || a.reference))
                    .then(a.seconds.total_cmp(&b.seconds))
            });
            for r in order {
                let c = colour(r.family);
                let p = (r.seconds, r.error.max(floor));
                chart.draw_series(std::iter::once(Circle::new(p, 5, c.filled())))?;
                let label: String = if r.reference {
                    "reference".into()
                } else {
                    r.setting
                        .split(',')
                        .next()
                        .unwrap_or("")
                        .chars()
                        .take(34)
                        .collect()
                };
                let (px, py) = chart.backend_coord(&p);
                let lw = 6 * label.chars().count() as i32;
                let free = |x0: i32, y0: i32| {
                    !placed
                        .iter()
                        .any(|&(a, b, c2, d)| x0 < c2 && x0 + lw > a && y0 < d && y0 + 12 > b)
                };
                let mut spot = None;
                'find: for dx in [7, -7 - lw] {
                    for dy in [-6, 6, -18, 18, -30, 30] {
                        if free(px + dx, py + dy) {
                            spot = Some((dx, dy));
                            break 'find;
                        }
                    }
                }
                match spot {
                    Some((dx, dy)) => {
                        placed.push((px + dx, py + dy, px + dx + lw, py + dy + 12));
                        let font = ("sans-serif", 11).into_font().color(&c);
                        chart.draw_series(std::iter::once(
                            EmptyElement::at(p) + Text::new(label, (dx, dy), font),
                        ))?;
                    }
                    None => crowded.push(format!("{label} ({:.2} s, {:.3})", r.seconds, r.error)),
                }
            }
        }
        if !crowded.is_empty() {
            let mut line = String::from("unlabelled (overlapping): ");
            line += &crowded.join("; ");
            let line: String = line.chars().take(230).collect();
            foot.draw(&Text::new(
                line,
                (14, 30),
                ("sans-serif", 12).into_font().color(&BLACK),
            ))?;
        }
        foot.draw(&Text::new(
            "red line: Pareto front; errors of 0 (the reference) drawn at the bottom; times are medians of the repeats; the other scenes are in the table",
            (14, 10),
            ("sans-serif", 12).into_font().color(&BLACK),
        ))?;
        root.present()?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| EvalError::Write("plot buffer size".into()))?;
    Ok(melanin_fitting::photo::save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )?)
}
