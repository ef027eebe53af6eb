//! Stress tests of the scene JSON (render/src/scene.rs, camera.rs, light.rs): the shipped scenes
//! (data/swatch.json, head.json, swatch10k.json, cycles/scenes/*.json) mutated at the JSON level (a value replaced by
//! an extreme or wrong-typed one, a key deleted, an unknown key added) and at the text level
//! (truncated, bytes flipped), plus random text. Each input goes through the `scene_json` fuzz
//! body (fuzz/src/render_bodies.rs): never a panic, an Err names the file, and what parses
//! validates (settings, camera frame, light directions, fibre parameters, small generated hair).
//!
//! Case count: 256 per property unless PROPTEST_CASES is set.
#[path = "../../fuzz/src/render_bodies.rs"]
#[allow(dead_code)]
mod bodies;
#[path = "../../physics/tests/stress_common/mod.rs"]
mod stress_common;

use melanin_render::generate::Rng;
use melanin_render::scene::{Overrides, SceneFile};
use proptest::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use stress_common::config;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data")
        .join(rel)
}

fn scenes() -> &'static [String] {
    static S: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        [
            "swatch.json",
            "head.json",
            "swatch10k.json",
            "cycles/scenes/light_blonde.json",
            "cycles/scenes/ombre.json",
        ]
        .iter()
        .map(|n| std::fs::read_to_string(data(n)).unwrap())
        .collect()
    })
}

/// A replacement value: extreme numbers, wrong types, empty containers.
fn wild(rng: &mut Rng) -> Value {
    let pick = rng.next_u64() % 24;
    match pick {
        0 => json!(0),
        1 => json!(-1),
        2 => json!(1e308),
        3 => json!(-1e308),
        4 => json!(5e-324),
        5 => json!(4294967296u64),
        6 => json!(u64::MAX),
        7 => json!(i64::MIN),
        8 => json!(0.5),
        9 => json!(65536),
        10 => json!(null),
        11 => json!(true),
        12 => json!("x"),
        13 => json!(""),
        14 => json!([]),
        15 => json!({}),
        16 => json!([0, 0, 0]),
        17 => json!([1e300, 1e300, 0]),
        18 => json!([1e-200, 0, 0]),
        19 => json!({"knots": [[0, 0], [0.5, 5e-324], [0.6, 1]], "interp": "monotone_cubic"}),
        20 => json!("perspective"),
        21 => json!(180),
        22 => json!(1e-300),
        _ => json!(rng.uniform(-1e3, 1e3)),
    }
}

/// A replacement of the same JSON type as `orig` (so that most mutated scenes still parse and
/// reach the validation): extreme integers for integers, extreme floats for floats, the
/// vocabulary of the schema for strings.
fn like(orig: &Value, rng: &mut Rng) -> Value {
    let pick = |rng: &mut Rng, n: u64| rng.next_u64() % n;
    match orig {
        Value::Number(n) if n.is_i64() || n.is_u64() => {
            let ints: [i64; 12] = [
                0,
                1,
                -1,
                2,
                3,
                64,
                65535,
                65536,
                1 << 31,
                1 << 32,
                i64::MAX,
                i64::MIN,
            ];
            json!(ints[pick(rng, ints.len() as u64) as usize])
        }
        Value::Number(_) => {
            let f = [
                0.0, -0.0, -1.0, 1e308, -1e308, 5e-324, 1e-300, 0.5, 1.0, 89.99, 180.0, 1e6,
            ];
            match pick(rng, 3) {
                0 => json!(rng.uniform(-10.0, 10.0)),
                _ => json!(f[pick(rng, f.len() as u64) as usize]),
            }
        }
        Value::String(_) => {
            let w = [
                "",
                "x",
                "perspective",
                "orthographic",
                "dual",
                "single",
                "path",
                "grid",
                "rays",
                "front",
                "back",
                "monotone_cubic",
                "linear",
                "planar",
                "spherical",
                "missing.hair",
                "../data/cycles/swatch_single.hair",
                "#ff0000",
                "#gg0000",
            ];
            json!(w[pick(rng, w.len() as u64) as usize])
        }
        Value::Bool(b) => json!(!b),
        Value::Array(a) => Value::Array(
            a.iter()
                .map(|x| {
                    if rng.next_u64().is_multiple_of(2) {
                        like(x, rng)
                    } else {
                        x.clone()
                    }
                })
                .collect(),
        ),
        Value::Object(_) => {
            let mut v = orig.clone();
            mutate(&mut v, rng, 3);
            v
        }
        Value::Null => wild(rng),
    }
}

