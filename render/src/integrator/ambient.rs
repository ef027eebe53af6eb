//! The ambient environment's contribution (module doc of [`super`], "Ambient term"): the
//! fixed direction set, its visibility from the density grids, and the single, forward and
//! backscattered light it brings, with the AVX2 build of the same arithmetic.
use super::*;
use crate::dual_scattering::ENVIRONMENT_BACK_SHARE;

/// The ambient multiplier (radiance toward wo per unit environment radiance), see the module
/// documentation.
pub(super) fn ambient(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
) -> [f64; 3] {
    ambient_with(scene, settings, grids, hit, wo, sigma, true)
}

/// [`ambient`], compiled for AVX2 where the CPU has it and `allow_avx` (the tests compare the
/// two). As for the moments' splat (`crate::density`), AVX2 is only a wider encoding of the same IEEE
/// operations (Rust never fuses a multiply and an add on its own, and the library calls are the
/// same functions), so the values are the same bit for bit (tested); the loops over the
/// directions run four lanes wide instead of two.
#[inline(always)]
pub(super) fn ambient_with(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
    allow_avx: bool,
) -> [f64; 3] {
    #[cfg(target_arch = "x86_64")]
    if allow_avx && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (detected just above), the one condition of calling a
        // function compiled for it.
        return unsafe { ambient_avx2(scene, settings, grids, hit, wo, sigma) };
    }
    let _ = allow_avx;
    ambient_sized(scene, settings, grids, hit, wo, sigma)
}

/// [`ambient_sized`] compiled with AVX2 (see [`ambient_with`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn ambient_avx2(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
) -> [f64; 3] {
    ambient_sized(scene, settings, grids, hit, wo, sigma)
}

#[inline(always)]
pub(super) fn ambient_sized(
    scene: &RenderScene,
    settings: &RenderSettings,
    grids: &DensityGrids,
    hit: &Hit,
    wo: DVec3,
    sigma: [f64; 3],
) -> [f64; 3] {
    // Per-direction arrays on the stack, only as long as the direction set needs (the default
    // 16 directions: with 256-entry arrays always, zeroing them took a fifth of the ambient).
    if grids.len() <= 16 {
        ambient_n::<16>(scene, settings, grids, hit, wo, sigma)
    } else if grids.len() <= 64 {
        ambient_n::<64>(scene, settings, grids, hit, wo, sigma)
    } else {
        ambient_n::<MAX_AMBIENT_DIRS>(scene, settings, grids, hit, wo, sigma)
    }
}

/// The largest ambient direction set (`RenderSettings::validate` allows 256).
pub(super) const MAX_AMBIENT_DIRS: usize = 256;

