//! How the fitter's occlusion law (`surrogate::occlusion_depth`, constants AMBIENT_DEPTH_OFFSET,
//! AMBIENT_DEPTH_ALONG and `spec::DEFAULT_DEPTH`; one law for the key light and the ambient) was
//! measured: for the camera's first hits on the fibres inside a pixel rectangle, the number of
//! fibres crossed by shadow rays from the surface point the camera ray entered (as the renderer
//! counts) toward directions at 0-85 degrees from the view axis, across the strands
//! (camera x for vertical strands), along them (camera y) and half-way between, and toward the
//! scene's own light, through the scene's BVH. Prints the mean count, P(n = 0) and the geometric
//! P(0) = 1 / (1 + mean) of each direction, the least-squares offset and slopes of
//! mean = a + b |d_across| / d_z + c |d_along| / d_z, and the law's value half-way.
//!
//! `cargo run --release -p melanin-fitting --example occlusion -- SCENE.json x,y,w,h`
//! data/swatch.json, rect 82,25,92,205: 0 toward the camera, 0.31 / 0.58 / 0.89 / 1.41 / 2.95 /
//! 8.44 at 15-85 degrees across, 0.02 / 0.04 / 0.08 / 0.14 / 0.28 / 0.91 along; 0.062 + 0.739
//! across + 0.071 along (OFFSET 0.08, ALONG 0.10); 0.343 at the scene's light (DEFAULT_DEPTH).
//! Re-run it after a change of the renderer's shadow-ray origins and update the three constants.
use melanin_render::scene::{Overrides, SceneFile};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: occlusion SCENE.json x,y,w,h");
        std::process::exit(2);
    }
    let sf = SceneFile::load(std::path::Path::new(&a[1])).unwrap_or_else(|e| panic!("{e}"));
    let r: Vec<u32> = a[2]
        .split(',')
        .map(|v| v.trim().parse().expect("x,y,w,h"))
        .collect();
    assert_eq!(r.len(), 4, "rect x,y,w,h");
    let (sc, _, _) = sf
        .build(&Overrides::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let cam = &sc.camera;
    let mut hits = Vec::new();
    for py in (r[1]..r[1] + r[3]).step_by(2) {
        for px in (r[0]..r[0] + r[2]).step_by(2) {
            let (o, d) = cam.ray(px as f64 + 0.5, py as f64 + 0.5);
            if let Some(h) = sc.bvh.intersect(o, d, 0.0, 1e9, None) {
                hits.push(h);
            }
        }
    }
    // From the surface point the camera ray entered, as the renderer counts.
    let count = |h: &melanin_render::bvh::Hit, l: glam::DVec3| {
        let ex = sc.bvh.self_exclusion(h.strand, h.segment, h.point, l);
        sc.bvh.count_crossings(h.point, l, 0.0, 1e9, Some(ex))
    };
    let mean_of = |l: glam::DVec3| {
        hits.iter().map(|h| count(h, l) as f64).sum::<f64>() / hits.len().max(1) as f64
    };
    // Rows of the least-squares fit: (1, across slope, along slope) -> mean count.
    let mut rows: Vec<([f64; 3], f64)> = Vec::new();
    for (name, across) in [
        ("across the strands (camera x)", true),
        ("along the strands (camera y)", false),
    ] {
        println!("{name}");
        for pol in [0.0f64, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0] {
            let p = pol.to_radians();
            let (dx, dy) = if across {
                (p.sin(), 0.0)
            } else {
                (0.0, p.sin())
            };
            let l = cam.right * dx + cam.up * dy + cam.back * p.cos();
            let (mut sum, mut zero) = (0.0, 0usize);
            for h in &hits {
                let n = count(h, l);
                sum += n as f64;
                zero += (n == 0) as usize;
            }
            let m = sum / hits.len().max(1) as f64;
            println!(
                "  {pol:4.0} deg: mean n {m:6.2}, P(0) {:.3}, geometric P(0) {:.3}",
                zero as f64 / hits.len().max(1) as f64,
                1.0 / (1.0 + m)
            );
            let s = p.tan();
            rows.push((
                [
                    1.0,
                    if across { s } else { 0.0 },
                    if across { 0.0 } else { s },
                ],
                m,
            ));
        }
    }
    // Normal equations of the 3-parameter fit.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for (x, y) in &rows {
        for i in 0..3 {
            atb[i] += x[i] * y;
            for j in 0..3 {
                ata[i][j] += x[i] * x[j];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| ata[i][j]);
    let b = nalgebra::Vector3::from_row_slice(&atb);
    let fit = m.lu().solve(&b);
    if let Some(c) = &fit {
        // Check of the additive form off the two axes: directions half-way between them.
        println!("diagonal (azimuth 45 deg between across and along): measured vs the fitted law");
        for pol in [30.0f64, 60.0, 75.0] {
            let p = pol.to_radians();
            let (dx, dy) = (p.sin() * 0.5f64.sqrt(), p.sin() * 0.5f64.sqrt());
            let l = cam.right * dx + cam.up * dy + cam.back * p.cos();
            let law = c[0] + (c[1] * dx + c[2] * dy) / p.cos();
            println!("  {pol:4.0} deg: mean n {:6.2}, law {law:6.2}", mean_of(l));
        }
    }
    // Directions behind the hair (away from the camera): the fitter's ambient leaves them out
    // unless `model.ambient_behind` (docs/reference.md, "Ambient" of the fitter); how many fibres lie
    // between a visible point and the environment behind, and how often none (light through a gap
    // in the swatch).
    println!("behind the hair (polar angle from the view axis > 90 deg)");
    for (name, across) in [("across", true), ("along", false)] {
        for pol in [100.0f64, 120.0, 150.0, 180.0] {
            let p = pol.to_radians();
            let (dx, dy) = if across {
                (p.sin(), 0.0)
            } else {
                (0.0, p.sin())
            };
            let l = cam.right * dx + cam.up * dy + cam.back * p.cos();
            let ns: Vec<u32> = hits.iter().map(|h| count(h, l) as u32).collect();
            let m = ns.iter().map(|&n| n as f64).sum::<f64>() / ns.len().max(1) as f64;
            let p0 = ns.iter().filter(|&&n| n == 0).count() as f64 / ns.len().max(1) as f64;
            let mut sorted = ns.clone();
            sorted.sort_unstable();
            let q = |f: f64| {
                sorted
                    .get(((sorted.len() as f64 - 1.0) * f) as usize)
                    .copied()
                    .unwrap_or(0)
            };
            println!(
                "  {name:6} {pol:4.0} deg: mean n {m:6.2}, P(0) {p0:.3}, quartiles {} / {} / {}",
                q(0.25),
                q(0.5),
                q(0.75)
            );
        }
    }
    // The scene's own (first) light, in the camera's axes (across = camera right for vertical strands).
    if let Some(light) = sc.lights.first() {
        let l = light.direction.normalize();
        let (across, along, z) = (l.dot(cam.right), l.dot(cam.up), l.dot(cam.back));
        println!(
            "scene light: across {across:.3}, along {along:.3}, z {z:.3}: mean n {:.3}",
            mean_of(l)
        );
    }
    match fit {
        Some(c) => println!(
            "mean n = {:.3} + {:.3} |d_across|/d_z + {:.3} |d_along|/d_z  (AMBIENT_DEPTH_OFFSET = {:.2}, AMBIENT_DEPTH_ALONG = {:.2})",
            c[0],
            c[1],
            c[2],
            c[0] / c[1],
            c[2] / c[1]
        ),
        None => println!("singular fit (no hits?)"),
    }
}
