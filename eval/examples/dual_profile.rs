//! Where dual mode's time goes on the bench's crop: set-up parts and the image loop.
//!
//! ```text
//! cargo run --release -p melanin-eval --example dual_profile -- [--size 96] [--ortho-scale 5.625] [--spp 4]
//!     [--voxels N] [--no-ambient] [--components] [--full] [--ambient-dump FILE] [--ambient-compare FILE]
//! ```
//!
//! `--setup-runs N`: the set-up's parts as the best of N runs (3); `--setup-only`: stop after them;
//! `--setup-threads N`: the set-up in a pool of N threads.
//! `--full`: also the full grids' set-up (every voxel). `--ambient-dump` / `--ambient-compare`:
//! write the ambient multiplier at the profile's camera hits / compare it with such a file
//! (another build's), for measured statements of value changes. `--image-dump` /
//! `--image-compare FILE`: the same for the dual image at `--spp` (same seed, so only the
//! shading differs): mean and max per-pixel Delta E00 over pixels with coverage >= 0.5.
use melanin_render::density::{DensityGrids, FibreMoments, GridLayout};
use melanin_render::integrator::{
    ambient_at, ambient_grids, render, Mode, RenderScene, RenderSettings,
};
use melanin_render::sampling::fibonacci_sphere;
use melanin_render::scene::{Overrides, SceneFile};
use std::time::Instant;

/// Process CPU seconds so far (0 where /proc is unreadable: the CPU columns are then 0).
fn cpu_seconds() -> f64 {
    melanin_render::process_time::cpu_seconds().unwrap_or(0.0)
}

/// Process CPU seconds so far at nanosecond resolution: the on-CPU time of every thread
/// (/proc/self/task/*/schedstat; threads that ended are not counted, rayon's pool lives on).
/// Falls back to [`cpu_seconds`] (10 ms ticks).
fn cpu_seconds_fine() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return cpu_seconds();
    };
    let mut ns = 0u64;
    for e in dir.flatten() {
        if let Some(v) = std::fs::read_to_string(e.path().join("schedstat"))
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        {
            ns += v;
        }
    }
    if ns == 0 {
        cpu_seconds()
    } else {
        ns as f64 * 1e-9
    }
}

