//! End-to-end tests of `melanin render`: run the built binary on small scenes and on the
//! shipped examples, check files, exit codes and messages.

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn melanin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_melanin"))
        .args(args)
        .output()
        .expect("the melanin binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_cli_render_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small_scene(rho_e: f64) -> Value {
    json!({
        "hair": { "swatch": { "strands": 200, "points_per_strand": 9, "root_x": [-1, 1], "root_y": 2, "span": 4 } },
        "regions": [ { "name": "all", "eumelanin": rho_e, "pheomelanin": 0.05 } ],
        "camera": { "projection": "orthographic", "position": [0, 0, 50], "look_at": [0, 0, 0], "ortho_scale": 5 },
        "lights": [ { "direction": [0.3, 0.5, 1], "irradiance": [5, 5, 5] } ],
        "ambient": [0.2, 0.2, 0.2],
        "render": { "width": 24, "height": 24, "spp": 2 }
    })
}

fn write(dir: &Path, name: &str, v: &Value) -> String {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p.to_string_lossy().into_owned()
}

fn assert_clean_exit(o: &Output, code: i32) {
    let e = stderr(o);
    assert!(!e.contains("panicked"), "panic: {e}");
    assert_eq!(o.status.code(), Some(code), "stderr: {e}");
}

fn mean_png(p: &Path) -> f64 {
    let img = image::open(p).unwrap().to_rgb8();
    img.pixels()
        .map(|p| p.0.iter().map(|&v| v as f64).sum::<f64>())
        .sum::<f64>()
        / img.pixels().len() as f64
}

