//! Tests of the image loop, the direct light and the ambient term.
use super::*;
use crate::bvh::FiberGeometry;
use crate::camera::Projection;
use crate::dual_scattering::ENVIRONMENT_BACK_SHARE;

/// One ambient direction as seen from a shading point.
#[derive(Clone, Copy, Default)]
struct Dir {
    theta: f64,
    back: bool,
    m: f64,
    p0: f64,
    e_m: f64,
    /// 1 / (1 - e^{-m}), the Poisson probability of crossing at least one fibre, inverted (0
    /// for m = 0, where the conditional mean below is a_f by its limit).
    inv_p_cross: f64,
    geo: f64,
    w_single: f64,
    w_back: f64,
}

/// `ambient` in its scalar reference form (one pass per channel over the directions):
/// the reference of the restructured one.
fn ambient_reference_per_channel(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
) -> [f64; 3] {
    let ds = &scene.shading;
    let mode = settings.mode;
    let (x, u) = (hit.point, hit.tangent);
    let sin_o = wo.dot(u).clamp(-1.0, 1.0);
    let theta_o = sin_o.asin();
    let cos_o = (1.0 - sin_o * sin_o).sqrt();
    let wo_perp = wo - u * wo.dot(u);
    const MAX_DIRS: usize = 256;
    let k = grids.len().min(MAX_DIRS);
    let mut ns = [0.0; MAX_DIRS];
    match settings.ambient_count {
        FibreCount::Grid => grids.crossings(x, &mut ns),
        FibreCount::Rays => {
            for (j, n) in ns.iter_mut().enumerate().take(k) {
                let w = grids.directions[j];
                let ex = scene.bvh.self_exclusion(hit.strand, hit.segment, x, w);
                *n = scene
                    .bvh
                    .count_crossings(x, w, 0.0, f64::INFINITY, Some(ex))
                    as f64;
            }
        }
    }
    // Per direction: inclination theta_j, side (true: the viewer's half of azimuths), the
    // crossings m_j (the grid's mean, or an exact count), the probability of crossing no fibre
    // (exp(-kappa_j m_j) with the grid's calibrated kappa_j), and the solid-angle factor
    // cos(theta_j) / cos^2(theta_d) that S cos(theta_i) dw carries besides M_p and N_p.
    let exact = settings.ambient_count == FibreCount::Rays;
    let mut dirs = [Dir::default(); MAX_DIRS];
    for (j, dj) in dirs.iter_mut().enumerate().take(k) {
        let d = grids.directions[j];
        let sin_j = d.dot(u).clamp(-1.0, 1.0);
        let cos_j = (1.0 - sin_j * sin_j).sqrt();
        // cos^2 of theta_d = (theta_o - theta_j)/2, by the half-angle identity.
        let cos2_td = 0.5 * (1.0 + cos_o * cos_j + sin_o * sin_j);
        let m = ns[j];
        *dj = Dir {
            theta: sin_j.asin(),
            back: d.dot(wo_perp) >= 0.0,
            m,
            p0: if exact {
                (m == 0.0) as u8 as f64
            } else {
                exp_neg(-grids.kappa()[j] * m)
            },
            e_m: exp_neg(-m),
            // expm1: no cancellation for small m (m = 1e-9 still has 7 digits).
            inv_p_cross: if m > 1e-9 { 1.0 / -(-m).exp_m1() } else { 0.0 },
            geo: cos_j / cos2_td.max(1e-6),
            ..Dir::default()
        };
    }
    let dirs = &mut dirs[..k];
    // Angular spacing of the direction set (solid angle per direction), added to the lobe
    // variances so that a narrow lobe still sees several directions.
    let spacing_sq = 4.0 * std::f64::consts::PI / k as f64;
    // Longitudinal weights from the green channel's lobe shifts and widths (the channel that
    // dominates luminance; the channels differ only in how R and TT share the energy, a second
    // order effect on an occlusion average): a lobe of shift alpha and variance beta^2 (in
    // theta_h) is in theta_i a Gaussian about 2 alpha - theta_o of variance 4 beta^2.
    let av_g = ds.table.averages(theta_o, sigma[1]);
    let bs_g = av_g.backscatter(ds.d_b);
    let lobe = |alpha: f64, beta_sq: f64| {
        (
            2.0 * alpha - theta_o,
            1.0 / (2.0 * (4.0 * beta_sq + spacing_sq)),
        )
    };
    let (mu_b, ib) = lobe(av_g.alpha_b, av_g.beta_b_sq);
    let (mu_f, if_) = lobe(av_g.alpha_f, av_g.beta_f_sq);
    let (mu_s, is) = lobe(bs_g.delta_b, bs_g.sigma_b * bs_g.sigma_b);
    let mut wsum = [0.0f64; 3];
    for d in dirs.iter_mut() {
        let (mu, inv) = if d.back { (mu_b, ib) } else { (mu_f, if_) };
        d.w_single = d.geo * exp_neg(-(d.theta - mu) * (d.theta - mu) * inv);
        wsum[if d.back { 0 } else { 1 }] += d.w_single;
        if mode == Mode::Dual {
            d.w_back = d.geo * exp_neg(-(d.theta - mu_s) * (d.theta - mu_s) * is);
            wsum[2] += d.w_back;
        }
    }
    let mut out = [0.0; 3];
    for c in 0..3 {
        let av = if c == 1 {
            av_g
        } else {
            ds.table.averages(theta_o, sigma[c])
        };
        let ln_af = av.a_f.max(1e-300).ln();
        let af2 = av.a_f * av.a_f;
        // Weighted transmission per part: back single scattering, front, local backscatter.
        let mut acc = [0.0f64; 3];
        for (j, d) in dirs.iter().enumerate() {
            // The share of the local backscatter that the fibres beyond x toward -d_j return:
            // 1 - a_f^{2n} for n fibres there (n of the direction nearest -d_j: exactly, or 0
            // with probability p0 and else Poisson given n >= 1).
            let o = &dirs[grids.opposite()[j]];
            let returned = if exact {
                1.0 - af2.powf(o.m)
            } else if o.inv_p_cross > 0.0 {
                let e = (exp_neg(-o.m * (1.0 - af2)) - o.e_m).max(0.0) * o.inv_p_cross;
                (1.0 - o.p0) * (1.0 - e)
            } else {
                (1.0 - o.p0) * (1.0 - af2)
            };
            // Light reaching x from this direction: unscattered with probability p0, else
            // (1 - p0) forward-scattered through n >= 1 fibres with Zinke's d_f a_f^n. With the
            // grid, n is Poisson of the grid's mean m given n >= 1: E[a_f^n | n >= 1] =
            // (exp(-m (1 - a_f)) - exp(-m)) / (1 - exp(-m)), which tends to a_f as m -> 0. The
            // two shares add to 1; weighting the scattered part by the uncalibrated
            // 1 - exp(-m) instead would count 13-41% of the light twice
            // toward the camera's side where kappa < 1 (docs/reference.md "Ambient").
            let t = match mode {
                Mode::Single => d.p0,
                _ if exact => d.p0 + (1.0 - d.p0) * ds.d_f * exp_neg(d.m * ln_af),
                _ => {
                    let scattered = if d.inv_p_cross > 0.0 {
                        (exp_neg(-d.m * (1.0 - av.a_f)) - d.e_m).max(0.0) * d.inv_p_cross
                    } else {
                        av.a_f
                    };
                    d.p0 + (1.0 - d.p0) * ds.d_f * scattered
                }
            };
            acc[if d.back { 0 } else { 1 }] += d.w_single * t;
            acc[2] += d.w_back * returned * t;
        }
        let o = [0, 1, 2].map(|i| if wsum[i] > 0.0 { acc[i] / wsum[i] } else { 0.0 });
        out[c] = av.a_b * o[0] + av.a_f * o[1];
        if mode == Mode::Dual {
            // f_back does not depend on phi and its energy over the sphere is 4 A_b
            // (dual_scattering/).
            let bs = if c == 1 { bs_g } else { av.backscatter(ds.d_b) };
            out[c] += ds.d_b * ENVIRONMENT_BACK_SHARE * 4.0 * bs.a_b * o[2];
        }
    }
    out
}