/// [`ambient`] for at most N directions.
///
/// The transmission toward direction j, t_j = p0_j + (1 - p0_j) d_f s_j(a_f), is split into
/// the channel-independent p0_j and the scattered share: per channel only s_j needs the
/// channel's a_f, and with the grid it is (e^{-m (1 - a_f)} - e^{-m}) / (1 - e^{-m}), one
/// exponential per direction and channel. So the weighted sums are
/// sum_j w_j t_j = sum_j w_j p0_j + sum_j [w_j (1 - p0_j) d_f / (1 - e^{-m_j})] (e^{-m_j (1 - a_f)} - e^{-m_j}),
/// with everything in brackets computed once per hit. The values equal the direct per-channel
/// evaluation (the scalar reference below) up to rounding (tested).
#[inline(always)]
pub(super) fn ambient_n<const N: usize>(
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
    // Per direction (element by element, so that the loop vectorizes): the weights of single
    // scattering and of local backscatter, p0, and the scattered share's coefficient h, the
    // weight (1 - p0) d_f over the Poisson probability of at least one fibre with the grid.
    // With the grid, directions with m <= 1e-9 take the m -> 0 limit of the scattered share,
    // a_f: their h is 0 and `lin` below holds their coefficients.
    // (Loops free of branches, the loop-invariant choices outside, so that they vectorize; both
    // sides of a choice are computed and one kept, as `one_minus_exp_neg` does.)
    let (mut w_s, mut w_b, mut p0s, mut gs, mut hs) = (
        [0.0f64; N],
        [0.0f64; N],
        [0.0f64; N],
        [0.0f64; N],
        [0.0f64; N],
    );
    for j in 0..k {
        w_s[j] = geo[j] * e_ws[j];
    }
    if dual {
        for j in 0..k {
            w_b[j] = geo[j] * e_wb[j];
        }
    }
    // With the grid also 1 / (1 - e^{-m}), the inverted Poisson probability of at least one
    // fibre (0 where m <= 1e-9), for the fibres beyond x of the local backscatter.
    let mut inv_cross = [0.0f64; N];
    if exact {
        for j in 0..k {
            let p0 = (ms[j] == 0.0) as u8 as f64;
            let g = (1.0 - p0) * ds.d_f;
            (p0s[j], gs[j], hs[j]) = (p0, g, g);
        }
    } else {
        for j in 0..k {
            let (m, p0) = (ms[j], e_p0[j]);
            let g = (1.0 - p0) * ds.d_f;
            // (Where m <= 1e-9 the quotient, possibly infinite, is not kept.)
            let q = one_minus_exp_neg(m, e_m[j]);
            let kept = m > 1e-9;
            (p0s[j], gs[j], hs[j]) = (p0, g, if kept { g / q } else { 0.0 });
            inv_cross[j] = if kept { 1.0 / q } else { 0.0 };
        }
    }
    // The weighted sums of single scattering, in the order of the directions (part 0 back,
    // 1 front): the weights, the unscattered light's sums (channel-independent) and the
    // coefficients of the scattered share, c_side; and the local backscatter's weights.
    let mut wsum = [0.0f64; 3];
    let mut base = [0.0f64; 3];
    let mut lin = [0.0f64; 3];
    let mut c_side = [0.0f64; N];
    let single = mode == Mode::Single;
    for j in 0..k {
        let side = if back[j] { 0 } else { 1 };
        let (ws, p0) = (w_s[j], p0s[j]);
        wsum[side] += ws;
        wsum[2] += w_b[j];
        base[side] += ws * p0;
        if single {
            continue;
        }
        // (Where the quotient was not kept: m <= 1e-9, or NaN, as the branch it replaced.)
        let kept = ms[j] > 1e-9;
        if !exact && !kept {
            lin[side] += ws * gs[j];
        }
        c_side[j] = ws * hs[j];
    }
    // The channels' tables first, then their scattered shares together: per direction the
    // three channels' sums are independent, so the additions (in the order of the directions
    // per sum, as ever) overlap instead of waiting on each other.
    let avs = [
        ds.table.averages(theta_o, sigma[0]),
        av_g,
        ds.table.averages(theta_o, sigma[2]),
    ];
    let mut accs = [base; 3];
    // Per channel and direction, the scattered share s_j (below).
    let mut s = [[0.0f64; N]; 3];
    if !single {
        // Light reaching x from direction j: unscattered with probability p0, else
        // (1 - p0) forward-scattered through n >= 1 fibres with Zinke's d_f a_f^n. With the
        // grid, n is Poisson of the grid's mean m given n >= 1: E[a_f^n | n >= 1] =
        // (exp(-m (1 - a_f)) - exp(-m)) / (1 - exp(-m)), which tends to a_f as m -> 0. The
        // two shares add to 1; weighting the scattered part by the uncalibrated
        // 1 - exp(-m) instead would count 13-41% of the light twice
        // toward the camera's side where kappa < 1 (docs/reference.md "Ambient").
        // With exact counts n = m and the share is a_f^n.
        for (sc, av) in s.iter_mut().zip(&avs) {
            if exact {
                let ln_af = av.a_f.max(1e-300).ln();
                for (sj, &m) in sc.iter_mut().zip(ms) {
                    *sj = exp_neg(m * ln_af);
                }
            } else {
                let one_minus_af = 1.0 - av.a_f;
                for ((sj, &m), &e) in sc.iter_mut().zip(ms).zip(&e_m[..k]) {
                    *sj = (exp_neg(-m * one_minus_af) - e).max(0.0);
                }
            }
        }
        // (The other side's coefficient is 0 and its terms, 0 x a finite s_j, added nothing
        // to its sum: leaving them out changes no bit.)
        for j in 0..k {
            let side = if back[j] { 0 } else { 1 };
            for (acc, sc) in accs.iter_mut().zip(&s) {
                acc[side] += c_side[j] * sc[j];
            }
        }
        for (acc, av) in accs.iter_mut().zip(&avs) {
            for i in 0..2 {
                acc[i] += lin[i] * av.a_f;
            }
        }
    }
    if dual {
        // Local backscatter returns light that went on past x into the hair beyond it, toward
        // -d_j: Zinke's A_b sums the paths that turn back after k fibres there (each crossed
        // twice, a_f^{2k}), so n fibres beyond return the share 1 - a_f^{2n} of it. The count
        // toward -d_j is that of the nearest direction of the set; with the grid n is 0 with
        // probability p0, else Poisson given n >= 1 as above.
        let opposite = grids.opposite();
        for ((acc, sc), av) in accs.iter_mut().zip(&s).zip(&avs) {
            let af2 = av.a_f * av.a_f;
            let ln_af2 = af2.max(1e-300).ln();
            let one_minus_af2 = 1.0 - af2;
            for j in 0..k {
                let o = opposite[j];
                let mo = ms[o];
                let returned = if exact {
                    1.0 - exp_neg(mo * ln_af2)
                } else {
                    let e = (exp_neg(-mo * one_minus_af2) - e_m[o]).max(0.0) * inv_cross[o];
                    (1.0 - p0s[o]) * (1.0 - if mo > 1e-9 { e } else { af2 })
                };
                let scattered = if exact || ms[j] > 1e-9 {
                    hs[j] * sc[j]
                } else {
                    gs[j] * av.a_f
                };
                acc[2] += w_b[j] * returned * (p0s[j] + scattered);
            }
        }
    }
    let mut out = [0.0; 3];
    for c in 0..3 {
        let (av, acc) = (&avs[c], &accs[c]);
        let o = [0, 1, 2].map(|i| if wsum[i] > 0.0 { acc[i] / wsum[i] } else { 0.0 });
        out[c] = av.a_b * o[0] + av.a_f * o[1];
        if dual {
            // f_back does not depend on phi and its energy over the sphere is 4 A_b
            // (dual_scattering/); an environment's share of d_b is ENVIRONMENT_BACK_SHARE.
            let big_a = if c == 1 {
                bs_g.a_b
            } else {
                av.backscatter_energy()
            };
            out[c] += ds.d_b * ENVIRONMENT_BACK_SHARE * 4.0 * big_a * o[2];
        }
    }
    out
}
