//! How the ambient occlusion law of the fitter (`surrogate::ambient_depth`, constants
//! AMBIENT_DEPTH_OFFSET and AMBIENT_DEPTH_ALONG) was measured: for the camera's first hits on
//! the fibres inside a pixel rectangle, the number of fibres crossed by shadow rays toward
//! directions at 0-85 degrees from the view axis, across the strands (camera x for vertical
//! strands) and along them (camera y), through the scene's BVH, as the renderer counts them.
//! Prints the mean count, P(n = 0) and the geometric P(0) = 1 / (1 + mean) of each direction,
//! and the least-squares offset and slopes of mean = a + b |d_across| / d_z + c |d_along| / d_z.
//!
//! `cargo run --release -p melanin-fitting --example occlusion -- SCENE.json x,y,w,h`
//! (the regress quick suite's q_blonde scene, `melanin regress --suite quick --keep DIR`, rect
//! 83,27,89,206, gave 0.47 toward the camera, 0.95 / 1.94 / 3.93 / 10.9 at 30 / 60 / 75 / 85
//! degrees across and 0.48 / 0.54 / 0.67 / 1.44 along: offset 0.47, across 0.87, along 0.05).
//! Re-run it after a change of the renderer's shadow-ray origins and update the constants.
use melanin_render::scene::{Overrides, SceneFile};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        eprintln!("usage: occlusion SCENE.json x,y,w,h");
        std::process::exit(2);
    }
    let sf = SceneFile::load(std::path::Path::new(&a[1])).unwrap_or_else(|e| panic!("{e}"));
    let r: Vec<u32> = a[2].split(',').map(|v| v.trim().parse().expect("x,y,w,h")).collect();
    assert_eq!(r.len(), 4, "rect x,y,w,h");
    let (sc, _, _) = sf.build(&Overrides::default()).unwrap_or_else(|e| panic!("{e}"));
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
    // Rows of the least-squares fit: (1, across slope, along slope) -> mean count.
    let mut rows: Vec<([f64; 3], f64)> = Vec::new();
    for (name, across) in [("across the strands (camera x)", true), ("along the strands (camera y)", false)] {
        println!("{name}");
        for pol in [0.0f64, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0] {
            let p = pol.to_radians();
            let (dx, dy) = if across { (p.sin(), 0.0) } else { (0.0, p.sin()) };
            let l = cam.right * dx + cam.up * dy + cam.back * p.cos();
            let (mut sum, mut zero) = (0.0, 0usize);
            for h in &hits {
                let ex = sc.bvh.self_exclusion(h.strand, h.segment, h.axis_point, l);
                let n = sc.bvh.count_crossings(h.axis_point, l, 1e-6, 1e9, Some(ex));
                sum += n as f64;
                zero += (n == 0) as usize;
            }
            let m = sum / hits.len().max(1) as f64;
            println!("  {pol:4.0} deg: mean n {m:6.2}, P(0) {:.3}, geometric P(0) {:.3}", zero as f64 / hits.len().max(1) as f64, 1.0 / (1.0 + m));
            let s = p.tan();
            rows.push(([1.0, if across { s } else { 0.0 }, if across { 0.0 } else { s }], m));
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
    match m.lu().solve(&b) {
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