fn main() {
    let mut size = 96u32;
    let mut ortho = 5.625;
    let mut spp = 4u32;
    let mut path_spp = 0u32;
    let mut rho: Option<f64> = None;
    let mut voxels: Option<usize> = None;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i + 1 < args.len() {
        match args[i].as_str() {
            "--size" => size = args[i + 1].parse().expect("--size"),
            "--ortho-scale" => ortho = args[i + 1].parse().expect("--ortho-scale"),
            "--spp" => spp = args[i + 1].parse().expect("--spp"),
            "--path-spp" => path_spp = args[i + 1].parse().expect("--path-spp"),
            "--rho-e" => rho = Some(args[i + 1].parse().expect("--rho-e")),
            "--voxels" => voxels = Some(args[i + 1].parse().expect("--voxels")),
            _ => {}
        }
        i += 2;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/swatch10k.json");
    let mut sf = SceneFile::load(std::path::Path::new(path)).expect("scene");
    sf.spec.camera.ortho_scale = Some(ortho);
    // The bench's brown (rho_p 0.12) unless --rho-e is given.
    let rho_e = rho.unwrap_or(0.15);
    for r in &mut sf.spec.regions {
        r.eumelanin = melanin_render::strand_melanin::Curve::Constant(rho_e);
        r.pheomelanin = melanin_render::strand_melanin::Curve::Constant(0.12);
    }
    let ov = Overrides {
        width: Some(size),
        height: Some(size),
        ..Overrides::default()
    };
    let (c0, t0) = (cpu_seconds_fine(), Instant::now());
    let (mut scene, mut base, _) = sf.build(&ov).expect("build");
    println!(
        "scene build (BVH included): {:.3} s CPU, {:.3} s wall",
        cpu_seconds_fine() - c0,
        t0.elapsed().as_secs_f64()
    );
    if let Some(v) = voxels {
        base.grid_voxels = v;
    }
    if args.iter().any(|a| a == "--no-ambient") {
        // What the ambient term costs: the same renders without it (no grids either).
        scene.ambient = [0.0; 3];
    }
    let time = |name: &str, f: &mut dyn FnMut()| {
        let (c0, t0) = (cpu_seconds(), Instant::now());
        f();
        println!(
            "{name}: {:.3} s CPU, {:.3} s wall",
            cpu_seconds() - c0,
            t0.elapsed().as_secs_f64()
        );
    };
    // The ambient set-up exactly as `render` builds it (restricted to what the camera sees),
    // part by part (CPU of all threads, ns resolution); best of 3.
    let st = RenderSettings {
        mode: Mode::Dual,
        spp,
        ..base.clone()
    };
    let mut best: Vec<(&'static str, f64, f64)> = Vec::new();
    let mut grids = None;
    let setup_runs: usize = args
        .iter()
        .position(|a| a == "--setup-runs")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse().expect("--setup-runs"))
        .unwrap_or(3);
    // `--setup-threads N`: the set-up in a pool of N threads (1: the least disturbed by other
    // jobs on a shared machine, and the CPU time without any parallel overhead).
    let setup_threads: Option<usize> = args
        .iter()
        .position(|a| a == "--setup-threads")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse().expect("--setup-threads"));
    let pool = setup_threads.map(|n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
    });
    for _ in 0..setup_runs.max(1) {
        let (mut c, mut t) = (cpu_seconds_fine(), Instant::now());
        let mut parts: Vec<(&'static str, f64, f64)> = Vec::new();
        let mut run = || {
            ambient_grids(&scene, &st, &mut |name| {
                let (c1, t1) = (cpu_seconds_fine(), Instant::now());
                parts.push((name, c1 - c, (t1 - t).as_secs_f64()));
                (c, t) = (c1, t1);
            })
        };
        grids = match &pool {
            Some(p) => p.install(run),
            None => run(),
        };
        if best.is_empty() {
            best = parts;
        } else {
            for (b, p) in best.iter_mut().zip(&parts) {
                (b.1, b.2) = (b.1.min(p.1), b.2.min(p.2));
            }
        }
    }
    let total = best.iter().fold((0.0, 0.0), |a, p| (a.0 + p.1, a.1 + p.2));
    println!(
        "ambient set-up as rendered (best of {setup_runs} per part): {:.4} s CPU, {:.4} s wall",
        total.0, total.1
    );
    for (name, c, w) in &best {
        println!("  {name}: {c:.4} s CPU, {w:.4} s wall");
    }
    if let Some(g) = &grids {
        println!("  dims {:?}, {} directions", g.layout.dims, g.len());
    }
    if args.iter().any(|a| a == "--setup-only") {
        return;
    }
    if args.iter().any(|a| a == "--moments-loop") {
        // One thread's on-CPU time of the full moments (every segment), best of 10.
        let geom = scene.bvh.geometry();
        let layout = GridLayout::fit(geom, base.grid_voxels, 8).expect("layout");
        let best = (0..10)
            .map(|_| {
                let t0 = thread_cpu_ns();
                std::hint::black_box(FibreMoments::build(geom, layout));
                (thread_cpu_ns() - t0) as f64 * 1e-9
            })
            .fold(f64::INFINITY, f64::min);
        println!("full moments: {best:.4} s on-CPU (one thread, best of 10)");
        return;
    }
    if args.iter().any(|a| a == "--full") {
        // The full grids (every voxel), for comparison.
        let geom = scene.bvh.geometry();
        let mut layout = None;
        time("full layout", &mut || {
            layout = GridLayout::fit(geom, base.grid_voxels, 8)
        });
        let layout = layout.expect("layout");
        let mut moments = None;
        time("full moments", &mut || {
            moments = Some(FibreMoments::build(geom, layout))
        });
        let moments = moments.expect("moments");
        time("full 16 sweeps", &mut || {
            std::hint::black_box(DensityGrids::build(&moments, &fibonacci_sphere(16)));
        });
    }
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    if let Some(g) = &grids {
        ambient_component(
            &scene,
            &st,
            g,
            arg("--ambient-dump"),
            arg("--ambient-compare"),
        );
    }
    if args.iter().any(|a| a == "--ambient-loop") {
        return;
    }
    if let (Some(_), _) | (_, Some(_)) = (arg("--image-dump"), arg("--image-compare")) {
        image_check(&scene, &st, arg("--image-dump"), arg("--image-compare"));
    }
    if args.iter().any(|a| a == "--components") {
        if !args.iter().any(|a| a == "--no-components") {
            components(&scene);
        }
        // `--split none,2,3,4,area`: the hierarchy rebuilt with each reference splitting
        // (Split::None, Fixed(k), the default MinArea; area<max>:<gain> for others), one after
        // the other in this process: its build time, whole renders (dual at --spp, path at
        // --path-spp) with a hash of the images' bits (equal hashes: bit-identical images),
        // then the components (unless --no-components).
        if let Some(list) = arg("--split") {
            for rule in list.split(',') {
                let split = match rule {
                    "none" => melanin_render::bvh::Split::None,
                    "area" => melanin_render::bvh::Split::default(),
                    k if k.starts_with("area") => {
                        let (m, g) = k[4..].split_once(':').expect("area<max>:<gain>");
                        melanin_render::bvh::Split::MinArea {
                            max: m.parse().expect("max"),
                            gain: g.parse().expect("gain"),
                        }
                    }
                    k => melanin_render::bvh::Split::Fixed(
                        k.parse().expect("--split: none, area or a piece count"),
                    ),
                };
                let geom = scene.bvh.geometry().clone();
                let (c0, t0) = (cpu_seconds_fine(), Instant::now());
                scene.bvh = melanin_render::bvh::Bvh::build_with(geom, split);
                println!(
                    "== split {split:?}: build {:.3} s CPU, {:.3} s wall",
                    cpu_seconds_fine() - c0,
                    t0.elapsed().as_secs_f64()
                );
                for (mode, s) in [(Mode::Dual, spp), (Mode::Path, path_spp)] {
                    if s == 0 {
                        continue;
                    }
                    let rs = RenderSettings {
                        mode,
                        spp: s,
                        ..base.clone()
                    };
                    // Best of --repeat renders (1 by default).
                    let repeat: usize = arg("--repeat").map_or(1, |v| v.parse().expect("--repeat"));
                    let (mut cpu, mut wall, mut out) = (f64::INFINITY, f64::INFINITY, None);
                    for _ in 0..repeat.max(1) {
                        let (c0, t0) = (cpu_seconds_fine(), Instant::now());
                        out = Some(render(&scene, &rs, &|_, _| {}).expect("render"));
                        (cpu, wall) = (
                            cpu.min(cpu_seconds_fine() - c0),
                            wall.min(t0.elapsed().as_secs_f64()),
                        );
                    }
                    let out = out.expect("one render");
                    let hash = out
                        .image
                        .pixels
                        .iter()
                        .flatten()
                        .fold(0xcbf29ce484222325u64, |h, v| {
                            (h ^ v.to_bits()).wrapping_mul(0x100000001b3)
                        });
                    println!("  {} {s} spp render: {cpu:.3} s CPU, {wall:.3} s wall, {:.3} us CPU a hair sample; image hash {hash:016x}", mode.name(), cpu * 1e6 / out.stats.hair_samples as f64);
                }
                if !args.iter().any(|a| a == "--no-components") {
                    components(&scene);
                }
            }
        }
        return;
    }
    for s in [1, spp] {
        let st = RenderSettings {
            mode: Mode::Dual,
            spp: s,
            ..base.clone()
        };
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
    // `--render-only`: the whole renders without the components (timing runs).
    if !args.iter().any(|a| a == "--render-only") {
        components(&scene);
    }
    if path_spp > 0 {
        let st = RenderSettings {
            mode: Mode::Path,
            spp: path_spp,
            ..base.clone()
        };
        let (c0, t0) = (cpu_seconds(), Instant::now());
        let out = render(&scene, &st, &|_, _| {}).expect("render");
        println!(
            "path {path_spp} spp: {:.3} s CPU, {:.3} s wall ({} hair samples)",
            cpu_seconds() - c0,
            t0.elapsed().as_secs_f64(),
            out.stats.hair_samples
        );
    }
}

/// Single-threaded timings of the parts of a dual sample at the camera's first hits: the
/// camera ray, the self-exclusion, the light's fibre count, the shading, and the counts met.
fn components(scene: &melanin_render::integrator::RenderScene) {
    let cam = &scene.camera;
    let light = scene.lights[0].direction;
    let mut rays = Vec::new();
    let mut rng = melanin_render::sampling::Rng::new(7, 0);
    // Pixel order, 4 jittered samples per pixel (coherent like the image loop).
    for y in 0..cam.height {
        for x in 0..cam.width {
            for _ in 0..4 {
                rays.push(cam.ray(x as f64 + rng.uniform(), y as f64 + rng.uniform()));
            }
        }
    }
    let t0 = Instant_now();
    let hits: Vec<_> = rays
        .iter()
        .filter_map(|&(o, d)| {
            scene
                .bvh
                .intersect(o, d, 0.0, f64::INFINITY, None)
                .map(|h| (h, -d))
        })
        .collect();
    // The hits per pixel (the bundles of the light counts): hits[pixel_hits[p]..pixel_hits[p + 1]].
    let mut pixel_hits = vec![0usize];
    for px in rays.chunks(4) {
        let n = px
            .iter()
            .filter(|&&(o, d)| {
                scene
                    .bvh
                    .intersect(o, d, 0.0, f64::INFINITY, None)
                    .is_some()
            })
            .count();
        pixel_hits.push(pixel_hits.last().expect("one entry") + n);
    }
    // On-CPU time of this thread (ns, /proc/thread-self/schedstat): unlike wall time it does
    // not count the time other jobs on the shared machine hold the core.
    fn on_cpu_ns() -> u64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse().ok())
            .unwrap_or(0)
    }
    struct T(u64);
    impl T {
        fn elapsed(&self) -> std::time::Duration {
            std::time::Duration::from_nanos(on_cpu_ns() - self.0)
        }
    }
    #[allow(non_snake_case)]
    fn Instant_now() -> T {
        T(on_cpu_ns())
    }
    let per = |t: T, n: usize| t.elapsed().as_secs_f64() / n as f64 * 1e6;
    // Best of 5 runs of each part (the machine is shared: the minimum is the robust figure).
    let best = |f: &dyn Fn() -> f64| (0..5).map(|_| f()).fold(f64::INFINITY, f64::min);
    let cam_us = best(&|| {
        let t0 = Instant_now();
        let n = rays
            .iter()
            .filter(|&&(o, d)| {
                scene
                    .bvh
                    .intersect(o, d, 0.0, f64::INFINITY, None)
                    .is_some()
            })
            .count();
        std::hint::black_box(n);
        per(t0, rays.len())
    });
    println!(
        "components over {} camera rays, {} hits (one thread):",
        rays.len(),
        hits.len()
    );
    let _ = t0;
    println!("  camera ray: {cam_us:.2} us per ray");
    // The same rays a pixel at a time (one traversal per pixel's bundle, as trace_pixel), and
    // at --spp rays a pixel when that is not 4 (the jitter of this section, not the image's
    // Sobol points); each checked hit for hit against the per-ray pass.
    let spp = std::env::args()
        .skip_while(|a| a != "--spp")
        .nth(1)
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(4)
        .clamp(1, 1024);
    let mut sets = vec![(4usize, rays.clone())];
    if spp != 4 {
        let mut rng = melanin_render::sampling::Rng::new(7, 1);
        let mut r = Vec::with_capacity(rays.len() / 4 * spp);
        for y in 0..cam.height {
            for x in 0..cam.width {
                for _ in 0..spp {
                    r.push(cam.ray(x as f64 + rng.uniform(), y as f64 + rng.uniform()));
                }
            }
        }
        sets.push((spp, r));
    }
    for (k, set) in &sets {
        let per_ray: Vec<_> = set
            .iter()
            .map(|&(o, d)| scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None))
            .collect();
        let mut differ = 0usize;
        for (px, want) in set.chunks(*k).zip(per_ray.chunks(*k)) {
            scene
                .bvh
                .intersect_bundle(px, |i, h| differ += (h != want[i]) as usize);
        }
        if *k != 4 {
            let us = best(&|| {
                let t0 = Instant_now();
                let n = set
                    .iter()
                    .filter(|&&(o, d)| {
                        scene
                            .bvh
                            .intersect(o, d, 0.0, f64::INFINITY, None)
                            .is_some()
                    })
                    .count();
                std::hint::black_box(n);
                per(t0, set.len())
            });
            println!("  camera ray at {k} a pixel: {us:.2} us per ray");
        }
        let us = best(&|| {
            let t0 = Instant_now();
            let mut n = 0usize;
            for px in set.chunks(*k) {
                scene
                    .bvh
                    .intersect_bundle(px, |_, h| n += h.is_some() as usize);
            }
            std::hint::black_box(n);
            per(t0, set.len())
        });
        println!("  camera rays per pixel ({k} a pixel, one intersect_bundle each): {us:.2} us per ray; {differ} of {} differ from the per-ray hits ({} nodes: {:.1} MB of projected boxes)", set.len(), scene.bvh.node_count(), scene.bvh.node_count() as f64 * 40e-6);
    }
    let ex: Vec<_> = hits
        .iter()
        .map(|(h, _)| {
            scene
                .bvh
                .self_exclusion(h.strand, h.segment, h.point, light)
        })
        .collect();
    let us = best(&|| {
        let t0 = Instant_now();
        for (h, _) in &hits {
            std::hint::black_box(
                scene
                    .bvh
                    .self_exclusion(h.strand, h.segment, h.point, light),
            );
        }
        per(t0, hits.len())
    });
    println!("  self-exclusion: {us:.2} us per hit");
    // The traversal's work per query (box tests, references tested, distinct capsules), and
    // the hierarchy's size.
    let (refs, caps) = scene.bvh.reference_count();
    println!("  hierarchy: {caps} capsules, {refs} references ({:.2} a capsule), {} nodes, {:.1} MB of nodes and references", refs as f64 / caps as f64, scene.bvh.node_count(), scene.bvh.memory_bytes() as f64 * 1e-6);
    let mut w = [0u64; 3];
    let mut dist_sum = 0.0;
    for &(o, d) in &rays {
        let (q, t) = scene.bvh.query_work(o, d, None, false);
        (0..3).for_each(|k| w[k] += q[k]);
        dist_sum += if t.is_finite() { t } else { 0.0 };
    }
    let n = rays.len() as f64;
    println!("  camera ray work: {:.1} box tests, {:.1} capsule tests ({:.1} distinct) a ray (distance checksum {dist_sum:.9})", w[0] as f64 / n, w[1] as f64 / n, w[2] as f64 / n);
    let mut w = [0u64; 3];
    let mut count_sum = 0.0;
    for ((h, _), e) in hits.iter().zip(&ex) {
        let (q, c) = scene.bvh.query_work(h.point, light, Some(*e), true);
        (0..3).for_each(|k| w[k] += q[k]);
        count_sum += c;
    }
    let n = hits.len() as f64;
    println!("  light count work: {:.1} box tests, {:.1} capsule tests ({:.1} distinct) a hit (count checksum {count_sum})", w[0] as f64 / n, w[1] as f64 / n, w[2] as f64 / n);
    let counts: Vec<usize> = hits
        .iter()
        .zip(&ex)
        .map(|((h, _), e)| {
            scene
                .bvh
                .count_crossings(h.point, light, 0.0, f64::INFINITY, Some(*e))
        })
        .collect();
    let us = best(&|| {
        let t0 = Instant_now();
        for ((h, _), e) in hits.iter().zip(&ex) {
            std::hint::black_box(scene.bvh.count_crossings(
                h.point,
                light,
                0.0,
                f64::INFINITY,
                Some(*e),
            ));
        }
        per(t0, hits.len())
    });
    println!("  light count: {us:.2} us per hit");
    // The same counts a pixel's hits at a time (one count_crossings_bundle each),
    // checked count for count against the per-ray ones, also capped at 1 (any-hit) and 3.
    let mut bundle_rays: Vec<_> = hits
        .iter()
        .zip(&ex)
        .map(|((h, _), e)| melanin_render::bvh::CountRay {
            origin: h.point,
            exclude: Some(*e),
            cap: usize::MAX,
        })
        .collect();
    let mut got = vec![0usize; bundle_rays.len()];
    let mut differ = 0usize;
    for cap in [usize::MAX, 1, 3] {
        bundle_rays.iter_mut().for_each(|r| r.cap = cap);
        for w in pixel_hits.windows(2) {
            scene.bvh.count_crossings_bundle(
                light,
                0.0,
                f64::INFINITY,
                &bundle_rays[w[0]..w[1]],
                &mut got[w[0]..w[1]],
            );
        }
        differ += got
            .iter()
            .zip(&counts)
            .filter(|(g, c)| **g != (**c).min(cap))
            .count();
    }
    // us per hit of the bundles, every ray capped at `cap`.
    let time_bundles = |cap: usize| {
        let rays: Vec<_> = bundle_rays
            .iter()
            .map(|r| melanin_render::bvh::CountRay { cap, ..*r })
            .collect();
        best(&|| {
            let mut out = [0usize; 4];
            let t0 = Instant_now();
            for w in pixel_hits.windows(2) {
                scene.bvh.count_crossings_bundle(
                    light,
                    0.0,
                    f64::INFINITY,
                    &rays[w[0]..w[1]],
                    &mut out[..w[1] - w[0]],
                );
                std::hint::black_box(&out);
            }
            per(t0, hits.len())
        })
    };
    let us = time_bundles(usize::MAX);
    println!("  light count, a pixel's hits a bundle (as the integrator): {us:.2} us per hit; {differ} of {} counts (exact, capped at 1, at 3) differ from the per-ray ones", 3 * hits.len());
    let occ = hits
        .iter()
        .zip(&ex)
        .filter(|((h, _), e)| {
            scene
                .bvh
                .occluded(h.point, light, 0.0, f64::INFINITY, Some(**e))
        })
        .count();
    let us = best(&|| {
        let t0 = Instant_now();
        for ((h, _), e) in hits.iter().zip(&ex) {
            std::hint::black_box(
                scene
                    .bvh
                    .occluded(h.point, light, 0.0, f64::INFINITY, Some(*e)),
            );
        }
        per(t0, hits.len())
    });
    println!(
        "  any-hit (for comparison): {us:.2} us per hit, {:.3} occluded",
        occ as f64 / hits.len() as f64
    );
    // The path tracer's first next-event rays as the integrator traces them: a pixel's hits a
    // bundle, counts capped at 1.
    let us = time_bundles(1);
    println!("  any-hit, a pixel's hits a bundle (path mode's first vertex): {us:.2} us per hit");
    let mut acc = 0.0;
    for ((h, wo), n) in hits.iter().zip(&counts) {
        let sigma = scene.absorption.sigma_a(h.strand, h.t);
        let f = scene
            .shading
            .shade_rgb(light, *wo, h.tangent, sigma, *n as f64);
        acc += f[0] + f[1] + f[2];
    }
    let us = best(&|| {
        let t0 = Instant_now();
        for ((h, wo), n) in hits.iter().zip(&counts) {
            let sigma = scene.absorption.sigma_a(h.strand, h.t);
            std::hint::black_box(
                scene
                    .shading
                    .shade_rgb(light, *wo, h.tangent, sigma, *n as f64),
            );
        }
        per(t0, hits.len())
    });
    println!("  shade_rgb: {us:.2} us per hit (checksum {acc:.6})");
    let three = melanin_render::dual_scattering::DualScattering::new(
        melanin_render::marschner::Marschner::with_residual(
            scene
                .shading
                .model
                .as_marschner()
                .expect("a Marschner scene")
                .params,
            false,
        ),
    );
    let us = best(&|| {
        let t0 = Instant_now();
        for ((h, wo), n) in hits.iter().zip(&counts) {
            let sigma = scene.absorption.sigma_a(h.strand, h.t);
            std::hint::black_box(three.shade_rgb(light, *wo, h.tangent, sigma, *n as f64));
        }
        per(t0, hits.len())
    });
    println!("  shade_rgb without the residual lobe (for comparison): {us:.2} us per hit");
    let mut hist = [0usize; 8];
    for &n in &counts {
        hist[match n {
            0 => 0,
            1 => 1,
            2..=3 => 2,
            4..=7 => 3,
            8..=15 => 4,
            16..=31 => 5,
            32..=63 => 6,
            _ => 7,
        }] += 1;
    }
    let mean = counts.iter().sum::<usize>() as f64 / counts.len().max(1) as f64;
    println!("  counts: mean {mean:.1}; 0 / 1 / 2-3 / 4-7 / 8-15 / 16-31 / 32-63 / 64+: {hist:?}");
}

