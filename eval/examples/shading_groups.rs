//! Per-sample against per-fibre, per-fibre-ambient and per-fibre-counts shading (`RenderSettings::shading`) on the dual_vs_path bench's
//! crop: time, shadings per pixel, and the error each makes against a converged per-sample
//! render; and the difference the grouping makes at convergence (its bias).
//!
//! ```text
//! cargo run --release -p melanin-eval --example shading_groups -- [--size 192]
//!     [--ortho-scale 11.25] [--conv-spp 128] [--max-spp 16] [--mode dual|single] [--repeats 3]
//!     [--no-ambient] [--path-spp N]
//! ```
//!
//! Same scene as the bench (data/swatch10k.json, brown: rho_e 0.15, rho_p 0.12, seed 11; the
//! reference is a per-sample render at `--conv-spp` with seed 1011). Errors are CIEDE2000 over
//! the pixels the reference covers with hair (coverage >= 0.5): mean per-pixel Delta E00 and the
//! Delta E00 of the mean colour. CPU seconds are the process's (load-robust), the least of
//! `--repeats` runs, as is the wall time.
use melanin_render::image_io::{masked_delta_e00, Image};
use melanin_render::integrator::{
    render, Mode, RenderOutput, RenderScene, RenderSettings, Shading,
};
use melanin_render::scene::{Overrides, SceneFile};
use melanin_render::strand_melanin::Curve;
use std::time::Instant;

fn cpu_seconds() -> f64 {
    melanin_render::process_time::cpu_seconds().unwrap_or(0.0)
}

struct Run {
    out: RenderOutput,
    cpu: f64,
    wall: f64,
}

fn run(scene: &RenderScene, s: &RenderSettings, repeats: u32) -> Run {
    let mut best: Option<Run> = None;
    for _ in 0..repeats.max(1) {
        let (c0, t0) = (cpu_seconds(), Instant::now());
        let out = render(scene, s, &|_, _| {}).expect("render");
        let (cpu, wall) = (cpu_seconds() - c0, t0.elapsed().as_secs_f64());
        best = Some(match best {
            None => Run { out, cpu, wall },
            Some(b) => Run {
                cpu: b.cpu.min(cpu),
                wall: b.wall.min(wall),
                out: b.out,
            },
        });
    }
    best.expect("one run")
}

/// (mean per-pixel Delta E00, Delta E00 of the mean colour) over the mask.
fn errors(a: &Image, b: &Image, mask: &[bool]) -> (f64, f64) {
    let d = masked_delta_e00(a, b, mask).unwrap_or_else(|e| panic!("{e}"));
    (d.mean, d.of_mean)
}

/// Mean linear colour over the mask.
fn mean_rgb(a: &Image, mask: &[bool]) -> [f64; 3] {
    let (mut m, mut n) = ([0.0; 3], 0usize);
    for (p, _) in a.pixels.iter().zip(mask).filter(|(_, &k)| k) {
        for c in 0..3 {
            m[c] += p[c];
        }
        n += 1;
    }
    m.map(|v| v / n.max(1) as f64)
}

