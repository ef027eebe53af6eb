//! Where converged `dual` differs from the converged `path` reference (docs/reference.md, "Dual
//! against path"): the bench's brown swatch crop, split by light source, scattering order and image
//! region, with the path references' own noise measured from two seeds.
//!
//! ```text
//! cargo run --release -p melanin-eval --example bias_decompose -- [--size 96]
//!     [--ortho-scale 5.625] [--ref-spp 512] [--dual-spp 256] [--cache DIR (default: the system temp dir/bias_cache)]
//!     [--orders 4] [--rho-e 0.15 --rho-p 0.12] [--ambient-rays 1] [--straight 0]
//! ```
//!
//! Every render is cached as EXR in `--cache` under a name that holds all its settings, so a
//! re-run only renders what is missing (delete the folder to start afresh). Path renders are
//! made per light source (the directional light alone, the ambient alone: radiance is linear
//! in the sources, so their sum is the full image) and with two seeds each, A and B; the full
//! path references are A = light_A + ambient_A and B = light_B + ambient_B. The hair mask is
//! the pixels whose coverage (from the first dual render) is >= 0.5, as in the bench.
//! `--orders K` path-traces the light with at most 2..=K bounces (K = 1: none of these);
//! `--straight 1` makes the swatch's fibres parallel (no tilt, no in-plane or depth waves: the
//! dual-scattering model's assumption); `--ambient-rays 0` skips the two ambient renders with exact shadow rays per direction (each
//! about 3 min CPU at 96 px).
//!
//! Cost at the defaults from an empty cache: about 12 min CPU (four 512-spp path renders of
//! 70-100 s, two 64-spp ambient renders with exact rays of ~180 s, the bounce-limited path
//! renders, and eleven dual/single renders of ~7 s).
use melanin_render::image_io::{delta_e00, masked_delta_e00, read_linear, write_image, Image};
use melanin_render::integrator::{render, FibreCount, Mode, RenderScene, RenderSettings};
use melanin_render::process_time::cpu_seconds;
use melanin_render::scene::{Overrides, SceneFile};
use melanin_render::strand_melanin::Curve;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One render configuration.
#[derive(Clone, Copy)]
struct Config {
    mode: Mode,
    spp: u32,
    seed: u64,
    light: bool,
    ambient: bool,
    max_bounces: u32,
    d_f: f64,
    d_b: f64,
    /// Dual and single: the ambient's fibre counts from exact shadow rays instead of the grids.
    ambient_rays: bool,
}

impl Config {
    fn key(&self, size: u32, ortho: f64, rho: (f64, f64)) -> String {
        format!(
            "{}_s{}_spp{}_seed{}_L{}_A{}_mb{}_df{}_db{}_rho{}-{}_o{}{}",
            self.mode.name(),
            size,
            self.spp,
            self.seed,
            self.light as u8,
            self.ambient as u8,
            self.max_bounces,
            self.d_f,
            self.d_b,
            rho.0,
            rho.1,
            ortho,
            if self.ambient_rays { "_arays" } else { "" }
        )
    }
}

struct Ctx {
    scene: RenderScene,
    base: RenderSettings,
    size: u32,
    ortho: f64,
    rho: (f64, f64),
    cache: PathBuf,
    coverage: Option<Vec<f64>>,
    /// Appended to every cache key ("" for the scene as it is).
    variant: &'static str,
}