/// `ambient_n` in its scalar reference form: what the batched form must equal (bit for
/// bit, or within the bound its test states).
fn ambient_reference_scalar<const N: usize>(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
) -> [f64; 3] {
    let ds = &scene.shading;
    let mode = settings.mode;
    let dual = mode == Mode::Dual;
    let (x, u) = (hit.point, hit.tangent);
    let sin_o = wo.dot(u).clamp(-1.0, 1.0);
    let theta_o = sin_o.asin();
    let cos_o = (1.0 - sin_o * sin_o).sqrt();
    let wo_perp = wo - u * wo.dot(u);
    let k = grids.len().min(N);
    let mut ms = [0.0; N];
    match settings.ambient_count {
        FibreCount::Grid => grids.crossings(x, &mut ms),
        FibreCount::Rays => {
            for (j, n) in ms.iter_mut().enumerate().take(k) {
                let w = grids.directions[j];
                let ex = scene.bvh.self_exclusion(hit.strand, hit.segment, x, w);
                *n = scene
                    .bvh
                    .count_crossings(x, w, 0.0, f64::INFINITY, Some(ex))
                    as f64;
            }
        }
    }
    let exact = settings.ambient_count == FibreCount::Rays;
    let ms = &ms[..k];
    // Angular spacing of the direction set (solid angle per direction), added to the lobe
    // variances so that a narrow lobe still sees several directions.
    let spacing_sq = 4.0 * std::f64::consts::PI / k as f64;
    // Longitudinal weights from the green channel's lobe shifts and widths (the channel that
    // dominates luminance; the channels differ only in how R and TT share the energy, a second
    // order effect on an occlusion average): a lobe of shift alpha and variance beta^2 (in
    // theta_h) is in theta_i a Gaussian about 2 alpha - theta_o of variance 4 beta^2.
    let av_g = ds.table.averages(theta_o, sigma[1]);
    let bs_g = av_g.backscatter(ds.d_b);
    let lobe = |alpha: f64, beta_sq: f64| {
        (
            2.0 * alpha - theta_o,
            1.0 / (2.0 * (4.0 * beta_sq + spacing_sq)),
        )
    };
    let (mu_b, ib) = lobe(av_g.alpha_b, av_g.beta_b_sq);
    let (mu_f, if_) = lobe(av_g.alpha_f, av_g.beta_f_sq);
    let (mu_s, is) = lobe(bs_g.delta_b, bs_g.sigma_b * bs_g.sigma_b);
    // Per direction: inclination theta_j, side (the viewer's half of azimuths or the other),
    // and the solid-angle factor cos(theta_j) / cos^2(theta_d) that S cos(theta_i) dw carries
    // besides M_p and N_p; then the exponents of the two longitudinal weights, of p0_j (the
    // probability of crossing no fibre: exp(-kappa_j m_j) with the grid's calibrated kappa_j)
    // and of e^{-m_j}, evaluated together below.
    let kappa = grids.kappa();
    let mut geo = [0.0; N];
    let mut back = [false; N];
    // The exponents, then exponentials, of the single-scattering weight, the backscatter
    // weight, p0 and e^{-m}.
    let (mut e_ws, mut e_wb, mut e_p0, mut e_m) =
        ([0.0f64; N], [0.0f64; N], [0.0f64; N], [0.0f64; N]);
    for j in 0..k {
        let d = grids.directions[j];
        let sin_j = d.dot(u).clamp(-1.0, 1.0);
        let cos_j = (1.0 - sin_j * sin_j).sqrt();
        // cos^2 of theta_d = (theta_o - theta_j)/2, by the half-angle identity.
        let cos2_td = 0.5 * (1.0 + cos_o * cos_j + sin_o * sin_j);
        geo[j] = cos_j / cos2_td.max(1e-6);
        // (2e-8 rad: the weights are Gaussians of variance >= the direction set's spacing.)
        let theta = asin_fast(sin_j);
        back[j] = d.dot(wo_perp) >= 0.0;
        let (mu, inv) = if back[j] { (mu_b, ib) } else { (mu_f, if_) };
        let m = ms[j];
        e_ws[j] = -(theta - mu) * (theta - mu) * inv;
        e_wb[j] = -(theta - mu_s) * (theta - mu_s) * is;
        e_p0[j] = -kappa[j] * m;
        e_m[j] = -m;
    }
    for e in [&mut e_ws, &mut e_wb, &mut e_p0, &mut e_m] {
        for v in e[..k].iter_mut() {
            *v = exp_neg(*v);
        }
    }
    // The weights, the unscattered light's weighted sums (channel-independent) and the
    // coefficients of the scattered share: part 0 back single scattering, 1 front, 2 local
    // backscatter (whose sums are per channel, below).
    let mut wsum = [0.0f64; 3];
    let mut base = [0.0f64; 3];
    let mut coef = [[0.0f64; 2]; N];
    // With the grid, directions with m <= 1e-9 take the m -> 0 limit of the scattered share,
    // a_f: `lin` holds their coefficients.
    let mut lin = [0.0f64; 2];
    let p0_of = |j: usize| {
        if exact {
            (ms[j] == 0.0) as u8 as f64
        } else {
            e_p0[j]
        }
    };
    // Per direction, the scattered share's weight g = (1 - p0) d_f and h, g over the Poisson
    // probability of at least one fibre with the grid (g with exact counts; 0 where m <= 1e-9),
    // and that probability inverted (0 where m <= 1e-9).
    let mut g_h_inv = [(0.0f64, 0.0f64, 0.0f64); N];
    for j in 0..k {
        let w_single = geo[j] * e_ws[j];
        let w_back = if dual { geo[j] * e_wb[j] } else { 0.0 };
        let side = if back[j] { 0 } else { 1 };
        let m = ms[j];
        let p0 = p0_of(j);
        wsum[side] += w_single;
        wsum[2] += w_back;
        base[side] += w_single * p0;
        let g = (1.0 - p0) * ds.d_f;
        g_h_inv[j] = if exact {
            (g, g, 0.0)
        } else if m > 1e-9 {
            let q = one_minus_exp_neg(m, e_m[j]);
            (g, g / q, 1.0 / q)
        } else {
            (g, 0.0, 0.0)
        };
        if mode == Mode::Single {
            continue;
        }
        if !exact && m <= 1e-9 {
            lin[side] += w_single * g;
        }
        coef[j][side] = w_single * g_h_inv[j].1;
    }
    let mut out = [0.0; 3];
    let mut s = [0.0f64; N];
    for c in 0..3 {
        let av = if c == 1 {
            av_g
        } else {
            ds.table.averages(theta_o, sigma[c])
        };
        let mut acc = base;
        if mode != Mode::Single {
            // Light reaching x from direction j: unscattered with probability p0, else
            // (1 - p0) forward-scattered through n >= 1 fibres with Zinke's d_f a_f^n. With the
            // grid, n is Poisson of the grid's mean m given n >= 1: E[a_f^n | n >= 1] =
            // (exp(-m (1 - a_f)) - exp(-m)) / (1 - exp(-m)), which tends to a_f as m -> 0. The
            // two shares add to 1; weighting the scattered part by the uncalibrated
            // 1 - exp(-m) instead would count 13-41% of the light twice
            // toward the camera's side where kappa < 1 (docs/reference.md "Ambient").
            // With exact counts n = m and the share is a_f^n.
            if exact {
                let ln_af = av.a_f.max(1e-300).ln();
                for (sj, &m) in s.iter_mut().zip(ms) {
                    *sj = exp_neg(m * ln_af);
                }
            } else {
                let one_minus_af = 1.0 - av.a_f;
                for ((sj, &m), &e) in s.iter_mut().zip(ms).zip(&e_m[..k]) {
                    *sj = (exp_neg(-m * one_minus_af) - e).max(0.0);
                }
            }
            for (sj, cj) in s[..k].iter().zip(&coef[..k]) {
                for i in 0..2 {
                    acc[i] += cj[i] * sj;
                }
            }
            for i in 0..2 {
                acc[i] += lin[i] * av.a_f;
            }
        }
        if dual {
            // The local backscatter of the light from direction j, times the share that the n
            // fibres beyond x toward -d_j return, 1 - a_f^{2n} (n of the direction nearest
            // -d_j).
            let af2 = av.a_f * av.a_f;
            let ln_af2 = af2.max(1e-300).ln();
            let one_minus_af2 = 1.0 - af2;
            for j in 0..k {
                let o = grids.opposite()[j];
                let mo = ms[o];
                let returned = if exact {
                    1.0 - exp_neg(mo * ln_af2)
                } else {
                    let e = (exp_neg(-mo * one_minus_af2) - e_m[o]).max(0.0) * g_h_inv[o].2;
                    (1.0 - p0_of(o)) * (1.0 - if mo > 1e-9 { e } else { af2 })
                };
                let (g, h, _) = g_h_inv[j];
                let scattered = if exact || ms[j] > 1e-9 {
                    h * s[j]
                } else {
                    g * av.a_f
                };
                acc[2] += geo[j] * e_wb[j] * returned * (p0_of(j) + scattered);
            }
        }
        let o = [0, 1, 2].map(|i| if wsum[i] > 0.0 { acc[i] / wsum[i] } else { 0.0 });
        out[c] = av.a_b * o[0] + av.a_f * o[1];
        if dual {
            // f_back does not depend on phi and its energy over the sphere is 4 A_b
            // (dual_scattering/); an environment's share of d_b is ENVIRONMENT_BACK_SHARE.
            let bs = if c == 1 { bs_g } else { av.backscatter(ds.d_b) };
            out[c] += ds.d_b * ENVIRONMENT_BACK_SHARE * 4.0 * bs.a_b * o[2];
        }
    }
    out
}

