//! Round trips of the whole fit on photos made by its own pixel model.
use super::*;
use crate::photo::Photo;
use crate::spec::FitSpec;
use crate::surrogate::tests::ToyPhysics;
use crate::surrogate::{angle_bin, build_tables};
use crate::surrogate::{depth_weights, SurrogateConfig};
use glam::DVec3;

/// A photo made by the pixel model itself with the toy physics (a round trip of the
/// machinery: binning, tables, solver, uncertainty; NOT a validation of the physics, which
/// the tests on renders of `melanin render` do).
fn round_trip_photo(
    rho_e: impl Fn(f64) -> f64,
    rho_p: impl Fn(f64) -> f64,
    x: f64,
    light: DVec3,
) -> Photo {
    round_trip_photo_ambient(rho_e, rho_p, x, light, 0.03)
}

/// [`round_trip_photo`] with the ambient level W / E `ambient`.
fn round_trip_photo_ambient(
    rho_e: impl Fn(f64) -> f64,
    rho_p: impl Fn(f64) -> f64,
    x: f64,
    light: DVec3,
    ambient: f64,
) -> Photo {
    let (w, h) = (48, 200);
    let cfg = SurrogateConfig::default();
    let mut need = vec![false; cfg.angle_bins];
    let bin = angle_bin(1.5 * std::f64::consts::PI, cfg.angle_bins);
    need[bin] = true;
    let tabs = build_tables(&ToyPhysics, light, &need, cfg);
    // The fitter's own depth for this light and strand direction (round trip).
    let dw = depth_weights(tabs.light_depth[bin], cfg.layers);
    let mut rgb = Vec::new();
    for y in 0..h {
        let t = (y as f64 + 0.5) / h as f64;
        let s = melanin_physics::absorption::sigma_a_rho(rho_e(t), rho_p(t));
        let v = s.map(|sc| {
            let l = &tabs.light[bin].as_ref().unwrap();
            ((0..cfg.layers).map(|j| dw[j] * l[j].eval(sc)).sum::<f64>()
                + ambient * tabs.ambient.eval(sc))
                * x
        });
        for xx in 0..w {
            // Strand texture: mean 1 over each 4 px period, so crop means are unbiased.
            let m = 1.0 + 0.3 * (xx as f64 * std::f64::consts::TAU / 4.0).sin();
            rgb.push(v.map(|c| (c * m) as f32));
        }
    }
    Photo::from_linear(w, h, rgb)
}

fn spec_json(exposure: &str, knots: usize) -> FitSpec {
    FitSpec::from_json(
        &format!(
            r#"{{"photo": "x.png", "light": {{"direction": [-0.3, 0.45, 0.84]}}, "exposure": {exposure},
            "regions": [{{"name": "a", "rects": [[0, 0, 48, 200]], "root": [24, 0], "tip": [24, 200]}}], "knots": {knots}}}"#
        ),
        std::path::Path::new(""),
        None,
    )
    .unwrap()
}