/// On-CPU time of this thread (ns, /proc/thread-self/schedstat; 0 where unreadable).
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// One thread's time of the ambient multiplier per camera hit (best of 5), and its values at
/// the hits: `dump` writes them (3 little-endian f64 per hit), `compare` reads such a file and
/// prints the relative change per channel (mean and max over hits and channels).
fn ambient_component(
    scene: &RenderScene,
    st: &RenderSettings,
    grids: &DensityGrids,
    dump: Option<String>,
    compare: Option<String>,
) {
    let cam = &scene.camera;
    let mut rng = melanin_render::sampling::Rng::new(7, 0);
    let mut hits = Vec::new();
    for y in 0..cam.height {
        for x in 0..cam.width {
            for _ in 0..4 {
                let (o, d) = cam.ray(x as f64 + rng.uniform(), y as f64 + rng.uniform());
                if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
                    let sigma = scene.absorption.sigma_a(h.strand, h.t);
                    hits.push((h, -d, sigma));
                }
            }
        }
    }
    let runs = if std::env::args().any(|a| a == "--ambient-loop") {
        40
    } else {
        5
    };
    let us = (0..runs)
        .map(|_| {
            let t0 = thread_cpu_ns();
            for (h, wo, sigma) in &hits {
                std::hint::black_box(ambient_at(scene, st, grids, h, *wo, *sigma));
            }
            (thread_cpu_ns() - t0) as f64 * 1e-3 / hits.len() as f64
        })
        .fold(f64::INFINITY, f64::min);
    let vals: Vec<[f64; 3]> = hits
        .iter()
        .map(|(h, wo, sigma)| ambient_at(scene, st, grids, h, *wo, *sigma))
        .collect();
    let mean = vals
        .iter()
        .fold([0.0; 3], |a, v| [a[0] + v[0], a[1] + v[1], a[2] + v[2]])
        .map(|v| v / vals.len() as f64);
    println!("ambient: {us:.3} us per hit (one thread, best of 5) over {} hits; mean multiplier {:.6} {:.6} {:.6}", hits.len(), mean[0], mean[1], mean[2]);
    if let Some(path) = dump {
        let bytes: Vec<u8> = vals
            .iter()
            .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
            .collect();
        std::fs::write(&path, bytes).expect("write --ambient-dump");
        println!("  wrote {path}");
    }
    if let Some(path) = compare {
        let bytes = std::fs::read(&path).expect("read --ambient-compare");
        let old: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
            .collect();
        assert_eq!(old.len(), vals.len() * 3, "{path}: another hit set");
        let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
        let mut sum_signed = 0.0f64;
        let same = vals
            .iter()
            .flatten()
            .zip(&old)
            .filter(|(v, o)| v.to_bits() == o.to_bits())
            .count();
        for (v, o) in vals.iter().flatten().zip(&old) {
            if *o > 0.0 {
                let r = v / o - 1.0;
                sum += r.abs();
                sum_signed += r;
                max = max.max(r.abs());
                n += 1;
            }
        }
        println!("  vs {path}: relative change of the multiplier: mean |.| {:.3e}, mean {:+.3e}, max {:.3e} over {n} values; {same} of {} bit for bit", sum / n as f64, sum_signed / n as f64, max, old.len());
    }
}