/// A small slab of fibres along y (3 layers deep) and an orthographic camera on it.
fn ambient_scene(seed: u64) -> RenderScene {
    use crate::dual_scattering::TableResolution;
    let mut rng = Rng::new(seed, 0);
    let mut g = FiberGeometry::new();
    for _ in 0..400 {
        let (x, z) = (-2.0 + 4.0 * rng.uniform(), -0.6 * rng.uniform());
        let pts: Vec<DVec3> = (0..9)
            .map(|i| {
                DVec3::new(
                    x + 0.15 * (i as f64 * 0.8 + 3.0 * z).sin(),
                    -2.0 + 0.5 * i as f64,
                    z,
                )
            })
            .collect();
        let t: Vec<f64> = (0..9).map(|i| i as f64 / 8.0).collect();
        g.push_strand(&pts, &t, 0.02);
    }
    let res = TableResolution {
        n_theta: 31,
        n_sigma: 16,
        n_theta_d: 8,
        n_phi: 16,
        n_window: 6,
        n_theta_r: 60,
        ..Default::default()
    };
    RenderScene {
        bvh: Bvh::build(g),
        camera: Camera::look_at(
            DVec3::new(0.3, 0.2, 20.0),
            DVec3::new(0.3, 0.2, 0.0),
            DVec3::Y,
            Projection::Orthographic { height: 2.0 },
            24,
            24,
        )
        .unwrap(),
        lights: vec![],
        ambient: [1.0; 3],
        background: [0.0; 3],
        shading: DualScattering::with_resolution(Marschner::new(Default::default()), res),
        absorption: Box::new(UniformAbsorption(crate::absorption::sigma_a_rho(0.2, 0.1))),
    }
}