/// Applies 1..4 random structural mutations to a JSON value.
fn mutate(v: &mut Value, rng: &mut Rng, depth: usize) {
    match v {
        Value::Object(map) if !map.is_empty() => {
            let keys: Vec<String> = map.keys().cloned().collect();
            let k = keys[(rng.next_u64() % keys.len() as u64) as usize].clone();
            match rng.next_u64() % 6 {
                0 => {
                    map.remove(&k);
                }
                1 => {
                    map.insert("unknown_key".into(), wild(rng));
                }
                2 | 3 if depth < 6 => mutate(map.get_mut(&k).unwrap(), rng, depth + 1),
                4 => {
                    map.insert(k, wild(rng));
                }
                _ => {
                    let v = like(&map[&k], rng);
                    map.insert(k, v);
                }
            }
        }
        Value::Array(a) if !a.is_empty() => {
            let i = (rng.next_u64() % a.len() as u64) as usize;
            match rng.next_u64() % 5 {
                0 => {
                    a.remove(i);
                }
                1 => a.push(wild(rng)),
                2 | 3 if depth < 6 => mutate(&mut a[i], rng, depth + 1),
                4 => a[i] = wild(rng),
                _ => a[i] = like(&a[i], rng),
            }
        }
        other => {
            *other = if rng.next_u64().is_multiple_of(4) {
                wild(rng)
            } else {
                like(other, rng)
            }
        }
    }
}

fn run(text: &str) {
    bodies::scene_json(text.as_bytes());
}

proptest! {
    #![proptest_config(config(256))]

    /// JSON-level mutations of the shipped scenes.
    #[test]
    fn mutated_scenes(which in 0usize..5, seed in any::<u64>(), k in 1usize..5) {
        let mut v: Value = serde_json::from_str(&scenes()[which]).unwrap();
        let mut rng = Rng::new(seed);
        for _ in 0..k {
            mutate(&mut v, &mut rng, 0);
        }
        run(&v.to_string());
    }

    /// Text-level mutations: truncation and byte flips (kept when still UTF-8).
    #[test]
    fn truncated_and_flipped_scenes(
        which in 0usize..5, cut in 0.0f64..=1.0,
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..6),
    ) {
        let mut b = scenes()[which].clone().into_bytes();
        for (pos, x) in flips {
            let i = ((pos * b.len() as f64) as usize).min(b.len() - 1);
            b[i] = x;
        }
        b.truncate((cut * b.len() as f64) as usize);
        bodies::scene_json(&b);
    }

    /// Random JSON-ish text.
    #[test]
    fn random_text(t in "[{}\\[\\]\":,0-9a-z_.e -]{0,200}") {
        run(&t);
    }

    /// Camera and light values drawn over every magnitude: Ok only with a finite frame.
    #[test]
    fn cameras_and_lights(
        pos in (-1e300f64..1e300, -10.0f64..10.0, prop_oneof![Just(0.0), -1e-200f64..1e-200]),
        up in (prop_oneof![Just(0.0), -1e3f64..1e3], -1e3f64..1e3, -1e3f64..1e3),
        fov in prop_oneof![Just(0.0), Just(180.0), Just(1e-300), 0.0f64..180.0],
        light in (prop_oneof![Just(0.0), Just(1e-200), -1e6f64..1e6], -1e6f64..1e6, -1e6f64..1e6),
        which in 0usize..3,
    ) {
        let (pos, up, light) = ([pos.0, pos.1, pos.2], [up.0, up.1, up.2], [light.0, light.1, light.2]);
        let mut v: Value = serde_json::from_str(&scenes()[which]).unwrap();
        v["camera"] = json!({"projection": "perspective", "position": pos, "look_at": [0, 0, 0],
                             "up": up, "fov_deg": fov});
        v["lights"] = json!([{"direction": light, "irradiance": [1, 1, 1]}]);
        run(&v.to_string());
    }
}

