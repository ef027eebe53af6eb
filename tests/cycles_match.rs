//! The forward model against an independent renderer: `melanin render` of the three Blender
//! Cycles 3.4 swatch scenes (data/cycles/scenes/*.json: the same strands, camera, sun, sky and
//! absorption, and Cycles' fibre: Chiang et al. 2016 with IOR 1.55, Roughness 0.3, Radial
//! Roughness 0.3, Offset 2 deg) against the Cycles renders shipped in data/cycles/renders/.
//!
//! Compared: the mean linear RGB of hair crops (the centre of the two uniform swatches, the
//! root and the tip of the ombre), per channel, and the Delta E00 of the crop means, rendered
//! through a camera whose pixels are exactly the Cycles pixels of the crop. The aim is `path`
//! within +-5 % per channel (Delta E00 <= 1) and `dual` within +-10 % (Delta E00 <= 2).
//!
//! The scene files take Cycles' fibre with Cycles' form of the cuticle tilt (`"tilt_side":
//! "light"`, physics::chiang, "Cuticle tilt"): `path` is within 3.2 % per channel and Delta E00
//! 0.6 on every crop, `dual` within 4.5 % and 0.8 (docs/reference.md, "Validation against Blender
//! Cycles").
#[path = "cycles_match/color.rs"]
mod color;

use glam::DVec3;
use melanin_eval::cycles::{compare_crops, render_crop, CASES, HEIGHT, PITCH, WIDTH};
use melanin_render::image_io::read_linear;
use melanin_render::integrator::{Mode, RenderScene};
use melanin_render::scene::{Overrides, SceneFile};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The whole scene as its file gives it (the Cycles camera and image size).
fn build_full(case: &str) -> (SceneFile, RenderScene) {
    let path = root()
        .join("data/cycles/scenes")
        .join(format!("{case}.json"));
    let sf = SceneFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let (scene, _, _) = sf
        .build(&Overrides::default())
        .unwrap_or_else(|e| panic!("{case}: {e}"));
    (sf, scene)
}

/// Renders every crop in `mode` and checks ours / Cycles within 1 +- `tol` per channel and the
/// Delta E00 of the means within `de_max`. Prints the table either way.
fn check(mode: Mode, spp: u32, tol: f64, de_max: f64) {
    let mut failures = Vec::new();
    for m in compare_crops(&root(), mode, spp, None).unwrap_or_else(|e| panic!("{e}")) {
        let (ours, cyc, ratio) = (m.ours, m.cycles, m.ratio());
        let de = color::delta_e00_linear(ours, cyc);
        let line = format!(
            "{mode:?} {} {}: ours {:.5} {:.5} {:.5} Cycles {:.5} {:.5} {:.5} ratio {:.3} {:.3} {:.3} dE00 {de:.2}",
            m.case, m.label, ours[0], ours[1], ours[2], cyc[0], cyc[1], cyc[2], ratio[0], ratio[1], ratio[2]
        );
        eprintln!("{line}");
        if ratio.iter().any(|q| (q - 1.0).abs() > tol) || de > de_max {
            failures.push(line);
        }
    }
    assert!(
        failures.is_empty(),
        "outside +-{tol} or dE00 > {de_max}:\n{}",
        failures.join("\n")
    );
}