#[test]
fn restructured_ambient_equals_the_per_channel_formula() {
    // Random camera hits on the slab, random view directions and absorptions (white to
    // black hair), all four mode / count combinations and three direction-set sizes (the
    // three array sizes of `ambient`): the restructured sums equal the direct evaluation
    // up to rounding. Where both are tiny (directions whose light is all but absorbed) the
    // comparison is absolute, relative to the multiplier's scale.
    let scene = ambient_scene(2);
    let mut rng = Rng::new(11, 3);
    let mut worst = 0.0f64;
    let mut checked = 0;
    for dirs in [16, 40, 100] {
        let base = RenderSettings {
            ambient_directions: dirs,
            grid_voxels: 20_000,
            ..RenderSettings::default()
        };
        let grids = ambient_grids(&scene, &base, &mut |_| {}).expect("grids");
        assert!(grids.kappa().iter().any(|&k| k != 1.0), "calibrated");
        for _ in 0..300 {
            let (o, d) = scene.camera.ray(rng.uniform() * 24.0, rng.uniform() * 24.0);
            let Some(hit) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) else {
                continue;
            };
            let wo = DVec3::new(
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            )
            .normalize();
            let sigma = [0, 1, 2].map(|_| 10f64.powf(-3.0 + 4.0 * rng.uniform()));
            for mode in [Mode::Dual, Mode::Single] {
                for count in [FibreCount::Grid, FibreCount::Rays] {
                    if count == FibreCount::Rays && dirs > 16 {
                        continue; // slow; the exact-count branch does not depend on the size
                    }
                    let st = RenderSettings {
                        mode,
                        ambient_count: count,
                        ..base.clone()
                    };
                    let a = ambient(&scene, &st, &grids, &hit, wo, sigma);
                    let b = ambient_reference_per_channel(&scene, &st, &grids, &hit, wo, sigma);
                    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    for c in 0..3 {
                        assert!(a[c].is_finite() && b[c] >= 0.0);
                        let e = (a[c] - b[c]).abs() / (b[c].abs().max(1e-6 * scale).max(1e-300));
                        worst = worst.max(e);
                    }
                    checked += 1;
                }
            }
        }
    }
    eprintln!("restructured ambient vs per-channel formula: {checked} cases, worst relative difference {worst:.2e}");
    assert!(checked > 1000, "{checked}");
    // exp_neg's own relative error (2.1e-10) is in both; the restructuring only reorders
    // sums and takes 1 - e^{-m} from the series or 1 - exp_neg(-m) instead of expm1, and
    // takes the directions' inclinations from asin_fast (within 2e-8 rad: the Gaussian
    // weights' exponents move by at most 2e-8 x 2 pi x 0.64, under 1e-7 relative).
    assert!(worst < 1e-6, "{worst:e}");
}

