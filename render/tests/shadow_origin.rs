//! Where light queries start: shadow rays, fibre counts and scattered rays leave from the surface
//! point the camera ray entered (as Cycles does), not from the fibre axis, which in
//! interpenetrating hair lies inside another strand (docs/reference.md, "Known traps"); and a fibre
//! never shadows itself through its own capsules or their joints.

use glam::DVec3;
use melanin_render::bvh::{Bvh, FiberGeometry};
use melanin_render::camera::{Camera, Projection};
use melanin_render::dual_scattering::DualScattering;
use melanin_render::fiber::FiberParams;
use melanin_render::integrator::{render, Mode, RenderScene, RenderSettings, UniformAbsorption};
use melanin_render::light::DirectionalLight;
use melanin_render::marschner::Marschner;
use melanin_render::sampling::{uniform_sphere, Rng};

/// Radius-1 strand along x through (y, z) = (y0, z0), 11 points from x = -20 to 20.
fn straight(g: &mut FiberGeometry, y0: f64, z0: f64) {
    let pts: Vec<DVec3> = (0..11)
        .map(|i| DVec3::new(-20.0 + 4.0 * i as f64, y0, z0))
        .collect();
    let t: Vec<f64> = (0..11).map(|i| i as f64 / 10.0).collect();
    g.push_strand(&pts, &t, 1.0);
}

/// Centre distance of the two parallel strands: below the radius, so each axis lies inside the
/// other strand.
const OFFSET: f64 = 0.8;
/// The light is below the horizon of the camera side (from the lower right), so shadow rays
/// from the upper strand's visible surface cross that strand and then may meet the lower one.
const LIGHT_TILT_DEG: f64 = 40.0;

fn light_dir() -> DVec3 {
    let a = LIGHT_TILT_DEG.to_radians();
    DVec3::new(0.0, a.sin(), -a.cos())
}

/// The lit fraction of the camera hits by 2-D geometry in the (y, z) plane, independent of the
/// BVH: the camera looks down -z, so a ray at offset y in (-1, 1) enters the upper strand
/// (centre (0, 0)) at p = (y, sqrt(1 - y^2)); the light ray p + t w (t > 0) is shadowed when it
/// passes within one radius of the lower strand's axis (0, -OFFSET). The upper strand itself is
/// the shaded fibre (its own transmission is in the BSDF).
fn analytic_lit(y: f64) -> bool {
    let w = light_dir();
    let (wy, wz) = (w.y, w.z);
    let (qy, qz) = (y, (1.0 - y * y).max(0.0).sqrt() + OFFSET);
    let t = (-(qy * wy + qz * wz)).max(0.0);
    let (dy, dz) = (qy + t * wy, qz + t * wz);
    dy * dy + dz * dz >= 1.0
}

fn pair_bvh() -> Bvh {
    let mut g = FiberGeometry::new();
    straight(&mut g, 0.0, 0.0);
    straight(&mut g, 0.0, -OFFSET);
    Bvh::build(g)
}

fn scene(bvh: Bvh, camera: Camera, lights: Vec<DirectionalLight>) -> RenderScene {
    RenderScene {
        bvh,
        camera,
        lights,
        ambient: [0.0; 3],
        background: [0.0; 3],
        shading: DualScattering::new(Marschner::new(FiberParams::default())),
        absorption: Box::new(UniformAbsorption([0.1, 0.2, 0.4])),
    }
}

