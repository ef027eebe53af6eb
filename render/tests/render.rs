//! Renderer tests on small scenes: the look (melanin darkens, a black fibre's highlight is
//! colourless), the camera mapping, scene errors, image files, and dual scattering against the
//! path-traced reference.

use melanin_render::image_io::{self, delta_e00, read_linear, Image};
use melanin_render::integrator::{render, RenderOutput};
use melanin_render::scene::{FitMelanin, Overrides, SceneFile};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_render_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small swatch (3 mm wide, 6 mm long, the Cycles swatch's layer depth) seen head-on by an
/// orthographic camera 7 mm high, lit from the upper right front.
fn swatch_scene(rho_e: f64, rho_p: f64, px: u32, spp: u32, mode: &str) -> Value {
    json!({
        "hair": { "swatch": { "seed": 3, "strands": 500, "points_per_strand": 13,
                              "root_x": [-1.5, 1.5], "root_y": 3.0, "span": 6.0, "span_jitter": 0.2 } },
        "regions": [ { "name": "all", "eumelanin": rho_e, "pheomelanin": rho_p } ],
        "camera": { "projection": "orthographic", "position": [0, 0, 100], "look_at": [0, 0, 0], "ortho_scale": 7.0 },
        "lights": [ { "direction": [0.3, 0.5, 1.0], "irradiance": [6.0, 6.0, 6.0] } ],
        "ambient": [0.2, 0.2, 0.2],
        "background": [0.0, 0.0, 0.0],
        "render": { "width": px, "height": px, "spp": spp, "mode": mode, "seed": 7 }
    })
}

fn scene_from(v: &Value, dir: &Path) -> SceneFile {
    SceneFile::parse(&v.to_string(), &dir.join("scene.json")).unwrap()
}

fn render_value(v: &Value) -> RenderOutput {
    let sf = scene_from(v, &std::env::temp_dir());
    let (scene, settings, _) = sf.build(&Overrides::default()).unwrap();
    render(&scene, &settings, &|_, _| {}).unwrap()
}

/// Mean over the central crop of the swatch image (x in [-1, 1] mm, y in [-2, 2] mm).
fn crop_mean(img: &Image) -> [f64; 3] {
    let s = img.width as f64 / 7.0;
    let px = |x: f64| ((x + 3.5) * s) as u32;
    let py = |y: f64| ((3.5 - y) * s) as u32;
    img.mean_rect(px(-1.0), py(2.0), px(1.0), py(-2.0))
}

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

#[test]
fn darker_eumelanin_gives_lower_mean_luminance() {
    let mut last = f64::INFINITY;
    for rho_e in [0.05, 0.15, 0.3, 0.6] {
        let out = render_value(&swatch_scene(rho_e, 0.05, 40, 4, "dual"));
        let y = luminance(crop_mean(&out.image));
        assert!(y.is_finite() && y > 0.0);
        assert!(y < last, "rho_e {rho_e}: luminance {y} not below {last}");
        last = y;
    }
}

#[test]
fn highlight_of_a_black_fibre_is_colourless() {
    // rho_e = 1: sigma_a = 33 (0.419, 0.697, 1.37) ~ (14, 23, 45) per radius, so TT, TRT and all
    // multiple scattering die inside the fibre and only the surface reflection R is left, which
    // has the light's colour. Ambient off so that only the white light is seen.
    let mut v = swatch_scene(1.0, 0.0, 40, 4, "dual");
    v["ambient"] = json!([0.0, 0.0, 0.0]);
    let out = render_value(&v);
    let mut px: Vec<[f64; 3]> = out
        .image
        .pixels
        .iter()
        .copied()
        .filter(|p| p.iter().sum::<f64>() > 0.0)
        .collect();
    px.sort_by(|a, b| luminance(*b).total_cmp(&luminance(*a)));
    assert!(px.len() > 100);
    // The brightest tenth: the highlight.
    let top = &px[..px.len() / 10];
    let m = top
        .iter()
        .fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]]);
    let mean = (m[0] + m[1] + m[2]) / 3.0;
    assert!(mean > 0.01, "no highlight: {m:?}");
    for c in 0..3 {
        assert!(
            (m[c] / 3.0 / mean * 3.0 - 1.0).abs() < 0.01,
            "highlight not grey: {m:?}"
        );
    }
    // And a blonde fibre's is not: its body colour (TT, TRT) is warm.
    let mut v = swatch_scene(0.1, 0.1, 40, 4, "dual");
    v["ambient"] = json!([0.0, 0.0, 0.0]);
    let c = crop_mean(&render_value(&v).image);
    assert!(c[0] > 1.3 * c[2], "blonde is not warm: {c:?}");
}