impl Ctx {
    fn get(&mut self, c: Config) -> Image {
        let key = format!("{}{}", c.key(self.size, self.ortho, self.rho), self.variant);
        let file = self.cache.join(format!("{key}.exr"));
        let cov_file = self.cache.join(format!("{key}.coverage.exr"));
        if let (Ok(img), Ok(cov)) = (read_linear(&file), read_linear(&cov_file)) {
            if self.coverage.is_none() {
                self.coverage = Some(cov.pixels.iter().map(|p| p[0]).collect());
            }
            return img;
        }
        let lights = self.scene.lights.clone();
        let ambient = self.scene.ambient;
        let (d_f, d_b) = (self.scene.shading.d_f, self.scene.shading.d_b);
        if !c.light {
            self.scene.lights.clear();
        }
        if !c.ambient {
            self.scene.ambient = [0.0; 3];
        }
        self.scene.shading.d_f = c.d_f;
        self.scene.shading.d_b = c.d_b;
        let ambient_count = if c.ambient_rays {
            FibreCount::Rays
        } else {
            self.base.ambient_count
        };
        let s = RenderSettings {
            mode: c.mode,
            spp: c.spp,
            seed: c.seed,
            max_bounces: c.max_bounces,
            ambient_count,
            ..self.base.clone()
        };
        let (c0, t0) = (cpu_seconds().unwrap_or(0.0), Instant::now());
        let out = render(&self.scene, &s, &|_, _| {}).expect("render");
        eprintln!(
            "rendered {key}: {:.1} s CPU, {:.1} s wall",
            cpu_seconds().unwrap_or(0.0) - c0,
            t0.elapsed().as_secs_f64()
        );
        self.scene.lights = lights;
        self.scene.ambient = ambient;
        self.scene.shading.d_f = d_f;
        self.scene.shading.d_b = d_b;
        write_image(&file, &out.image).expect("write");
        let mut cov = Image::new(out.image.width, out.image.height);
        for (p, &v) in cov.pixels.iter_mut().zip(&out.coverage) {
            *p = [v; 3];
        }
        write_image(&cov_file, &cov).expect("write");
        if self.coverage.is_none() {
            self.coverage = Some(out.coverage.clone());
        }
        out.image
    }
}

fn add(a: &Image, b: &Image) -> Image {
    let mut o = a.clone();
    for (p, q) in o.pixels.iter_mut().zip(&b.pixels) {
        for c in 0..3 {
            p[c] += q[c];
        }
    }
    o
}

fn avg(a: &Image, b: &Image) -> Image {
    let mut o = add(a, b);
    for p in o.pixels.iter_mut() {
        for v in p.iter_mut() {
            *v *= 0.5;
        }
    }
    o
}

fn sub(a: &Image, b: &Image) -> Image {
    let mut o = a.clone();
    for (p, q) in o.pixels.iter_mut().zip(&b.pixels) {
        for c in 0..3 {
            p[c] -= q[c];
        }
    }
    o
}

/// (mean per-pixel dE00, RMS per-pixel dE00, dE00 of the mean colour) over the mask.
fn errors(a: &Image, b: &Image, mask: &[bool]) -> (f64, f64, f64) {
    let d = masked_delta_e00(a, b, mask).unwrap_or_else(|e| panic!("{e}"));
    (d.mean, d.rms, d.of_mean)
}

/// Box blur of radius r (clipped at the borders).
fn blur(a: &Image, r: i64) -> Image {
    let (w, h) = (a.width as i64, a.height as i64);
    let mut o = a.clone();
    for y in 0..h {
        for x in 0..w {
            let (mut s, mut n) = ([0.0; 3], 0.0);
            for yy in (y - r).max(0)..=(y + r).min(h - 1) {
                for xx in (x - r).max(0)..=(x + r).min(w - 1) {
                    let p = a.pixels[(yy * w + xx) as usize];
                    for c in 0..3 {
                        s[c] += p[c];
                    }
                    n += 1.0;
                }
            }
            o.pixels[(y * w + x) as usize] = s.map(|v| v / n);
        }
    }
    o
}

fn mean(a: &Image, mask: &[bool]) -> [f64; 3] {
    let (mut m, mut n) = ([0.0; 3], 0usize);
    for (i, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
        for (mc, v) in m.iter_mut().zip(a.pixels[i]) {
            *mc += v;
        }
        n += 1;
    }
    m.map(|v| v / n.max(1) as f64)
}

fn fmt3(v: [f64; 3]) -> String {
    format!("({:.5}, {:.5}, {:.5})", v[0], v[1], v[2])
}

fn ratio3(a: [f64; 3], b: [f64; 3]) -> String {
    format!(
        "({:.3}, {:.3}, {:.3})",
        a[0] / b[0],
        a[1] / b[1],
        a[2] / b[2]
    )
}

fn luminance(p: [f64; 3]) -> f64 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

