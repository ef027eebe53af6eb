//! End-to-end tests of `melanin fit`: the bundled example (the README's main command) writes
//! FIT.json (schema melanin-fit/1), compare.png and curves.png; the flag form works; bad specs
//! exit with code 2, a message naming the key, no output file and no panic.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn melanin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_melanin"))
        .args(args)
        .output()
        .expect("the melanin binary runs")
}

fn repo(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(p)
        .display()
        .to_string()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_cli_fit_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bundled_example_writes_fit_compare_and_curves() {
    let (fit, cmp, plot) = (tmp("FIT.json"), tmp("compare.png"), tmp("curves.png"));
    let o = melanin(&[
        "fit",
        &repo("data/fit_example.json"),
        "-o",
        fit.to_str().unwrap(),
        "--compare",
        cmp.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        o.stdout.is_empty(),
        "--quiet printed {:?}",
        String::from_utf8_lossy(&o.stdout)
    );
    let text = std::fs::read_to_string(&fit).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["schema"], "melanin-fit/1");
    // The shared reader of the melanin curves reads back exactly what was written.
    let curves = melanin_physics::fit_file::FitCurves::parse(&text).unwrap();
    let back = serde_json::to_value(&curves).unwrap();
    assert_eq!(back["schema"], v["schema"]);
    let written = v["regions"].as_object().unwrap();
    assert_eq!(curves.regions.len(), written.len());
    for (name, r) in written {
        for key in ["eumelanin", "pheomelanin"] {
            assert_eq!(back["regions"][name][key], r[key], "{name}.{key}");
        }
    }
    let r = &v["regions"]["swatch"];
    for key in ["eumelanin", "pheomelanin"] {
        assert_eq!(r[key]["t"].as_array().unwrap().len(), 2);
        assert_eq!(r[key]["value"].as_array().unwrap().len(), 2);
        assert_eq!(r[key]["std"].as_array().unwrap().len(), 2);
    }
    // The example photo was rendered with rho_e 0.15 -> 0.07 and rho_p 0.06 (data/photos).
    let e: Vec<f64> = r["eumelanin"]["value"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let p: Vec<f64> = r["pheomelanin"]["value"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (e[0] - 0.15).abs() < 0.02 && (e[1] - 0.07).abs() < 0.02,
        "{e:?}"
    );
    assert!(p.iter().all(|x| (x - 0.06).abs() < 0.02), "{p:?}");
    // sigma_a at the knots is the absorption formula of the fitted amounts.
    let s = r["sigma_a"]["rgb"][0].as_array().unwrap()[0]
        .as_f64()
        .unwrap();
    let want = 33.0 * (e[0] * e[0] * 0.419 + p[0] * p[0] * 0.187);
    assert!((s - want).abs() < 1e-4 * want.max(1e-3), "{s} vs {want}");
    for key in ["pbrt", "blender"] {
        assert!(r[key].is_object(), "{key}");
    }
    assert_eq!(v["exposure"]["source"], "reference");
    assert_eq!(v["white_balance"].as_array().unwrap().len(), 3);
    for key in ["loss", "iterations", "seconds"] {
        assert!(v[key].is_number(), "{key}");
    }
    assert!(v["quality"]["delta_e00_per_pixel_mean"].as_f64().unwrap() >= 0.0);
    assert!(v["warnings"].is_array());
    // The fibre the fit used, every key present (the spec gives none: the default model).
    assert_eq!(v["fiber"]["model"], "chiang");
    assert_eq!(v["fiber"]["eta"], 1.55);
    // The region-mean colour of the strand re-render matches the photo's (measured 0.52; the
    // bound on the re-render itself is tested in tests/fit_rerender.rs).
    let q = &v["quality"]["regions"]["swatch"];
    let de = q["delta_e00_mean_colour"].as_f64().unwrap();
    assert!((0.0..1.0).contains(&de), "{q}");
    assert!(
        q["delta_e00_per_pixel_mean"].as_f64().unwrap() >= 0.0,
        "{q}"
    );
    let img = image::open(&plot).expect("a readable PNG");
    assert!(img.width() > 300 && img.height() > 200);
    compare_layout(&cmp);
}

/// The example's comparison image: one row (one region) of four columns, each the narrowest
/// column since the region's panel (112 x 256 px scaled to the panel height) is narrower; the
/// strand re-render shows strand texture like the photo's, and the two mean-colour patches
/// agree.
fn compare_layout(cmp: &Path) {
    use melanin_fitting::compare::{COLUMNS, FOOTER, LABEL_H, MARGIN, MIN_COLUMN, PANEL_H};
    let img = image::open(cmp).expect("a readable PNG").to_rgb8();
    assert_eq!(COLUMNS, 4);
    assert_eq!(
        (img.width() as usize, img.height() as usize),
        (
            COLUMNS * MIN_COLUMN + (COLUMNS + 1) * MARGIN,
            PANEL_H + LABEL_H + 2 * MARGIN + FOOTER
        )
    );
    // Grey levels of a panel's pixels: the panels start MARGIN + LABEL_H from the top, column
    // c at MARGIN + c (MIN_COLUMN + MARGIN); the region's panel is 114 x 260 px.
    let panel = |c: usize| -> Vec<f64> {
        let x0 = MARGIN + c * (MIN_COLUMN + MARGIN);
        let y0 = MARGIN + LABEL_H;
        let mut v = Vec::new();
        for y in y0..y0 + PANEL_H {
            for x in x0..x0 + 114 {
                let p = img.get_pixel(x as u32, y as u32).0;
                v.push((p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0);
            }
        }
        v
    };
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        (m, sd)
    };
    let (photo, rerender) = (stats(&panel(0)), stats(&panel(1)));
    eprintln!("grey mean / std: photo {photo:?}, re-render {rerender:?}");
    assert!(
        (photo.0 - rerender.0).abs() < 10.0 && rerender.1 > 0.5 * photo.1,
        "grey mean / std: photo {photo:?}, re-render {rerender:?}"
    );
    // The patches: 110 px squares 22 px below the panels' top in column 2.
    let x0 = MARGIN + 2 * (MIN_COLUMN + MARGIN);
    let y = (MARGIN + LABEL_H + 22 + 55) as u32;
    let a = img.get_pixel((x0 + 55) as u32, y).0;
    let b = img.get_pixel((x0 + 110 + MARGIN + 55) as u32, y).0;
    assert!(
        a.iter().zip(&b).all(|(p, q)| p.abs_diff(*q) <= 4) && a != [255; 3],
        "patches {a:?} {b:?}"
    );
}

#[test]
fn an_unwritable_compare_exits_1_and_writes_nothing() {
    let dir = tmp("unwritable_compare");
    std::fs::create_dir_all(&dir).unwrap();
    let fit = dir.join("FIT.json");
    // A compare image in a folder that does not exist.
    let missing = dir.join("no_such_dir").join("compare.png");
    let o = melanin(&[
        "fit",
        &repo("data/fit_example.json"),
        "-o",
        fit.to_str().unwrap(),
        "--compare",
        missing.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("compare.png"), "{}", stderr(&o));
    assert!(!dir.join("no_such_dir").exists());
    assert!(
        !fit.exists(),
        "FIT.json was written although the run failed"
    );
    // A compare image whose path is a folder: the rename fails, no temporary is left beside it.
    let folder = dir.join("a_folder.png");
    std::fs::create_dir_all(&folder).unwrap();
    let o = melanin(&[
        "fit",
        &repo("data/fit_example.json"),
        "-o",
        fit.to_str().unwrap(),
        "--compare",
        folder.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        !fit.exists(),
        "FIT.json was written although the run failed"
    );
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("a_folder.png")],
        "{left:?}"
    );
    assert_eq!(std::fs::read_dir(&folder).unwrap().count(), 0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn flag_form_fits_the_example_photo() {
    let fit = tmp("flags.json");
    let o = melanin(&[
        "fit",
        &repo("data/photos/swatch_example.png"),
        "--rect",
        "72,32,112,256",
        "--root",
        "128,21.3",
        "--tip",
        "128,298.7",
        "--light",
        "-0.3,0.45,0.84",
        "--reference",
        "256,34,40,40,0.18",
        "--knots",
        "2",
        "-o",
        fit.to_str().unwrap(),
        "--verbose",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("fit itself") && out.contains("optimisation"),
        "{out}"
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&fit).unwrap()).unwrap();
    assert!(v["regions"]["hair"]["eumelanin"]["value"].is_array());
}

/// Runs a bad spec: exit code 2, the message names `needle`, no output file, no panic.
fn bad(spec: &str, needle: &str) {
    let path = tmp(&format!(
        "bad_{}.json",
        needle.replace(|c: char| !c.is_alphanumeric(), "_")
    ));
    std::fs::write(&path, spec).unwrap();
    let out = tmp(&format!(
        "out_{}.json",
        needle.replace(|c: char| !c.is_alphanumeric(), "_")
    ));
    let _ = std::fs::remove_file(&out);
    let o = melanin(&[
        "fit",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{needle}: {e}");
    assert!(e.contains(needle), "{needle} not in: {e}");
    assert!(!e.contains("panicked"), "{e}");
    assert!(!out.exists(), "{needle}: an output file was written");
}

#[test]
fn bad_specs_exit_2_with_a_named_error_and_no_output() {
    let photo = repo("data/photos/swatch_example.png");
    let ok_region =
        r#"{"name": "a", "rects": [[72, 32, 112, 256]], "root": [128, 21], "tip": [128, 298]}"#;
    let with =
        |region: &str| format!(r#"{{"photo": "{photo}", "light": "auto", "regions": [{region}]}}"#);
    bad(
        &with(
            r#"{"name": "a", "rects": [[0, 0, 10, 10]], "root": [1, 1], "tip": [1, 9], "colour": "x"}"#,
        ),
        "colour",
    );
    bad(
        &with(r#"{"name": "a", "rects": [[300, 300, 40, 40]], "root": [1, 1], "tip": [1, 9]}"#),
        "outside",
    );
    bad(
        &with(r#"{"name": "a", "rects": [[0, 0, 10, 10]], "root": [5, 5], "tip": [5, 5]}"#),
        "coincide",
    );
    let mask = tmp("mask.png");
    image::RgbImage::new(320, 320).save(&mask).unwrap();
    bad(
        &with(&format!(
            r##"{{"name": "a", "mask": "{}", "color": "#ff0000", "root": [1, 1], "tip": [1, 9]}}"##,
            mask.display()
        )),
        "empty region",
    );
    bad(
        &format!(
            r#"{{"photo": "/nonexistent/photo.png", "light": "auto", "regions": [{ok_region}]}}"#
        ),
        "/nonexistent/photo.png",
    );
    bad(
        &format!(
            r#"{{"photo": "{photo}", "light": {{"direction": [0, 0, -1]}}, "regions": [{ok_region}]}}"#
        ),
        "light.direction",
    );
    bad(
        &format!(
            r#"{{"photo": "{photo}", "light": "auto", "regions": [{ok_region}], "knots": 0}}"#
        ),
        "knots",
    );
    bad(
        &format!(
            r#"{{"photo": "{photo}", "light": "auto", "regions": [{ok_region}], "fiber": {{"etaa": 1}}}}"#
        ),
        "etaa",
    );
    bad("{ not json", "spec");
}

/// `melanin render SCENE --params FIT.json` renders the fitted melanin: the example scene with
/// its own melanin and with the fitted one give hair means within 5% (same geometry, seed and
/// samples; only the melanin differs).
#[test]
fn fitted_params_render_like_the_truth() {
    let fit = tmp("FIT_for_render.json");
    let o = melanin(&[
        "fit",
        &repo("data/fit_example.json"),
        "-o",
        fit.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scene = repo("data/photos/swatch_example_scene.json");
    let mean = |extra: &[&str], out: &Path| -> [f64; 3] {
        let mut args = vec![
            "render",
            scene.as_str(),
            "-o",
            out.to_str().unwrap(),
            "--width",
            "96",
            "--height",
            "96",
            "--spp",
            "2",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let o = melanin(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let img = melanin_fitting::photo::Photo::open(out).unwrap();
        let mut s = [0.0; 3];
        let mut n = 0.0;
        for y in 0..img.height {
            for x in 0..img.width {
                let p = img.at(x, y);
                if p[0] + p[1] + p[2] > 1e-6 {
                    for c in 0..3 {
                        s[c] += p[c];
                    }
                    n += 1.0;
                }
            }
        }
        s.map(|v| v / n)
    };
    let truth = mean(&[], &tmp("truth.exr"));
    let fitted = mean(&["--params", fit.to_str().unwrap()], &tmp("fitted.exr"));
    for c in 0..3 {
        assert!(
            (fitted[c] - truth[c]).abs() < 0.05 * truth[c],
            "{truth:?} vs {fitted:?}"
        );
    }
    // The params are really used: darker fitted values render darker.
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&fit).unwrap()).unwrap();
    v["regions"]["swatch"]["eumelanin"]["value"] = serde_json::json!([0.4, 0.4]);
    let dark = tmp("FIT_dark.json");
    std::fs::write(&dark, v.to_string()).unwrap();
    let darker = mean(&["--params", dark.to_str().unwrap()], &tmp("dark.exr"));
    assert!(darker[0] < 0.8 * truth[0], "{truth:?} vs {darker:?}");
}
