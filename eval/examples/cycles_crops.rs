//! The table of the forward model against the bundled Blender Cycles renders: for each hair
//! crop of `melanin_eval::cycles::CROPS`, ours / Cycles per channel and the Delta E00 of the
//! crop means, as a Markdown row. The scene files' fibre unless `--fiber` gives another (the
//! `fiber` JSON object of the scene files, e.g. `'{"model": "marschner", "eta": 1.55,
//! "alpha_r_deg": -2.0, "beta_r_deg": 8.333}'`).
//!
//! ```text
//! cargo run --release -p melanin-eval --example cycles_crops -- [--mode path|dual|single]
//!     [--spp N] [--fiber JSON]
//! ```
use melanin_eval::cycles::compare_crops;
use melanin_render::image_io::delta_e00;
use melanin_render::integrator::Mode;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut mode, mut spp, mut fiber) = (Mode::Path, 64, None);
    let mut i = 0;
    while i < args.len() {
        let value = args.get(i + 1).unwrap_or_else(|| {
            eprintln!("cycles_crops: {} needs a value", args[i]);
            std::process::exit(2)
        });
        match args[i].as_str() {
            "--mode" => {
                mode = match value.as_str() {
                    "path" => Mode::Path,
                    "dual" => Mode::Dual,
                    "single" => Mode::Single,
                    m => {
                        eprintln!("cycles_crops: unknown mode {m} (path, dual, single)");
                        std::process::exit(2)
                    }
                }
            }
            "--spp" => {
                spp = value.parse().unwrap_or_else(|_| {
                    eprintln!("cycles_crops: --spp takes a positive integer, got {value}");
                    std::process::exit(2)
                })
            }
            "--fiber" => {
                fiber = Some(serde_json::from_str(value).unwrap_or_else(|e| {
                    eprintln!("cycles_crops: --fiber: {e}");
                    std::process::exit(2)
                }))
            }
            a => {
                eprintln!("cycles_crops: unknown option {a}");
                std::process::exit(2)
            }
        }
        i += 2;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let crops = compare_crops(&root, mode, spp, fiber.as_ref()).unwrap_or_else(|e| {
        eprintln!("cycles_crops: {e}");
        std::process::exit(1)
    });
    println!("| crop | ours / Cycles, R / G / B (Delta E00) |");
    println!("| --- | --- |");
    for m in crops {
        let r = m.ratio();
        let de = delta_e00(m.ours, m.cycles);
        println!(
            "| {} {} | {:.2} / {:.2} / {:.2} ({de:.1}) |",
            m.case, m.label, r[0], r[1], r[2]
        );
    }
}