#[test]
fn round_trip_recovers_curves_with_given_exposure() {
    let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
    let photo = round_trip_photo(|t| 0.10 + 0.12 * t, |_| 0.06, 3.0, l);
    let spec = spec_json(r#"{"value": 3.0}"#, 2);
    let st = run_fit(
        &spec,
        &photo,
        &ToyPhysics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    let r = &st.regions[0];
    assert!(
        (r.rho_e[0] - 0.10).abs() < 0.01 && (r.rho_e[1] - 0.22).abs() < 0.01,
        "{:?}",
        r.rho_e
    );
    assert!(
        (r.rho_p[0] - 0.06).abs() < 0.02 && (r.rho_p[1] - 0.06).abs() < 0.02,
        "{:?}",
        r.rho_p
    );
    for k in 0..2 {
        assert!(r.std_e[k] > 0.0 && r.std_e[k] < 0.05, "{:?}", r.std_e);
    }
    assert!(st.loss < 1.0, "loss {}", st.loss);
}

#[test]
fn round_trip_is_deterministic_and_auto_exposure_is_close() {
    let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
    let photo = round_trip_photo(|_| 0.15, |_| 0.1, 2.0, l);
    let spec = spec_json(r#""auto""#, 1);
    let a = run_fit(
        &spec,
        &photo,
        &ToyPhysics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    let b = run_fit(
        &spec,
        &photo,
        &ToyPhysics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(a.regions[0].rho_e, b.regions[0].rho_e);
    assert_eq!(a.physical.exposure, b.physical.exposure);
    let r = &a.regions[0];
    // The truth lies within 2 std (exposure and darkness trade off; the std must say so).
    assert!(
        (r.rho_e[0] - 0.15).abs() < 2.0 * r.std_e[0].max(0.005),
        "{:?} {:?}",
        r.rho_e,
        r.std_e
    );
}

#[test]
fn unknown_ambient_std_covers_the_levels_the_photo_cannot_tell_apart() {
    // The same hair under ambients from 0.3% to 20% of the key (the key's own diffuse share
    // on a card is cos / pi = 0.27), exposed by a grey card beside it, the ambient left to
    // the fit. The card's radiance is albedo (cos / pi + a) per unit key irradiance, so the
    // exposure the fit infers follows the ambient it assumes: the photo's three colour
    // numbers meet rho_e, rho_p, the R scale and the ambient, and the level comes mostly
    // from its prior (0.01 x/ 10). At a low level the pixels hardly depend on it
    // (d ln X / d ln a = a / (0.27 + a)), so a std linearised there misses what a level
    // of 0.1-0.2 does; the truth must lie within 2 reported std for every level. Measured:
    // z = 0.1 / 0.9 / 1.5 (rho_e; rho_p alike); the linearised std gave 0.2 / 1.7 / 2.8.
    let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
    let spec = FitSpec::from_json(
        r#"{"photo": "x.png", "light": {"direction": [-0.3, 0.45, 0.84]},
            "exposure": {"reference": {"rect": [50, 10, 12, 12], "albedo": 0.18}},
            "regions": [{"name": "a", "rects": [[0, 0, 48, 200]], "root": [24, 0], "tip": [24, 200]}], "knots": 1}"#,
        std::path::Path::new(""),
        None,
    )
    .unwrap();
    let x = 2.0;
    for amb in [0.003, 0.1, 0.2] {
        let hair = round_trip_photo_ambient(|_| 0.12, |_| 0.08, x, l, amb);
        // The hair in columns 0-47, a card of albedo 0.18 facing the camera in 48-63.
        let card = (0.18 * x * (l.z / std::f64::consts::PI + amb)) as f32;
        let (w, h) = (64, hair.height);
        let mut rgb = Vec::with_capacity(w * h);
        for y in 0..h {
            for xx in 0..w {
                rgb.push(if xx < hair.width {
                    hair.rgb[y * hair.width + xx]
                } else {
                    [card; 3]
                });
            }
        }
        let photo = Photo::from_linear(w, h, rgb);
        let st = run_fit(
            &spec,
            &photo,
            &ToyPhysics,
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .unwrap();
        let r = &st.regions[0];
        eprintln!(
            "ambient {amb}: fit {:.4} x/ {:.2}, rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}",
            st.physical.ambient,
            st.ambient_log_std.exp(),
            r.rho_e[0],
            r.std_e[0],
            r.rho_p[0],
            r.std_p[0]
        );
        assert!(
            (r.rho_e[0] - 0.12).abs() <= 2.0 * r.std_e[0],
            "ambient {amb}: rho_e {} +- {}",
            r.rho_e[0],
            r.std_e[0]
        );
        assert!(
            (r.rho_p[0] - 0.08).abs() <= 2.0 * r.std_p[0],
            "ambient {amb}: rho_p {} +- {}",
            r.rho_p[0],
            r.std_p[0]
        );
        assert!(st.ambient_log_std > 0.0 && st.ambient_log_std.is_finite());
    }
}