/// A scene with a generated swatch builds end to end (table, BVH, melanin), and a missing or
/// wrong hair source is a named error.
#[test]
fn small_scene_builds_and_sources_are_checked() {
    let mut v: Value = serde_json::from_str(&scenes()[0]).unwrap();
    v["hair"]["swatch"]["strands"] = json!(20);
    v["hair"]["swatch"]["points_per_strand"] = json!(8);
    v["render"]["width"] = json!(8);
    v["render"]["height"] = json!(8);
    let s = SceneFile::parse(&v.to_string(), Path::new("small.json")).unwrap();
    let (_, _, info) = s.build(&Overrides::default()).unwrap();
    assert_eq!(info.strands, 20);
    for hair in [
        json!({}),
        json!({"swatch": {}, "head": {}}),
        json!({"file": "missing.hair"}),
    ] {
        let mut w = v.clone();
        w["hair"] = hair.clone();
        let s = SceneFile::parse(&w.to_string(), Path::new("small.json")).unwrap();
        let e = s.hair_model().unwrap_err().0;
        assert!(e.contains("hair"), "{hair}: {e}");
    }
}

/// Huge render sizes must be rejected by the settings: `integrator::render` computes the
/// pixel count as `(w * h) as usize` in u32 (4294967296 for 65536 x 65536 wraps to 0), and a
/// density grid of u32::MAX voxels needs ~34 GB.
#[test]
fn huge_render_sizes_are_rejected() {
    let base: Value = serde_json::from_str(&scenes()[0]).unwrap();
    for (key, val) in [("width", 65536u64), ("grid_voxels", u32::MAX as u64)] {
        let mut v = base.clone();
        v["render"][key] = json!(val);
        if key == "width" {
            v["render"]["height"] = json!(65536);
        }
        let s = SceneFile::parse(&v.to_string(), Path::new("big.json")).unwrap();
        let r = s.settings(&Overrides::default());
        assert!(r.is_err(), "render.{key} = {val} accepted");
    }
}

/// A light direction of finite but huge components has a direction; `to_light` returns the
/// zero vector for it (glam's normalize of an infinite length) instead of the unit vector or an
/// Err.
#[test]
fn huge_light_direction_is_normalised() {
    let l = melanin_render::light::LightSpec {
        direction: [1e200, 1e200, 0.0],
        irradiance: [1.0; 3],
    };
    match l.to_light("lights[0]") {
        Ok(light) => {
            let d = light.direction;
            assert!((d.length() - 1.0).abs() < 1e-12, "direction {d}");
        }
        Err(e) => assert!(e.message().contains("lights[0].direction"), "{e}"),
    }
}

/// A camera 1e200 units from its target is rejected with "camera.position and camera.look_at
/// coincide", which is false (the difference overflows in normalize_or_zero); likewise an up
/// vector of 1e200 is "parallel to the viewing direction".
#[test]
fn far_camera_messages_are_true() {
    let c = melanin_render::camera::CameraSpec {
        projection: "orthographic".into(),
        position: [1e200, 0.0, 0.0],
        look_at: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        ortho_scale: Some(1.0),
        fov_deg: None,
    };
    if let Err(e) = c.to_camera(8, 8) {
        assert!(!e.message().contains("coincide"), "{e}");
    }
    let c = melanin_render::camera::CameraSpec {
        position: [0.0, 0.0, 1.0],
        up: [0.0, 1e200, 0.0],
        ..c
    };
    if let Err(e) = c.to_camera(8, 8) {
        assert!(!e.message().contains("parallel"), "{e}");
    }
}