/// The dual image at `st.spp`: `dump` writes its linear RGB (3 f64 per pixel), `compare`
/// prints the mean and max per-pixel Delta E00 against such a file over hair pixels
/// (coverage >= 0.5, as the bench's mask).
fn image_check(
    scene: &RenderScene,
    st: &RenderSettings,
    dump: Option<String>,
    compare: Option<String>,
) {
    let out = render(scene, st, &|_, _| {}).expect("render");
    if let Some(path) = dump {
        let bytes: Vec<u8> = out
            .image
            .pixels
            .iter()
            .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
            .collect();
        std::fs::write(&path, bytes).expect("write --image-dump");
        println!("image {} spp: wrote {path}", st.spp);
    }
    if let Some(path) = compare {
        let bytes = std::fs::read(&path).expect("read --image-compare");
        let old: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
            .collect();
        assert_eq!(
            old.len(),
            out.image.pixels.len() * 3,
            "{path}: another image size"
        );
        let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
        for (i, p) in out.image.pixels.iter().enumerate() {
            if out.coverage[i] >= 0.5 {
                let e = melanin_render::image_io::delta_e00(
                    *p,
                    [old[3 * i], old[3 * i + 1], old[3 * i + 2]],
                );
                sum += e;
                max = max.max(e);
                n += 1;
            }
        }
        let same = out
            .image
            .pixels
            .iter()
            .enumerate()
            .filter(|(i, p)| (0..3).all(|c| p[c].to_bits() == old[3 * i + c].to_bits()))
            .count();
        println!("image {} spp vs {path}: per-pixel Delta E00 mean {:.4}, max {:.4} over {n} hair pixels; {same} of {} pixels bit for bit", st.spp, sum / n.max(1) as f64, max, out.image.pixels.len());
    }
}