#[test]
fn path_mode_matches_cycles_within_5_percent() {
    let spp = std::env::var("MELANIN_SPP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    check(Mode::Path, spp, 0.05, 1.0);
}

#[test]
fn dual_mode_matches_cycles_within_10_percent() {
    check(Mode::Dual, 8, 0.10, 2.0);
}

#[test]
fn delta_e00_matches_sharma_2005() {
    // Sharma, Wu, Dalal 2005, table 1: pairs 1, 7, 17, 25 and 34.
    let pairs = [
        ([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485], 2.0425),
        ([50.0, 0.0, 0.0], [50.0, -1.0, 2.0], 2.3669),
        ([50.0, 2.5, 0.0], [73.0, 25.0, -18.0], 27.1492),
        (
            [60.2574, -34.0099, 36.2677],
            [60.4626, -34.1751, 39.4387],
            1.2644,
        ),
        (
            [22.7233, 20.0904, -46.694],
            [23.0331, 14.973, -42.5619],
            2.0373,
        ),
    ];
    for (a, b, want) in pairs {
        let d = color::delta_e00(a, b);
        assert!((d - want).abs() < 1e-4, "{a:?} {b:?}: {d} vs {want}");
        assert!((color::delta_e00(b, a) - d).abs() < 1e-12, "symmetry");
    }
    // Linear sRGB white (1, 1, 1) is the D65 white: L* = 100, a* = b* = 0.
    let w = color::lab_from_linear_srgb([1.0; 3]);
    assert!(
        (w[0] - 100.0).abs() < 1e-3 && w[1].abs() < 1e-2 && w[2].abs() < 1e-2,
        "{w:?}"
    );
}

#[test]
fn scene_files_reproduce_the_cycles_cases() {
    // sigma_a at t = 0 and t = 1, from each CASE.json `sigma_a_at_knots`.
    let sigma_truth: [(&str, [f64; 3], [f64; 3]); 3] = [
        (
            "light_blonde",
            [0.089_967_9, 0.160_224_9, 0.346_269],
            [0.089_967_9, 0.160_224_9, 0.346_269],
        ),
        (
            "medium_brown",
            [1.172_899_2, 1.993_358_4, 4.043_424],
            [1.172_899_2, 1.993_358_4, 4.043_424],
        ),
        (
            "ombre",
            [2.251_814_4, 3.764_64, 7.455_36],
            [0.177_764_4, 0.314_49, 0.673_86],
        ),
    ];
    let sun = DVec3::new(
        -0.300_285_428_762_435_9,
        0.450_428_128_242_492_7,
        0.840_799_152_851_104_7,
    );
    for (case, s0, s1) in sigma_truth {
        let (sf, scene) = build_full(case);
        let model = sf.hair_model().unwrap();
        assert_eq!(model.strands.len(), 2000, "{case}");
        assert!(
            model
                .strands
                .iter()
                .all(|s| (s.radius - 0.04).abs() < 1e-6 && s.points.len() == 49),
            "{case}: radius 0.04 mm, 49 points"
        );
        // Camera: Cycles' u = (x + 12)/0.06, v = (15 - y)/0.06 at 400 x 500.
        assert_eq!((scene.camera.width, scene.camera.height), (WIDTH, HEIGHT));
        for (x, y) in [(-10.0, 13.0), (2.0, -13.0), (0.0, 0.0)] {
            let (u, v) = scene.camera.project(DVec3::new(x, y, -0.6)).unwrap();
            assert!(
                (u - (x + 12.0) / PITCH).abs() < 1e-9 && (v - (15.0 - y) / PITCH).abs() < 1e-9,
                "{case}: ({x}, {y}) -> ({u}, {v})"
            );
        }
        assert_eq!(scene.lights.len(), 1);
        assert!(
            (scene.lights[0].direction - sun).length() < 2e-4,
            "{case}: sun direction {}",
            scene.lights[0].direction
        );
        assert_eq!(
            scene.lights[0].irradiance, [3.0; 3],
            "{case}: sun strength 3 = irradiance"
        );
        assert_eq!(scene.ambient, [0.03; 3], "{case}: world 0.03");
        assert_eq!(scene.background, [0.0; 3], "{case}: black backdrop");
        // Cycles' fibre: IOR 1.55, Roughness 0.3, Radial Roughness 0.3, Offset 2 deg.
        let p = *scene
            .shading
            .model
            .as_chiang()
            .expect("a Chiang scene")
            .params();
        assert!(
            (p.eta - 1.55).abs() < 1e-12
                && p.beta_m == 0.3
                && p.beta_n == 0.3
                && (p.alpha.to_degrees() - 2.0).abs() < 1e-9,
            "{case}: {p:?}"
        );
        for (t, want) in [(0.0, s0), (1.0, s1)] {
            let got = scene.absorption.sigma_a(17, t);
            for c in 0..3 {
                assert!(
                    (got[c] - want[c]).abs() < 1e-9 * want[c].max(1.0),
                    "{case} t {t}: sigma_a {got:?} vs {want:?}"
                );
            }
        }
    }
    // The ombre's rho_e is linear in t: sigma_a at t = 0.5 is that of rho_e = 0.25.
    let (_, scene) = build_full("ombre");
    let mid = scene.absorption.sigma_a(3, 0.5);
    let want = melanin_physics::absorption::sigma_a_rho(0.25, 0.08);
    assert!(
        (0..3).all(|c| (mid[c] - want[c]).abs() < 1e-12),
        "{mid:?} vs {want:?}"
    );
}

#[test]
fn cycles_renders_are_exposed_as_their_scene_says() {
    // The grey cards read albedo (S max(0, n.L)/pi + 0.03) with S = 3 as irradiance: the sun
    // and sky of the scene files are the renders' own.
    let nl = 0.840_799_152_851_104_7;
    for case in CASES {
        let img = read_linear(&root().join(format!("data/cycles/renders/{case}.exr")))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((img.width, img.height), (WIDTH, HEIGHT));
        for (rect, albedo) in [([297, 30, 73, 73], 0.8), ([297, 397, 73, 73], 0.18)] {
            let want = albedo * (3.0 * nl / std::f64::consts::PI + 0.03);
            let m = img.mean_rect(rect[0], rect[1], rect[0] + rect[2], rect[1] + rect[3]);
            assert!(
                m.iter().all(|v| (v - want).abs() < 1e-3 * want.max(0.2)),
                "{case}: card {albedo}: {m:?} vs {want}"
            );
        }
    }
}

/// The white furnace of the swatch in `path` mode: non-absorbing fibres, no sun, radiance 1
/// from every direction. An energy-conserving fibre, an unbiased estimator and consistent ray
/// rules give exactly 1 whatever the geometry; Marschner's fibre loses energy at every event.
#[test]
fn swatch_white_furnace_is_one_with_chiang_in_path_mode() {
    let furnace = |fiber: serde_json::Value| -> f64 {
        let path = root().join("data/cycles/scenes/light_blonde.json");
        let mut sf = SceneFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut v = serde_json::to_value(&sf.spec).expect("scene as JSON");
        v["regions"][0]["eumelanin"] = 0.0.into();
        v["regions"][0]["pheomelanin"] = 0.0.into();
        v["lights"] = serde_json::json!([]);
        v["ambient"] = serde_json::json!([1.0, 1.0, 1.0]);
        v["fiber"] = fiber;
        sf.spec = serde_json::from_value(v).expect("edited scene");
        let o = Overrides {
            mode: Some(Mode::Path),
            spp: Some(8),
            ..Overrides::default()
        };
        let (mut scene, settings, _) = sf.build(&o).unwrap_or_else(|e| panic!("{e}"));
        render_crop(&mut scene, &settings, [110, 222, 48, 48]).unwrap_or_else(|e| panic!("{e}"))[0]
    };
    let chiang = furnace(serde_json::json!({"model": "chiang"}));
    let marschner = furnace(
        serde_json::json!({"model": "marschner", "eta": 1.55, "alpha_r_deg": -2.0, "beta_r_deg": 8.333}),
    );
    eprintln!("swatch white furnace, path mode: Chiang {chiang:.4}, Marschner {marschner:.4}");
    assert!((chiang - 1.0).abs() < 0.002, "Chiang: {chiang}");
    assert!(marschner < 0.5, "Marschner: {marschner}");
}