/// The hair transform is validated (finite, scale > 0) but its result is not: a scale of 1e308
/// turns a swatch into infinite points, and `hair_model` returns them as a model.
#[test]
fn overflowing_transform_is_an_error() {
    let mut v: Value = serde_json::from_str(&scenes()[0]).unwrap();
    v["hair"]["swatch"]["strands"] = json!(4);
    v["hair"]["transform"] = json!({"scale": 1e308});
    let s = SceneFile::parse(&v.to_string(), Path::new("s.json")).unwrap();
    if let Ok(m) = s.hair_model() {
        assert!(m.validate().is_ok(), "{:?}", m.validate());
    }
}

/// Renders of extreme image shapes (1x1, 16384x1, 1x16384) of a small swatch, in each shading
/// mode: the right size, every pixel finite and >= 0, coverage in [0, 1].
#[test]
fn extreme_image_shapes_render() {
    let mut v: Value = serde_json::from_str(&scenes()[0]).unwrap();
    v["hair"]["swatch"]["strands"] = json!(30);
    v["hair"]["swatch"]["points_per_strand"] = json!(8);
    v["render"]["spp"] = json!(1);
    let s = SceneFile::parse(&v.to_string(), Path::new("shapes.json")).unwrap();
    // One build (the dual-scattering table is the slow part); each shape swaps the camera.
    let (mut scene, settings, _) = s.build(&Overrides::default()).unwrap();
    for (w, h, mode) in [
        (1, 1, "dual"),
        (1, 1, "path"),
        (16_384, 1, "dual"),
        (1, 16_384, "single"),
    ] {
        scene.camera = s.spec.camera.to_camera(w, h).unwrap();
        let settings = melanin_render::integrator::RenderSettings {
            mode: mode.parse().unwrap(),
            ..settings.clone()
        };
        let out = melanin_render::integrator::render(&scene, &settings, &|_, _| {}).unwrap();
        assert_eq!((out.image.width, out.image.height), (w, h));
        assert_eq!(out.image.pixels.len(), (w * h) as usize);
        for p in &out.image.pixels {
            assert!(
                p.iter().all(|c| c.is_finite() && *c >= 0.0),
                "{w}x{h} {mode}: {p:?}"
            );
        }
        assert!(out.coverage.iter().all(|c| (0.0..=1.0).contains(c)));
    }
}

/// The stricter checks (generators and `hair_model` validate what they build, segment lengths
/// must not overflow or underflow) still accept every shipped scene's hair.
#[test]
fn shipped_scenes_build_renderable_hair() {
    for name in [
        "swatch.json",
        "head.json",
        "swatch10k.json",
        "cycles/scenes/light_blonde.json",
        "cycles/scenes/ombre.json",
    ] {
        let s = SceneFile::load(&data(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let m = s.hair_model().unwrap_or_else(|e| panic!("{name}: {e}"));
        m.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        s.settings(&Overrides::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// A scene asking for a huge generated model is refused up front by `hair_model`, with an error
/// naming the key(s) (before: validate passed and the allocation aborted the process).
#[test]
fn huge_generated_hair_is_an_error_naming_the_keys() {
    let base: Value = serde_json::from_str(&scenes()[0]).unwrap();
    for (n, np) in [
        (10_000_000u64, 65_536u64),
        (100_000_000, 2),
        (2_000_000, 64),
    ] {
        let mut v = base.clone();
        v["hair"]["swatch"]["strands"] = json!(n);
        v["hair"]["swatch"]["points_per_strand"] = json!(np);
        let s = SceneFile::parse(&v.to_string(), Path::new("huge.json")).unwrap();
        match s.hair_model() {
            Ok(m) => panic!("{n} x {np}: built {} strands", m.strands.len()),
            Err(e) => assert!(e.0.contains("swatch.strands"), "{n} x {np}: {e}"),
        }
    }
}