fn main() {
    let mut size = 96u32;
    let mut ortho = 5.625f64;
    let mut ref_spp = 512u32;
    let mut dual_spp = 256u32;
    let mut orders = 4u32;
    let mut rho = (0.15, 0.12);
    let mut cache = std::env::temp_dir().join("bias_cache");
    let mut ambient_rays = true;
    let mut straight = false;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i + 1 < args.len() {
        let v = &args[i + 1];
        match args[i].as_str() {
            "--size" => size = v.parse().expect("--size N"),
            "--ortho-scale" => ortho = v.parse().expect("--ortho-scale MM"),
            "--ref-spp" => ref_spp = v.parse().expect("--ref-spp N"),
            "--dual-spp" => dual_spp = v.parse().expect("--dual-spp N"),
            "--orders" => orders = v.parse().expect("--orders N"),
            "--rho-e" => rho.0 = v.parse().expect("--rho-e R"),
            "--rho-p" => rho.1 = v.parse().expect("--rho-p R"),
            "--cache" => cache = PathBuf::from(v),
            "--ambient-rays" => ambient_rays = v != "0",
            "--straight" => straight = v != "0",
            a => panic!("unknown argument {a}"),
        }
        i += 2;
    }
    std::fs::create_dir_all(&cache).expect("cache folder");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/swatch10k.json");
    let mut sf = SceneFile::load(Path::new(path)).expect("scene");
    sf.spec.camera.ortho_scale = Some(ortho);
    if straight {
        // Parallel fibres (the dual-scattering model's assumption): no tilt, no waves.
        let sw = sf.spec.hair.swatch.get_or_insert_with(Default::default);
        sw.tilt_deg = 0.0;
        sw.wave_amplitude = [0.0, 0.0];
        sw.depth_wave_amplitude = [0.0, 0.0];
    }
    for r in &mut sf.spec.regions {
        r.eumelanin = Curve::Constant(rho.0);
        r.pheomelanin = Curve::Constant(rho.1);
    }
    let ov = Overrides {
        width: Some(size),
        height: Some(size),
        ..Overrides::default()
    };
    let (scene, base, _) = sf.build(&ov).expect("build");
    let (d_f, d_b) = (scene.shading.d_f, scene.shading.d_b);
    println!("swatch10k crop {size} px, ortho {ortho} mm, rho_e {} rho_p {}; path {ref_spp} spp, dual {dual_spp} spp; d_f {d_f} d_b {d_b}", rho.0, rho.1);
    // The fibre averages at the light's inclination to a fibre along y (the swatch's strands run
    // roughly along y): the colour of each scattering order's light follows products of them.
    let ld = scene.lights[0].direction.normalize();
    let theta_l = ld.y.clamp(-1.0, 1.0).asin();
    let sig = melanin_render::absorption::sigma_a_rho(rho.0, rho.1);
    let av = sig.map(|sc| scene.shading.table.averages(theta_l, sc));
    let bs = av.map(|a| a.backscatter(d_b));
    println!(
        "fibre averages at theta = {:.1} deg, sigma_a {}:",
        theta_l.to_degrees(),
        fmt3(sig)
    );
    println!(
        "  a_f {} a_b {} A_b {} Delta_b (deg) {} sigma_b (deg) {}",
        fmt3(av.map(|a| a.a_f)),
        fmt3(av.map(|a| a.a_b)),
        fmt3(bs.map(|b| b.a_b)),
        fmt3(bs.map(|b| b.delta_b.to_degrees())),
        fmt3(bs.map(|b| b.sigma_b.to_degrees()))
    );
    let rel = |v: [f64; 3]| format!("1 : {:.3} : {:.3}", v[1] / v[0], v[2] / v[0]);
    println!(
        "  colour (R : G : B) of a_b a_f {}, of a_b a_f^2 {}, of A_b {}",
        rel(av.map(|a| a.a_b * a.a_f)),
        rel(av.map(|a| a.a_b * a.a_f * a.a_f)),
        rel(bs.map(|b| b.a_b))
    );
    let variant = if straight { "_straight" } else { "" };
    let mut ctx = Ctx {
        scene,
        base,
        size,
        ortho,
        rho,
        cache,
        coverage: None,
        variant,
    };
    let (seed_a, seed_b) = (1011u64, 2022u64);
    let dual = |light: bool, ambient: bool, d_f: f64, d_b: f64| Config {
        mode: Mode::Dual,
        spp: dual_spp,
        seed: 11,
        light,
        ambient,
        max_bounces: 256,
        d_f,
        d_b,
        ambient_rays: false,
    };
    let path = |seed: u64, spp: u32, light: bool, ambient: bool, mb: u32| Config {
        mode: Mode::Path,
        spp,
        seed,
        light,
        ambient,
        max_bounces: mb,
        d_f,
        d_b,
        ambient_rays: false,
    };

    let dual_l = ctx.get(dual(true, false, d_f, d_b));
    let mask: Vec<bool> = ctx
        .coverage
        .as_ref()
        .expect("coverage")
        .iter()
        .map(|&c| c >= 0.5)
        .collect();
    println!("hair pixels: {}", mask.iter().filter(|&&m| m).count());
    let dual_a = ctx.get(dual(false, true, d_f, d_b));
    let dual_full = ctx.get(dual(true, true, d_f, d_b));
    let pl_a = ctx.get(path(seed_a, ref_spp, true, false, 256));
    let pa_a = ctx.get(path(seed_a, ref_spp, false, true, 256));
    let pl_b = ctx.get(path(seed_b, ref_spp, true, false, 256));
    let pa_b = ctx.get(path(seed_b, ref_spp, false, true, 256));
    let ref_a = add(&pl_a, &pa_a);
    let ref_b = add(&pl_b, &pa_b);
    let ref_ab = avg(&ref_a, &ref_b);
    let show = |name: &str, e: (f64, f64, f64)| {
        println!(
            "  {name}: mean px dE00 {:.3}, RMS {:.3}, dE00 of mean {:.3}",
            e.0, e.1, e.2
        )
    };

    println!("\n## 1. Sum of the parts and the references' noise");
    show(
        "dual (light + ambient renders summed) vs dual full render",
        errors(&add(&dual_l, &dual_a), &dual_full, &mask),
    );
    show(
        "path A vs path B (two independent references)",
        errors(&ref_a, &ref_b, &mask),
    );
    show("dual vs path A", errors(&dual_full, &ref_a, &mask));
    show("dual vs path B", errors(&dual_full, &ref_b, &mask));
    show("dual vs (A + B) / 2", errors(&dual_full, &ref_ab, &mask));
    let (ea, eb, eab, enoise) = (
        errors(&dual_full, &ref_a, &mask),
        errors(&dual_full, &ref_b, &mask),
        errors(&dual_full, &ref_ab, &mask),
        errors(&ref_a, &ref_b, &mask),
    );
    let e1 = 0.5 * (ea.0 + eb.0);
    let r1 = 0.5 * (ea.1 * ea.1 + eb.1 * eb.1);
    // Noise variance sigma^2 per reference from |A - B|^2 = 2 sigma^2 (RMS); the bias b from
    // E|dual - A|^2 = b^2 + sigma^2 and, independently, 2 E|dual - (A+B)/2|^2 - E|dual - A|^2.
    println!(
        "  noise-free bias, RMS: sqrt(rms(dual,A)^2 - rms(A,B)^2/2) = {:.3}; sqrt(2 rms(dual,(A+B)/2)^2 - rms(dual,A)^2) = {:.3}",
        (r1 - 0.5 * enoise.1 * enoise.1).max(0.0).sqrt(),
        (2.0 * eab.1 * eab.1 - r1).max(0.0).sqrt()
    );
    println!(
        "  mean px: (linear extrapolation in 1/spp of the mean dE: 2 e(A+B) - e(A)) = {:.3}",
        2.0 * eab.0 - e1
    );
    println!(
        "  hair means: dual {} path A {} path B {}",
        fmt3(mean(&dual_full, &mask)),
        fmt3(mean(&ref_a, &mask)),
        fmt3(mean(&ref_b, &mask))
    );
    println!(
        "  ratio dual / path (A+B)/2: {}",
        ratio3(mean(&dual_full, &mask), mean(&ref_ab, &mask))
    );

    println!("\n## 2. By light source (each component swapped into the path reference A)");
    println!(
        "  light only: dual {} path A {} path B {}; dual/path {}",
        fmt3(mean(&dual_l, &mask)),
        fmt3(mean(&pl_a, &mask)),
        fmt3(mean(&pl_b, &mask)),
        ratio3(mean(&dual_l, &mask), mean(&avg(&pl_a, &pl_b), &mask))
    );
    println!(
        "  ambient only: dual {} path A {} path B {}; dual/path {}",
        fmt3(mean(&dual_a, &mask)),
        fmt3(mean(&pa_a, &mask)),
        fmt3(mean(&pa_b, &mask)),
        ratio3(mean(&dual_a, &mask), mean(&avg(&pa_a, &pa_b), &mask))
    );
    show(
        "dual light + path ambient A vs path A (the light's bias + nothing of the ambient)",
        errors(&add(&dual_l, &pa_a), &ref_a, &mask),
    );
    show(
        "path light B + path ambient A vs path A (the light's noise)",
        errors(&add(&pl_b, &pa_a), &ref_a, &mask),
    );
    show(
        "path light A + dual ambient vs path A (the ambient's bias)",
        errors(&add(&pl_a, &dual_a), &ref_a, &mask),
    );
    show(
        "path light A + path ambient B vs path A (the ambient's noise)",
        errors(&add(&pl_a, &pa_b), &ref_a, &mask),
    );

    println!("\n## 3. Single scattering: the same function in both modes?");
    let single_l = ctx.get(Config {
        mode: Mode::Single,
        ..dual(true, false, d_f, d_b)
    });
    let p1_l = ctx.get(Config {
        spp: dual_spp,
        seed: 11,
        ..path(11, dual_spp, true, false, 1)
    });
    show(
        "single (light only) vs path max_bounces 1 (light only), same camera samples",
        errors(&single_l, &p1_l, &mask),
    );
    println!(
        "  means: single {} path-1 {}",
        fmt3(mean(&single_l, &mask)),
        fmt3(mean(&p1_l, &mask))
    );
    let single_a = ctx.get(Config {
        mode: Mode::Single,
        ..dual(false, true, d_f, d_b)
    });
    let p1_a = ctx.get(path(seed_a, ref_spp, false, true, 1));
    println!(
        "  ambient, one scattering (unscattered environment): single {} path-1 {}; ratio {}",
        fmt3(mean(&single_a, &mask)),
        fmt3(mean(&p1_a, &mask)),
        ratio3(mean(&single_a, &mask), mean(&p1_a, &mask))
    );

    if ambient_rays {
        let single_a_rays = ctx.get(Config {
            mode: Mode::Single,
            spp: 64,
            ambient_rays: true,
            ..dual(false, true, d_f, d_b)
        });
        let dual_a_rays = ctx.get(Config {
            spp: 64,
            ambient_rays: true,
            ..dual(false, true, d_f, d_b)
        });
        println!("  the same with exact shadow rays per ambient direction (64 spp): single {} (ratio to path-1 {}); dual ambient {} (ratio to path {})", fmt3(mean(&single_a_rays, &mask)), ratio3(mean(&single_a_rays, &mask), mean(&p1_a, &mask)), fmt3(mean(&dual_a_rays, &mask)), ratio3(mean(&dual_a_rays, &mask), mean(&avg(&pa_a, &pa_b), &mask)));
    }
    let pa_mean = mean(&avg(&pa_a, &pa_b), &mask);
    let p1a_mean = mean(&p1_a, &mask);
    println!(
        "  ambient multiple scattering: path (full - 1 bounce) {}; dual (dual - single) {}",
        fmt3([0, 1, 2].map(|c| pa_mean[c] - p1a_mean[c])),
        fmt3([0, 1, 2].map(|c| mean(&dual_a, &mask)[c] - mean(&single_a, &mask)[c]))
    );

    println!("\n## 4. Multiple scattering of the light");
    let ms_path = sub(&avg(&pl_a, &pl_b), &p1_l);
    let ms_dual = sub(&dual_l, &single_l);
    println!(
        "  path (full - 1 bounce) {}; dual (dual - single) {}; ratio {}",
        fmt3(mean(&ms_path, &mask)),
        fmt3(mean(&ms_dual, &mask)),
        ratio3(mean(&ms_dual, &mask), mean(&ms_path, &mask))
    );
    let (a, b) = (mean(&ms_path, &mask), mean(&ms_dual, &mask));
    println!(
        "  colour (R : G : B): path MS 1 : {:.3} : {:.3}, dual MS 1 : {:.3} : {:.3}",
        a[1] / a[0],
        a[2] / a[0],
        b[1] / b[0],
        b[2] / b[0]
    );
    let dual_nog = ctx.get(dual(true, false, 0.0, d_b));
    let dual_noloc = ctx.get(dual(true, false, d_f, 0.0));
    let dual_none = ctx.get(dual(true, false, 0.0, 0.0));
    println!(
        "  dual's parts (light only): single {} | d_f = 0, d_b = 0 {}",
        fmt3(mean(&single_l, &mask)),
        fmt3(mean(&dual_none, &mask))
    );
    println!(
        "    global (dual - dual d_f=0) {}",
        fmt3(mean(&sub(&dual_l, &dual_nog), &mask))
    );
    let loc = mean(&sub(&dual_l, &dual_noloc), &mask);
    println!(
        "    local backscatter (dual - dual d_b=0) {}, colour 1 : {:.3} : {:.3}",
        fmt3(loc),
        loc[1] / loc[0],
        loc[2] / loc[0]
    );
    // Diagnosis only (nothing in the renderer changes): dual's multiple scattering of the light
    // rescaled per channel to the path's mean, i.e. dual's spatial pattern with the right
    // energy and colour, with the path's ambient.
    let (mp, md) = (mean(&ms_path, &mask), mean(&ms_dual, &mask));
    let k = [0, 1, 2].map(|c| mp[c] / md[c]);
    let mut hybrid = single_l.clone();
    for (h, m) in hybrid.pixels.iter_mut().zip(&ms_dual.pixels) {
        for c in 0..3 {
            h[c] += k[c] * m[c];
        }
    }
    show(&format!("single + dual's light MS x {} + path ambient A vs path A (diagnosis: MS energy and colour put right)", fmt3(k)), errors(&add(&hybrid, &pa_a), &ref_a, &mask));
    show("single + path's light MS (A) blurred 5 x 5 + path ambient A vs path A (diagnosis: a smooth but exact MS)", errors(&add(&add(&single_l, &blur(&sub(&pl_a, &p1_l), 2)), &pa_a), &ref_a, &mask));
    let mut prev = p1_l.clone();
    let mut prev_mean = mean(&prev, &mask);
    println!(
        "  path by scattering order (light only, {} spp, seed A):",
        ref_spp / 2
    );
    println!("    order 1 {}", fmt3(prev_mean));
    for k in 2..=orders {
        let pk = ctx.get(path(seed_a, ref_spp / 2, true, false, k));
        let mk = mean(&pk, &mask);
        let ok = [0, 1, 2].map(|c| mk[c] - prev_mean[c]);
        println!(
            "    order {k} {} (up to {k}: {}), colour 1 : {:.3} : {:.3}",
            fmt3(ok),
            fmt3(mk),
            ok[1] / ok[0],
            ok[2] / ok[0]
        );
        prev = pk;
        prev_mean = mk;
    }
    let pl = avg(&pl_a, &pl_b);
    let ml = mean(&pl, &mask);
    println!(
        "    orders > {orders} {} (all: {})",
        fmt3([0, 1, 2].map(|c| ml[c] - prev_mean[c])),
        fmt3(ml)
    );
    let _ = prev;

    println!("\n## 5. Where in the image (full images, dual vs path (A+B)/2)");
    // Per pixel: the share of camera samples whose first hit sees the light (n = 0), from 16
    // fresh samples per pixel, and the coverage.
    let sc = &ctx.scene;
    let light = sc.lights[0].direction;
    let w = size as usize;
    let mut lit = vec![0.0; w * w];
    // And the mean theta_h = (theta_i + theta_r) / 2 of the first hits (degrees).
    let mut theta_h = vec![f64::NAN; w * w];
    for y in 0..size {
        for x in 0..size {
            let rng = melanin_render::sampling::Rng::new(77, (y * size + x) as u64);
            let (mut n, mut l, mut th) = (0, 0, 0.0);
            for s in 0..16 {
                let (dx, dy) = melanin_render::sampling::pixel_sample(s, &rng);
                let (o, d) = sc.camera.ray(x as f64 + dx, y as f64 + dy);
                if let Some(h) = sc.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
                    n += 1;
                    th += 0.5
                        * (light.dot(h.tangent).clamp(-1.0, 1.0).asin()
                            + (-d).normalize().dot(h.tangent).clamp(-1.0, 1.0).asin())
                        .to_degrees();
                    let ex = sc.bvh.self_exclusion(h.strand, h.segment, h.point, light);
                    l += (!sc
                        .bvh
                        .occluded(h.point, light, 0.0, f64::INFINITY, Some(ex)))
                        as u32;
                }
            }
            lit[(y * size + x) as usize] = if n > 0 { l as f64 / n as f64 } else { f64::NAN };
            if n > 0 {
                theta_h[(y * size + x) as usize] = th / n as f64;
            }
        }
    }
    let cov = ctx.coverage.clone().expect("coverage");
    type Class<'a> = (&'a str, Box<dyn Fn(usize) -> bool + 'a>);
    let classes: [Class; 6] = [
        ("all hair pixels", Box::new(|_| true)),
        (
            "lit share 0 (every first hit in shadow)",
            Box::new(|i| lit[i] == 0.0),
        ),
        (
            "lit share in (0, 0.5)",
            Box::new(|i| lit[i] > 0.0 && lit[i] < 0.5),
        ),
        (
            "lit share in [0.5, 1)",
            Box::new(|i| lit[i] >= 0.5 && lit[i] < 1.0),
        ),
        (
            "lit share 1 (every first hit lit)",
            Box::new(|i| lit[i] == 1.0),
        ),
        (
            "coverage < 1 (fibre edges, gaps)",
            Box::new(|i| cov[i] < 1.0),
        ),
    ];
    println!("  | pixels | count | mean px dE00 dual vs path | path A vs B | luminance dual/path | dual light/path light | dual ambient/path ambient |");
    println!("  |---|---|---|---|---|---|---|");
    let pa = avg(&pa_a, &pa_b);
    for (name, f) in classes.iter() {
        let m: Vec<bool> = (0..w * w).map(|i| mask[i] && f(i)).collect();
        let cnt = m.iter().filter(|&&v| v).count();
        if cnt == 0 {
            continue;
        }
        let e = errors(&dual_full, &ref_ab, &m);
        let en = errors(&ref_a, &ref_b, &m);
        let lum = |img: &Image| luminance(mean(img, &m));
        println!(
            "  | {name} | {cnt} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            e.0,
            en.0,
            lum(&dual_full) / lum(&ref_ab),
            lum(&dual_l) / lum(&pl),
            lum(&dual_a) / lum(&pa)
        );
    }
    // Per-pixel luminance ratio distribution and its link to the dE.
    let mut ratios: Vec<(f64, f64)> = (0..w * w)
        .filter(|&i| mask[i])
        .map(|i| {
            (
                luminance(dual_full.pixels[i]) / luminance(ref_ab.pixels[i]),
                delta_e00(dual_full.pixels[i], ref_ab.pixels[i]),
            )
        })
        .collect();
    ratios.sort_by(|a, b| a.0.total_cmp(&b.0));
    let q = |p: f64| ratios[((ratios.len() - 1) as f64 * p) as usize].0;
    println!("  per-pixel luminance ratio dual/path: 5% {:.3}, 25% {:.3}, median {:.3}, 75% {:.3}, 95% {:.3}", q(0.05), q(0.25), q(0.5), q(0.75), q(0.95));
    // The dE a pure brightness error of each pixel's ratio would give: dual's pixel replaced
    // by the path pixel times the ratio (same chromaticity).
    let mut only_brightness = ref_ab.clone();
    for i in 0..w * w {
        let r = luminance(dual_full.pixels[i]) / luminance(ref_ab.pixels[i]);
        if r.is_finite() {
            only_brightness.pixels[i] = ref_ab.pixels[i].map(|v| v * r);
        }
    }
    show(
        "path (A+B)/2 scaled to dual's per-pixel luminance vs path (A+B)/2 (brightness only)",
        errors(&only_brightness, &ref_ab, &mask),
    );
    // Per pixel by the path's share of multiple scattering in the light's image.
    let share: Vec<f64> = (0..w * w)
        .map(|i| 1.0 - luminance(p1_l.pixels[i]) / luminance(pl.pixels[i]))
        .collect();
    let mut sorted: Vec<f64> = (0..w * w).filter(|&i| mask[i]).map(|i| share[i]).collect();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let cut = |p: f64| sorted[((sorted.len() - 1) as f64 * p) as usize];
    let edges = [
        f64::NEG_INFINITY,
        cut(0.25),
        cut(0.5),
        cut(0.75),
        f64::INFINITY,
    ];
    println!("  by the path's multiple-scattering share of the light's luminance (quartiles):");
    println!("  | MS share | mean px dE00 dual vs path | luminance dual/path (light) | MS dual/path (luminance) | single-scattering luminance | path MS luminance | lit share |");
    println!("  |---|---|---|---|---|---|---|");
    for q in 0..4 {
        let m: Vec<bool> = (0..w * w)
            .map(|i| mask[i] && share[i] > edges[q] && share[i] <= edges[q + 1])
            .collect();
        let lum = |img: &Image| luminance(mean(img, &m));
        let cnt = m.iter().filter(|&&v| v).count().max(1) as f64;
        let lit_mean = (0..w * w).filter(|&i| m[i]).map(|i| lit[i]).sum::<f64>() / cnt;
        println!(
            "  | {:.3} .. {:.3} | {:.3} | {:.3} | {:.3} | {:.5} | {:.5} | {:.3} |",
            edges[q].max(sorted[0]),
            edges[q + 1].min(*sorted.last().unwrap()),
            errors(&dual_full, &ref_ab, &m).0,
            lum(&dual_l) / lum(&pl),
            lum(&ms_dual) / lum(&ms_path),
            lum(&single_l),
            lum(&ms_path),
            lit_mean
        );
    }
    // Per pixel by theta_h of the first hits (the longitudinal half angle of light and view: the
    // specular cone of the R lobe is theta_h = alpha_R = -5 deg).
    let mut sorted: Vec<f64> = (0..w * w)
        .filter(|&i| mask[i] && theta_h[i].is_finite())
        .map(|i| theta_h[i])
        .collect();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let cut = |p: f64| sorted[((sorted.len() - 1) as f64 * p) as usize];
    let edges = [
        f64::NEG_INFINITY,
        cut(0.2),
        cut(0.4),
        cut(0.6),
        cut(0.8),
        f64::INFINITY,
    ];
    println!("  by theta_h of the first hits (quintiles, degrees):");
    println!("  | theta_h | mean px dE00 dual vs path | single luminance | path MS luminance | dual MS luminance | MS dual/path |");
    println!("  |---|---|---|---|---|---|");
    for q in 0..5 {
        let m: Vec<bool> = (0..w * w)
            .map(|i| mask[i] && theta_h[i] > edges[q] && theta_h[i] <= edges[q + 1])
            .collect();
        let lum = |img: &Image| luminance(mean(img, &m));
        println!(
            "  | {:.1} .. {:.1} | {:.3} | {:.5} | {:.5} | {:.5} | {:.3} |",
            edges[q].max(sorted[0]),
            edges[q + 1].min(*sorted.last().unwrap()),
            errors(&dual_full, &ref_ab, &m).0,
            lum(&single_l),
            lum(&ms_path),
            lum(&ms_dual),
            lum(&ms_dual) / lum(&ms_path)
        );
    }
    // A global exposure: the dE left if dual were scaled by one constant to the path's mean.
    let k = luminance(mean(&ref_ab, &mask)) / luminance(mean(&dual_full, &mask));
    let mut scaled = dual_full.clone();
    scaled.pixels.iter_mut().for_each(|p| *p = p.map(|v| v * k));
    show(
        &format!("dual x {k:.3} (mean luminance matched) vs path (A+B)/2"),
        errors(&scaled, &ref_ab, &mask),
    );
}
