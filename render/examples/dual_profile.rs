//! Where dual mode's time goes on the bench's crop: set-up parts and the image loop.
//!
//! ```text
//! cargo run --release -p melanin-render --example dual_profile -- [--size 96] [--ortho-scale 5.625] [--spp 4]
//! ```
use glam::DVec3;
use melanin_render::density::{DensityGrids, FibreMoments, GridLayout};
use melanin_render::integrator::{render, Mode, RenderSettings};
use melanin_render::sampling::fibonacci_sphere;
use melanin_render::scene::{Overrides, SceneFile};
use std::time::Instant;

use melanin_render::integrator::process_cpu_seconds as cpu_seconds;

fn main() {
    let mut size = 96u32;
    let mut ortho = 5.625;
    let mut spp = 4u32;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i + 1 < args.len() {
        match args[i].as_str() {
            "--size" => size = args[i + 1].parse().expect("--size"),
            "--ortho-scale" => ortho = args[i + 1].parse().expect("--ortho-scale"),
            "--spp" => spp = args[i + 1].parse().expect("--spp"),
            _ => {}
        }
        i += 2;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/swatch10k.json");
    let mut sf = SceneFile::load(std::path::Path::new(path)).expect("scene");
    sf.spec.camera.ortho_scale = Some(ortho);
    let ov = Overrides { width: Some(size), height: Some(size), ..Overrides::default() };
    let (scene, base, _) = sf.build(&ov).expect("build");
    let geom = scene.bvh.geometry();
    let time = |name: &str, f: &mut dyn FnMut()| {
        let (c0, t0) = (cpu_seconds(), Instant::now());
        f();
        println!("{name}: {:.3} s CPU, {:.3} s wall", cpu_seconds() - c0, t0.elapsed().as_secs_f64());
    };
    let mut layout = None;
    time("layout", &mut || layout = GridLayout::fit(geom, base.grid_voxels, 8));
    let layout = layout.expect("layout");
    println!("  dims {:?}", layout.dims);
    let mut moments = None;
    time("moments", &mut || moments = Some(FibreMoments::build(geom, layout)));
    let moments = moments.expect("moments");
    let mut grids = None;
    time("16 grids", &mut || grids = Some(DensityGrids::build(&moments, &fibonacci_sphere(16))));
    let mut grids = grids.expect("grids");
    let mut pts: Vec<(DVec3, usize, usize)> = Vec::new();
    let cam = &scene.camera;
    for k in 0..512 {
        let (o, d) = cam.ray((k % 23) as f64 / 23.0 * cam.width as f64, (k / 23) as f64 / 23.0 * cam.height as f64);
        if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
            pts.push((h.point, h.strand, h.segment));
        }
    }
    time("calibration", &mut || grids.calibrate_visibility(&scene.bvh, &pts));
    for s in [1, spp] {
        let st = RenderSettings { mode: Mode::Dual, spp: s, ..base.clone() };
        let (c0, t0) = (cpu_seconds(), Instant::now());
        let out = render(&scene, &st, &|_, _| {}).expect("render");
        println!(
            "dual {s} spp: {:.3} s CPU, {:.3} s wall (setup {:.3} s wall, loop {:.3} s wall, {} hair samples)",
            cpu_seconds() - c0,
            t0.elapsed().as_secs_f64(),
            out.stats.setup_seconds,
            out.stats.render_seconds,
            out.stats.hair_samples
        );
    }
}
