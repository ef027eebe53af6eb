//! Extreme photos through ingest (fitting/src/photo.rs) and the whole fit (fitting/src/fit/):
//! all-black, all-white, saturated, 1x1, 16k-wide, NaN / Inf / negative / huge values in an EXR,
//! empty and truncated files. Each must give an Err with a clear message or an Ok whose numbers
//! are finite and whose problems are flagged (warnings, clipped counts, large std), never a
//! panic. Files are written to a temporary folder and read back through `Photo::open`, so the
//! real decoders run.
//!
//! The fits use a coarse surrogate and dual-scattering table (the physics is not under test
//! here, only what the pipeline does with hostile pixels): about 0.1-0.5 s each.
use melanin_fitting::fit::{run_fit, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::dual_scattering::TableResolution;
use melanin_physics::fiber_config::FiberConfig;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::{mpsc, OnceLock};
use std::time::Duration;

/// A fresh folder under the system temp dir for this test binary.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("melanin_stress_photos_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn physics() -> &'static RenderPhysics {
    static P: OnceLock<RenderPhysics> = OnceLock::new();
    P.get_or_init(|| {
        let res = TableResolution {
            n_theta: 8,
            n_sigma: 16,
            n_theta_d: 8,
            n_phi: 16,
            n_window: 4,
            n_theta_r: 16,
            ..TableResolution::default()
        };
        RenderPhysics::with_resolution(FiberConfig::default(), res)
    })
}

fn config() -> SurrogateConfig {
    SurrogateConfig {
        angle_bins: 12,
        tilt_nodes: 1,
        sigma_nodes: 16,
        layers: 4,
        ambient_polar: 2,
        ambient_azimuth: 4,
        ..SurrogateConfig::default()
    }
}

/// A one-region spec over `rect` = [x, y, w, h], strands running down the rect's centre line.
fn spec(rect: [usize; 4], exposure: &str, knots: usize) -> FitSpec {
    let [x, y, w, h] = rect;
    let cx = x as f64 + 0.5 * w as f64;
    let json = format!(
        r#"{{"photo": "p.png", "light": {{"direction": [0.0, 0.5, 0.866]}}, "exposure": {exposure},
            "knots": {knots},
            "regions": [{{"name": "hair", "rects": [[{x}, {y}, {w}, {h}]],
                          "root": [{cx}, {y}], "tip": [{cx}, {}]}}]}}"#,
        y + h
    );
    FitSpec::from_json(&json, Path::new(""), None).expect("test spec")
}

/// Longest a fit of these small photos may take before it counts as hung (they take well under
/// a second; the limit is generous for a loaded CI machine).
const FIT_TIMEOUT: Duration = Duration::from_secs(60);

/// Runs the fit in its own thread; a panic or a fit that does not return within
/// [`FIT_TIMEOUT`] is a test failure naming the case (a hung thread is left behind and dies
/// with the test process).
fn fit(what: &str, photo: &Photo, spec: &FitSpec) -> Result<FitState, String> {
    let (photo, spec) = (photo.clone(), spec.clone());
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let r = catch_unwind(AssertUnwindSafe(|| {
            run_fit(&spec, &photo, physics(), config(), &mut |_| {})
        }));
        let _ = tx.send(r.map(|r| r.map_err(|e| e.to_string())));
    });
    match rx.recv_timeout(FIT_TIMEOUT) {
        Ok(Ok(r)) => {
            match &r {
                Ok(st) => eprintln!(
                    "{what}: Ok, rho_e {:?} +- {:?}, rho_p {:?}, warnings {:?}",
                    st.regions[0].rho_e, st.regions[0].std_e, st.regions[0].rho_p, st.warnings
                ),
                Err(e) => eprintln!("{what}: Err {e}"),
            }
            r
        }
        Ok(Err(_)) => panic!("{what}: run_fit panicked"),
        Err(_) => panic!("{what}: run_fit did not return within {FIT_TIMEOUT:?} (hung)"),
    }
}

