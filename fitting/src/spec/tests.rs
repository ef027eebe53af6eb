use super::*;

fn parse(s: &str) -> Result<FitSpec, SpecError> {
    FitSpec::from_json(s, Path::new("/specs"), None)
}

const GOOD: &str = r##"{
    "photo": "swatch.png",
    "light": {"direction": [0.0, 0.5, 0.866]},
    "exposure": {"reference": {"rect": [1, 2, 3, 4], "albedo": 0.18}},
    "regions": [
        {"name": "front", "rects": [[0, 0, 8, 8]], "root": [4, 0], "tip": [4, 8]},
        {"name": "back", "mask": "mask.png", "color": "#ff0000", "root": [0, 0], "tip": [0, 9]}
    ],
    "knots": 4
}"##;

#[test]
fn good_spec_parses_with_relative_paths() {
    let s = parse(GOOD).unwrap();
    assert_eq!(s.photo, PathBuf::from("/specs/swatch.png"));
    assert_eq!(s.knots, 4);
    assert_eq!(
        s.exposure,
        Exposure::Reference {
            rect: [1, 2, 3, 4],
            albedo: 0.18
        }
    );
    let d = s.light.direction().unwrap();
    assert!((d.length() - 1.0).abs() < 1e-12);
    assert_eq!(
        s.regions[1].area,
        Area::Mask {
            path: PathBuf::from("/specs/mask.png"),
            color: [255, 0, 0]
        }
    );
    // A CLI photo wins.
    let s2 = FitSpec::from_json(GOOD, Path::new("/specs"), Some(Path::new("other.exr"))).unwrap();
    assert_eq!(s2.photo, PathBuf::from("other.exr"));
}

