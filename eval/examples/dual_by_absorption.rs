//! How far `dual`'s multiple scattering falls short of the path tracer's, channel by channel,
//! as a function of the channel's absorption: the Cycles swatch (data/cycles/, the light-blonde
//! scene's strands, camera and sun, no environment) with one uniform melanin pair at a time,
//! its centre crop rendered in `path` and in `dual`. Each row prints sigma_a (per unit radius),
//! the single-scattering radiance, `path`'s multiple scattering (path minus single) and
//! `dual` over `path` per channel. The light-blonde row is the one `DENSITY_BACK` is
//! calibrated on (docs/reference.md, "Dual against path").
//!
//! ```text
//! cargo run --release -p melanin-eval --example dual_by_absorption -- [--spp 128]
//! ```
use melanin_eval::cycles::render_crop;
use melanin_physics::absorption::sigma_a_rho;
use melanin_render::integrator::Mode;
use melanin_render::scene::{Overrides, SceneFile};
use std::path::Path;

/// The centre crop of the Cycles swatch (x, y, w, h in Cycles pixels).
const CROP: [u32; 4] = [110, 222, 48, 48];
/// Melanin pairs (rho_e, rho_p): light blonde, two darker blondes, medium brown, dark brown.
const PAIRS: [(f64, f64); 5] = [
    (0.07, 0.06),
    (0.10, 0.08),
    (0.13, 0.08),
    (0.28, 0.12),
    (0.40, 0.08),
];

fn crop(mode: Mode, spp: u32, rho: (f64, f64), root: &Path) -> Result<[f64; 3], String> {
    // The light-blonde scene file with the region's melanin replaced.
    let mut sf = SceneFile::load(&root.join("data/cycles/scenes/light_blonde.json"))
        .map_err(|e| e.to_string())?;
    let mut v = serde_json::to_value(&sf.spec).map_err(|e| e.to_string())?;
    v["regions"][0]["eumelanin"] = rho.0.into();
    v["regions"][0]["pheomelanin"] = rho.1.into();
    sf.spec = serde_json::from_value(v).map_err(|e| e.to_string())?;
    let o = Overrides {
        mode: Some(mode),
        spp: Some(spp),
        ..Overrides::default()
    };
    let (mut scene, settings, _) = sf.build(&o).map_err(|e| e.to_string())?;
    scene.ambient = [0.0; 3];
    render_crop(&mut scene, &settings, CROP).map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spp = match args.as_slice() {
        [] => 128,
        [flag, n] if flag == "--spp" => n.parse().unwrap_or_else(|_| {
            eprintln!("dual_by_absorption: --spp takes a positive integer, got {n}");
            std::process::exit(2)
        }),
        _ => {
            eprintln!("usage: dual_by_absorption [--spp N]");
            std::process::exit(2)
        }
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    println!(
        "| rho_e / rho_p | channel | sigma_a | single | path's multiple scattering | dual / path |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for rho in PAIRS {
        let run = |mode, spp| {
            crop(mode, spp, rho, &root).unwrap_or_else(|e| {
                eprintln!("dual_by_absorption: {e}");
                std::process::exit(1)
            })
        };
        let path = run(Mode::Path, spp);
        let single = run(Mode::Single, 32);
        let dual = run(Mode::Dual, 32);
        let sigma = sigma_a_rho(rho.0, rho.1);
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            println!(
                "| {:.2} / {:.2} | {name} | {:.3} | {:.4} | {:.4} | {:.3} |",
                rho.0,
                rho.1,
                sigma[c],
                single[c],
                path[c] - single[c],
                dual[c] / path[c]
            );
        }
    }
}