/// Every number of an Ok fit finite, amounts in [0, 1], std >= 0.
fn check_finite(what: &str, st: &FitState) {
    for r in &st.regions {
        for v in r.rho_e.iter().chain(&r.rho_p) {
            assert!(
                v.is_finite() && (0.0..=1.0).contains(v),
                "{what}: rho {v} in {:?}",
                r
            );
        }
        for v in r.std_e.iter().chain(&r.std_p) {
            assert!(!v.is_nan() && *v >= 0.0, "{what}: std {v} in {:?}", r);
        }
    }
    assert!(st.loss.is_finite(), "{what}: loss {}", st.loss);
    for o in &st.observations {
        assert!(
            o.observed.iter().chain(&o.predicted).all(|v| v.is_finite()),
            "{what}: observation {o:?}"
        );
    }
}

/// A w x h 8-bit RGB PNG of one colour, written and read back.
fn png(name: &str, w: u32, h: u32, c: [u8; 3]) -> Photo {
    let p = tmp(name);
    image::RgbImage::from_pixel(w, h, image::Rgb(c))
        .save(&p)
        .unwrap();
    Photo::open(&p).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A w x h float EXR whose pixel i is `f(i)`, written and read back.
fn exr(name: &str, w: u32, h: u32, f: impl Fn(usize) -> [f32; 3]) -> Photo {
    let p = tmp(name);
    let mut img = image::Rgb32FImage::new(w, h);
    for (i, px) in img.pixels_mut().enumerate() {
        *px = image::Rgb(f(i));
    }
    image::DynamicImage::ImageRgb32F(img)
        .save_with_format(&p, image::ImageFormat::OpenExr)
        .unwrap();
    Photo::open(&p).unwrap_or_else(|e| panic!("{name}: {e}"))
}

const RECT: [usize; 4] = [4, 2, 24, 36];

/// Mid-brown hair colour (linear), roughly what a render of rho_e 0.15 gives at exposure 1.
const BROWN: [f32; 3] = [0.12, 0.07, 0.04];

#[test]
fn all_black_photo_is_an_error_or_flagged() {
    let photo = png("black.png", 32, 40, [0, 0, 0]);
    assert_eq!(photo.clipped_count(), 0);
    for exposure in [r#""auto""#, r#"{"value": 1.0}"#] {
        match fit("all black", &photo, &spec(RECT, exposure, 1)) {
            Err(e) => assert!(!e.is_empty()),
            Ok(st) => {
                check_finite("all black", &st);
                assert!(
                    !st.warnings.is_empty(),
                    "all-black photo (exposure {exposure}) fitted without a warning: {:?}",
                    st.regions
                );
            }
        }
    }
}

#[test]
fn all_white_and_saturated_photos_are_errors() {
    for (name, c) in [
        ("white.png", [255u8, 255, 255]),
        ("red_saturated.png", [255, 40, 20]),
        ("near_white.png", [254, 254, 254]),
    ] {
        let photo = png(name, 32, 40, c);
        assert_eq!(
            photo.clipped_count(),
            32 * 40,
            "{name}: every pixel is clipped"
        );
        let e = fit(name, &photo, &spec(RECT, r#""auto""#, 1))
            .err()
            .unwrap_or_else(|| panic!("{name}: a fit of only clipped pixels returned Ok"));
        assert!(
            e.contains("usable") || e.contains("clipped"),
            "{name}: unclear message: {e}"
        );
    }
}

#[test]
fn partly_saturated_region_counts_its_clipped_pixels() {
    // The left half of the region saturated, the right half brown.
    let p = tmp("half.png");
    let brown =
        BROWN.map(|v| (melanin_fitting::photo::linear_to_srgb(v as f64) * 255.0).round() as u8);
    let img = image::RgbImage::from_fn(32, 40, |x, _| {
        if x < 16 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb(brown)
        }
    });
    img.save(&p).unwrap();
    let photo = Photo::open(&p).unwrap();
    let st = fit(
        "half saturated",
        &photo,
        &spec(RECT, r#"{"value": 3.0}"#, 1),
    )
    .unwrap_or_else(|e| panic!("half-saturated region: {e}"));
    check_finite("half saturated", &st);
    let r = &st.regions[0];
    assert!(r.clipped > 0, "{r:?}");
    assert!(
        st.warnings.iter().any(|w| w.contains("clipped")),
        "no warning about clipped pixels: {:?}",
        st.warnings
    );
}

#[test]
fn one_pixel_photo_is_an_error_or_flagged() {
    let photo = png("one.png", 1, 1, [90, 60, 40]);
    assert_eq!((photo.width, photo.height), (1, 1));
    // A rect inside the photo, and one reaching past it.
    for rect in [[0, 0, 1, 1], [0, 0, 4, 4]] {
        match fit("1x1", &photo, &spec(rect, r#""auto""#, 1)) {
            Err(e) => assert!(!e.is_empty()),
            Ok(st) => {
                check_finite("1x1", &st);
                assert!(!st.warnings.is_empty(), "1x1 fit without a warning");
            }
        }
    }
}

#[test]
fn sixteen_k_wide_photo_fits() {
    // 16384 x 4 (a 16k-wide strip; the full 16384 x 10000 would be 2 GB of f32 RGB).
    let photo = png("wide.png", 16_384, 48, [90, 60, 40]);
    assert_eq!(photo.width, 16_384);
    let rect = [16_000, 4, 40, 40];
    match fit("16k wide", &photo, &spec(rect, r#"{"value": 3.0}"#, 1)) {
        Err(e) => panic!("16k-wide photo: {e}"),
        Ok(st) => check_finite("16k wide", &st),
    }
    // A rect beyond the right edge is an error naming the key.
    let e = fit(
        "16k wide",
        &photo,
        &spec([16_380, 4, 40, 40], r#""auto""#, 1),
    )
    .err()
    .map(|e| e.to_string());
    if let Some(e) = e {
        assert!(e.contains("rect") || e.contains("usable"), "{e}");
    }
}

#[test]
fn exr_with_nan_and_inf_marks_them_clipped_and_fits_the_rest() {
    let (w, h) = (32u32, 40u32);
    let bad = |i: usize| i.is_multiple_of(7);
    let photo = exr("nan_inf.exr", w, h, |i| {
        if bad(i) {
            match i % 3 {
                0 => [f32::NAN, 0.1, 0.1],
                1 => [f32::INFINITY, 0.1, 0.1],
                _ => [0.1, f32::NEG_INFINITY, 0.1],
            }
        } else {
            BROWN
        }
    });
    let n_bad = (0..(w * h) as usize).filter(|&i| bad(i)).count();
    assert_eq!(
        photo.clipped_count(),
        n_bad,
        "every NaN / inf pixel is marked clipped"
    );
    let st = fit("nan/inf exr", &photo, &spec(RECT, r#"{"value": 3.0}"#, 2))
        .unwrap_or_else(|e| panic!("EXR with some NaN / inf: {e}"));
    check_finite("nan/inf exr", &st);
    assert!(st.regions[0].clipped > 0);
}

#[test]
fn exr_of_only_nan_or_inf_is_an_error() {
    for (name, v) in [("all_nan.exr", f32::NAN), ("all_inf.exr", f32::INFINITY)] {
        let photo = exr(name, 32, 40, |_| [v; 3]);
        assert_eq!(photo.clipped_count(), 32 * 40);
        let e = fit(name, &photo, &spec(RECT, r#""auto""#, 1))
            .err()
            .unwrap_or_else(|| panic!("{name}: fitted a photo with no finite pixel"));
        assert!(e.contains("usable") || e.contains("clipped"), "{name}: {e}");
    }
}

/// Negative linear values (an EXR after a bad black-level subtraction), huge finite ones and
/// subnormal ones: an error, or a finite flagged fit.
fn exr_uniform_case(name: &str, c: [f32; 3]) {
    let photo = exr(name, 32, 40, |_| c);
    match fit(name, &photo, &spec(RECT, r#""auto""#, 1)) {
        Err(e) => assert!(!e.is_empty()),
        Ok(st) => {
            check_finite(name, &st);
            assert!(
                !st.warnings.is_empty(),
                "{name}: fitted without a warning: {:?}",
                st.regions
            );
        }
    }
}

/// Found by this suite (fixed): uncertainty.rs gauss_newton called nalgebra's pseudo_inverse
/// (SVD) on a J^T J that was not finite, and the SVD never converged, so `run_fit` hung on a
/// 32x40 EXR of linear (-0.05, -0.02, -0.01) with exposure auto. Now an error or a flagged fit.
#[test]
fn exr_negative_values() {
    exr_uniform_case("negative.exr", [-0.05, -0.02, -0.01]);
}

#[test]
fn exr_huge_values() {
    exr_uniform_case("huge.exr", [1e30; 3]);
}

#[test]
fn exr_f32_max_values() {
    exr_uniform_case("max.exr", [f32::MAX; 3]);
}

#[test]
fn exr_subnormal_values() {
    exr_uniform_case("subnormal.exr", [1e-40; 3]);
}

#[test]
fn empty_and_truncated_files_are_errors_naming_the_file() {
    let empty = tmp("empty.png");
    std::fs::write(&empty, b"").unwrap();
    let p = tmp("full.png");
    image::RgbImage::from_pixel(64, 64, image::Rgb([10, 20, 30]))
        .save(&p)
        .unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let cut = tmp("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = tmp("cut.exr");
    let mut img = image::Rgb32FImage::new(16, 16);
    img.pixels_mut().for_each(|p| *p = image::Rgb(BROWN));
    image::DynamicImage::ImageRgb32F(img)
        .save_with_format(&e, image::ImageFormat::OpenExr)
        .unwrap();
    let eb = std::fs::read(&e).unwrap();
    std::fs::write(&e, &eb[..eb.len() / 2]).unwrap();
    for f in [&empty, &cut, &e, &tmp("missing.png")] {
        let r = catch_unwind(|| Photo::open(f))
            .unwrap_or_else(|_| panic!("{f:?}: Photo::open panicked"));
        let msg = r
            .err()
            .unwrap_or_else(|| panic!("{f:?}: read as a photo"))
            .to_string();
        let name = f.file_name().unwrap().to_str().unwrap();
        assert!(msg.contains(name), "error does not name {name}: {msg}");
    }
}

/// Found by this suite (fixed): photos that carry no information about the hair came back as an
/// Ok fit with a standard deviation of exactly 0, i.e. a claim of certainty. A uniform EXR at
/// f32::MAX and one at 1e-40 (exposure auto) both give rho_e 0.0589, rho_p 0.03 +- 0 (the same
/// numbers for photos 10^78 apart in level, flagged only with "weak orientation"); an all-black
/// PNG gives rho_e 0.60 +- 0.00 while its "dark hair" warning says "trust the std". Expected: an
/// Err, or a std > 0 (and for the EXRs a warning about the level).
#[test]
fn information_free_photos_do_not_claim_certainty() {
    let cases = [
        ("max.exr", exr("max2.exr", 32, 40, |_| [f32::MAX; 3])),
        (
            "subnormal.exr",
            exr("subnormal2.exr", 32, 40, |_| [1e-40; 3]),
        ),
        ("black.png", png("black2.png", 32, 40, [0, 0, 0])),
    ];
    let mut bad = Vec::new();
    for (name, photo) in &cases {
        if let Ok(st) = fit(name, photo, &spec(RECT, r#""auto""#, 1)) {
            let r = &st.regions[0];
            if r.std_e.iter().chain(&r.std_p).any(|&s| s == 0.0) {
                bad.push(format!(
                    "{name}: rho_e {:?} +- {:?}, rho_p {:?} +- {:?}",
                    r.rho_e, r.std_e, r.rho_p, r.std_p
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "fits claiming certainty:\n{}",
        bad.join("\n")
    );
}