fn main() {
    let (mut size, mut ortho, mut conv_spp, mut max_spp, mut repeats) =
        (192u32, 11.25f64, 128u32, 16u32, 3u32);
    let mut mode = Mode::Dual;
    let mut path_spp = 0u32;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i + 1 < args.len() {
        let v = &args[i + 1];
        match args[i].as_str() {
            "--size" => size = v.parse().expect("--size N"),
            "--ortho-scale" => ortho = v.parse().expect("--ortho-scale MM"),
            "--conv-spp" => conv_spp = v.parse().expect("--conv-spp N"),
            "--max-spp" => max_spp = v.parse().expect("--max-spp N"),
            "--repeats" => repeats = v.parse().expect("--repeats N"),
            "--mode" => mode = v.parse().expect("--mode dual|single"),
            "--path-spp" => path_spp = v.parse().expect("--path-spp N"),
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/swatch10k.json");
    let mut sf = SceneFile::load(std::path::Path::new(path)).expect("scene");
    sf.spec.camera.ortho_scale = Some(ortho);
    for r in &mut sf.spec.regions {
        r.eumelanin = Curve::Constant(0.15);
        r.pheomelanin = Curve::Constant(0.12);
    }
    let ov = Overrides {
        width: Some(size),
        height: Some(size),
        ..Overrides::default()
    };
    let (mut scene, mut base, _) = sf.build(&ov).expect("build");
    if args.iter().any(|a| a == "--no-ambient") {
        // Which part of the grouping's difference is the ambient term's.
        scene.ambient = [0.0; 3];
    }
    base.seed = 11;
    base.mode = mode;
    let per = |shading: Shading, spp: u32, seed: u64| RenderSettings {
        shading,
        spp,
        seed,
        ..base.clone()
    };
    println!("{size} x {size} px, ortho_scale {ortho} mm, mode {}, reference: per-sample {conv_spp} spp seed 1011", mode.name());
    let reference = run(&scene, &per(Shading::PerSample, conv_spp, 1011), 1);
    let mask: Vec<bool> = reference.out.coverage.iter().map(|&c| c >= 0.5).collect();
    let hair_px = reference
        .out
        .coverage
        .iter()
        .filter(|&&c| c > 0.0)
        .count()
        .max(1) as f64;
    println!(
        "reference: {:.1} s CPU, {:.1} s wall, {} masked pixels",
        reference.cpu,
        reference.wall,
        mask.iter().filter(|&&m| m).count()
    );
    // Bias at convergence: the same samples (seed 1011) shaded per fibre.
    let grouped = run(&scene, &per(Shading::PerFibre, conv_spp, 1011), 1);
    for g in [
        Shading::PerFibre,
        Shading::PerFibreAmbient,
        Shading::PerFibreCounts,
    ] {
        let r = if g == Shading::PerFibre {
            None
        } else {
            Some(run(&scene, &per(g, conv_spp, 1011), 1))
        };
        let r = r.as_ref().unwrap_or(&grouped);
        let (e, m) = errors(&r.out.image, &reference.out.image, &mask);
        let (a, b) = (
            mean_rgb(&r.out.image, &mask),
            mean_rgb(&reference.out.image, &mask),
        );
        println!(
            "converged {} vs per-sample, same samples ({conv_spp} spp): mean px dE00 {e:.3}, dE00 of the mean {m:.4} (mean RGB ratio {:.4} {:.4} {:.4}); {:.1} s CPU, {:.2} shadings per hair pixel",
            g.name(),
            a[0] / b[0],
            a[1] / b[1],
            a[2] / b[2],
            r.cpu,
            r.out.stats.shadings as f64 / hair_px
        );
    }
    // The noise floor of that comparison: per-sample at another seed.
    let other = run(&scene, &per(Shading::PerSample, conv_spp, 11), 1);
    let (e, m) = errors(&other.out.image, &reference.out.image, &mask);
    println!("per-sample seed 11 vs seed 1011 ({conv_spp} spp, noise floor): mean px dE00 {e:.3}, dE00 of the mean {m:.4}");
    let grouped_other = run(&scene, &per(Shading::PerFibre, conv_spp, 11), 1);
    let (e, m) = errors(&grouped_other.out.image, &reference.out.image, &mask);
    println!("per-fibre seed 11 vs per-sample seed 1011 ({conv_spp} spp): mean px dE00 {e:.3}, dE00 of the mean {m:.4}");
    if path_spp > 0 {
        // Against the path-traced reference (seed 2011): does the grouping's difference add to
        // dual's own bias?
        let path = run(
            &scene,
            &RenderSettings {
                mode: Mode::Path,
                ..per(Shading::PerSample, path_spp, 2011)
            },
            1,
        );
        println!(
            "path reference: {path_spp} spp, {:.1} s CPU, {:.1} s wall",
            path.cpu, path.wall
        );
        let pmask: Vec<bool> = path.out.coverage.iter().map(|&c| c >= 0.5).collect();
        for (name, img) in [
            ("per-sample", &reference.out.image),
            ("per-fibre", &grouped.out.image),
        ] {
            // (per-fibre-ambient: its difference to per-sample above bounds its change here)
            let (e, m) = errors(img, &path.out.image, &pmask);
            println!("converged {name} ({conv_spp} spp, seed 1011) vs path {path_spp} spp: mean px dE00 {e:.3}, dE00 of the mean {m:.4}");
        }
        for spp in [4, 8] {
            for shading in [
                Shading::PerSample,
                Shading::PerFibre,
                Shading::PerFibreAmbient,
                Shading::PerFibreCounts,
            ] {
                let r = run(&scene, &per(shading, spp, 11), 1);
                let (e, m) = errors(&r.out.image, &path.out.image, &pmask);
                println!("{} {spp} spp vs path {path_spp} spp: mean px dE00 {e:.3}, dE00 of the mean {m:.4}", shading.name());
            }
        }
    }
    println!();
    println!("| shading | spp | CPU s | wall s | hair samples / hair px | shadings / hair px | mean px dE00 vs reference | dE00 of mean |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut spp = 1;
    while spp <= max_spp {
        for shading in [
            Shading::PerSample,
            Shading::PerFibre,
            Shading::PerFibreAmbient,
            Shading::PerFibreCounts,
        ] {
            let r = run(&scene, &per(shading, spp, 11), repeats);
            let (e, m) = errors(&r.out.image, &reference.out.image, &mask);
            let st = &r.out.stats;
            println!(
                "| {} | {spp} | {:.2} | {:.2} | {:.2} | {:.2} | {e:.2} | {m:.3} |",
                shading.name(),
                r.cpu,
                r.wall,
                st.hair_samples as f64 / hair_px,
                st.shadings as f64 / hair_px,
            );
        }
        spp *= 2;
    }
}
