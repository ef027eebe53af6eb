//! The photo-like Blender Cycles render (data/cycles/photo_like: a medium-brown swatch, rho_e
//! 0.28, rho_p 0.12, under an HDRI environment and a sun, through Blender's Filmic tone curve
//! at +0.5 EV, with a 24-patch chart, a white and a grey card in frame) read through its chart:
//! the fitted camera response linearises the display-referred PNG so that patches and cards
//! stand in the ratios of the scene-referred EXR, `melanin fit` of its spec reports the chart,
//! and bad chart input exits 2 naming the key.
use melanin_fitting::fit::open_photo;
use melanin_fitting::photo::Photo;
use melanin_fitting::spec::{Exposure, FitSpec};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

const SPEC: &str = "data/cycles/photo_like/fit_pl_medium_brown_filmic.json";

fn truth() -> Value {
    let p = repo("data/cycles/photo_like/pl_medium_brown_filmic.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn arr3(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|i| v[i].as_f64().unwrap())
}

fn rect(v: &Value) -> [usize; 4] {
    [0, 1, 2, 3].map(|i| v[i].as_u64().unwrap() as usize)
}

/// The largest |ln| deviation of (photo / EXR) patch means from their per-channel median, over
/// the chart patches whose scene value is at least `min` (a perfect linearisation gives one
/// ratio per channel), and the medians.
fn patch_ratio_spread(photo: &Photo, t: &Value, min: f64) -> (f64, [f64; 3]) {
    let exr = &t["measured_linear_means_from_exr"];
    let mut ratios: Vec<[f64; 3]> = Vec::new();
    for p in t["chart"]["patches"].as_array().unwrap() {
        let key = format!("patch_{:02}", p["index"].as_u64().unwrap());
        let want = arr3(&exr[key.as_str()]);
        let (got, _, _) = photo.rect_mean(rect(&p["rect_xywh"]));
        ratios.push([0, 1, 2].map(|c| {
            if want[c] >= min {
                got[c] / want[c]
            } else {
                f64::NAN
            }
        }));
    }
    let median = [0, 1, 2].map(|c| {
        let mut v: Vec<f64> = ratios
            .iter()
            .map(|r| r[c])
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    let worst = ratios
        .iter()
        .flat_map(|r| (0..3).map(move |c| (r[c], c)))
        .filter(|(x, _)| x.is_finite())
        .map(|(x, c)| (x / median[c]).ln().abs())
        .fold(0.0f64, f64::max);
    (worst, median)
}

#[test]
fn chart_response_linearises_the_filmic_photo() {
    let t = truth();
    let spec = FitSpec::from_file(&repo(SPEC), None).unwrap();
    let chart = open_photo(&spec).unwrap();
    let srgb = Photo::open(&spec.photo).unwrap();
    // Patches whose scene value is at least 0.02 (the darkest chart channels, a few codes
    // deep in Filmic's toe, carry quantisation errors of tens of percent in either decoding).
    let (worst_chart, _) = patch_ratio_spread(&chart, &t, 0.02);
    let (worst_srgb, _) = patch_ratio_spread(&srgb, &t, 0.02);
    eprintln!("patch ratio spread: chart {worst_chart:.4}, plain sRGB {worst_srgb:.4}");
    // Measured: 0.093 through the chart (the bright saturated patches, where Filmic's
    // desaturation of bright colours is not a per-channel curve), 0.81 as plain sRGB.
    assert!(
        worst_chart < 0.12,
        "chart: worst patch off by {worst_chart}"
    );
    assert!(worst_srgb > 3.0 * worst_chart, "sRGB {worst_srgb}");

    // The cards, not part of the chart fit: white 0.8 and grey 0.18 stand in the ratio of
    // their scene values, and each reads its albedo under the chart's gains.
    let Exposure::Chart(c) = &spec.exposure else {
        panic!("the spec uses a chart")
    };
    let cal = melanin_fitting::chart::calibrate(&chart, c, |v| chart.code_of(v)).unwrap();
    let cards = t["cards"].as_array().unwrap();
    let mut read = Vec::new();
    for card in cards {
        let (m, _, _) = chart.rect_mean(rect(&card["rect_xywh"]));
        let want = arr3(&card["expected_linear_value"]);
        let albedo = card["albedo"].as_f64().unwrap();
        let err = [0, 1, 2].map(|c| (m[c] / cal.gains[c] / albedo).ln());
        eprintln!(
            "card {}: {m:.4?} (scene {want:.4?}), albedo as read {:.4?}",
            card["name"],
            [0, 1, 2].map(|c| m[c] / cal.gains[c])
        );
        // Measured: within 6 % of the albedo in every channel (the white card's blue, the
        // brightest channel, on Filmic's shoulder, reads 5.8 % low, as the chart's white does).
        for e in err {
            assert!(e.abs() < 0.07, "card {}: {err:?}", card["name"]);
        }
        read.push((m, want));
    }
    let (w, g) = (&read[0], &read[1]);
    for c in 0..3 {
        let ratio = (w.0[c] / g.0[c]) / (w.1[c] / g.1[c]);
        eprintln!("white / grey channel {c}: {ratio:.4} of the scene's");
        // Measured: 0.988, 0.985, 0.945 (the white's blue on the shoulder, as above; the grey
        // card reads 0.1785, 0.1778, 0.1796 for its 0.18).
        assert!(
            (ratio.ln()).abs() < 0.07,
            "white / grey channel {c}: {ratio}"
        );
    }
    // The grey card, mid-range, within 2 % in every channel.
    let g18 = &read[1];
    for c in 0..3 {
        let a = g18.0[c] / cal.gains[c];
        assert!((a / 0.18 - 1.0).abs() < 0.02, "grey card channel {c}: {a}");
    }
}

fn melanin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_melanin"))
        .args(args)
        .output()
        .expect("the melanin binary runs")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_photo_like_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn fit(spec_text: &str, name: &str) -> Value {
    let spec = tmp(&format!("{name}.json"));
    std::fs::write(&spec, spec_text).unwrap();
    let out = tmp(&format!("{name}_fit.json"));
    let o = melanin(&["fit", spec.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    if name == "chart" {
        let s = String::from_utf8_lossy(&o.stdout);
        assert!(s.contains("chart (colorchecker24): Delta E00 mean"), "{s}");
    }
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

fn values(v: &Value, key: &str) -> Vec<f64> {
    v["regions"]["swatch"][key]["value"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The bundled spec with the photo made absolute, `photo_encoding` and `exposure` replaced.
fn variant(photo: &str, encoding: Option<&str>, exposure: Value) -> String {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(repo(SPEC)).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    o.insert(
        "photo".into(),
        Value::from(
            repo(&format!("data/cycles/photo_like/{photo}"))
                .display()
                .to_string(),
        ),
    );
    match encoding {
        Some(e) => o.insert("photo_encoding".into(), Value::from(e)),
        None => o.remove("photo_encoding"),
    };
    o.insert("exposure".into(), exposure);
    v.to_string()
}

#[test]
fn fit_through_the_chart_sees_what_the_linear_render_shows() {
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(repo(SPEC)).unwrap()).unwrap();
    let chart_exposure = spec["exposure"].clone();
    let grey = serde_json::json!({"reference": {"rect": [223, 298, 54, 54], "albedo": 0.18}});
    let chart = fit(
        &variant("pl_medium_brown_filmic.png", Some("chart"), chart_exposure),
        "chart",
    );
    let srgb = fit(
        &variant("pl_medium_brown_filmic.png", None, grey.clone()),
        "srgb",
    );
    let exr = fit(&variant("pl_medium_brown_filmic.exr", None, grey), "exr");

    // The report: the chart's residual per patch with names, the response samples (monotone).
    let c = &chart["chart"];
    assert_eq!(chart["exposure"]["source"], "chart");
    assert_eq!(chart["photo_encoding"], "chart");
    assert_eq!(srgb["photo_encoding"], "srgb");
    let patches = c["patches"].as_array().unwrap();
    assert_eq!(patches.len(), 24);
    assert_eq!(patches[0]["name"], "dark skin");
    let mean = c["delta_e00_mean"].as_f64().unwrap();
    let max = c["delta_e00_max"].as_f64().unwrap();
    eprintln!("chart residual: Delta E00 mean {mean:.2}, max {max:.2}");
    // Measured: mean 0.38, max 2.2 (white 9.5, at Filmic's shoulder).
    assert!(mean < 1.0 && max < 3.0, "{mean} {max}");
    let lin: Vec<f64> = c["response"]["linear"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(lin.windows(2).all(|w| w[1] >= w[0]), "{lin:?}");

    // The melanin: through the chart the PNG fits like the linear scene-referred EXR with the
    // grey card, closer than the PNG read as plain sRGB.
    let (ce, cp) = (values(&chart, "eumelanin"), values(&chart, "pheomelanin"));
    let (se, sp) = (values(&srgb, "eumelanin"), values(&srgb, "pheomelanin"));
    let (xe, xp) = (values(&exr, "eumelanin"), values(&exr, "pheomelanin"));
    eprintln!("rho_e chart {ce:?} sRGB+grey {se:?} EXR+grey {xe:?}");
    eprintln!("rho_p chart {cp:?} sRGB+grey {sp:?} EXR+grey {xp:?}");
    let dist = |e: &[f64], p: &[f64]| -> f64 {
        (0..e.len())
            .map(|k| (e[k] - xe[k]).abs() + (p[k] - xp[k]).abs())
            .sum()
    };
    let (d_chart, d_srgb) = (dist(&ce, &cp), dist(&se, &sp));
    // Measured (summed over both melanins and knots): 0.046 through the chart, 0.21 as plain
    // sRGB.
    assert!(
        d_chart < 0.08 && d_chart < d_srgb,
        "chart {d_chart}, sRGB {d_srgb}"
    );
    // And against the truth (rho_e 0.28, rho_p 0.12): measured rho_e 0.270 / 0.259 at the two
    // knots, rho_p 0.21 +- 0.29 / 0.19 +- 0.30.
    let std = |v: &Value, key: &str| -> Vec<f64> {
        v["regions"]["swatch"][key]["std"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let sp = std(&chart, "pheomelanin");
    for k in 0..ce.len() {
        assert!((ce[k] - 0.28).abs() <= 0.03, "knot {k}: rho_e {}", ce[k]);
        assert!(
            (cp[k] - 0.12).abs() <= 2.0 * sp[k],
            "knot {k}: rho_p {} +- {}",
            cp[k],
            sp[k]
        );
    }
}

/// Runs a bad spec: exit code 2, the message names `needle`, no output file, no panic.
fn bad(spec: &str, needle: &str, name: &str) {
    let path = tmp(&format!("bad_{name}.json"));
    std::fs::write(&path, spec).unwrap();
    let out = tmp(&format!("bad_{name}_out.json"));
    let _ = std::fs::remove_file(&out);
    let o = melanin(&[
        "fit",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {e}");
    assert!(e.contains(needle), "{name}: {needle} not in: {e}");
    assert!(!e.contains("panicked"), "{e}");
    assert!(!out.exists(), "{name}: an output file was written");
}

#[test]
fn bad_environment_keys_exit_2_naming_the_key() {
    let png = "pl_medium_brown_filmic.png";
    let grey = serde_json::json!({"reference": {"rect": [223, 298, 54, 54], "albedo": 0.18}});
    for (i, (model, key)) in [
        (r#"{"ambient_tint": [1, -1, 1]}"#, "model.ambient_tint"),
        (r#"{"ambient_tint": "warm"}"#, "model.ambient_tint"),
        (r#"{"ambient_front": 2}"#, "model.ambient_front"),
        (r#"{"ambient_up": "above"}"#, "model.ambient_up"),
    ]
    .into_iter()
    .enumerate()
    {
        let mut v: Value = serde_json::from_str(&variant(png, None, grey.clone())).unwrap();
        v["model"] = serde_json::from_str(model).unwrap();
        bad(&v.to_string(), key, &format!("env_{i}"));
    }
}

#[test]
fn bad_chart_input_exits_2_naming_the_key() {
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(repo(SPEC)).unwrap()).unwrap();
    let rects = spec["exposure"]["chart"]["patches"].as_array().unwrap();
    let cc = |r: Vec<Value>| serde_json::json!({"chart": {"kind": "colorchecker24", "patches": r}});
    let png = "pl_medium_brown_filmic.png";
    // Wrong count.
    bad(
        &variant(png, Some("chart"), cc(rects[..23].to_vec())),
        "exposure.chart.patches",
        "count",
    );
    // A rect outside the photo (300 x 375).
    let mut out = rects.clone();
    out[5] = serde_json::json!([290, 10, 14, 14]);
    bad(
        &variant(png, Some("chart"), cc(out)),
        "exposure.chart.patches[5]",
        "outside",
    );
    // White and black swapped: the patches read against their reference order.
    let mut swapped = rects.clone();
    swapped.swap(18, 23);
    bad(
        &variant(png, Some("chart"), cc(swapped)),
        "exposure.chart",
        "order",
    );
    // Every rect on one patch: no span of codes to fit a response to.
    bad(
        &variant(png, Some("chart"), cc(vec![rects[21].clone(); 24])),
        "photo_encoding",
        "degenerate",
    );
    // The chart encoding without a chart, and an unknown encoding.
    let grey = serde_json::json!({"reference": {"rect": [223, 298, 54, 54], "albedo": 0.18}});
    bad(
        &variant(png, Some("chart"), grey.clone()),
        "photo_encoding",
        "no_chart",
    );
    bad(
        &variant(png, Some("log"), grey),
        "photo_encoding",
        "unknown",
    );
}

/// The linear EXR's hair with its channels scaled by `gain` (an exposure change times a white
/// balance), fitted with exposure "auto" and nothing else in the spec to set it: rho_e, rho_p
/// and their std per knot, and the warnings.
fn fit_without_reference(gain: [f64; 3]) -> (Vec<[f64; 4]>, Vec<String>) {
    use melanin_fitting::fit::run_fit;
    use melanin_fitting::physics::RenderPhysics;
    use melanin_fitting::surrogate::SurrogateConfig;
    let text = variant("pl_medium_brown_filmic.exr", None, Value::from("auto"));
    let spec = FitSpec::from_json(&text, Path::new(""), None).unwrap();
    let exr = Photo::open(&spec.photo).unwrap();
    let (w, h) = (exr.width, exr.height);
    let mut rgb = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let v = exr.at(x, y);
            rgb.push([0, 1, 2].map(|c| (v[c] * gain[c]) as f32));
        }
    }
    let photo = Photo::from_linear(w, h, rgb);
    let physics = RenderPhysics::new(RenderPhysics::params_from_spec(spec.fiber.as_ref()).unwrap());
    let st = run_fit(
        &spec,
        &photo,
        &physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    let r = &st.regions[0];
    let knots = (0..r.rho_e.len())
        .map(|k| [r.rho_e[k], r.std_e[k], r.rho_p[k], r.std_p[k]])
        .collect();
    (knots, st.warnings.clone())
}

#[test]
fn without_a_reference_exposure_and_white_balance_move_the_answer_within_its_std_or_warn() {
    // The same photo at -1, 0 and +1 EV and with a warm white balance (red up, blue down by
    // 20%), exposure "auto", no chart, card or given exposure.
    let (base, base_warn) = fit_without_reference([1.0; 3]);
    let variants = [
        ("-1 EV", [0.5; 3]),
        ("+1 EV", [2.0; 3]),
        ("warm", [1.2, 1.0, 0.8]),
    ];
    let (te, tp) = (0.28, 0.12);
    let warned = |w: &[String]| w.iter().any(|m| m.starts_with("no highlight"));
    let check = |name: &str, k: &[[f64; 4]], warn: &[String]| {
        eprintln!(
            "{name}: [rho_e, std, rho_p, std] per knot {k:.3?}, warned {}",
            warned(warn)
        );
        for (i, [e, se, p, sp]) in k.iter().copied().enumerate() {
            // The truth within 2 std, warned or not.
            assert!(
                (e - te).abs() <= 2.0 * se && (p - tp).abs() <= 2.0 * sp,
                "{name} knot {i}: rho_e {e:.3} +- {se:.3}, rho_p {p:.3} +- {sp:.3}"
            );
            // Moved from the 0 EV answer only within the std, unless the result says that the
            // exposure could not be pinned (and names what is missing).
            let [be, bse, bp, bsp] = base[i];
            let within = (e - be).abs() <= se.max(bse) && (p - bp).abs() <= sp.max(bsp);
            assert!(
                within || warned(warn),
                "{name} knot {i}: rho_e {e:.3} vs {be:.3} at 0 EV, no warning: {warn:?}"
            );
        }
        if warned(warn) {
            let w = warn.iter().find(|m| m.starts_with("no highlight")).unwrap();
            assert!(
                w.contains("colour chart") && w.contains("card") && w.contains("white balance"),
                "{w}"
            );
        }
    };
    // Measured: rho_e 1.00 +- 1.00 at 0 and +1 EV, 0.86 +- 1.00 at -1 EV (the EXR's blue
    // environment read as black hair), 0.22 +- 0.05 warm; every one warned `no highlight`.
    check("0 EV", &base, &base_warn);
    for (name, gain) in variants {
        let (k, warn) = fit_without_reference(gain);
        check(name, &k, &warn);
    }
}
