//! The hair's radiance over the environment's, per channel, in each render mode: a scene's
//! hair under its uniform environment alone (its lights removed). With no absorption
//! (`--white`) this is a white furnace, and every mode must give 1: the hair neither makes nor
//! loses light. Mean over the pixels fully covered by hair; the path tracer's line also prints
//! its standard error.
//!
//! ```text
//! cargo run --release -p melanin-eval --example furnace -- SCENE.json [--white]
//!     [--spp-path 16] [--spp 8] [--size 128] [--d-b X]
//! ```
use melanin_render::integrator::{render, Mode, UniformAbsorption};
use melanin_render::scene::{Overrides, SceneFile};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("furnace: usage: furnace SCENE.json [--white] [--spp-path N] [--spp N] [--size N] [--d-b X]");
        std::process::exit(2)
    };
    let (mut white, mut spp_path, mut spp, mut size, mut d_b) = (false, 16u32, 8u32, 128u32, None);
    let mut i = 1;
    while i < args.len() {
        let value = |i: usize| -> &str {
            args.get(i + 1).map(String::as_str).unwrap_or_else(|| {
                eprintln!("furnace: {} needs a value", args[i]);
                std::process::exit(2)
            })
        };
        let bad = |a: &str| -> ! {
            eprintln!("furnace: bad value for {a}");
            std::process::exit(2)
        };
        match args[i].as_str() {
            "--white" => {
                white = true;
                i += 1;
                continue;
            }
            "--spp-path" => spp_path = value(i).parse().unwrap_or_else(|_| bad("--spp-path")),
            "--spp" => spp = value(i).parse().unwrap_or_else(|_| bad("--spp")),
            "--size" => size = value(i).parse().unwrap_or_else(|_| bad("--size")),
            "--d-b" => d_b = Some(value(i).parse::<f64>().unwrap_or_else(|_| bad("--d-b"))),
            a => {
                eprintln!("furnace: unknown argument {a}");
                std::process::exit(2)
            }
        }
        i += 2;
    }
    let sf = SceneFile::load(std::path::Path::new(path)).unwrap_or_else(|e| {
        eprintln!("furnace: {e}");
        std::process::exit(2)
    });
    for (mode, n) in [
        (Mode::Path, spp_path),
        (Mode::Dual, spp),
        (Mode::Single, spp),
    ] {
        let ov = Overrides {
            mode: Some(mode),
            spp: Some(n),
            width: Some(size),
            height: Some(size),
        };
        let (mut scene, settings, _) = sf.build(&ov).unwrap_or_else(|e| {
            eprintln!("furnace: {e}");
            std::process::exit(2)
        });
        scene.lights.clear();
        let env = [1.0; 3];
        scene.ambient = env;
        scene.background = env;
        if white {
            scene.absorption = Box::new(UniformAbsorption([0.0; 3]));
        }
        if let Some(d) = d_b {
            scene.shading.d_b = d;
        }
        let out = render(&scene, &settings, &|_, _| {}).unwrap_or_else(|e| {
            eprintln!("furnace: {e}");
            std::process::exit(1)
        });
        let (mut sum, mut sq, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
        for (p, &c) in out.image.pixels.iter().zip(&out.coverage) {
            if c >= 1.0 {
                for k in 0..3 {
                    sum[k] += p[k] / env[k];
                    sq[k] += (p[k] / env[k]).powi(2);
                }
                n += 1;
            }
        }
        if n == 0 {
            eprintln!("furnace: no pixel is fully covered by hair");
            std::process::exit(1)
        }
        let nf = n as f64;
        let mean = sum.map(|s| s / nf);
        let se: Vec<f64> = (0..3)
            .map(|k| ((sq[k] / nf - mean[k] * mean[k]).max(0.0) / nf).sqrt())
            .collect();
        println!(
            "{:<6} {:>4} spp  {:.4} / {:.4} / {:.4}  (standard error {:.4}; {n} pixels)",
            mode.name(),
            if mode == Mode::Path { spp_path } else { spp },
            mean[0],
            mean[1],
            mean[2],
            se[1],
        );
    }
}