#[test]
fn ambient_equals_its_scalar_reference_bit_for_bit() {
    // The AVX2 build and the baseline build of `ambient`, and the scalar reference of
    // `ambient_n` (kept above), at random camera hits, view directions
    // and absorptions, in both modes with grid and exact counts and the three array sizes:
    // every value the same bit for bit (the loops were only reordered into branch-free
    // passes whose sums keep their order, and AVX2 only widens the same operations).
    let scene = ambient_scene(5);
    let mut rng = Rng::new(17, 1);
    let mut checked = 0;
    for dirs in [16, 40, 100] {
        let base = RenderSettings {
            ambient_directions: dirs,
            grid_voxels: 20_000,
            ..RenderSettings::default()
        };
        let grids = ambient_grids(&scene, &base, &mut |_| {}).expect("grids");
        for i in 0..200 {
            let (o, d) = scene.camera.ray(rng.uniform() * 24.0, rng.uniform() * 24.0);
            let Some(hit) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) else {
                continue;
            };
            // Every tenth a view along the tangent's normal plane or the camera's own.
            let wo = if i % 10 == 0 {
                -d
            } else {
                DVec3::new(
                    rng.uniform() - 0.5,
                    rng.uniform() - 0.5,
                    rng.uniform() - 0.5,
                )
                .normalize()
            };
            let sigma = [0, 1, 2].map(|_| 10f64.powf(-3.0 + 4.0 * rng.uniform()));
            for mode in [Mode::Dual, Mode::Single] {
                for count in [FibreCount::Grid, FibreCount::Rays] {
                    if count == FibreCount::Rays && dirs > 16 && i % 4 != 0 {
                        continue; // slow
                    }
                    let st = RenderSettings {
                        mode,
                        ambient_count: count,
                        ..base.clone()
                    };
                    let reference = match dirs {
                        16 => ambient_reference_scalar::<16>(&scene, &st, &grids, &hit, wo, sigma),
                        40 => ambient_reference_scalar::<64>(&scene, &st, &grids, &hit, wo, sigma),
                        _ => ambient_reference_scalar::<MAX_AMBIENT_DIRS>(
                            &scene, &st, &grids, &hit, wo, sigma,
                        ),
                    };
                    for allow_avx in [true, false] {
                        let a = ambient_with(&scene, &st, &grids, &hit, wo, sigma, allow_avx);
                        assert!(
                            reference.iter().all(|v| v.is_finite() && *v >= 0.0),
                            "{reference:?}"
                        );
                        assert_eq!(a.map(f64::to_bits), reference.map(f64::to_bits), "dirs {dirs} {mode:?} {count:?} avx {allow_avx}: {a:?} vs {reference:?}");
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 800, "{checked}");
}

#[test]
fn one_minus_exp_neg_matches_expm1() {
    let mut worst = 0.0f64;
    for i in 0..100_000 {
        let m = 10f64.powf(-12.0 + 14.0 * i as f64 / 100_000.0);
        let (e, b) = ((-m).exp(), -(-m).exp_m1());
        let a = one_minus_exp_neg(m, exp_neg(-m));
        // The series below 0.5 is exact to rounding; above, 1 - e inherits exp_neg's error.
        let bound = if m < 0.5 {
            1e-15
        } else {
            3e-10 * e / b + 1e-15
        };
        assert!((a / b - 1.0).abs() <= bound, "m {m:e}: {a:e} vs {b:e}");
        worst = worst.max((a / b - 1.0).abs());
    }
    assert!(worst > 0.0 && worst < 5e-10, "{worst:e}");
}

#[test]
fn a_camera_beyond_the_pixel_limit_is_an_error_before_any_buffer() {
    let mut g = FiberGeometry::new();
    g.push_strand(
        &[DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, 1.0, 0.0)],
        &[0.0, 1.0],
        0.05,
    );
    // 65536^2 = 2^32 pixels: w * h in u32 wraps to 0; it must be refused, not rendered empty.
    let camera = Camera::look_at(
        DVec3::new(0.0, 0.0, 5.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Orthographic { height: 3.0 },
        65536,
        65536,
    )
    .expect("the camera itself may be that large");
    let scene = RenderScene {
        bvh: Bvh::build(g),
        camera,
        lights: vec![],
        ambient: [0.0; 3],
        background: [0.0; 3],
        shading: DualScattering::with_resolution(
            Marschner::new(Default::default()),
            crate::dual_scattering::TableResolution {
                n_theta: 9,
                n_sigma: 6,
                n_theta_d: 6,
                n_phi: 12,
                n_window: 4,
                n_theta_r: 24,
                ..Default::default()
            },
        ),
        absorption: Box::new(UniformAbsorption([1.0; 3])),
    };
    let err = render(&scene, &RenderSettings::default(), &|_, _| {})
        .err()
        .expect("refused");
    assert!(
        err.message().contains("65536 x 65536") && err.message().contains("at most"),
        "{err}"
    );
}

#[test]
fn capped_light_counts_change_the_image_within_the_bound() {
    use crate::dual_scattering::TableResolution;
    use crate::light::DirectionalLight;
    // A thick swatch (16 layers of fibres along y) lit from behind, so that the light's
    // counts exceed the cap at many points; brown hair.
    let mut rng = Rng::new(5, 0);
    let mut g = FiberGeometry::new();
    for _ in 0..300 {
        let (x, z) = (-2.0 + 4.0 * rng.uniform(), -1.6 * rng.uniform());
        let pts: Vec<DVec3> = (0..9)
            .map(|i| {
                DVec3::new(
                    x + 0.1 * (i as f64 * 0.9 + z).sin(),
                    -2.0 + 0.5 * i as f64,
                    z,
                )
            })
            .collect();
        let t: Vec<f64> = (0..9).map(|i| i as f64 / 8.0).collect();
        g.push_strand(&pts, &t, 0.04);
    }
    let res = TableResolution {
        n_theta: 31,
        n_sigma: 16,
        n_theta_d: 16,
        n_phi: 40,
        n_window: 10,
        n_theta_r: 90,
        ..Default::default()
    };
    let scene = RenderScene {
        bvh: Bvh::build(g),
        camera: Camera::look_at(
            DVec3::new(0.0, 0.0, 20.0),
            DVec3::ZERO,
            DVec3::Y,
            Projection::Orthographic { height: 3.0 },
            32,
            32,
        )
        .unwrap(),
        lights: vec![DirectionalLight {
            direction: DVec3::new(0.2, 0.3, -0.9).normalize(),
            irradiance: [4.0; 3],
        }],
        ambient: [0.0; 3],
        background: [0.0; 3],
        shading: DualScattering::with_resolution(Marschner::new(Default::default()), res),
        absorption: Box::new(UniformAbsorption(crate::absorption::sigma_a_rho(0.2, 0.1))),
    };
    let bound = 1e-3;
    let base = RenderSettings {
        spp: 2,
        ..RenderSettings::default()
    };
    let exact = render(&scene, &base, &|_, _| {}).unwrap();
    let capped = render(
        &scene,
        &RenderSettings {
            count_bound: bound,
            ..base.clone()
        },
        &|_, _| {},
    )
    .unwrap();
    // The cap is reached at many camera hits (else this test would prove nothing).
    let light = scene.lights[0].direction;
    let (mut hits, mut over) = (0, 0);
    for py in 0..32 {
        for px in 0..32 {
            let (o, d) = scene.camera.ray(px as f64 + 0.5, py as f64 + 0.5);
            if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
                let ex = scene
                    .bvh
                    .self_exclusion(h.strand, h.segment, h.point, light);
                let n = scene
                    .bvh
                    .count_crossings(h.point, light, 0.0, f64::INFINITY, Some(ex));
                let sigma = scene.absorption.sigma_a(h.strand, h.t);
                let cap = scene
                    .shading
                    .count_cap(light.dot(h.tangent).asin(), sigma, bound);
                hits += 1;
                over += (n > cap) as usize;
            }
        }
    }
    assert!(
        hits > 300 && over > hits / 10 && over < hits,
        "{over} of {hits} hits beyond the cap"
    );
    // Dropping the light beyond the cap can only darken, per shading point by at most
    // bound d_f E times the scattered shading of unattenuated light
    // (DualScattering::count_cap; asserted per point in tests/dual_scattering.rs). On the
    // image: at most bound d_f E G, G the largest scattered shading per unit weight over
    // a 10-degree grid of angles and n in 1..=40 (times 2 for the grid's gaps).
    let ds = &scene.shading;
    let sigma = crate::absorption::sigma_a_rho(0.2, 0.1);
    let mut g_max = 0.0f64;
    for ti in (-80..=80).step_by(10) {
        for tr in (-80..=80).step_by(10) {
            for phi in (0..=180).step_by(10) {
                let a = crate::marschner::FiberAngles {
                    theta_i: (ti as f64).to_radians(),
                    theta_r: (tr as f64).to_radians(),
                    phi: (phi as f64).to_radians(),
                };
                for n in 1..=40 {
                    for &sc in &sigma {
                        let t = ds.terms(&a, sc, n as f64);
                        let w = (t.transmittance - t.direct_fraction) * ds.d_f;
                        if w > 0.0 {
                            g_max = g_max.max((t.scattered_forward + t.scattered_back) / w);
                        }
                    }
                }
            }
        }
    }
    let limit = bound * ds.d_f * 4.0 * 2.0 * g_max;
    let (mut worst, mut mean) = (0.0f64, 0.0);
    for (a, b) in exact.image.pixels.iter().zip(&capped.image.pixels) {
        for c in 0..3 {
            assert!(b[c] <= a[c] + 1e-15, "capped {} above exact {}", b[c], a[c]);
            worst = worst.max(a[c] - b[c]);
            mean += a[c] / (3.0 * 1024.0);
        }
    }
    eprintln!("count cap {bound}: {over} of {hits} hits capped; largest pixel change {worst:.3e} (limit {limit:.3e}), mean pixel {mean:.3e}");
    assert!(worst > 0.0, "the cap changed nothing");
    assert!(worst <= limit, "{worst} > {limit}");
}

/// A small swatch of interpenetrating wavy strands (3 layers deep), lit from the front
/// and the side, with an environment: shadow edges, several fibres per pixel.
fn grouping_scene(size: u32, ambient: f64) -> RenderScene {
    use crate::dual_scattering::TableResolution;
    use crate::light::DirectionalLight;
    let mut rng = Rng::new(9, 0);
    let mut g = FiberGeometry::new();
    for _ in 0..160 {
        let (x, z) = (-1.5 + 3.0 * rng.uniform(), -0.3 * rng.uniform());
        let pts: Vec<DVec3> = (0..9)
            .map(|i| {
                DVec3::new(
                    x + 0.1 * (i as f64 * 0.9 + 7.0 * z).sin(),
                    -2.0 + 0.5 * i as f64,
                    z,
                )
            })
            .collect();
        let t: Vec<f64> = (0..9).map(|i| i as f64 / 8.0).collect();
        g.push_strand(&pts, &t, 0.03);
    }
    let res = TableResolution {
        n_theta: 13,
        n_sigma: 8,
        n_theta_d: 8,
        n_phi: 16,
        n_window: 5,
        n_theta_r: 30,
        ..Default::default()
    };
    RenderScene {
        bvh: Bvh::build(g),
        camera: Camera::look_at(
            DVec3::new(0.0, 0.0, 20.0),
            DVec3::ZERO,
            DVec3::Y,
            Projection::Orthographic { height: 2.0 },
            size,
            size,
        )
        .unwrap(),
        lights: vec![
            DirectionalLight {
                direction: DVec3::new(0.3, 0.4, 0.85).normalize(),
                irradiance: [3.0; 3],
            },
            DirectionalLight {
                direction: DVec3::new(-0.9, 0.1, -0.3).normalize(),
                irradiance: [1.0, 0.8, 0.6],
            },
        ],
        ambient: [ambient; 3],
        background: [0.05, 0.1, 0.2],
        shading: DualScattering::with_resolution(Marschner::new(Default::default()), res),
        absorption: Box::new(UniformAbsorption(crate::absorption::sigma_a_rho(0.15, 0.1))),
    }
}

/// A pixel's light counts from one bundle per light ([`light_counts_bundled`], as every
/// dual shading with ray counts and single mode use them) are [`light_count`]'s, bit for
/// bit: exact counts, capped counts (count_bound > 0) and single mode's shadowed-or-not,
/// under a front light and a back light through the hair.
#[test]
fn bundled_light_counts_equal_light_count() {
    let scene = grouping_scene(24, 0.0);
    let prep = Prepared {
        ambient: None,
        lights: None,
    };
    let mut px = PixelSamples::default();
    let (mut checked, mut counted, mut infinite) = (0, 0, 0);
    for (mode, count_bound) in [(Mode::Dual, 0.0), (Mode::Dual, 0.05), (Mode::Single, 0.0)] {
        let settings = RenderSettings {
            mode,
            spp: 6,
            count_bound,
            ..RenderSettings::default()
        };
        for y in 0..24 {
            for x in 0..24 {
                trace_pixel(&scene, &settings, x, y, &mut px);
                assert!(light_counts_bundled(&scene, &settings, &mut px));
                for (i, s) in px.samples.iter().enumerate() {
                    let Some((hit, _)) = s else { continue };
                    for li in 0..scene.lights.len() {
                        let want = light_count(&scene, &settings, &prep, hit, li);
                        let got = px.sample_counts[i * scene.lights.len() + li];
                        assert_eq!(got.to_bits(), want.to_bits(), "{mode:?} bound {count_bound} pixel ({x}, {y}) sample {i} light {li}: {got} vs {want}");
                        checked += 1;
                        counted += (want > 0.0 && want.is_finite()) as usize;
                        infinite += want.is_infinite() as usize;
                    }
                }
            }
        }
    }
    assert!(
        checked > 3000 && counted > 300 && infinite > 100,
        "{checked} counts, {counted} finite above 0, {infinite} infinite: not a test of all"
    );
    // Grid counts are not bundled.
    let grid = RenderSettings {
        fibre_count: FibreCount::Grid,
        ..RenderSettings::default()
    };
    assert!(!light_counts_bundled(&scene, &grid, &mut px));
}

#[test]
fn per_fibre_shading_with_one_sample_per_pixel_is_bit_identical() {
    let scene = grouping_scene(12, 0.3);
    for (mode, grouped) in [Mode::Dual, Mode::Single, Mode::Path]
        .into_iter()
        .flat_map(|m| {
            [
                (m, Shading::PerFibre),
                (m, Shading::PerFibreAmbient),
                (m, Shading::PerFibreCounts),
            ]
        })
    {
        let base = RenderSettings {
            spp: 1,
            mode,
            ..RenderSettings::default()
        };
        let a = render(
            &scene,
            &RenderSettings {
                shading: Shading::PerSample,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        let b = render(
            &scene,
            &RenderSettings {
                shading: grouped,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        assert!(
            a.stats.hair_samples > 50,
            "{mode:?}: {} hits",
            a.stats.hair_samples
        );
        assert_eq!(a.image.pixels, b.image.pixels, "{mode:?}");
        assert_eq!(
            (&a.coverage, &a.region),
            (&b.coverage, &b.region),
            "{mode:?}"
        );
        assert!(
            a.t.iter()
                .zip(&b.t)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{mode:?}"
        );
        assert_eq!(
            (a.stats.shadings, b.stats.shadings),
            (a.stats.hair_samples, b.stats.hair_samples),
            "{mode:?}"
        );
    }
    // Path mode ignores the setting at any spp (its noise is its random walk).
    let base = RenderSettings {
        spp: 3,
        mode: Mode::Path,
        ..RenderSettings::default()
    };
    let a = render(&scene, &base, &|_, _| {}).unwrap();
    for grouped in [
        Shading::PerFibre,
        Shading::PerFibreAmbient,
        Shading::PerFibreCounts,
    ] {
        let b = render(
            &scene,
            &RenderSettings {
                shading: grouped,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        assert_eq!(a.image.pixels, b.image.pixels);
    }
}

#[test]
fn one_segment_under_uniform_light_shades_the_same_per_fibre() {
    use crate::light::DirectionalLight;
    // One straight strand of one segment, wider than the view: every sample of every pixel
    // hits the same element, unshadowed, seen along the same direction (orthographic), so
    // every shading is the same and one per pixel stands for all of them.
    let mut g = FiberGeometry::new();
    g.push_strand(
        &[DVec3::new(0.0, -3.0, 0.0), DVec3::new(0.1, 3.0, 0.0)],
        &[0.0, 1.0],
        2.0,
    );
    let scene = RenderScene {
        bvh: Bvh::build(g),
        camera: Camera::look_at(
            DVec3::new(0.0, 0.0, 20.0),
            DVec3::ZERO,
            DVec3::Y,
            Projection::Orthographic { height: 1.0 },
            6,
            6,
        )
        .unwrap(),
        lights: vec![DirectionalLight {
            direction: DVec3::new(0.3, 0.5, 0.8).normalize(),
            irradiance: [2.0, 1.5, 1.0],
        }],
        ambient: [0.0; 3],
        background: [1.0; 3],
        shading: DualScattering::with_resolution(
            Marschner::new(Default::default()),
            crate::dual_scattering::TableResolution {
                n_theta: 9,
                n_sigma: 6,
                n_theta_d: 6,
                n_phi: 12,
                n_window: 4,
                n_theta_r: 24,
                ..Default::default()
            },
        ),
        absorption: Box::new(UniformAbsorption(crate::absorption::sigma_a_rho(0.2, 0.05))),
    };
    for (mode, grouped) in [Mode::Dual, Mode::Single].into_iter().flat_map(|m| {
        [
            (m, Shading::PerFibre),
            (m, Shading::PerFibreAmbient),
            (m, Shading::PerFibreCounts),
        ]
    }) {
        let base = RenderSettings {
            spp: 37,
            mode,
            shading: Shading::PerSample,
            ..RenderSettings::default()
        };
        let a = render(&scene, &base, &|_, _| {}).unwrap();
        let b = render(
            &scene,
            &RenderSettings {
                shading: grouped,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        assert_eq!(
            a.stats.hair_samples,
            36 * 37,
            "{mode:?}: the strand covers the view"
        );
        // (Without an environment per-fibre-ambient is per-sample shading.)
        let per_pixel = if grouped == Shading::PerFibreAmbient {
            36 * 37
        } else {
            36
        };
        assert_eq!(
            b.stats.shadings, per_pixel,
            "{mode:?} {grouped:?}: shadings"
        );
        for (p, q) in a.image.pixels.iter().zip(&b.image.pixels) {
            assert!(p[0] > 0.0, "{mode:?}: lit");
            for c in 0..3 {
                assert!(
                    (p[c] - q[c]).abs() <= 1e-12 * p[c].abs(),
                    "{mode:?}: per sample {p:?}, per fibre {q:?}"
                );
            }
        }
    }
}

#[test]
fn per_fibre_ambient_differs_from_per_sample_only_by_the_ambient_lookups() {
    // Shadow edges inside pixels (two lights, three layers): the lights are per sample,
    // so without an environment per-fibre-ambient is the per-sample image; full per-fibre
    // shading moves the shadow edges. With an environment both move, per-fibre more.
    let mut worst = [0.0f64; 2];
    for ambient in [0.0, 0.3] {
        let scene = grouping_scene(16, ambient);
        let base = RenderSettings {
            spp: 16,
            shading: Shading::PerSample,
            ..RenderSettings::default()
        };
        let a = render(&scene, &base, &|_, _| {}).unwrap();
        let change = |shading: Shading| {
            let b = render(
                &scene,
                &RenderSettings {
                    shading,
                    ..base.clone()
                },
                &|_, _| {},
            )
            .unwrap();
            assert_eq!(
                (&a.coverage, &a.region),
                (&b.coverage, &b.region),
                "AOVs are per sample"
            );
            if ambient == 0.0 && shading == Shading::PerFibreAmbient {
                assert_eq!(
                    a.image.pixels, b.image.pixels,
                    "no environment: per-fibre-ambient is per-sample"
                );
            } else {
                assert!(
                    b.stats.shadings < a.stats.shadings / 2,
                    "{shading:?}: {} shadings for {} hits",
                    b.stats.shadings,
                    a.stats.hair_samples
                );
            }
            let (mut d, mut m, mut px_max) = (0.0, 0.0, 0.0f64);
            for (p, q) in a.image.pixels.iter().zip(&b.image.pixels) {
                for c in 0..3 {
                    d += (p[c] - q[c]).abs();
                    m += p[c];
                    px_max = px_max.max((p[c] - q[c]).abs() / p[c].abs().max(1e-300));
                }
            }
            (d / m, px_max)
        };
        let (ambient_only, full) = (change(Shading::PerFibreAmbient), change(Shading::PerFibre));
        let counts = change(Shading::PerFibreCounts);
        eprintln!(
            "ambient {ambient}: mean relative pixel change per-fibre-ambient {:.2e}, per-fibre {:.2e}, per-fibre-counts {:.2e} (max {:.2e})",
            ambient_only.0, full.0, counts.0, counts.1
        );
        // Per-fibre-counts keeps every sample's shadow edge: it differs from per-sample
        // by the response's frame (the representative's blended tangent and t), far less
        // than full per-fibre moves the shadow edges (measured 1.0e-3 against 3.3e-2), and
        // by per-fibre-ambient's ambient lookups.
        assert!(
            counts.0 < ambient_only.0 + 0.1 * full.0,
            "per-fibre-counts {:e} vs per-fibre {:e}",
            counts.0,
            full.0
        );
        if ambient == 0.0 {
            assert!(
                ambient_only.1 <= 1e-12,
                "no environment: per-fibre-ambient changed a pixel by {:e}",
                ambient_only.1
            );
            assert!(
                full.0 > 1e-3,
                "per-fibre moved no shadow edge: {:e}",
                full.0
            );
        }
        worst = [ambient_only.0, full.0];
    }
    assert!(
        worst[0] > 0.0 && worst[0] < worst[1],
        "with an environment: per-fibre-ambient {} vs per-fibre {}",
        worst[0],
        worst[1]
    );
}

#[test]
fn per_fibre_groups_count_every_hit_once() {
    let scene = grouping_scene(8, 0.0);
    let mut px = PixelSamples::default();
    let (mut multi, mut shared) = (0, 0);
    // Hundreds of samples per pixel: nothing of fixed size overflows.
    for spp in [1, 4, 300] {
        let settings = RenderSettings {
            spp,
            ..RenderSettings::default()
        };
        for (x, y) in [(0, 0), (3, 4), (4, 4), (7, 2), (5, 7)] {
            trace_pixel(&scene, &settings, x, y, &mut px);
            assert_eq!(px.samples.len(), spp as usize);
            let hits: Vec<usize> = (0..px.samples.len())
                .filter(|&i| px.samples[i].is_some())
                .collect();
            let keys: Vec<Option<(usize, usize)>> = px
                .samples
                .iter()
                .map(|s| s.as_ref().map(|(h, _)| (h.strand, h.segment)))
                .collect();
            let key = |i: usize| keys[i].unwrap();
            group_hits(Shading::PerSample, &mut px);
            assert_eq!(px.groups.iter().map(|g| g.rep).collect::<Vec<_>>(), hits);
            assert!(px.groups.iter().all(|g| g.weight == 1));
            group_hits(Shading::PerFibre, &mut px);
            let groups = px.groups.clone();
            assert_eq!(
                groups.iter().map(|g| g.weight as usize).sum::<usize>(),
                hits.len(),
                "weights add up to the hits"
            );
            for (gi, g) in groups.iter().enumerate() {
                // Distinct elements, each with exactly its own hits, represented by one of
                // them: the one nearest the members' centroid.
                assert!(
                    groups[..gi].iter().all(|o| key(o.rep) != key(g.rep)),
                    "element grouped twice"
                );
                let members: Vec<usize> = hits
                    .iter()
                    .copied()
                    .filter(|&i| key(i) == key(g.rep))
                    .collect();
                assert_eq!(members.len(), g.weight as usize);
                let pt = |i: usize| px.samples[i].as_ref().unwrap().0.point;
                let c = members.iter().map(|&i| pt(i)).sum::<DVec3>() / members.len() as f64;
                let best = members
                    .iter()
                    .map(|&i| pt(i).distance_squared(c))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    pt(g.rep).distance_squared(c) <= best * (1.0 + 1e-9) + 1e-300,
                    "representative not nearest the centroid"
                );
                multi += (members.len() > 1) as usize;
            }
            shared += (groups.len() > 1 && groups.len() < hits.len()) as usize;
        }
    }
    // The test met pixels with several samples on one element and several elements.
    assert!(
        multi > 5 && shared > 2,
        "{multi} multi-sample groups, {shared} pixels of several groups"
    );
}

#[test]
fn shading_names_parse_and_bad_ones_are_refused() {
    for s in [
        Shading::PerSample,
        Shading::PerFibre,
        Shading::PerFibreAmbient,
        Shading::PerFibreCounts,
    ] {
        assert_eq!(s.name().parse::<Shading>(), Ok(s));
    }
    let e = "per_pixel".parse::<Shading>().unwrap_err();
    assert!(
        e.message().contains("per-sample") && e.message().contains("per_pixel"),
        "{e}"
    );
}

#[test]
fn visible_bounds_hold_every_camera_hit_and_crop_the_hair() {
    // A 20 x 20 slab of fibres along y; cameras framing a 4 x 4 part of it, straight on
    // (orthographic) and at an angle (perspective).
    let mut rng = Rng::new(3, 0);
    let mut g = FiberGeometry::new();
    for _ in 0..3000 {
        let (x, z) = (-10.0 + 20.0 * rng.uniform(), -rng.uniform());
        let pts: Vec<DVec3> = (0..21)
            .map(|i| DVec3::new(x + 0.3 * (i as f64 * 0.7).sin(), -10.0 + i as f64, z))
            .collect();
        let t: Vec<f64> = (0..21).map(|i| i as f64 / 20.0).collect();
        g.push_strand(&pts, &t, 0.02);
    }
    let bvh = Bvh::build(g);
    let (full_lo, full_hi) = bvh.geometry().bounds().unwrap();
    let cams = [
        Camera::look_at(
            DVec3::new(1.0, 2.0, 50.0),
            DVec3::new(1.0, 2.0, 0.0),
            DVec3::Y,
            Projection::Orthographic { height: 4.0 },
            40,
            40,
        )
        .unwrap(),
        Camera::look_at(
            DVec3::new(6.0, -3.0, 12.0),
            DVec3::new(1.0, 2.0, 0.0),
            DVec3::Y,
            Projection::Perspective { fov_y: 0.3 },
            40,
            30,
        )
        .unwrap(),
    ];
    for cam in &cams {
        let (lo, hi) = visible_bounds(&bvh, cam).expect("hair in view");
        assert!(
            (hi - lo).x < 0.5 * (full_hi - full_lo).x && (hi - lo).y < 0.5 * (full_hi - full_lo).y,
            "not cropped: {lo} {hi}"
        );
        let mut hits = 0;
        for py in 0..cam.height * 4 {
            for px in 0..cam.width * 4 {
                let (o, d) = cam.ray((px as f64 + 0.5) / 4.0, (py as f64 + 0.5) / 4.0);
                if let Some(h) = bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
                    hits += 1;
                    assert!(
                        h.point.cmpge(lo).all() && h.point.cmple(hi).all(),
                        "hit {} outside {lo} {hi}",
                        h.point
                    );
                }
            }
        }
        assert!(hits > 1000, "{hits}");
    }
}