#[test]
fn renders_png_exr_and_aovs() {
    let dir = tmp_dir("ok");
    let scene = write(&dir, "s.json", &small_scene(0.2));
    let png = dir.join("out.png");
    let o = melanin(&["render", &scene, "-o", png.to_str().unwrap(), "--aov"]);
    assert_clean_exit(&o, 0);
    assert!(stderr(&o).contains("24 x 24 px"), "{}", stderr(&o));
    assert_eq!(image::open(&png).unwrap().to_rgb8().dimensions(), (24, 24));
    for aov in ["out.region.png", "out.t.exr", "out.coverage.exr"] {
        assert!(image::open(dir.join(aov)).is_ok(), "{aov}");
    }
    // The t AOV: -1 off the hair, in [0, 1] on it.
    let t = image::open(dir.join("out.t.exr")).unwrap().to_rgb32f();
    assert!(t
        .pixels()
        .all(|p| p[0] == -1.0 || (0.0..=1.0).contains(&p[0])));
    assert!(t.pixels().any(|p| p[0] >= 0.0));
    // EXR, with overrides, quietly.
    let exr = dir.join("out.exr");
    let o = melanin(&[
        "render",
        &scene,
        "-o",
        exr.to_str().unwrap(),
        "--mode",
        "single",
        "--spp",
        "1",
        "--width",
        "10",
        "--height",
        "8",
        "--quiet",
    ]);
    assert_clean_exit(&o, 0);
    assert!(stderr(&o).is_empty(), "--quiet printed: {}", stderr(&o));
    assert_eq!(image::open(&exr).unwrap().to_rgb32f().dimensions(), (10, 8));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_exits_2_and_names_it() {
    let dir = tmp_dir("bad");
    let out = dir.join("o.png");
    let out = out.to_str().unwrap();
    let mut v = small_scene(0.2);
    v["render"]["samples"] = json!(4);
    let o = melanin(&["render", &write(&dir, "a.json", &v), "-o", out]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("samples"), "{}", stderr(&o));
    let mut v = small_scene(0.2);
    v["hair"] = json!({ "file": "no_such.hair" });
    let o = melanin(&["render", &write(&dir, "b.json", &v), "-o", out]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("no_such.hair"), "{}", stderr(&o));
    let mut v = small_scene(0.2);
    v["render"]["spp"] = json!(-1);
    let o = melanin(&["render", &write(&dir, "c.json", &v), "-o", out]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("render.spp"), "{}", stderr(&o));
    let mut v = small_scene(0.2);
    v["render"]["shading"] = json!("per-pixel");
    let o = melanin(&["render", &write(&dir, "e.json", &v), "-o", out]);
    assert_clean_exit(&o, 2);
    assert!(
        stderr(&o).contains("render.shading") && stderr(&o).contains("per-fibre"),
        "{}",
        stderr(&o)
    );
    let good = write(&dir, "d.json", &small_scene(0.2));
    let o = melanin(&["render", &good, "-o", dir.join("o.jpg").to_str().unwrap()]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains(".png"), "{}", stderr(&o));
    let o = melanin(&["render", &good, "-o", out, "--spp", "0"]);
    assert_clean_exit(&o, 2);
    let o = melanin(&[
        "render",
        dir.join("missing.json").to_str().unwrap(),
        "-o",
        out,
    ]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("missing.json"), "{}", stderr(&o));
    let o = melanin(&[
        "render",
        &good,
        "-o",
        out,
        "--params",
        dir.join("nofit.json").to_str().unwrap(),
    ]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("nofit.json"), "{}", stderr(&o));
    assert!(!Path::new(out).exists(), "no output on error");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn params_take_the_melanin_from_a_fit() {
    let dir = tmp_dir("params");
    let scene = write(&dir, "s.json", &small_scene(0.05));
    let fit = json!({
        "schema": "melanin-fit/1",
        "regions": {
            "all": { "eumelanin": { "t": [0, 1], "value": [0.6, 0.6], "std": [0.01, 0.01] },
                     "pheomelanin": { "t": [0], "value": [0.0], "std": [0.0] } },
            "other": { "eumelanin": { "t": [0], "value": [0.1], "std": [0.0] },
                       "pheomelanin": { "t": [0], "value": [0.0], "std": [0.0] } }
        }
    });
    let fit = write(&dir, "fit.json", &fit);
    let a = dir.join("a.png");
    let b = dir.join("b.png");
    assert_clean_exit(
        &melanin(&["render", &scene, "-o", a.to_str().unwrap(), "--quiet"]),
        0,
    );
    let o = melanin(&[
        "render",
        &scene,
        "-o",
        b.to_str().unwrap(),
        "--params",
        &fit,
        "--quiet",
    ]);
    assert_clean_exit(&o, 0);
    assert!(
        stderr(&o).contains("warning") && stderr(&o).contains("other"),
        "{}",
        stderr(&o)
    );
    assert!(
        mean_png(&b) < 0.8 * mean_png(&a),
        "the fit's darker melanin did not darken: {} vs {}",
        mean_png(&b),
        mean_png(&a)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn shipped_examples_render() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let dir = tmp_dir("examples");
    for (name, strands_note) in [("swatch.json", "strands"), ("head.json", "strands")] {
        let out = dir.join(name.replace(".json", ".png"));
        let o = melanin(&[
            "render",
            data.join(name).to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--width",
            "32",
            "--height",
            "32",
            "--spp",
            "1",
        ]);
        assert_clean_exit(&o, 0);
        assert!(stderr(&o).contains(strands_note));
        assert!(mean_png(&out) > 5.0, "{name} rendered black");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn shading_key_selects_per_sample_or_per_fibre() {
    let dir = tmp_dir("shading");
    let mut px = Vec::new();
    for shading in ["per-sample", "per-fibre", "per-fibre-counts"] {
        let mut v = small_scene(0.2);
        v["render"]["shading"] = json!(shading);
        let out = dir.join(format!("{shading}.exr"));
        // One sample per pixel: the shadings are the same image.
        let o = melanin(&[
            "render",
            &write(&dir, &format!("{shading}.json"), &v),
            "-o",
            out.to_str().unwrap(),
            "--spp",
            "1",
            "--quiet",
        ]);
        assert_clean_exit(&o, 0);
        px.push(exr_pixels(&out));
    }
    assert_eq!(px[0], px[1]);
    assert_eq!(px[0], px[2]);
    assert!(px[0].iter().any(|&v| v > 0.0));
    std::fs::remove_dir_all(&dir).ok();
}

fn exr_pixels(p: &Path) -> Vec<f32> {
    image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgb32f()
        .into_raw()
}

/// `--explain` prints the plan before the work, and the render is that plan: a skipped ambient
/// is really not evaluated (the image equals a render of the scene with ambient 0 by hand,
/// planned alike), and
/// a plan that skips nothing renders exactly what the plain render does.
#[test]
fn explain_prints_the_plan_and_renders_exactly_it() {
    let dir = tmp_dir("explain");
    let mut weak = small_scene(0.2);
    weak["ambient"] = json!([0.0005, 0.0005, 0.0005]);
    let weak_path = write(&dir, "weak.json", &weak);
    let planned = dir.join("planned.exr");
    let o = melanin(&[
        "render",
        &weak_path,
        "-o",
        planned.to_str().unwrap(),
        "--explain",
    ]);
    assert_clean_exit(&o, 0);
    let e = stderr(&o);
    assert!(
        e.contains("plan (bound:") && e.contains("skip ambient") && e.contains("est. saving"),
        "{e}"
    );
    assert!(
        e.find("plan (bound:").unwrap() < e.find("planned.exr").unwrap(),
        "the plan comes before the render's summary: {e}"
    );
    assert!(
        String::from_utf8_lossy(&o.stdout).is_empty(),
        "--explain prints to stderr"
    );
    let mut off = weak.clone();
    off["ambient"] = json!([0, 0, 0]);
    // By hand: the same scene with ambient 0, planned the same way, so that every other
    // decision (a lobe the plan skips, such as a direct TT that leaves away from the camera)
    // is the same in both and the ambient is the only difference.
    let by_hand = dir.join("by_hand.exr");
    let o_off = melanin(&[
        "render",
        &write(&dir, "off.json", &off),
        "-o",
        by_hand.to_str().unwrap(),
        "--explain",
    ]);
    assert_clean_exit(&o_off, 0);
    let lobe_lines = |e: &str| -> Vec<String> {
        e.lines()
            .filter(|l| {
                l.contains("(direct)") || l.contains("scattering") || l.contains("backscatter")
            })
            .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .collect()
    };
    assert_eq!(
        lobe_lines(&e),
        lobe_lines(&stderr(&o_off)),
        "both plans decide the lobes alike"
    );
    let with_ambient = dir.join("with_ambient.exr");
    assert_clean_exit(
        &melanin(&[
            "render",
            &weak_path,
            "-o",
            with_ambient.to_str().unwrap(),
            "--quiet",
        ]),
        0,
    );
    let (a, b, c) = (
        exr_pixels(&planned),
        exr_pixels(&by_hand),
        exr_pixels(&with_ambient),
    );
    assert_eq!(
        a, b,
        "the planned render differs from the scene with ambient 0 by hand"
    );
    assert_ne!(
        a, c,
        "the weak ambient changes the image (else the test proves nothing)"
    );
    // The planner's bound: the skipped ambient changes the hair's mean radiance by <= 1%.
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    assert!(
        (mean(&c) - mean(&a)).abs() <= 0.01 * mean(&c),
        "skipping changed the mean by {} of {}",
        mean(&c) - mean(&a),
        mean(&c)
    );

    // Strong ambient, Marschner's fibre: the only skip is TT, which is exactly 0 under this
    // front light (Marschner's TT lobe has no root toward the camera; Chiang's logistic lobe is
    // small there but not 0), so the plan renders the plain render exactly; to stdout.
    let mut strong = small_scene(0.2);
    strong["fiber"] = json!({ "model": "marschner" });
    let strong = write(&dir, "strong.json", &strong);
    let (p, q) = (dir.join("p.exr"), dir.join("q.exr"));
    let o = melanin(&[
        "render",
        &strong,
        "-o",
        p.to_str().unwrap(),
        "--explain=stdout",
        "--quiet",
    ]);
    assert_clean_exit(&o, 0);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("keep ambient")
            && out.contains("above the bound")
            && out.contains("skip TT (direct)"),
        "{out}"
    );
    assert_clean_exit(
        &melanin(&["render", &strong, "-o", q.to_str().unwrap(), "--quiet"]),
        0,
    );
    assert_eq!(
        exr_pixels(&p),
        exr_pixels(&q),
        "a plan without skips must render the plain scene"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Culling: strands that neither appear in the image nor shadow it are not built, and the image
/// is the same as the full render's (no ambient, so culling is exact).
#[test]
fn plan_culls_strands_outside_the_view_without_changing_the_image() {
    let dir = tmp_dir("cull");
    let mut v = small_scene(0.2);
    v["ambient"] = json!([0, 0, 0]);
    // A camera zoomed on the left edge of the swatch (x in [-1, 1]); light from the camera.
    v["camera"] = json!({ "projection": "orthographic", "position": [-0.8, 0, 50], "look_at": [-0.8, 0, 0], "ortho_scale": 1.0 });
    v["lights"] = json!([{ "direction": [0, 0, 1], "irradiance": [5, 5, 5] }]);
    let scene = write(&dir, "zoom.json", &v);
    let (p, q) = (dir.join("p.exr"), dir.join("q.exr"));
    let o = melanin(&["render", &scene, "-o", p.to_str().unwrap(), "--plan"]);
    assert_clean_exit(&o, 0);
    let e = stderr(&o);
    assert!(
        !e.contains("plan (bound:"),
        "--plan alone prints no plan: {e}"
    );
    let kept: usize = e
        .split(" strands (")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{e}"));
    assert!(kept < 150, "only {kept} of 200 strands culled: {e}");
    assert_clean_exit(
        &melanin(&["render", &scene, "-o", q.to_str().unwrap(), "--quiet"]),
        0,
    );
    let (a, b) = (exr_pixels(&p), exr_pixels(&q));
    let dev = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    let peak = b.iter().copied().fold(0.0f32, f32::max);
    // The same to rounding: the culled BVH holds the same capsules in another order, and the
    // fibre's offset h at a hit (from the hit point, Chiang's per-offset shading) inherits the
    // rounding of the hit point.
    assert!(
        peak > 0.0 && dev <= 1e-4 * peak,
        "culled render differs by {dev} (peak {peak})"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn plan_flags_reject_bad_input() {
    let dir = tmp_dir("planbad");
    let scene = write(&dir, "s.json", &small_scene(0.2));
    let out = dir.join("o.png");
    let o = melanin(&[
        "render",
        &scene,
        "-o",
        out.to_str().unwrap(),
        "--bound",
        "2",
    ]);
    assert_clean_exit(&o, 2);
    assert!(stderr(&o).contains("bound"), "{}", stderr(&o));
    let o = melanin(&[
        "render",
        &scene,
        "-o",
        out.to_str().unwrap(),
        "--explain=stdlog",
    ]);
    assert_clean_exit(&o, 2);
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// `--aov` with `--plan`: the planned (culled) render writes the same AOVs as the plain one:
/// the region colours (from the scalp table or the palette), t and coverage.
#[test]
fn plan_writes_the_same_aovs_as_the_plain_render() {
    let dir = tmp_dir("planaov");
    let mut v = small_scene(0.2);
    v["ambient"] = json!([0, 0, 0]);
    v["regions"] = json!([
        { "name": "left", "eumelanin": 0.2, "pheomelanin": 0.05 },
        { "name": "right", "eumelanin": 0.4, "pheomelanin": 0.05 }
    ]);
    // A left | right scalp texture for the swatch's planar UVs (u along the root line).
    let mut tex = image::RgbImage::new(64, 4);
    for (x, _, p) in tex.enumerate_pixels_mut() {
        *p = if x < 32 {
            image::Rgb([10, 200, 30])
        } else {
            image::Rgb([200, 40, 90])
        };
    }
    tex.save(dir.join("scalp.png")).unwrap();
    v["scalp"] = json!({ "texture": "scalp.png", "regions": [ { "name": "left", "colour": "#0ac81e" }, { "name": "right", "colour": "#c8285a" } ] });
    v["camera"] = json!({ "projection": "orthographic", "position": [-0.5, 0, 50], "look_at": [-0.5, 0, 0], "ortho_scale": 1.5 });
    v["lights"] = json!([{ "direction": [0, 0, 1], "irradiance": [5, 5, 5] }]);
    let scene = write(&dir, "zoom.json", &v);
    let (p, q) = (dir.join("p.png"), dir.join("q.png"));
    let o = melanin(&[
        "render",
        &scene,
        "-o",
        p.to_str().unwrap(),
        "--plan",
        "--aov",
    ]);
    assert_clean_exit(&o, 0);
    let kept: usize = stderr(&o)
        .split(" strands (")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{}", stderr(&o)));
    assert!(
        kept < 200,
        "nothing culled: the test would not exercise the planned build"
    );
    assert_clean_exit(
        &melanin(&[
            "render",
            &scene,
            "-o",
            q.to_str().unwrap(),
            "--aov",
            "--quiet",
        ]),
        0,
    );
    let region = |n: &str| image::open(dir.join(n)).unwrap().to_rgb8().into_raw();
    let (a, b) = (region("p.region.png"), region("q.region.png"));
    assert_eq!(
        a, b,
        "the planned render's region AOV differs from the plain one"
    );
    let colours: std::collections::HashSet<[u8; 3]> =
        a.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert!(
        colours.contains(&[10, 200, 30]) && colours.contains(&[200, 40, 90]),
        "both scalp colours appear: {colours:?}"
    );
    for aov in ["t", "coverage"] {
        let (x, y) = (
            exr_pixels(&dir.join(format!("p.{aov}.exr"))),
            exr_pixels(&dir.join(format!("q.{aov}.exr"))),
        );
        let dev = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(dev <= 1e-5, "{aov} AOV differs by {dev}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
