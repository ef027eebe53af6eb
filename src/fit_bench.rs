//! `melanin bench --fit`: the fit command's per-stage wall seconds on the bench inputs, best of
//! N runs per stage.
//!
//! Cases: `data/bench_fit_spec.json` on the render of `data/bench_fit_scene.json` (1024 x 1024,
//! 2 regions x 4 knots, the ambient fitted), the same spec with `light: "auto"`, and the same
//! render upscaled to 4608 x 4608 (21 MP) and saved as an sRGB JPEG with the regions scaled
//! alike (the big-photo case). The inputs are generated into a scratch folder and removed
//! afterwards. Each run is the whole `melanin fit` pipeline in this process (decode, fibre
//! model, fit, strand re-render, quality, output), as `melanin fit --verbose` times it.
use crate::cli_error::CliError;
use crate::fit_cmd;
use clap::Parser;
use serde_json::{json, Value};
use std::path::Path;

/// Side of the big-photo case, px (4608^2 = 21.2 MP).
pub const BIG_SIDE: u32 = 4608;

/// Wraps the fit command's arguments for parsing them from a list.
#[derive(Parser, Debug)]
struct FitCli {
    #[command(flatten)]
    args: fit_cmd::Args,
}

/// One case's stages: (name, best wall seconds over the runs).
pub struct CaseTimes {
    pub name: String,
    pub stages: Vec<(String, f64)>,
}