#[test]
fn orthographic_camera_maps_a_known_point_to_its_pixel() {
    // One vertical strand at x = 1.05, y from 2 to -2, in a 10 x 10 world-unit view of 100 x 100
    // px: column (1.05 + 5) / 10 * 100 = 60.5, the centre of pixel column 60.
    let dir = tmp_dir("ortho");
    let pts: Vec<[f64; 3]> = (0..5).map(|i| [1.05, 2.0 - i as f64, 0.0]).collect();
    let model = melanin_render::strands::HairModel {
        strands: vec![melanin_render::strands::Strand::new(
            pts.iter().map(|p| glam::DVec3::from_array(*p)).collect(),
            0.03,
        )],
    };
    melanin_render::hair_file::write_hair(dir.join("one.hair"), &model).unwrap();
    let v = json!({
        "hair": { "file": "one.hair" },
        "regions": [ { "name": "all", "eumelanin": 0.3 } ],
        "camera": { "projection": "orthographic", "position": [0, 0, 50], "look_at": [0, 0, 0], "ortho_scale": 10.0 },
        "lights": [ { "direction": [0, 0, 1], "irradiance": [1, 1, 1] } ],
        "render": { "width": 100, "height": 100, "spp": 16, "mode": "single" }
    });
    let sf = scene_from(&v, &dir);
    let (scene, settings, _) = sf.build(&Overrides::default()).unwrap();
    let out = render(&scene, &settings, &|_, _| {}).unwrap();
    // Row 50 (y = -0.05): covered only in column 60, by 2 r / pixel = 0.06 / 0.1 of its width.
    for x in 0..100 {
        let c = out.coverage[50 * 100 + x];
        if x == 60 {
            assert!((c - 0.6).abs() < 0.15, "coverage {c}");
        } else {
            assert_eq!(c, 0.0, "column {x}");
        }
    }
    // Rows: the strand spans y in [-2, 2] (+ radius): rows 30..=69 are covered, 25 and 75 not.
    assert!(out.coverage[30 * 100 + 60] > 0.0 && out.coverage[69 * 100 + 60] > 0.0);
    assert_eq!(out.coverage[25 * 100 + 60], 0.0);
    assert_eq!(out.coverage[75 * 100 + 60], 0.0);
    // t runs root (top, y = 2) to tip: at y = 0 it is 0.5.
    let t = out.t[50 * 100 + 60];
    assert!((t - 0.5125).abs() < 0.02, "t {t}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_scenes_are_errors_that_name_the_problem() {
    let dir = tmp_dir("bad");
    let base = swatch_scene(0.2, 0.1, 8, 1, "dual");
    // Unknown key, nested.
    let mut v = base.clone();
    v["camera"]["zoom"] = json!(2);
    let e = SceneFile::parse(&v.to_string(), &dir.join("s.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("zoom") && e.contains("s.json"), "{e}");
    // Unknown top-level key.
    let mut v = base.clone();
    v["lightz"] = json!([]);
    let e = SceneFile::parse(&v.to_string(), &dir.join("s.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lightz"), "{e}");
    // Missing hair file: the path is named.
    let mut v = base.clone();
    v["hair"] = json!({ "file": "nowhere/hair.hair" });
    let e = scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nowhere/hair.hair"), "{e}");
    // Negative spp.
    let mut v = base.clone();
    v["render"]["spp"] = json!(-4);
    let e = scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("render.spp") && e.contains("-4"), "{e}");
    // Bad mode, bad light, two hair sources, missing scalp texture.
    let mut v = base.clone();
    v["render"]["mode"] = json!("fast");
    assert!(scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string()
        .contains("mode"));
    let mut v = base.clone();
    v["lights"][0]["irradiance"] = json!([1, -1, 1]);
    assert!(scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string()
        .contains("lights[0].irradiance"));
    let mut v = base.clone();
    v["hair"]["head"] = json!({});
    assert!(scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string()
        .contains("exactly one"));
    let mut v = base.clone();
    v["scalp"] =
        json!({ "texture": "missing.png", "regions": [ { "name": "all", "colour": "#ff0000" } ] });
    let e = scene_from(&v, &dir)
        .build(&Overrides::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("missing.png"), "{e}");
    // Melanin out of range names the region.
    let mut v = base.clone();
    v["regions"][0]["eumelanin"] = json!(1.5);
    let e = SceneFile::parse(&v.to_string(), &dir.join("s.json"))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("1.5"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn exr_png_and_aov_files_are_written_and_readable() {
    let dir = tmp_dir("files");
    let out = render_value(&swatch_scene(0.2, 0.1, 24, 2, "dual"));
    let exr = dir.join("a.exr");
    let png = dir.join("a.png");
    image_io::write_image(&exr, &out.image).unwrap();
    image_io::write_image(&png, &out.image).unwrap();
    let e = read_linear(&exr).unwrap();
    let p = read_linear(&png).unwrap();
    assert_eq!((e.width, e.height, p.width, p.height), (24, 24, 24, 24));
    for i in 0..out.image.pixels.len() {
        for c in 0..3 {
            let v = out.image.pixels[i][c];
            assert!(
                (e.pixels[i][c] - v).abs() <= 1e-6 * (1.0 + v),
                "exr pixel {i}"
            );
            assert!((p.pixels[i][c] - v.min(1.0)).abs() < 0.01, "png pixel {i}");
        }
    }
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")),
        "no temporary file left"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fit_params_replace_region_melanin_and_warn_about_the_rest() {
    let dir = tmp_dir("fit");
    let fit = json!({
        "schema": "melanin-fit/1",
        "exposure": 1.0,
        "regions": {
            "all": { "eumelanin": { "t": [0, 1], "value": [0.5, 0.1], "std": [0.01, 0.01] },
                     "pheomelanin": { "t": [0.5], "value": [0.2], "std": [0.02] } },
            "fringe": { "eumelanin": { "t": [0], "value": [0.3], "std": [0] },
                        "pheomelanin": { "t": [0], "value": [0.0], "std": [0] } }
        }
    });
    let p = dir.join("fit.json");
    std::fs::write(&p, fit.to_string()).unwrap();
    let f = FitMelanin::load(&p).unwrap();
    let mut sf = scene_from(&swatch_scene(0.2, 0.1, 8, 1, "dual"), &dir);
    let w = sf.apply_fit(&f);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("fringe"));
    let r = &sf.spec.regions[0];
    assert!(
        (r.eumelanin.eval(0.0) - 0.5).abs() < 1e-12 && (r.eumelanin.eval(0.5) - 0.3).abs() < 1e-12
    );
    assert!((r.pheomelanin.eval(0.9) - 0.2).abs() < 1e-12);
    // A wrong schema or a bad curve is an error naming it.
    std::fs::write(
        &p,
        json!({ "schema": "other/2", "regions": {} }).to_string(),
    )
    .unwrap();
    assert!(FitMelanin::load(&p)
        .unwrap_err()
        .to_string()
        .contains("other/2"));
    std::fs::write(&p, json!({ "schema": "melanin-fit/1", "regions": { "a": { "eumelanin": { "t": [0, 1], "value": [0.1] }, "pheomelanin": { "t": [0], "value": [0] } } } }).to_string()).unwrap();
    assert!(FitMelanin::load(&p)
        .unwrap_err()
        .to_string()
        .contains("regions.a.eumelanin"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn renders_are_deterministic_for_a_seed() {
    let a = render_value(&swatch_scene(0.2, 0.1, 16, 2, "path"));
    let b = render_value(&swatch_scene(0.2, 0.1, 16, 2, "path"));
    assert_eq!(a.image, b.image);
}

/// Delta E00 between the crop means of a dual render and a path-traced render of the same
/// swatch with fibre `model`. `path_spp` path samples on `px` x `px` pixels.
fn dual_vs_path(
    model: &str,
    rho_e: f64,
    rho_p: f64,
    px: u32,
    dual_spp: u32,
    path_spp: u32,
) -> (f64, [f64; 3], [f64; 3]) {
    let scene = |spp, mode| {
        let mut v = swatch_scene(rho_e, rho_p, px, spp, mode);
        v["fiber"] = json!({ "model": model });
        v
    };
    let d = crop_mean(&render_value(&scene(dual_spp, "dual")).image);
    let p = crop_mean(&render_value(&scene(path_spp, "path")).image);
    (delta_e00(d, p), d, p)
}

/// The agreement of dual scattering with the path-traced reference, Delta E00 of the crop
/// means, per case: (name, fibre model, rho_e, rho_p, converged bound, fast bound). The fast
/// test uses 16 path samples on 24 x 24 px, whose noise (about 0.3 Delta E00) its bounds add.
/// With Chiang's fibre both modes shade the direct single scattering at the camera ray's offset
/// h across the fibre (the h that reflects the light toward the camera lies on the fibre's lit
/// side, which other fibres shadow less); the multiple scattering of `dual` is far-field.
const DUAL_VS_PATH: [(&str, &str, f64, f64, f64, f64); 6] = [
    ("blonde", "marschner", 0.07, 0.06, 1.5, 1.5),
    ("brown", "marschner", 0.2, 0.1, 0.8, 1.5),
    ("black", "marschner", 0.5, 0.05, 0.6, 1.0),
    ("blonde", "chiang", 0.07, 0.06, 0.8, 1.8),
    ("brown", "chiang", 0.2, 0.1, 0.8, 1.5),
    ("black", "chiang", 0.5, 0.05, 0.5, 1.2),
];

#[test]
fn dual_agrees_with_path_on_a_small_swatch_fast() {
    for (name, model, e, p, _, bound) in DUAL_VS_PATH {
        let (de, d, r) = dual_vs_path(model, e, p, 24, 16, 16);
        println!("{name} ({model}): dual {d:.4?} path {r:.4?} dE00 {de:.2}");
        assert!(
            de < bound,
            "{name} ({model}): Delta E00 {de:.2} (dual {d:?}, path {r:?})"
        );
    }
}

/// The converged statement: dual within the converged bounds of [`DUAL_VS_PATH`] of a
/// 1024-spp path reference on the crop means, for blonde, brown and black. About 2 minutes on 2 cores:
/// `cargo test --release -p melanin-render --test render -- --ignored --nocapture`.
#[test]
#[ignore = "slow (about 2 min on 2 cores, 1024-spp path references); the always-run _fast variant checks the same at 16 spp"]
fn dual_agrees_with_path_on_a_small_swatch_converged() {
    for (name, model, e, p, bound, _) in DUAL_VS_PATH {
        let (de, d, r) = dual_vs_path(model, e, p, 48, 64, 1024);
        println!("{name} ({model}): dual {d:.4?} path {r:.4?} dE00 {de:.2}");
        assert!(
            de < bound,
            "{name} ({model}): Delta E00 {de:.2} (dual {d:?}, path {r:?})"
        );
    }
}

/// The swatch under a uniform environment of radiance 1 alone (no light), background
/// `background`: the crop mean in `mode`.
fn environment_only(rho_e: f64, rho_p: f64, background: f64, mode: &str, spp: u32) -> [f64; 3] {
    let mut v = swatch_scene(rho_e, rho_p, 32, spp, mode);
    v["lights"] = json!([]);
    v["ambient"] = json!([1.0, 1.0, 1.0]);
    v["background"] = json!([background, background, background]);
    crop_mean(&render_value(&v).image)
}

/// Dual scattering's environment term against the path tracer. Hair of no absorption in a
/// white furnace (environment and background alike) must keep about the environment's
/// radiance: Zinke's series is not energy-conserving, and this swatch gives 0.81 (the path
/// tracer: exactly 1).
/// Light blonde under the environment alone, where the local backscatter is half the light:
/// 1.11 / 1.07 / 1.01 of the path tracer on this thin swatch (on the thick 2000-strand swatch
/// of the regression suite 1.02 / 0.99 / 0.98).
#[test]
fn dual_environment_term_agrees_with_path_on_light_hair() {
    let white = environment_only(0.0, 0.0, 1.0, "dual", 4);
    println!("white furnace: dual {white:.4?}");
    for c in white {
        assert!((0.7..=1.1).contains(&c), "white furnace: dual {white:?}");
    }
    let d = environment_only(0.07, 0.06, 0.0, "dual", 4);
    let p = environment_only(0.07, 0.06, 0.0, "path", 32);
    println!("blonde under the environment: dual {d:.4?} path {p:.4?}");
    for c in 0..3 {
        assert!(
            (d[c] / p[c] - 1.0).abs() < 0.15,
            "channel {c}: dual {d:?} against path {p:?}"
        );
    }
}