#[test]
fn light_and_exposure_forms() {
    let mk = |light: &str, exp: &str| {
        parse(&format!(
            r#"{{"photo": "p.png", "light": {light}, "exposure": {exp},
             "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
        ))
    };
    assert_eq!(mk(r#""auto""#, r#""auto""#).unwrap().light, Light::Auto);
    assert_eq!(
        mk(r#"{"flash": true}"#, r#"{"value": 2.5}"#).unwrap().light,
        Light::Flash
    );
    assert_eq!(
        mk(r#"{"flash": true}"#, r#"{"value": 2.5}"#)
            .unwrap()
            .exposure,
        Exposure::Value(2.5)
    );
    for (l, e, key) in [
        (r#"{"dir": [0,0,1]}"#, r#""auto""#, "dir"),
        (r#"{"direction": [0,0,-1]}"#, r#""auto""#, "light.direction"),
        (r#"{"direction": [0,0]}"#, r#""auto""#, "light.direction"),
        (r#""sun""#, r#""auto""#, "light"),
        (r#""auto""#, r#"{"value": -1}"#, "exposure.value"),
        (
            r#""auto""#,
            r#"{"reference": {"rect": [0,0,1,1], "albedo": 2}}"#,
            "albedo",
        ),
        (
            r#""auto""#,
            r#"{"reference": {"rect": [0,0,1,1], "albedo": 0.5, "x": 1}}"#,
            "`x`",
        ),
    ] {
        let e = mk(l, e).unwrap_err().0;
        assert!(e.contains(key), "{e} should name {key}");
    }
}

#[test]
fn chart_exposure_and_photo_encoding_keys() {
    let rects: Vec<String> = (0..24).map(|i| format!("[{}, 0, 4, 4]", 4 * i)).collect();
    let cc = format!(
        r#"{{"chart": {{"kind": "colorchecker24", "patches": [{}]}}}}"#,
        rects.join(", ")
    );
    let mk = |exp: &str, enc: &str| {
        parse(&format!(
            r#"{{"photo": "p.png", "light": "auto", "exposure": {exp}, {enc}
             "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
        ))
    };
    let s = mk(&cc, r#""photo_encoding": "chart","#).unwrap();
    assert_eq!(s.photo_encoding, Some(PhotoEncoding::Chart));
    match &s.exposure {
        Exposure::Chart(c) => {
            assert_eq!(c.patches.len(), 24);
            assert_eq!(c.patches[23].name, "black 2");
        }
        other => panic!("expected a chart, got {other:?}"),
    }
    assert_eq!(mk(&cc, "").unwrap().photo_encoding, None);
    assert_eq!(
        mk(r#""auto""#, r#""photo_encoding": "linear","#)
            .unwrap()
            .photo_encoding,
        Some(PhotoEncoding::Linear)
    );
    for (exp, enc, key) in [
        (
            r#""auto""#,
            r#""photo_encoding": "chart","#,
            "photo_encoding",
        ),
        (
            r#"{"value": 2}"#,
            r#""photo_encoding": "chart","#,
            "exposure.chart",
        ),
        (
            r#""auto""#,
            r#""photo_encoding": "gamma22","#,
            "photo_encoding",
        ),
        (r#""auto""#, r#""photo_encoding": 1,"#, "photo_encoding"),
        (
            r#"{"chart": {"kind": "colorchecker24", "patches": [[0, 0, 4, 4]]}}"#,
            "",
            "exposure.chart.patches",
        ),
        (
            r#"{"chart": {"patches": [{"rect": [0, 0, 2, 2], "srgb8": [1, 2]}]}, "value": 1}"#,
            "",
            "exactly one",
        ),
    ] {
        let e = mk(exp, enc).unwrap_err().0;
        assert!(e.contains(key), "{e} should name {key}");
    }
    // A patch outside the photo is named by the check against it.
    let s = mk(&cc, "").unwrap();
    let photo = Photo::from_linear(95, 10, vec![[0.1; 3]; 950]);
    let e = s.check_against(&photo).unwrap_err().0;
    assert!(
        e.contains("exposure.chart.patches[23]") && e.contains("outside"),
        "{e}"
    );
}

#[test]
fn bad_regions_are_named() {
    let reg = |r: &str| {
        parse(&format!(
            r#"{{"photo": "p.png", "light": "auto", "regions": [{r}]}}"#
        ))
    };
    let cases = [
        (
            r##"{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5], "colour": "#fff"}"##,
            "colour",
        ),
        (
            r#"{"name": "a", "rects": [[0,0,1,1]], "root": [3,3], "tip": [3,3]}"#,
            "coincide",
        ),
        (
            r#"{"name": "a", "rects": [[0,0,0,1]], "root": [0,0], "tip": [0,5]}"#,
            "rects[0]",
        ),
        (
            r#"{"name": "a", "root": [0,0], "tip": [0,5]}"#,
            "`rects` or `mask`",
        ),
        (
            r#"{"name": "a", "mask": "m.png", "root": [0,0], "tip": [0,5]}"#,
            "`color`",
        ),
        (
            r#"{"name": "a", "mask": "m.png", "color": "red", "root": [0,0], "tip": [0,5]}"#,
            "`color`",
        ),
    ];
    for (r, key) in cases {
        let e = reg(r).unwrap_err().0;
        assert!(
            e.contains(key) && e.contains("regions[0]"),
            "{e} should name {key}"
        );
    }
    let e = parse(r#"{"photo": "p.png", "light": "auto", "regions": [], "knots": 2}"#)
        .unwrap_err()
        .0;
    assert!(e.contains("regions"), "{e}");
    let e = parse(r#"{"photo": "p.png", "light": "auto", "regionz": []}"#)
        .unwrap_err()
        .0;
    assert!(e.contains("regionz"), "{e}");
    let e = parse(r#"{"light": "auto", "regions": [{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}]}"#)
        .unwrap_err()
        .0;
    assert!(e.contains("photo"), "{e}");
}

#[test]
fn rect_outside_photo_and_empty_mask() {
    let photo = Photo::from_linear(10, 10, vec![[0.1; 3]; 100]);
    let s = parse(
        r#"{"photo": "p.png", "light": "auto",
            "regions": [{"name": "a", "rects": [[5,5,6,2]], "root": [0,0], "tip": [0,5]}]}"#,
    )
    .unwrap();
    let e = region_pixels(&s, &photo).unwrap_err().0;
    assert!(e.contains("outside") && e.contains("rects[0]"), "{e}");

    let d = std::env::temp_dir().join(format!("melanin_spec_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let mut m = image::RgbImage::new(10, 10);
    m.put_pixel(2, 3, image::Rgb([255, 0, 0]));
    m.save(d.join("m.png")).unwrap();
    let mk = |c: &str| {
        FitSpec::from_json(
            &format!(
                r#"{{"photo": "p.png", "light": "auto",
                "regions": [{{"name": "a", "mask": "m.png", "color": "{c}", "root": [0,0], "tip": [0,5]}}]}}"#
            ),
            &d,
            None,
        )
        .unwrap()
    };
    let px = region_pixels(&mk("#ff0000"), &photo).unwrap();
    assert_eq!(px[0].pixels, vec![32]);
    let e = region_pixels(&mk("#00ff00"), &photo).unwrap_err().0;
    assert!(e.contains("empty region") && e.contains("#00ff00"), "{e}");
}

#[test]
fn model_keys() {
    let mk = |m: &str| {
        parse(&format!(
            r#"{{"photo": "p.png", "light": "auto", "model": {m},
             "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
        ))
    };
    let s = mk(r#"{"ambient": 0.02, "specular": "fit", "depth": "fit", "tilt_spread_deg": 10}"#)
        .unwrap();
    assert_eq!(s.model.ambient, Ambient::Fixed(0.02));
    assert_eq!(s.model.specular, Specular::Fit);
    assert_eq!(s.model.depth, Depth::Fit);
    assert_eq!(s.model.behind_fibres, 0.0, "nothing behind by default");
    assert_eq!(
        s.model.ambient_tint,
        Given::Fixed([1.0; 3]),
        "the key's colour"
    );
    assert_eq!(s.model.ambient_front, Given::Fixed(0.0), "uniform");
    let e = mk(r#"{"ambient_tint": [0.9, 1.2, 1.8], "ambient_front": "fit", "ambient_up": 0.5}"#)
        .unwrap()
        .model;
    // The tint is relative to green.
    assert_eq!(e.ambient_tint, Given::Fixed([0.75, 1.0, 1.5]));
    assert_eq!(e.ambient_front, Given::Fit);
    assert_eq!(e.ambient_up, Given::Fixed(0.5));
    assert_eq!(
        mk(r#"{"ambient_tint": "fit"}"#).unwrap().model.ambient_tint,
        Given::Fit
    );
    assert_eq!(
        mk(r#"{"ambient_behind": true}"#)
            .unwrap()
            .model
            .behind_fibres,
        BEHIND_FIBRES
    );
    assert_eq!(
        mk(r#"{"ambient_behind": 5}"#).unwrap().model.behind_fibres,
        5.0
    );
    for (m, key) in [
        (r#"{"ambient_behind": "yes"}"#, "model.ambient_behind"),
        (r#"{"ambient_behind": -2}"#, "model.ambient_behind"),
        (r#"{"ambient": -1}"#, "model.ambient"),
        (r#"{"specular": "yes"}"#, "model.specular"),
        (r#"{"depth": 50}"#, "model.depth"),
        (r#"{"tilt": 3}"#, "tilt"),
        (r#"{"ambient_tint": [1, 1]}"#, "model.ambient_tint"),
        (r#"{"ambient_tint": [1, 0, 1]}"#, "model.ambient_tint"),
        (r#"{"ambient_tint": [1, 1, 500]}"#, "model.ambient_tint"),
        (r#"{"ambient_tint": "blue"}"#, "model.ambient_tint"),
        (r#"{"ambient_front": 1.5}"#, "model.ambient_front"),
        (r#"{"ambient_front": "yes"}"#, "model.ambient_front"),
        (r#"{"ambient_up": -2}"#, "model.ambient_up"),
        (r#"{"ambient_up": [0]}"#, "model.ambient_up"),
    ] {
        let e = mk(m).unwrap_err().0;
        assert!(e.contains(key), "{e} should name {key}");
    }
}

#[test]
fn flag_form() {
    let s = FitSpec::from_flags(
        Path::new("a.jpg"),
        &["1,2,3,4".into()],
        "2,2",
        "2,40",
        Some("0,0.5,0.866"),
        None,
        Some("5,5,4,4,0.18"),
        3,
    )
    .unwrap();
    assert_eq!(s.regions[0].area, Area::Rects(vec![[1, 2, 3, 4]]));
    assert_eq!(
        s.exposure,
        Exposure::Reference {
            rect: [5, 5, 4, 4],
            albedo: 0.18
        }
    );
    assert_eq!(s.knots, 3);
    let e = FitSpec::from_flags(
        Path::new("a.jpg"),
        &["1,2,3".into()],
        "2,2",
        "2,4",
        None,
        None,
        None,
        1,
    )
    .unwrap_err()
    .0;
    assert!(e.contains("--rect"), "{e}");
}