/// Runs the cases `repeats` times each from the data folder `data`; `progress` gets a line per
/// step.
pub fn run(
    data: &Path,
    repeats: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<CaseTimes>, CliError> {
    let dir = std::env::temp_dir().join(format!("melanin-fit-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::failure(format!("{}: {e}", dir.display())))?;
    let out = cases(data, &dir, repeats, progress);
    // Scratch inputs only: nothing of the user's is there.
    let _ = std::fs::remove_dir_all(&dir);
    out
}

fn cases(
    data: &Path,
    dir: &Path,
    repeats: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<CaseTimes>, CliError> {
    let fail = |e: String| CliError::failure(e);
    let scene = data.join("bench_fit_scene.json");
    let spec_path = data.join("bench_fit_spec.json");
    let exr = dir.join("bench_fit.exr");
    progress("rendering the bench photo");
    let exe = std::env::current_exe().map_err(|e| fail(e.to_string()))?;
    let status = std::process::Command::new(&exe)
        .args(["render", "--quiet", "-o"])
        .arg(&exr)
        .arg(&scene)
        .status()
        .map_err(|e| fail(format!("{}: {e}", exe.display())))?;
    if !status.success() {
        return Err(fail(format!("rendering {} failed", scene.display())));
    }
    let spec: Value = serde_json::from_str(
        &std::fs::read_to_string(&spec_path)
            .map_err(|e| fail(format!("{}: {e}", spec_path.display())))?,
    )
    .map_err(|e| fail(format!("{}: {e}", spec_path.display())))?;

    let mut auto = spec.clone();
    auto["light"] = json!("auto");
    let auto_path = dir.join("auto.json");
    write(&auto_path, &auto)?;

    progress("writing the 21 MP JPEG");
    let big = dir.join("big.jpg");
    let scale = big_photo(&exr, &big)?;
    let mut big_spec = spec.clone();
    big_spec["photo"] = json!("big.jpg");
    scale_regions(&mut big_spec, scale);
    let big_path = dir.join("big.json");
    write(&big_path, &big_spec)?;

    let list: [(&str, &Path, Option<&Path>); 3] = [
        ("bench spec (ambient fitted)", &spec_path, Some(&exr)),
        ("bench spec, light \"auto\"", &auto_path, Some(&exr)),
        ("21 MP JPEG, 2 regions", &big_path, None),
    ];
    let mut out = Vec::new();
    for (name, spec, photo) in list {
        let mut best: Vec<(String, f64)> = Vec::new();
        for i in 0..repeats.max(1) {
            progress(&format!("{name}: run {} of {repeats}", i + 1));
            let mut argv: Vec<std::ffi::OsString> = vec!["fit".into(), spec.into()];
            argv.extend(["-o".into(), dir.join("fit.json").into_os_string()]);
            if let Some(p) = photo {
                argv.extend(["--photo".into(), p.as_os_str().to_owned()]);
            }
            argv.push("--quiet".into());
            let cli = FitCli::try_parse_from(argv).map_err(|e| fail(e.to_string()))?;
            let (_, stages) = fit_cmd::run_timed(cli.args)?;
            if best.is_empty() {
                best = stages;
            } else {
                for (b, s) in best.iter_mut().zip(&stages) {
                    b.1 = b.1.min(s.1);
                }
            }
        }
        out.push(CaseTimes {
            name: name.into(),
            stages: best,
        });
    }
    Ok(out)
}

/// Upscales the linear EXR at `src` to [`BIG_SIDE`] square (bilinear), encodes it as sRGB and
/// saves it as a JPEG at `dst`; returns the scale factor.
fn big_photo(src: &Path, dst: &Path) -> Result<f64, CliError> {
    let fail = |e: String| CliError::failure(format!("{}: {e}", src.display()));
    let img = image::open(src)
        .map_err(|e| fail(e.to_string()))?
        .to_rgb32f();
    let srgb = image::RgbImage::from_fn(img.width(), img.height(), |x, y| {
        let p = img.get_pixel(x, y).0;
        image::Rgb(p.map(|v| (encode_srgb(v) * 255.0).round() as u8))
    });
    let big = image::imageops::resize(
        &srgb,
        BIG_SIDE,
        BIG_SIDE,
        image::imageops::FilterType::Triangle,
    );
    let scale = BIG_SIDE as f64 / img.width() as f64;
    melanin_render::atomic_file::replace_with(dst, |tmp| {
        image::DynamicImage::ImageRgb8(big).save_with_format(tmp, image::ImageFormat::Jpeg)
    })
    .map_err(|e| fail(e.to_string()))?;
    Ok(scale)
}

/// The sRGB encoding of a linear value in [0, 1] (clamped).
fn encode_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Multiplies the spec's region rectangles (whole pixels), roots and tips by `s`.
fn scale_regions(spec: &mut Value, s: f64) {
    let Some(regions) = spec["regions"].as_array_mut() else {
        return;
    };
    let scale = |v: &mut Value, whole: bool| {
        if let Some(a) = v.as_array_mut() {
            for x in a.iter_mut() {
                if let Some(f) = x.as_f64() {
                    *x = if whole {
                        json!((f * s).round() as i64)
                    } else {
                        json!(f * s)
                    };
                }
            }
        }
    };
    for r in regions {
        if let Some(rects) = r["rects"].as_array_mut() {
            rects.iter_mut().for_each(|v| scale(v, true));
        }
        scale(&mut r["root"], false);
        scale(&mut r["tip"], false);
    }
}

fn write(path: &Path, v: &Value) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(v).map_err(|e| CliError::failure(e.to_string()))?;
    melanin_render::atomic_file::write_bytes(path, text.as_bytes())
        .map_err(|e| CliError::failure(format!("{}: {e}", path.display())))
}

/// The table: one row per stage, one column per case (blank where a case has no such stage).
pub fn table(cases: &[CaseTimes]) -> String {
    // Every case's stages in pipeline order: a stage only one case has goes after the stage
    // that precedes it there.
    let mut names: Vec<&str> = Vec::new();
    for c in cases {
        let mut at = 0;
        for (n, _) in &c.stages {
            match names.iter().position(|m| m == n) {
                Some(i) => at = i + 1,
                None => {
                    names.insert(at, n);
                    at += 1;
                }
            }
        }
    }
    let mut out = format!("{:<46}", "stage (best wall seconds)");
    for c in cases {
        out += &format!(" {:>30}", c.name);
    }
    out += "\n";
    for n in names {
        out += &format!("{n:<46}");
        for c in cases {
            match c.stages.iter().find(|s| s.0 == n) {
                Some(s) => out += &format!(" {:>30.3}", s.1),
                None => out += &format!(" {:>30}", ""),
            }
        }
        out += "\n";
    }
    out
}

/// The report as JSON (schema melanin-fit-bench/1): per case its stages and seconds.
pub fn report(cases: &[CaseTimes], repeats: usize) -> Value {
    json!({
        "schema": "melanin-fit-bench/1",
        "repeats": repeats,
        "cases": cases.iter().map(|c| json!({
            "name": c.name,
            "stages": c.stages.iter().map(|(n, s)| json!({"stage": n, "seconds": s})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}