#[test]
fn interpenetrating_strands_are_lit_as_seen_from_the_entry_point() {
    let n_y = 200_000;
    let lit = (0..n_y)
        .filter(|&i| analytic_lit(-1.0 + 2.0 * (i as f64 + 0.5) / n_y as f64))
        .count();
    let expected = lit as f64 / n_y as f64;
    // From the axis every shadow ray starts inside the lower strand, so nothing would be lit: the
    // test separates the two conventions only if the entry-point fraction is far from 0 and 1.
    assert!(
        expected > 0.3 && expected < 0.9,
        "test geometry: entry-point lit fraction {expected}"
    );

    // The BVH queries the renderer makes, on the same rays.
    let bvh = pair_bvh();
    let w = light_dir();
    let (mut n, mut agree) = (0usize, 0usize);
    for i in 0..2000 {
        let y = -1.0 + 2.0 * (i as f64 + 0.5) / 2000.0;
        let hit = bvh
            .intersect(
                DVec3::new(1.3, y, 50.0),
                -DVec3::Z,
                0.0,
                f64::INFINITY,
                None,
            )
            .expect("camera ray hits the pair");
        assert_eq!(hit.strand, 0, "the upper strand is in front");
        n += 1;
        let ex = bvh.self_exclusion(hit.strand, hit.segment, hit.point, w);
        let occ = bvh.occluded(hit.point, w, 0.0, f64::INFINITY, Some(ex));
        let count = bvh.count_crossings(hit.point, w, 0.0, f64::INFINITY, Some(ex));
        assert_eq!(count > 0, occ, "y {y}: count {count} vs occluded {occ}");
        assert!(
            count <= 1,
            "y {y}: {count} crossings, only one other fibre exists"
        );
        agree += (occ != analytic_lit(y)) as usize;
    }
    assert!(
        agree as f64 >= 0.995 * n as f64,
        "BVH shadow test agrees with the 2-D geometry on {agree} of {n} rays"
    );

    // And the renderer: single mode, one light, no ambient, 1 spp: a hair sample is lit iff its
    // radiance is positive.
    let camera = Camera::look_at(
        DVec3::new(1.3, 0.0, 50.0),
        DVec3::new(1.3, 0.0, 0.0),
        DVec3::Y,
        Projection::Orthographic { height: 2.5 },
        4,
        500,
    )
    .unwrap();
    let sc = scene(
        bvh,
        camera,
        vec![DirectionalLight {
            direction: w,
            irradiance: [1.0; 3],
        }],
    );
    let settings = RenderSettings {
        spp: 1,
        mode: Mode::Single,
        ..RenderSettings::default()
    };
    let out = render(&sc, &settings, &|_, _| {}).unwrap();
    let (mut hits, mut lit_px) = (0usize, 0usize);
    for (p, &c) in out.image.pixels.iter().zip(&out.coverage) {
        if c > 0.0 {
            hits += 1;
            lit_px += (p[1] > 0.0) as usize;
        }
    }
    assert!(hits > 300, "{hits} hair pixels");
    let f = lit_px as f64 / hits as f64;
    assert!(
        (f - expected).abs() < 0.02,
        "single mode lit fraction {f:.4} vs entry-point geometry {expected:.4} (axis origin: 0)"
    );
}

#[test]
fn a_lone_bent_strand_never_shadows_itself() {
    // A zig-zag of radius-1 capsules with 20 deg bends at every joint and segments 4 radii long
    // (real hair: segments of ~25 radii, bends of a few degrees): creases at every joint on the
    // inner side, where a ray leaving the surface can clip the neighbouring capsule. Light within
    // 30 deg of the strand's mean axis is left out: such rays run along the zig-zag and can meet
    // its next waves several segments on, a real (if tiny: cos(theta_i) < 0.5) self-shadow.
    let mut g = FiberGeometry::new();
    let bend = 20f64.to_radians();
    let mut pts = vec![DVec3::ZERO];
    for i in 0..16 {
        let a = if i % 2 == 0 { bend / 2.0 } else { -bend / 2.0 };
        let p = *pts.last().unwrap() + DVec3::new(a.cos(), a.sin(), 0.0) * 4.0;
        pts.push(p);
    }
    let t: Vec<f64> = (0..pts.len())
        .map(|i| i as f64 / (pts.len() - 1) as f64)
        .collect();
    g.push_strand(&pts, &t, 1.0);
    let bvh = Bvh::build(g);
    let centre = DVec3::new(32.0, 0.0, 0.0);
    let mut rng = Rng::new(11, 0);
    let (mut hits, mut rays) = (0usize, 0usize);
    for _ in 0..4000 {
        let o = centre + uniform_sphere(rng.uniform(), rng.uniform()) * 60.0;
        let target = centre
            + DVec3::new(
                (rng.uniform() - 0.5) * 64.0,
                (rng.uniform() - 0.5) * 3.0,
                (rng.uniform() - 0.5) * 3.0,
            );
        let d = (target - o).normalize();
        let Some(hit) = bvh.intersect(o, d, 0.0, f64::INFINITY, None) else {
            continue;
        };
        hits += 1;
        for _ in 0..20 {
            let w = uniform_sphere(rng.uniform(), rng.uniform());
            if w.x.abs() > 30f64.to_radians().cos() {
                continue;
            }
            rays += 1;
            let ex = bvh.self_exclusion(hit.strand, hit.segment, hit.point, w);
            assert!(
                !bvh.occluded(hit.point, w, 0.0, f64::INFINITY, Some(ex)),
                "hit {hit:?} shadowed toward {w}"
            );
            assert_eq!(
                bvh.count_crossings(hit.point, w, 0.0, f64::INFINITY, Some(ex)),
                0,
                "hit {hit:?} toward {w}"
            );
            assert!(
                bvh.intersect(hit.point, w, 0.0, f64::INFINITY, Some(ex))
                    .is_none(),
                "scattered ray from {hit:?} toward {w} re-hits its strand"
            );
        }
    }
    assert!(hits > 1000 && rays > 15_000, "{hits} hits");
}
