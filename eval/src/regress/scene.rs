//! The scene JSON of a case (hair, lights, sky, scalp texture) and its render with AOVs.
use super::*;

pub(super) fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

/// The scene of a case, as scene-file JSON (written beside the photo so that `melanin render`
/// reproduces it), and the camera-space -> world rotation.
pub(super) fn scene_json(
    case: &Case,
    data_dir: &Path,
    full_melanin: &[RegionMelanin],
) -> Result<Value, EvalError> {
    let (hair, camera, scalp) = match &case.hair {
        Hair::Swatch { strands, seed } => (
            json!({"swatch": {"seed": seed, "strands": strands, "points_per_strand": 49}}),
            json!({"projection": "orthographic", "position": [-4.0, 0.0, 100.0], "look_at": [-4.0, 0.0, 0.0], "ortho_scale": 30.0}),
            (case.regions.len() == 2).then(|| {
                json!({"texture": "scalp.png", "regions": [
                    {"name": case.regions[0].name, "colour": "#ff0000"},
                    {"name": case.regions[1].name, "colour": "#0000ff"}]})
            }),
        ),
        Hair::Ponytail => {
            let p = data_dir.join("tressfx_ponytail").join("ponytail.tfxproj");
            if !p.is_file() {
                return Err(EvalError::Input(format!(
                    "{} not found (give the data folder with --data)",
                    p.display()
                )));
            }
            let abs = std::fs::canonicalize(&p)
                .map_err(|e| EvalError::Input(format!("{}: {e}", p.display())))?;
            if case.regions.len() != 1 {
                return Err(EvalError::Input("the ponytail case has one region".into()));
            }
            (
                json!({"file": abs}),
                json!({"projection": "orthographic", "position": [0.0, 80.0, -300.0], "look_at": [0.0, 80.0, 0.0], "ortho_scale": 120.0}),
                None,
            )
        }
    };
    let cam_spec: melanin_render::camera::CameraSpec =
        serde_json::from_value(camera.clone()).map_err(|e| EvalError::Render(e.to_string()))?;
    let cam = cam_spec.to_camera(case.size, case.size)?;
    let l = glam::DVec3::from_array(case.light).normalize();
    let world = cam.right * l.x + cam.up * l.y + cam.back * l.z;
    let e = case.irradiance;
    let a = case.ambient * e;
    let mut lights =
        vec![json!({"direction": [world.x, world.y, world.z], "irradiance": [e, e, e]})];
    for (d, irradiance) in sky_lights(case) {
        let w = cam.right * d.x + cam.up * d.y + cam.back * d.z;
        lights.push(json!({"direction": [w.x, w.y, w.z], "irradiance": [irradiance, irradiance, irradiance]}));
    }
    let mut scene = json!({
        "hair": hair,
        "regions": serde_json::to_value(full_melanin).map_err(|e| EvalError::Render(e.to_string()))?,
        "jitter_seed": 7,
        "camera": camera,
        "lights": lights,
        "ambient": [a, a, a],
        "background": [0.02 * e, 0.02 * e, 0.02 * e],
        "render": {"width": case.size, "height": case.size, "spp": case.spp, "mode": "dual", "seed": 3}
    });
    if let Some(s) = scalp {
        scene["scalp"] = s;
    }
    Ok(scene)
}

/// A photo-like case's environment lights: unit direction (camera space) and irradiance.
pub(super) fn sky_lights(case: &Case) -> Vec<(glam::DVec3, f64)> {
    match case.photo_like {
        Some(pl) if pl.sky > 0.0 => SKY_DIRECTIONS
            .iter()
            .map(|d| {
                (
                    glam::DVec3::from_array(*d).normalize(),
                    pl.sky * case.irradiance,
                )
            })
            .collect(),
        _ => Vec::new(),
    }
}

/// The radiance of a Lambertian patch of albedo `albedo` facing the camera under the case's
/// lights and ambient: albedo (sum_l E_l max(0, n . l) / pi + W), n = +z (the fitter's model of
/// its grey card).
pub(super) fn lambert_radiance(case: &Case, albedo: f64) -> f64 {
    let l = glam::DVec3::from_array(case.light).normalize();
    let mut e = case.irradiance * l.z.max(0.0);
    for (d, irradiance) in sky_lights(case) {
        e += irradiance * d.z.max(0.0);
    }
    albedo * (e / std::f64::consts::PI + case.ambient * case.irradiance)
}

/// The scene-file JSON of a case (what `prepare_case` writes as scene.json).
pub fn scene_json_pub(case: &Case, data_dir: &Path) -> Result<Value, EvalError> {
    scene_json(case, data_dir, &case.regions)
}

/// A left | right scalp texture for the swatch's planar UVs (u along the root line).
pub(super) fn write_scalp_texture(path: &Path) -> Result<(), EvalError> {
    let mut img = image::RgbImage::new(64, 4);
    for (x, _, p) in img.enumerate_pixels_mut() {
        *p = if x < 32 {
            image::Rgb([255, 0, 0])
        } else {
            image::Rgb([0, 0, 255])
        };
    }
    Ok(melanin_fitting::photo::save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )?)
}

pub(super) fn render_scene(path: &Path) -> Result<(SceneFile, RenderOutput), EvalError> {
    let sf = SceneFile::load(path)?;
    let out = render_file(&sf)?;
    Ok((sf, out))
}

pub(super) fn render_file(sf: &SceneFile) -> Result<RenderOutput, EvalError> {
    let (scene, settings, _) = sf.build(&Overrides::default())?;
    Ok(integrator::render(&scene, &settings, &|_, _| {})?)
}
