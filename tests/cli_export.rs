//! End-to-end tests of `melanin export`: the three exports of the bundled example fit; the round
//! trip (what `melanin render --params FIT.json` gives a strand at every t against what each
//! export carries); bad input (another schema, a missing or empty region, NaN, a bad option)
//! exits 2 and an unwritable output exits 1, with a message naming the file or key and nothing
//! written.

use melanin_render::absorption::{cycles_sigma_a, sigma_a_rho, MELANIN_K};
use melanin_render::integrator::Mode;
use melanin_render::scene::{FitMelanin, Overrides, SceneFile};
use serde_json::{json, Value};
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

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_cli_export_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_exit(o: &Output, code: i32) {
    let e = stderr(o);
    assert!(!e.contains("panicked"), "panic: {e}");
    assert_eq!(o.status.code(), Some(code), "stderr: {e}");
}

fn export(fit: &str, to: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["export", fit, "--to", to, "-o", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    melanin(&args)
}

/// The check fit: the bundled Cycles ombre's melanin, three knots, the Chiang fibre, a warning.
const CHECK_FIT: &str = "data/cycles/export_check_fit.json";

/// The `DATA = {...}` literal of a Blender export (JSON).
fn blender_data(script: &str) -> Value {
    let start = script.find("DATA = ").expect("DATA in the script") + "DATA = ".len();
    let end = start + script[start..].find("\n\n").unwrap();
    serde_json::from_str(&script[start..end]).expect("DATA is JSON")
}

/// rho(t) as the Blender node graph computes it from knots: the first value plus, per
/// interval, its change times clamp((t - t0) / (t1 - t0), 0, 1).
fn blender_curve(knots: &Value, t: f64) -> f64 {
    let k: Vec<(f64, f64)> = knots
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    let mut v = k[0].1;
    for w in k.windows(2) {
        let ((t0, v0), (t1, v1)) = (w[0], w[1]);
        if v1 != v0 {
            v += (v1 - v0) * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        }
    }
    v
}

/// A piece of a pbrt or Mitsuba export: t range and concentrations.
#[derive(Debug)]
struct Piece {
    t0: f64,
    t1: f64,
    c_e: f64,
    c_p: f64,
}

/// The first number after `key` on each line where it occurs, in order.
fn numbers_after(text: &str, key: &str) -> Vec<f64> {
    text.lines()
        .filter_map(|l| l.find(key).map(|i| &l[i + key.len()..]))
        .map(|rest| {
            let s: String = rest
                .chars()
                .skip_while(|c| !(c.is_ascii_digit() || *c == '-'))
                .take_while(|c| c.is_ascii_digit() || "-.e+".contains(*c))
                .collect();
            s.parse::<f64>()
                .unwrap_or_else(|_| panic!("no number in {rest:?}"))
        })
        .collect()
}

/// The pieces of a pbrt export (its "t in [a, b]" comments and the materials after them).
fn pbrt_pieces(text: &str) -> Vec<Piece> {
    let ranges: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with("# region") && l.contains("t in ["))
        .map(|l| {
            let r = &l[l.find("t in [").unwrap() + 6..];
            let (a, b) = r[..r.find(']').unwrap()].split_once(", ").unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    let (ce, cp) = (
        numbers_after(text, "\"float eumelanin\" ["),
        numbers_after(text, "\"float pheomelanin\" ["),
    );
    assert_eq!((ranges.len(), ce.len()), (cp.len(), cp.len()));
    ranges
        .iter()
        .zip(ce.iter().zip(&cp))
        .map(|(&(t0, t1), (&c_e, &c_p))| Piece { t0, t1, c_e, c_p })
        .collect()
}

/// The pieces of a Mitsuba Python export (PIECES and the BSDFS entries).
fn mitsuba_pieces(text: &str) -> Vec<Piece> {
    let start = text.find("PIECES = ").unwrap() + "PIECES = ".len();
    let pieces: Value = serde_json::from_str(text[start..].trim()).expect("PIECES is JSON");
    let (ce, cp) = (
        numbers_after(text, "\"eumelanin\":"),
        numbers_after(text, "\"pheomelanin\":"),
    );
    let list = pieces
        .as_object()
        .unwrap()
        .values()
        .next()
        .unwrap()
        .as_array()
        .unwrap();
    assert_eq!(list.len(), ce.len());
    list.iter()
        .zip(ce.iter().zip(&cp))
        .map(|(p, (&c_e, &c_p))| Piece {
            t0: p[0].as_f64().unwrap(),
            t1: p[1].as_f64().unwrap(),
            c_e,
            c_p,
        })
        .collect()
}

#[test]
fn the_bundled_example_fit_exports_to_all_three() {
    let dir = tmp_dir("example");
    let fit = dir.join("FIT.json");
    let o = melanin(&[
        "fit",
        &repo("data/fit_example.json"),
        "-o",
        fit.to_str().unwrap(),
        "--quiet",
    ]);
    assert_exit(&o, 0);
    let fit_s = fit.to_str().unwrap();
    for (to, name) in [
        ("blender", "hair.py"),
        ("pbrt", "hair.pbrt"),
        ("mitsuba", "hair_mi.py"),
        ("mitsuba", "hair.xml"),
    ] {
        let out = dir.join(name);
        let o = export(fit_s, to, &out, &[]);
        assert_exit(&o, 0);
        assert!(String::from_utf8_lossy(&o.stdout).contains("wrote"), "{to}");
        let text = std::fs::read_to_string(&out).unwrap();
        // The header: units, the fibre's provenance (this fit used the default Chiang fibre,
        // passed on as it is) and the fit's warnings.
        assert!(
            text.contains("per unit") && text.contains("RADIUS"),
            "{to}: units"
        );
        assert!(
            text.contains("The fit's own fibre: Chiang") && !text.contains("alpha = -alpha_R"),
            "{to}: fibre provenance"
        );
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&fit).unwrap()).unwrap();
        for w in doc["warnings"].as_array().unwrap() {
            assert!(
                text.contains(w.as_str().unwrap()),
                "{to}: warning {w} not repeated"
            );
        }
        assert!(text.contains("melanin_swatch"), "{to}: material name");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// sigma_a of strand 0 at t, as `melanin render SCENE --params FIT` sees it.
fn renderer_sigma(fit: &str) -> impl Fn(f64) -> [f64; 3] {
    let mut sf = SceneFile::load(Path::new(&repo("data/cycles/scenes/ombre.json"))).unwrap();
    let warnings = sf.apply_fit(&FitMelanin::load(Path::new(fit)).unwrap());
    assert!(warnings.is_empty(), "{warnings:?}");
    let o = Overrides {
        mode: Some(Mode::Single),
        ..Overrides::default()
    };
    let (scene, _, _) = sf.build(&o).unwrap();
    move |t| scene.absorption.sigma_a(0, t)
}

fn close3(a: [f64; 3], b: [f64; 3], rel: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= rel * b[k].abs().max(1e-9))
}

#[test]
fn round_trip_the_exports_carry_the_renderers_melanin_at_every_t() {
    let dir = tmp_dir("round_trip");
    let fit = repo(CHECK_FIT);
    let sigma = renderer_sigma(&fit);
    let ts: Vec<f64> = (0..=1000).map(|i| i as f64 / 1000.0).collect();

    // Blender, absorption: the node graph's sigma_a is the renderer's, to rounding.
    let out = dir.join("b.py");
    assert_exit(&export(&fit, "blender", &out, &[]), 0);
    let data = blender_data(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(data["parametrization"], "ABSORPTION");
    let m = &data["materials"][0];
    assert_eq!(m["region"], "swatch");
    for &t in &ts {
        let (e, p) = (
            blender_curve(&m["eumelanin"], t),
            blender_curve(&m["pheomelanin"], t),
        );
        let s = sigma_a_rho(e, p);
        assert!(
            close3(s, sigma(t), 1e-12),
            "t {t}: Blender {s:?} vs render {:?}",
            sigma(t)
        );
    }
    assert_eq!(data["fibre"]["ior"], 1.55);
    assert!((data["fibre"]["offset"].as_f64().unwrap() - 2f64.to_radians()).abs() < 1e-15);

    // Blender, Melanin / Melanin Redness: Cycles' sigma_a of the graph's inputs, every channel
    // within 3e-4 of the rms sigma_a.
    let out = dir.join("bm.py");
    assert_exit(
        &export(&fit, "blender", &out, &["--parametrization", "melanin"]),
        0,
    );
    let data = blender_data(&std::fs::read_to_string(&out).unwrap());
    assert_eq!(data["parametrization"], "MELANIN");
    let [[a, b], [c, d]]: [[f64; 2]; 2] =
        serde_json::from_value(data["cycles_from_pbrt"].clone()).unwrap();
    let [e2, f2]: [f64; 2] =
        serde_json::from_value(data["cycles_pheomelanin_only"].clone()).unwrap();
    let m = &data["materials"][0];
    for &t in &ts {
        let (e, p) = (
            blender_curve(&m["eumelanin"], t),
            blender_curve(&m["pheomelanin"], t),
        );
        let (ce, cp) = (MELANIN_K * e * e, MELANIN_K * p * p);
        let inside = if a * ce + b * cp > 0.0 { 1.0 } else { 0.0 };
        let (ce2, cp2) = (
            (a * ce + b * cp) * inside,
            (c * ce + d * cp) * inside + (e2 * ce + f2 * cp) * (1.0 - inside),
        );
        let q = ce2 + cp2;
        let s = cycles_sigma_a((1.0 - (-q).exp()).min(0.9999), cp2 / q.max(1e-12));
        let r = sigma(t);
        let rms = (r.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt();
        assert!(
            (0..3).all(|k| (s[k] - r[k]).abs() <= 3e-4 * rms),
            "t {t}: Blender melanin mode {s:?} vs render {r:?}"
        );
    }

    // pbrt and Mitsuba: pieces cover [0, 1] in order; each is within the tolerance of the
    // renderer's melanin everywhere on it, and carries it exactly at its middle.
    let rho = |c: f64| (c / MELANIN_K).sqrt();
    for tol in ["0.005", "0.05"] {
        let tolerance: f64 = tol.parse().unwrap();
        let pbrt = dir.join("p.pbrt");
        assert_exit(&export(&fit, "pbrt", &pbrt, &["--piece-tolerance", tol]), 0);
        let mi = dir.join("m.py");
        assert_exit(
            &export(&fit, "mitsuba", &mi, &["--piece-tolerance", tol]),
            0,
        );
        let xml = dir.join("m.xml");
        assert_exit(
            &export(&fit, "mitsuba", &xml, &["--piece-tolerance", tol]),
            0,
        );
        let xml_text = std::fs::read_to_string(&xml).unwrap();
        let (xe, xp) = (
            numbers_after(&xml_text, "name=\"eumelanin\" value=\""),
            numbers_after(&xml_text, "name=\"pheomelanin\" value=\""),
        );
        for (name, pieces) in [
            (
                "pbrt",
                pbrt_pieces(&std::fs::read_to_string(&pbrt).unwrap()),
            ),
            (
                "mitsuba",
                mitsuba_pieces(&std::fs::read_to_string(&mi).unwrap()),
            ),
        ] {
            assert!(pieces.len() > 1, "{name}: the ombre is not flat");
            assert_eq!(
                (pieces[0].t0, pieces.last().unwrap().t1),
                (0.0, 1.0),
                "{name}"
            );
            for w in pieces.windows(2) {
                assert_eq!(w[0].t1, w[1].t0, "{name}: gap");
            }
            if name == "mitsuba" {
                assert_eq!(
                    xe,
                    pieces.iter().map(|p| p.c_e).collect::<Vec<_>>(),
                    "XML and Python differ"
                );
                assert_eq!(
                    xp,
                    pieces.iter().map(|p| p.c_p).collect::<Vec<_>>(),
                    "XML and Python differ"
                );
            }
            let melanin = melanin_render::scene::FitMelanin::load(Path::new(&fit)).unwrap();
            let (_, ce, cp) = &melanin.regions[0];
            for &t in &ts {
                let p = pieces.iter().find(|p| p.t0 <= t && t <= p.t1).unwrap();
                let d = (rho(p.c_e) - ce.eval(t))
                    .abs()
                    .max((rho(p.c_p) - cp.eval(t)).abs());
                assert!(d <= tolerance + 1e-9, "{name} tol {tol}, t {t}: {d}");
            }
            for p in &pieces {
                let s = [0, 1, 2]
                    .map(|k| p.c_e * [0.419, 0.697, 1.37][k] + p.c_p * [0.187, 0.4, 1.05][k]);
                let mid = sigma(0.5 * (p.t0 + p.t1));
                assert!(
                    close3(s, mid, 1e-9),
                    "{name}: piece {p:?} sigma_a {s:?} vs render {mid:?}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_flat_region_is_one_material_with_the_fibre_of_the_fit() {
    let dir = tmp_dir("flat");
    let fit = dir.join("F.json");
    let doc = json!({
        "schema": "melanin-fit/1",
        "regions": {
            "back": {"eumelanin": {"t": [0, 1], "value": [0.3, 0.3]}, "pheomelanin": {"t": [0], "value": [0.1]}},
            "front": {"eumelanin": {"t": [0, 1], "value": [0.2, 0.1]}, "pheomelanin": {"t": [0], "value": [0.05]}}
        },
        "fiber": {"model": "chiang", "eta": 1.6, "beta_m": 0.25, "beta_n": 0.4, "alpha_deg": -3}
    });
    std::fs::write(&fit, doc.to_string()).unwrap();
    let fit = fit.to_str().unwrap();
    let pbrt = dir.join("h.pbrt");
    assert_exit(&export(fit, "pbrt", &pbrt, &[]), 0);
    let text = std::fs::read_to_string(&pbrt).unwrap();
    // back: one material, 33 rho^2 = 2.97 and 0.33; front: pieces.
    assert!(
        text.contains("MakeNamedMaterial \"melanin_back\"\n"),
        "{text}"
    );
    assert!(
        text.contains("\"float eumelanin\" [ 2.97 ]")
            && text.contains("\"float pheomelanin\" [ 0.33"),
        "{text}"
    );
    assert!(text.contains("melanin_front_p00"));
    for want in [
        "\"float eta\" [ 1.6 ]",
        "\"float beta_m\" [ 0.25 ]",
        "\"float beta_n\" [ 0.4 ]",
        "\"float alpha\" [ -3.0 ]",
    ] {
        assert!(text.contains(want), "{want}");
    }
    assert!(text.contains("The fit has no warnings"));
    let mi = dir.join("h.py");
    assert_exit(&export(fit, "mitsuba", &mi, &[]), 0);
    let text = std::fs::read_to_string(&mi).unwrap();
    for want in [
        "\"longitudinal_roughness\": 0.25",
        "\"azimuthal_roughness\": 0.4",
        "\"scale_tilt\": -3.0",
        "\"int_ior\": 1.6",
        "\"ext_ior\": 1.0",
    ] {
        assert!(text.contains(want), "{want}");
    }
    // Blender: materials assigned per region on request; Offset in radians.
    let b = dir.join("h_blender.py");
    assert_exit(
        &export(
            fit,
            "blender",
            &b,
            &["--object", "front=HairFront", "--object", "AllHair"],
        ),
        0,
    );
    let data = blender_data(&std::fs::read_to_string(&b).unwrap());
    assert_eq!(
        data["assign"],
        json!([{"object": "HairFront", "regions": ["front"]}, {"object": "AllHair", "regions": ["back", "front"]}])
    );
    assert!((data["fibre"]["offset"].as_f64().unwrap() + 3f64.to_radians()).abs() < 1e-15);
    // No fibre record: Chiang's defaults, and the header says so.
    let old = dir.join("old.json");
    std::fs::write(
        &old,
        json!({"schema": "melanin-fit/1", "regions": doc["regions"]}).to_string(),
    )
    .unwrap();
    assert_exit(&export(old.to_str().unwrap(), "pbrt", &pbrt, &[]), 0);
    let text = std::fs::read_to_string(&pbrt).unwrap();
    assert!(
        text.contains("no \"fiber\" record") && text.contains("\"float alpha\" [ 2.0 ]"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_exits_2_naming_the_key_and_writes_nothing() {
    let dir = tmp_dir("bad");
    let region =
        json!({"eumelanin": {"t": [0], "value": [0.1]}, "pheomelanin": {"t": [0], "value": [0.0]}});
    let cases: Vec<(&str, String, &str)> = vec![
        ("schema", json!({"schema": "melanin-fit/2", "regions": {"a": region}}).to_string(), "melanin-fit/2"),
        ("no_regions", json!({"schema": "melanin-fit/1", "regions": {}}).to_string(), "empty"),
        ("no_key", json!({"schema": "melanin-fit/1"}).to_string(), "regions"),
        (
            "missing_curve",
            json!({"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0], "value": [0.1]}}}}).to_string(),
            "regions.a.pheomelanin is missing",
        ),
        ("nan_literal", r#"{"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0], "value": [NaN]}, "pheomelanin": {"t": [0], "value": [0]}}}}"#.into(), "NaN"),
        (
            "nan_as_null",
            json!({"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0, 1], "value": [0.1, null]}, "pheomelanin": {"t": [0], "value": [0]}}}}).to_string(),
            "regions.a.eumelanin.value[1]",
        ),
        (
            "out_of_range",
            json!({"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0], "value": [1.5]}, "pheomelanin": {"t": [0], "value": [0]}}}}).to_string(),
            "regions.a.eumelanin",
        ),
        ("bad_fiber", json!({"schema": "melanin-fit/1", "regions": {"a": region}, "fiber": {"model": "chiang", "beta_m": 7}}).to_string(), "beta_m"),
    ];
    for (name, text, key) in cases {
        let fit = dir.join(format!("{name}.json"));
        std::fs::write(&fit, &text).unwrap();
        for to in ["blender", "pbrt", "mitsuba"] {
            let out = dir.join(format!("{name}_{to}.out"));
            std::fs::write(&out, "old").unwrap();
            let o = export(fit.to_str().unwrap(), to, &out, &[]);
            assert_exit(&o, 2);
            let e = stderr(&o);
            assert!(
                e.contains(key) && e.contains(&format!("{name}.json")),
                "{name} --to {to}: {e}"
            );
            assert_eq!(
                std::fs::read_to_string(&out).unwrap(),
                "old",
                "{name} --to {to}: the old file was touched"
            );
        }
    }
    // A missing FIT.json, and options that do not fit the target or the fit.
    let good = dir.join("good.json");
    std::fs::write(
        &good,
        json!({"schema": "melanin-fit/1", "regions": {"a": region}}).to_string(),
    )
    .unwrap();
    let good = good.to_str().unwrap();
    let out = dir.join("never.out");
    let missing = dir.join("missing.json");
    for (args, key) in [
        (
            vec!["export", missing.to_str().unwrap(), "--to", "pbrt"],
            "missing.json",
        ),
        (
            vec!["export", good, "--to", "pbrt", "--object", "Hair"],
            "--object",
        ),
        (
            vec![
                "export",
                good,
                "--to",
                "mitsuba",
                "--parametrization",
                "melanin",
            ],
            "--parametrization",
        ),
        (
            vec!["export", good, "--to", "pbrt", "--piece-tolerance", "0"],
            "--piece-tolerance",
        ),
        (
            vec!["export", good, "--to", "pbrt", "--piece-tolerance", "nan"],
            "--piece-tolerance",
        ),
        (
            vec![
                "export",
                good,
                "--to",
                "blender",
                "--piece-tolerance",
                "0.01",
            ],
            "--piece-tolerance",
        ),
        (vec!["export", good, "--to", "gltf"], "gltf"),
    ] {
        let mut a = args.clone();
        a.extend_from_slice(&["-o", out.to_str().unwrap()]);
        let o = melanin(&a);
        assert_exit(&o, 2);
        assert!(stderr(&o).contains(key), "{a:?}: {}", stderr(&o));
        assert!(!out.exists(), "{a:?} wrote a file");
    }
    let o = melanin(&["export", good, "--to", "pbrt", "-o", dir.to_str().unwrap()]);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("directory"), "{}", stderr(&o));
    // The fit itself as the output: refused, the fit untouched.
    let before = std::fs::read_to_string(good).unwrap();
    let o = melanin(&["export", good, "--to", "pbrt", "-o", good]);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("the fit itself"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(good).unwrap(), before);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unwritable_output_exits_1_and_leaves_nothing() {
    let dir = tmp_dir("unwritable");
    let fit = repo(CHECK_FIT);
    let out = dir.join("no_such_dir").join("hair.py");
    let o = export(&fit, "blender", &out, &[]);
    assert_exit(&o, 1);
    assert!(stderr(&o).contains("hair.py"), "{}", stderr(&o));
    assert!(!dir.join("no_such_dir").exists());
    // A read-only directory: the old file stays as it was and no temporary is left.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = dir.join("ro");
        std::fs::create_dir_all(&ro).unwrap();
        let target = ro.join("hair.pbrt");
        std::fs::write(&target, "old").unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        // Root ignores permissions: then the write succeeds and there is nothing to test.
        let probe = std::fs::File::create(ro.join("probe")).is_ok();
        if !probe {
            let o = export(&fit, "pbrt", &target, &[]);
            assert_exit(&o, 1);
            assert!(stderr(&o).contains("hair.pbrt"), "{}", stderr(&o));
            assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
            assert_eq!(
                std::fs::read_dir(&ro).unwrap().count(),
                1,
                "a temporary was left"
            );
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    std::fs::remove_dir_all(&dir).ok();
}
