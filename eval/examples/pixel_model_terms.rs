//! Where the fitter's pixel model and the strand renderer's `dual` shading part, term by term,
//! on a scene's own camera hits: the key light's response per unit irradiance (no ambient),
//! averaged over the samples of a pixel rectangle (misses count 0, as in a photo's pixel mean),
//! in bands of t along the rectangle's height.
//!
//! ```text
//! cargo run --release -p melanin-eval --example pixel_model_terms -- SCENE.json x,y,w,h [--bands 5]
//! ```
//!
//! Columns (per channel), each the mean over every sample of the band:
//! * `render`: the renderer's `dual` light term: the direct single scattering at the hit's own
//!   offset h with D = max(0, 1 - n) for the exact count n toward the light, plus the scattered
//!   terms at that n (`DualScattering::shade_rgb_with_single`);
//! * `far n`: the same in the far field (S averaged over h);
//! * `far geo`: the far field at the hit's exact tangent, with n drawn from the fitter's
//!   geometric distribution of the band's measured mean count (the fitter's depth model on the
//!   true geometry);
//! * `far 0`: the far field unshadowed (n = 0).
//!
//! Also per band: the coverage (share of samples that hit), the mean count toward the light
//! and P(n = 0) against the geometric 1 / (1 + mean); and on stderr the strands' in-plane angle
//! and tilt, the far field at the fitter's tilt quadrature, the direct single scattering at
//! the hits' own offsets against the far field (all hits, lit hits, a uniform random offset per
//! hit, another hit's offset), and the histogram of the visible offsets h with the lit share
//! per bin (`melanin_fitting::physics`, the density of visible offsets).
use glam::DVec3;
use melanin_fitting::surrogate::depth_weights;
use melanin_physics::chiang::offset_from_normal;
use melanin_physics::fiber_model::{FiberModel, ScatterPoint};
use melanin_physics::sampling::Rng;
use melanin_render::scene::{Overrides, SceneFile};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: pixel_model_terms SCENE.json x,y,w,h [--bands 5]");
        std::process::exit(2);
    }
    let bands: usize = a
        .iter()
        .position(|x| x == "--bands")
        .map(|i| a[i + 1].parse().expect("--bands N"))
        .unwrap_or(5);
    let sf = SceneFile::load(std::path::Path::new(&a[1])).unwrap_or_else(|e| panic!("{e}"));
    let r: Vec<u32> = a[2]
        .split(',')
        .map(|v| v.trim().parse().expect("x,y,w,h"))
        .collect();
    assert_eq!(r.len(), 4, "rect x,y,w,h");
    let (sc, _, _) = sf
        .build(&Overrides::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let wi = sc.lights[0].direction;
    let shading = &sc.shading;
    let model = &shading.model;
    // Per sample: band, hit data (u, sigma, h, n) or a miss.
    struct S {
        band: usize,
        hit: Option<(DVec3, [f64; 3], Option<f64>, f64)>,
    }
    let mut samples = Vec::new();
    for py in r[1]..r[1] + r[3] {
        let band = (((py - r[1]) as usize * bands) / r[3] as usize).min(bands - 1);
        for px in r[0]..r[0] + r[2] {
            for sub in 0..4 {
                let (o, d) = sc.camera.ray(
                    px as f64 + 0.25 + 0.5 * (sub % 2) as f64,
                    py as f64 + 0.25 + 0.5 * (sub / 2) as f64,
                );
                let hit = sc.bvh.intersect(o, d, 0.0, 1e9, None).map(|h| {
                    let wo = -d.normalize();
                    let ex = sc.bvh.self_exclusion(h.strand, h.segment, h.point, wi);
                    let n = sc.bvh.count_crossings(h.point, wi, 0.0, 1e9, Some(ex)) as f64;
                    let off = model
                        .shades_per_offset()
                        .then(|| offset_from_normal(h.tangent, wo, h.point - h.axis_point));
                    (h.tangent, sc.absorption.sigma_a(h.strand, h.t), off, n)
                });
                samples.push(S { band, hit });
            }
        }
    }
    let wo = DVec3::Z;
    println!("light {wi:?}; model {}", model.name());
    println!("| band | coverage | mean n | P(0) (geometric) | render | far n | far geo | far 0 |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let f3 = |v: [f64; 3]| format!("{:.4} {:.4} {:.4}", v[0], v[1], v[2]);
    for b in 0..bands {
        let band: Vec<&S> = samples.iter().filter(|s| s.band == b).collect();
        let hits: Vec<_> = band.iter().filter_map(|s| s.hit).collect();
        let total = band.len().max(1) as f64;
        let mean_n = hits.iter().map(|h| h.3).sum::<f64>() / hits.len().max(1) as f64;
        let p0 = hits.iter().filter(|h| h.3 == 0.0).count() as f64 / hits.len().max(1) as f64;
        let dw = depth_weights(mean_n, 8);
        let mut acc = [[0.0f64; 3]; 4];
        let mut acc2 = [[0.0f64; 3]; 2];
        // Direct single scattering S cos over all hits and over the lit ones: at h, far field.
        let mut dir = [[0.0f64; 3]; 4];
        let mut h_hist = [0usize; 10];
        let mut h_lit = [0usize; 10];
        let (mut a_sum, mut a_sq, mut t_sq) = (0.0, 0.0, 0.0);
        let tilts = melanin_fitting::surrogate::tilt_quadrature(5, 6f64.to_radians());
        for &(u, sigma, h, n) in &hits {
            let single = model.eval_at(
                wi,
                &ScatterPoint {
                    tangent: u,
                    wo,
                    h,
                    sigma_a: sigma,
                    weight: [1.0; 3],
                },
            );
            let cos_i = (1.0 - wi.dot(u).powi(2)).max(0.0).sqrt();
            let far = model.eval_rgb(wi, wo, u, sigma);
            if let Some(hv) = h {
                let k = (((hv + 1.0) / 2.0 * 10.0) as usize).min(9);
                h_hist[k] += 1;
                if n == 0.0 {
                    h_lit[k] += 1;
                }
            }
            for c in 0..3 {
                dir[0][c] += single[c] * cos_i;
                dir[1][c] += far[c] * cos_i;
                if n == 0.0 {
                    dir[2][c] += single[c] * cos_i;
                    dir[3][c] += far[c] * cos_i;
                }
            }
            let render = shading.shade_rgb_with_single(wi, wo, u, sigma, n, single);
            let far_n = shading.shade_rgb(wi, wo, u, sigma, n);
            let far_0 = shading.shade_rgb(wi, wo, u, sigma, 0.0);
            let mut geo = [0.0; 3];
            for (j, w) in dw.iter().enumerate() {
                let v = shading.shade_rgb(wi, wo, u, sigma, j as f64);
                for c in 0..3 {
                    geo[c] += w * v[c];
                }
            }
            let alpha = u.y.atan2(u.x);
            let tau = u.z.clamp(-1.0, 1.0).asin();
            a_sum += alpha.to_degrees();
            a_sq += alpha.to_degrees().powi(2);
            t_sq += tau.to_degrees().powi(2);
            for (k, al) in [alpha, -std::f64::consts::FRAC_PI_2].iter().enumerate() {
                for &(tq, tw) in &tilts {
                    let v = shading.shade_rgb(
                        wi,
                        wo,
                        melanin_fitting::surrogate::tangent(*al, tq),
                        sigma,
                        0.0,
                    );
                    for c in 0..3 {
                        acc2[k][c] += tw * v[c];
                    }
                }
            }
            for (k, v) in [render, far_n, geo, far_0].iter().enumerate() {
                for c in 0..3 {
                    acc[k][c] += v[c];
                }
            }
        }
        let m = acc.map(|v| v.map(|x| x / total));
        let m2 = acc2.map(|v| v.map(|x| x / total));
        let md = dir.map(|v| v.map(|x| x / total));
        eprintln!(
            "band {b}: direct S cos, all hits: at h {} far {}; lit hits: at h {} far {}",
            f3(md[0]),
            f3(md[1]),
            f3(md[2]),
            f3(md[3])
        );
        // The direct term with each hit's h replaced by a uniform random offset, and by another
        // hit's h (the same distribution, decorrelated from this hit's own shadowing).
        // The direct S cos over the hits with hit i's offset replaced by h_of(i) (None: far
        // field).
        let direct_with = |h_of: &mut dyn FnMut(usize) -> Option<f64>| {
            let mut m = [0.0f64; 3];
            for (i, &(u, sigma, _, _)) in hits.iter().enumerate() {
                let v = model.eval_at(
                    wi,
                    &ScatterPoint {
                        tangent: u,
                        wo,
                        h: h_of(i),
                        sigma_a: sigma,
                        weight: [1.0; 3],
                    },
                );
                let cos_i = (1.0 - wi.dot(u).powi(2)).max(0.0).sqrt();
                for c in 0..3 {
                    m[c] += v[c] * cos_i / total;
                }
            }
            m
        };
        let mut rng = Rng::new(1, 0);
        let rnd = direct_with(&mut |i| hits[i].2.map(|_| 2.0 * rng.uniform() - 1.0));
        eprintln!(
            "band {b}: direct S cos at a uniform random h per hit {}",
            f3(rnd)
        );
        let half = hits.len() / 2;
        let sh = direct_with(&mut |i| hits[(i + half) % hits.len()].2);
        eprintln!(
            "band {b}: direct S cos with the h of another hit {}",
            f3(sh)
        );
        eprintln!(
            "band {b}: h histogram {h_hist:?}, lit share per h bin {:?}",
            h_hist
                .iter()
                .zip(&h_lit)
                .map(|(a, l)| format!("{:.2}", *l as f64 / (*a).max(1) as f64))
                .collect::<Vec<_>>()
        );
        let nh = hits.len().max(1) as f64;
        eprintln!("band {b}: alpha {:.2} +- {:.2} deg, rms tilt {:.2} deg; far 0 at true alpha, quadrature tilt {}; at -90 deg {}", a_sum / nh, (a_sq / nh - (a_sum / nh).powi(2)).sqrt(), (t_sq / nh).sqrt(), f3(m2[0]), f3(m2[1]));
        println!(
            "| {b} | {:.3} | {mean_n:.3} | {p0:.3} ({:.3}) | {} | {} | {} | {} |",
            hits.len() as f64 / total,
            1.0 / (1.0 + mean_n),
            f3(m[0]),
            f3(m[1]),
            f3(m[2]),
            f3(m[3])
        );
    }
}
