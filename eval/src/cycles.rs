//! The forward model against the bundled Blender Cycles renders (data/cycles/): `melanin
//! render` of a case's scene file (data/cycles/scenes/CASE.json) through a camera whose pixels
//! are exactly the Cycles pixels of a hair crop, against the mean linear RGB of that crop in the
//! Cycles EXR (data/cycles/renders/CASE.exr). Used by `tests/cycles_match.rs` and the
//! `cycles_crops` example.
use crate::error::EvalError;
use glam::DVec3;
use melanin_render::camera::{Camera, Projection};
use melanin_render::image_io::read_linear;
use melanin_render::integrator::{self, Mode, RenderScene, RenderSettings};
use melanin_render::scene::{Overrides, SceneFile};
use std::path::Path;

/// Pixel pitch of the Cycles camera, mm (ortho_scale 30 mm over 500 rows).
pub const PITCH: f64 = 0.06;
/// The Cycles image size.
pub const WIDTH: u32 = 400;
pub const HEIGHT: u32 = 500;
/// The cases of the bundled renders.
pub const CASES: [&str; 3] = ["light_blonde", "medium_brown", "ombre"];

/// A hair crop of a case: (case, label, [x, y, w, h] in Cycles pixels, origin top left).
pub const CROPS: [(&str, &str, [u32; 4]); 4] = [
    ("light_blonde", "centre", [110, 222, 48, 48]),
    ("medium_brown", "centre", [110, 222, 48, 48]),
    ("ombre", "root", [85, 56, 96, 32]),
    ("ombre", "tip", [85, 400, 96, 32]),
];

/// The mean linear RGB of the rectangle `r` of the Cycles render of `case`, under the
/// repository root `root`.
pub fn cycles_mean(root: &Path, case: &str, r: [u32; 4]) -> Result<[f64; 3], EvalError> {
    let img = read_linear(&root.join(format!("data/cycles/renders/{case}.exr")))?;
    Ok(img.mean_rect(r[0], r[1], r[0] + r[2], r[1] + r[3]))
}

/// An orthographic camera whose pixels are exactly the Cycles pixels of the rectangle `r`.
pub fn crop_camera(r: [u32; 4]) -> Camera {
    let cx = (r[0] as f64 + r[2] as f64 / 2.0) * PITCH - 12.0;
    let cy = 15.0 - (r[1] as f64 + r[3] as f64 / 2.0) * PITCH;
    Camera::look_at(
        DVec3::new(cx, cy, 100.0),
        DVec3::new(cx, cy, 0.0),
        DVec3::Y,
        Projection::Orthographic {
            height: r[3] as f64 * PITCH,
        },
        r[2],
        r[3],
    )
    .expect("a crop of positive size")
}

/// The scene of `case` in `mode` at `spp`, with its `fiber` replaced by `fiber` when given
/// (the JSON object of docs/guide/scenes.md).
pub fn case_scene(
    root: &Path,
    case: &str,
    mode: Mode,
    spp: u32,
    fiber: Option<&serde_json::Value>,
) -> Result<(RenderScene, RenderSettings), EvalError> {
    let path = root.join("data/cycles/scenes").join(format!("{case}.json"));
    let mut sf = SceneFile::load(&path)?;
    if let Some(f) = fiber {
        let mut v = serde_json::to_value(&sf.spec).map_err(|e| EvalError::Render(e.to_string()))?;
        v["fiber"] = f.clone();
        sf.spec =
            serde_json::from_value(v).map_err(|e| EvalError::Input(format!("fiber {f}: {e}")))?;
    }
    let o = Overrides {
        mode: Some(mode),
        spp: Some(spp),
        ..Overrides::default()
    };
    let (scene, settings, _) = sf.build(&o).map_err(|e| EvalError::from(e).context(case))?;
    Ok((scene, settings))
}

/// The mean linear RGB of our render of the crop `r` of `scene`.
pub fn render_crop(
    scene: &mut RenderScene,
    settings: &RenderSettings,
    r: [u32; 4],
) -> Result<[f64; 3], EvalError> {
    scene.camera = crop_camera(r);
    let img = integrator::render(scene, settings, &|_, _| {})?.image;
    Ok(img.mean_rect(0, 0, r[2], r[3]))
}

/// One crop compared: ours and Cycles' mean linear RGB.
#[derive(Clone, Debug)]
pub struct CropMeans {
    pub case: &'static str,
    pub label: &'static str,
    pub ours: [f64; 3],
    pub cycles: [f64; 3],
}

impl CropMeans {
    /// Ours over Cycles per channel.
    pub fn ratio(&self) -> [f64; 3] {
        [0, 1, 2].map(|c| self.ours[c] / self.cycles[c])
    }
}

/// Every crop of [`CROPS`] rendered in `mode` at `spp` (the fibre of the scene files, or
/// `fiber`), against the Cycles renders.
pub fn compare_crops(
    root: &Path,
    mode: Mode,
    spp: u32,
    fiber: Option<&serde_json::Value>,
) -> Result<Vec<CropMeans>, EvalError> {
    let mut out = Vec::new();
    for case in CASES {
        let (mut scene, settings) = case_scene(root, case, mode, spp, fiber)?;
        for (_, label, r) in CROPS.iter().filter(|c| c.0 == case) {
            out.push(CropMeans {
                case,
                label,
                ours: render_crop(&mut scene, &settings, *r)?,
                cycles: cycles_mean(root, case, *r)?,
            });
        }
    }
    Ok(out)
}
