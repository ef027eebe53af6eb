//! Property tests of Marschner 2003 single scattering (physics/src/marschner.rs): energy (white
//! furnace, with and without the energy normalisation), positivity and finiteness, symmetry and
//! reciprocity, absorption, geometry.
use glam::DVec3;
use melanin_physics::fiber::FiberParams;
use melanin_physics::marschner::{FiberAngles, Lobe, Marschner};
use std::f64::consts::{FRAC_PI_2, PI};

fn model_beta(beta_deg: f64) -> Marschner {
    Marschner::new(FiberParams {
        beta_r: beta_deg.to_radians(),
        ..FiberParams::default()
    })
}

/// Integral over phi in [-pi, pi] of N_p(theta_d, phi), per lobe, by the midpoint rule on
/// [0, pi] (N is even in phi) with `n_phi` points.
fn n_integrals(m: &Marschner, theta_d: f64, sigma_a: f64, n_phi: usize) -> [f64; 3] {
    let dphi = PI / n_phi as f64;
    let mut acc = [0.0; 3];
    for k in 0..n_phi {
        let phi = (k as f64 + 0.5) * dphi;
        let n = m.azimuthal_rgb(theta_d, phi, [sigma_a; 3]);
        for p in 0..3 {
            acc[p] += n[p][0];
        }
    }
    acc.map(|v| 2.0 * v * dphi)
}

/// The furnace integrand's azimuthal part, E_p(|theta_d|) = int N_p dphi at sigma_a = 0,
/// tabulated on `n_td` + 1 uniform nodes over [0, pi/2] from [`n_integrals`] (the model's N by
/// quadrature in phi, independent of the model's own h-integral `azimuthal_energies`) and
/// interpolated linearly (error ~h^2/8 E'', 1e-6 at 450 nodes). N, hence E, does not depend on
/// alpha_R or beta_R: one table serves every roughness.
struct Energies {
    h: f64,
    v: Vec<[f64; 3]>,
}

impl Energies {
    fn new(m: &Marschner, n_td: usize, n_phi: usize) -> Energies {
        let h = FRAC_PI_2 / n_td as f64;
        let v = (0..=n_td)
            .map(|k| n_integrals(m, k as f64 * h, 0.0, n_phi))
            .collect();
        Energies { h, v }
    }

    fn at(&self, theta_d: f64) -> [f64; 3] {
        let u = theta_d.abs() / self.h;
        let k = (u as usize).min(self.v.len() - 2);
        let t = u - k as f64;
        [0, 1, 2].map(|p| self.v[k][p] + t * (self.v[k + 1][p] - self.v[k][p]))
    }
}

/// Nodes and weights in theta_i over [-pi/2, pi/2]: the midpoint rule in s on each half, with
/// theta_i = -+(pi/2 - s^2), d theta_i = 2 s ds. The nodes crowd toward the axis, where the
/// furnace integrand of a view near the axis has a corner of the width of the view's distance
/// to it (cos^2(theta_i)/cos^2(theta_d) falls from ~4 to 0 there); in the middle they are
/// pi/(2 n_half) apart (0.06 deg at 1500, 0.12 standard deviations of the narrowest lobe
/// asked for, TT at beta_R = 0.5 deg, whose width in theta_i is beta_R).
fn theta_nodes(n_half: usize) -> Vec<(f64, f64)> {
    let ds = FRAC_PI_2.sqrt() / n_half as f64;
    let mut v = Vec::with_capacity(2 * n_half);
    for sign in [-1.0, 1.0] {
        for k in 0..n_half {
            let s = (k as f64 + 0.5) * ds;
            v.push((sign * (FRAC_PI_2 - s * s), 2.0 * s * ds));
        }
    }
    v
}

/// White-furnace albedo at theta_r per lobe [R, TT, TRT]:
/// integral over the sphere of wi of S cos(theta_i) d omega
///   = int_{-pi/2}^{pi/2} int_{-pi}^{pi} S cos^2(theta_i) dphi dtheta_i
///   = int M_p(theta_i, theta_r) E_p(theta_d) cos^2(theta_i) / cos^2(theta_d) dtheta_i,
/// on `nodes`, with the model's M_p (`scaled`, the energy normalisation included) or the
/// paper's form without it (`longitudinal_unscaled`). The model's floor 1e-6 of cos^2(theta_d)
/// is copied: it is part of S.
fn furnace(
    m: &Marschner,
    e: &Energies,
    theta_r: f64,
    nodes: &[(f64, f64)],
    scaled: bool,
) -> [f64; 3] {
    let mut out = [0.0; 3];
    for &(ti, w) in nodes {
        let td = 0.5 * (theta_r - ti);
        let en = e.at(td);
        let geo = ti.cos().powi(2) / td.cos().powi(2).max(1e-6) * w;
        for lobe in Lobe::ALL {
            let p = lobe.index();
            let mp = if scaled {
                m.longitudinal(lobe, ti, theta_r, 0.0)
            } else {
                m.longitudinal_unscaled(lobe, ti, theta_r, 0.0)
            };
            out[p] += mp * en[p] * geo;
        }
    }
    out
}

/// The same albedo with the exact phi integral at every node (no table), on the uniform
/// midpoint rule in theta_i with `n_theta` points, for the check against `eval`.
fn furnace_direct(m: &Marschner, theta_r: f64, n_theta: usize, n_phi: usize) -> f64 {
    let dth = PI / n_theta as f64;
    let mut out = 0.0;
    for k in 0..n_theta {
        let ti = -FRAC_PI_2 + (k as f64 + 0.5) * dth;
        let td = 0.5 * (theta_r - ti);
        let ni = n_integrals(m, td, 0.0, n_phi);
        let geo = ti.cos().powi(2) / td.cos().powi(2).max(1e-6) * dth;
        for lobe in Lobe::ALL {
            out += m.longitudinal(lobe, ti, theta_r, 0.0) * ni[lobe.index()] * geo;
        }
    }
    out
}

/// Rows of the furnace table (degrees): the whole range, dense near the axis.
const THETA_R_DEG: [f64; 27] = [
    -90.0, -89.9, -89.5, -89.0, -88.0, -87.0, -85.0, -80.0, -75.0, -60.0, -45.0, -30.0, -15.0, 0.0,
    15.0, 30.0, 45.0, 60.0, 75.0, 80.0, 85.0, 87.0, 88.0, 89.0, 89.5, 89.9, 90.0,
];
const BETA_DEG: [f64; 6] = [0.5, 2.5, 5.0, 7.5, 10.0, 15.0];

/// The furnace bounds: a loose one (1.05), and ours: 1 plus the error of the model's energy table (its
/// theta_d interpolation and the linear interpolation of d between nodes, measured <= 6e-4
/// over the parameter domain) and of this quadrature (~1e-5).
const FURNACE_MAX: f64 = 1.05;
const FURNACE_TIGHT: f64 = 1.002;

/// 1/2 int_{-1}^{1} f(gamma(h)) dh = 1/2 int f(gamma) cos(gamma) dgamma, midpoint in gamma.
fn h_average(f: impl Fn(f64) -> f64) -> f64 {
    let n = 4000;
    let dg = PI / n as f64;
    (0..n)
        .map(|k| {
            let g = -FRAC_PI_2 + (k as f64 + 0.5) * dg;
            f(g) * g.cos()
        })
        .sum::<f64>()
        * dg
        * 0.5
}

/// Fresnel factor of the model at (theta_d, gamma_i), eta = 1.55: the exact 3-D form.
fn fresnel_at(theta_d: f64, gamma: f64) -> f64 {
    melanin_physics::marschner::fresnel_dielectric(1.55, theta_d.cos() * gamma.cos())
}

/// The energy that a smooth fibre (beta -> 0, alpha = 0) sends into each order p at theta_d:
/// 1/2 int A(p, h) dh with sigma_a = 0, for p = 0, 1, 2 and the sum over all p >= 3.
fn smooth_orders(theta_d: f64) -> [f64; 4] {
    [
        h_average(|g| fresnel_at(theta_d, g)),
        h_average(|g| (1.0 - fresnel_at(theta_d, g)).powi(2)),
        h_average(|g| {
            let f = fresnel_at(theta_d, g);
            (1.0 - f).powi(2) * f
        }),
        // sum_{p >= 3} (1-F)^2 F^(p-1) = (1-F) F^2.
        h_average(|g| {
            let f = fresnel_at(theta_d, g);
            (1.0 - f) * f * f
        }),
    ]
}

/// Markdown header of a table with one column per beta_R and the `extra` columns.
fn beta_header(extra: &[&str]) -> String {
    let names: Vec<String> = BETA_DEG
        .iter()
        .map(|b| format!("beta {b} deg"))
        .chain(extra.iter().map(|e| e.to_string()))
        .collect();
    format!(
        "| theta_r | {} |\n|---|{}\n",
        names.join(" | "),
        "---|".repeat(names.len())
    )
}

/// Lower bound of the (normalised) furnace at theta_r (degrees) for beta_R in [0.5, 15] deg:
/// what the model allows (see the note). Positive theta_r within 45 deg: the lobes sit near
/// the specular cone and only the orders p >= 3, the TRT fade and the width loss of
/// cos^2(theta_i)/cos^2(theta_d) are missing (>= 0.88). Elsewhere the shifted lobes lose off the
/// cone and part of each Gaussian lies beyond theta_i = +-90 deg (>= 0.6; the deepest dip,
/// 0.62 at theta_r = -75 deg for beta_R = 0.5 deg, and 0.65 at +85 deg for beta_R <= 2.5 deg);
/// toward theta_r = +90 deg the R lobe leaves the domain (theta_i = 2 alpha_R - 90 deg) and
/// narrow fibres keep about half (>= 0.5).
fn furnace_min(tr: f64) -> f64 {
    if (0.0..=45.0).contains(&tr) {
        0.88
    } else if tr <= 85.0 {
        0.6
    } else {
        0.5
    }
}

/// White furnace, sigma_a = 0, for the default fibre and beta_R from 0.5 to 15 deg, over
/// theta_r in [-90, 90] deg including the axis. Quadrature: [`theta_nodes`] with 1500 points
/// per half in theta_i, E_p from 450 theta_d nodes x 160 phi midpoints; converged (checked here
/// by doubling all three) to < 2e-4.
///
/// Asserts: <= 1.05 everywhere and <= 1.002 (the normalisation's target, 1, plus its
/// table error); the lower bounds of [`furnace_min`]; and that the normalisation is what
/// brings the paper's form (whose albedo reaches 2.7 at theta_r = -90 deg) under the bound.
/// The tables are printed (`cargo test --release -p melanin-physics furnace -- --nocapture`)
/// and, when FURNACE_MD names a file, written there as Markdown.
#[test]
fn furnace_white_is_at_most_one_and_close_to_it() {
    let nodes = theta_nodes(1500);
    let models: Vec<Marschner> = BETA_DEG.iter().map(|&b| model_beta(b)).collect();
    let e = Energies::new(&models[0], 450, 160);
    // [row][beta] -> lobes, normalised and not.
    let table: Vec<Vec<[f64; 3]>> = THETA_R_DEG
        .iter()
        .map(|&tr| {
            models
                .iter()
                .map(|m| furnace(m, &e, tr.to_radians(), &nodes, true))
                .collect()
        })
        .collect();
    let raw: Vec<Vec<f64>> = THETA_R_DEG
        .iter()
        .map(|&tr| {
            models
                .iter()
                .map(|m| furnace(m, &e, tr.to_radians(), &nodes, false).iter().sum())
                .collect()
        })
        .collect();

    // Convergence: every resolution doubled, at the rows where the integrand is hardest.
    let nodes2 = theta_nodes(3000);
    let e2 = Energies::new(&models[0], 900, 320);
    for &tr in &[-90.0, -89.9, -89.0, -60.0, 0.0, 60.0, 89.0, 89.9, 90.0] {
        for (j, m) in models.iter().enumerate() {
            let i = THETA_R_DEG.iter().position(|&x| x == tr).unwrap();
            let a: f64 = table[i][j].iter().sum();
            let b: f64 = furnace(m, &e2, f64::to_radians(tr), &nodes2, true)
                .iter()
                .sum();
            assert!(
                (a - b).abs() < 2e-4,
                "quadrature not converged at theta_r {tr}, beta {}: {a} vs {b}",
                BETA_DEG[j]
            );
        }
    }

    let mut md = String::new();
    md.push_str("# White furnace of the Marschner model (sigma_a = 0)\n\n");
    md.push_str(
        "albedo(theta_r) = integral over the sphere of wi of S cos(theta_i), default fibre \
         (eta 1.55, alpha_R -5 deg, glint 0.5, caustic width 15 deg, residual lobe p >= 3, fade 0.3, limit 0.5, round) \
         unless stated, by `FURNACE_MD=furnace.md cargo test --release -p melanin-physics \
         furnace -- --nocapture` (physics/tests/marschner.rs; midpoint rule in s with \
         theta_i = -+(90 deg - s^2), 2 x 1500 points crowding toward the axis, times the phi integrals \
         of N on 450 theta_d nodes x 160 phi points; converged to < 2e-4 by doubling all three).\n\n",
    );
    md.push_str("## The model (with the energy normalisation)\n\n");
    md.push_str("Total (R + TT + TRT + the residual p >= 3) per beta_R; last columns: what a smooth fibre at theta_d = theta_r sends into R+TT+TRT and into the orders p >= 3 (the residual lobe).\n\n");
    md.push_str(&beta_header(&["smooth R+TT+TRT", "smooth p>=3"]));
    let mut worst = (0.0f64, 0.0, 0.0);
    for (i, &tr) in THETA_R_DEG.iter().enumerate() {
        let smooth = smooth_orders(tr.to_radians());
        md.push_str(&format!("| {tr} |"));
        for (j, &b) in BETA_DEG.iter().enumerate() {
            let total: f64 = table[i][j].iter().sum();
            if total > worst.0 {
                worst = (total, tr, b);
            }
            assert!(
                total.is_finite(),
                "furnace {total} at theta_r {tr}, beta {b}"
            );
            assert!(
                total <= FURNACE_MAX,
                "furnace {total} > {FURNACE_MAX} at theta_r {tr} deg, beta {b} deg"
            );
            assert!(
                total <= FURNACE_TIGHT,
                "furnace {total} > {FURNACE_TIGHT} at theta_r {tr} deg, beta {b} deg"
            );
            let lower = furnace_min(tr);
            assert!(
                total >= lower,
                "furnace {total} < {lower} at theta_r {tr} deg, beta {b} deg"
            );
            md.push_str(&format!(" {total:.4} |"));
        }
        md.push_str(&format!(
            " {:.4} | {:.4} |\n",
            smooth[0] + smooth[1] + smooth[2],
            smooth[3]
        ));
    }
    md.push_str(&format!(
        "\nLargest: {:.5} (theta_r {} deg, beta_R {} deg).\n",
        worst.0, worst.1, worst.2
    ));

    md.push_str("\nPer lobe (R / TT / TRT with the residual):\n\n| theta_r | beta 0.5 deg | beta 2.5 deg | beta 7.5 deg | beta 15 deg |\n|---|---|---|---|---|\n");
    for (i, &tr) in THETA_R_DEG.iter().enumerate() {
        md.push_str(&format!("| {tr} |"));
        for (j, &b) in BETA_DEG.iter().enumerate() {
            if [0.5, 2.5, 7.5, 15.0].contains(&b) {
                let l = table[i][j];
                md.push_str(&format!(" {:.3} / {:.3} / {:.3} |", l[0], l[1], l[2]));
            }
        }
        md.push('\n');
    }

    md.push_str("\n## Without the normalisation (the paper's form), and the scale d(theta_r)\n\n");
    md.push_str("Each cell: albedo of the paper's form -> d(theta_r) (1 = unchanged).\n\n");
    md.push_str(&beta_header(&[]));
    let mut raw_max = 0.0f64;
    for (i, &tr) in THETA_R_DEG.iter().enumerate() {
        md.push_str(&format!("| {tr} |"));
        for (j, m) in models.iter().enumerate() {
            raw_max = raw_max.max(raw[i][j]);
            let d = m.energy_scale(tr.to_radians());
            assert!(d > 0.0 && d <= 1.0, "d = {d} at {tr}");
            md.push_str(&format!(" {:.4} -> {d:.4} |", raw[i][j]));
        }
        md.push('\n');
    }
    // The paper's form does break the bound near the axis, so the check above has teeth.
    assert!(
        raw_max > 1.5,
        "the un-normalised model should exceed 1 near the axis: {raw_max}"
    );

    md.push_str(&domain_sweep());
    md.push_str(FURNACE_NOTE);
    println!("{md}");
    if let Ok(path) = std::env::var("FURNACE_MD") {
        let tmp = format!("{path}.tmp");
        std::fs::write(&tmp, &md).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
    }
}

/// The furnace over the parameter domain of the task: eta in {1.3, 1.55, 2}, alpha_R in
/// {-10, -5} deg (Marschner's table 1 range), beta_R in {0.5, 2.5, 5, 7.5, 15} deg, plus an
/// eccentric fibre; every row <= 1.002. Returns the Markdown summary: per parameter set the
/// largest albedo of the paper's form and of the model, the smallest d, and the largest
/// relative change of a row within |theta_r| <= 60 deg whose albedo was already <= 1 (what
/// reciprocity costs the partners of the rows that are scaled; see the note).
fn domain_sweep() -> String {
    let nodes = theta_nodes(1000);
    let rows: Vec<f64> = THETA_R_DEG
        .iter()
        .cloned()
        .chain([-70.0, -50.0, 50.0, 70.0, -89.99, 89.99])
        .collect();
    let mut md = String::from(
        "\n## Over the parameter domain\n\n\
         | eta | alpha_R deg | beta_R deg | eccentricity | paper's form: max albedo (at theta_r) | model: max albedo | min d | largest change of a conserving row, abs(theta_r) <= 60 deg |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for (eta, ecc) in [(1.3, 1.0), (1.55, 1.0), (2.0, 1.0), (1.55, 0.85)] {
        let base = Marschner::new(FiberParams {
            eta,
            eccentricity: ecc,
            ..FiberParams::default()
        });
        let e = Energies::new(&base, 300, 128);
        for alpha in [-10.0f64, -5.0] {
            for beta in [0.5f64, 2.5, 5.0, 7.5, 15.0] {
                if ecc != 1.0 && (alpha != -5.0 || beta != 7.5) {
                    continue;
                }
                let m = Marschner::new(FiberParams {
                    eta,
                    eccentricity: ecc,
                    alpha_r: alpha.to_radians(),
                    beta_r: beta.to_radians(),
                    ..FiberParams::default()
                });
                let (mut raw_max, mut raw_at, mut max, mut change) = (0.0f64, 0.0, 0.0f64, 0.0f64);
                for &tr in &rows {
                    let t = tr.to_radians();
                    let a: f64 = furnace(&m, &e, t, &nodes, true).iter().sum();
                    let r: f64 = furnace(&m, &e, t, &nodes, false).iter().sum();
                    assert!(
                        a.is_finite() && a <= FURNACE_TIGHT,
                        "furnace {a} at eta {eta} alpha {alpha} beta {beta} ecc {ecc} theta_r {tr}"
                    );
                    if r > raw_max {
                        raw_max = r;
                        raw_at = tr;
                    }
                    max = max.max(a);
                    if tr.abs() <= 60.0 && r <= 1.0 {
                        change = change.max(1.0 - a / r);
                    }
                }
                let min_d = (0..=1800)
                    .map(|k| m.energy_scale(f64::to_radians(-90.0 + 0.1 * k as f64)))
                    .fold(1.0, f64::min);
                md.push_str(&format!(
                    "| {eta} | {alpha} | {beta} | {ecc} | {raw_max:.3} ({raw_at}) | {max:.5} | {min_d:.3} | {:.1} % |\n",
                    100.0 * change
                ));
            }
        }
    }
    md
}

const FURNACE_NOTE: &str = "
## Where the numbers depart from 1, and why

* Normalisation of M_p. M_p = g(beta_p; theta_h - alpha_p) / 2, a unit-area density in theta_i.
  The paper's unit-area Gaussian in theta_h has area 2 over theta_i (d theta_h = d theta_i / 2)
  and would double every number; the paper's own smooth-fibre limit delta(theta_i + theta_r)
  has unit area in theta_i, which is what we keep.
* Orders p >= 3 (TRRT, ...): the model has them as one residual lobe (marschner.rs,
  \"Residual lobe\"; in the TRT column of the per-lobe table): column `smooth p>=3`, the h-average
  of (1-F) F^2 at theta_d = theta_r, 0.008 at normal incidence, 0.14 at 85 deg, 1 at 90 deg
  (where F -> 1 and a smooth fibre's R takes everything; the rough lobes there are far from
  smooth). Without it (`Marschner::with_residual(params, false)`) the model loses exactly that column.
* TRT caustic. Below eta' = 2 + Delta eta' (theta_d < ~50 deg) the fade removes most of the TRT
  lobe and the glint gives it back: k_G = 0.5 (the default) about half (TRT 0.031 at theta_r = 0
  against the smooth fibre's 0.056), k_G = 1 about all of it. k_G = 1 takes the paper's form
  above 1 on more rows (from theta_r ~ 24 deg on for the default fibre, by up to 4 %), which the
  normalisation below scales back to 1 (largest albedo 1.0005); why it is not the default: the
  section on the residual lobe below.
* The factor 1/cos^2(theta_d) is exact only on the specular cone theta_i = -theta_r. Off it the
  furnace integrand carries r = cos^2(theta_i)/cos^2(theta_d) ~ 1 + 2 theta_h tan(theta_r)
  + O(theta_h^2) (at theta_r = 0, r = cos^2(theta_i)/cos^2(theta_i/2) ~ 1 - (3/4) theta_i^2):
  a rough lobe loses more the wider it is (0.96 -> 0.89 at theta_r = 0 from beta 2.5 to 15
  deg), and a lobe shifted to theta_h = alpha_p gains 2 alpha_p tan(theta_r): for theta_r > 0
  TT and TRT (alpha > 0) gain and R (alpha < 0) loses, for theta_r < 0 the reverse. That makes
  the table asymmetric in theta_r, gives the dip at negative theta_r (0.62 - 0.68 at -75 deg)
  and, in the paper's form, albedos above 1: up to 1.05 at theta_r = 45 - 75 deg for narrow
  lobes (1.14 for eta 1.3, alpha_R -10 deg). Near the axis the linearisation fails and the gain
  of the shifted R lobe becomes a factor: at theta_r = -90 deg the R lobe sits at
  theta_i = 90 deg + 2 alpha_R, where r = sin^2(2 alpha_R)/sin^2(alpha_R) = 4 cos^2(alpha_R),
  and the Fresnel factor is near 1 there, so R alone reaches 2.7 (beta_R 0.5 deg), 1.74
  (7.5 deg). The grazing floor of cos^2(theta_d) (1e-6) is not the cause: removing it changes
  the albedo by < 0.007, at theta_r = +-90 deg exactly. Marschner's separable form cannot be
  both reciprocal and energy conserving once the lobes are shifted.
* Near grazing, part of each Gaussian lies beyond theta_i = +-90 deg and is lost (R at
  theta_r = 85 deg is centred at theta_i = 2 alpha_R - 85 = -95 deg).

## The fix: reciprocal energy normalisation

S(wi, wo) = d(theta_i) d(theta_r) sum_p M_p N_p / cos^2(theta_d) with d in (0, 1] a function of
one angle, built in `Marschner::new` from the model's own sigma_a = 0 albedo: the kernel
K(theta_r, theta_i) of the furnace integral is tabulated on 181 nodes of theta_r (uniform in
sqrt(90 deg - abs(theta_r)), which resolves the e ln(1/e) rise of the albedo at distance e from
the axis) and the rows above 1 are scaled by the capped symmetric Sinkhorn iteration
d <- min(1, d / sqrt(A_d)), A_d(theta) = d(theta) int K(theta, theta_i) d(theta_i). At its fixed
point every row is <= 1, rows with d < 1 are 1 (to the table's accuracy, <= 1e-3 above), and
d = 1 wherever the paper's form does not exceed 1. Building the table takes about 1 ms (1.7 ms
for an eccentric fibre; `cargo test --release -p melanin-physics --test marschner timing --
--ignored --nocapture`). Why this form:
* it is reciprocal by construction (a symmetric product), independent of phi and of sigma_a (so
  R stays independent of sigma_a, and since absorption only lowers S, the bound at sigma_a = 0
  bounds every colour), and it keeps the separable form M_p N_p / cos^2(theta_d) that dual
  scattering integrates (d sits in `Marschner::longitudinal`);
* it changes only what must change: d stays 1 on every row that does not exceed 1. A single
  pass c = sqrt(max(1, A)) is not enough, because the light of a row near the axis comes from
  the other side of the fibre (the row theta_r = -90 deg takes its R light from
  theta_i ~ 80 deg, whose own albedo is < 1): one pass leaves about sqrt(A), still ~1.37 at
  -90 deg; the iteration puts the whole correction where it is needed;
* fixing the form of 1/cos^2(theta_d) instead cannot work: for any symmetric replacement G
  with G = 1/cos^2(theta_r) on the specular cone, the furnace factors of the two reciprocal
  rows, cos^2(theta_i) G and cos^2(theta_r) G, have the ratio cos^2(theta_i)/cos^2(theta_r),
  which takes every value near the corner theta_i = -theta_r = +-90 deg, so no G keeps both
  near 1 there; and the floor is not the cause (above).
The price of reciprocity: where a row is scaled down, S(theta_i, theta_r) = S(theta_r, theta_i)
also shrinks for its partner rows, the directions its light comes from. Near the axis those
are themselves near the axis; but where the paper's form exceeds 1 inside the core (narrow
lobes, alpha_R -10 deg, low eta: rows 30 - 75 deg) the partners are rows -45 to -75 deg, which
lose up to the same absolute amount (last column above). No
reciprocal scaling can avoid that: the light that row 60 deg must give up comes from
theta_i ~ -55 deg.

Dual scattering (physics/src/dual_scattering/) integrates this S through
`Marschner::longitudinal` and `azimuthal_rgb`, so its table sees the normalisation. Its own
cap of rows above 1 still triggers, but only on rows the normalisation holds at 1, and only by
its quadrature error: the largest uncapped row is 1.0013 (theta -89 deg, beta_R 2.5 deg;
1.0011 at 7.5 deg), against 1.88 before.

## The residual lobe p >= 3, and k_G = 1 measured

Default fibre (beta_R 7.5 deg), white albedo with Marschner's three lobes (k_G 0.5), with the
residual lobe (the default), and with the residual and k_G = 1 (measured, not the default):

| theta_r | -80 | -60 | -30 | 0 | 30 | 60 | 80 |
|---|---|---|---|---|---|---|---|
| three lobes | 0.718 | 0.764 | 0.885 | 0.942 | 0.974 | 0.985 | 0.881 |
| + residual | 0.758 | 0.777 | 0.892 | 0.948 | 0.982 | 1.000 | 0.949 |
| + k_G 1 | 0.753 | 0.772 | 0.902 | 0.968 | 1.000 | 1.000 | 0.953 |

The largest albedo stays <= 1.0005 (the energy normalisation caps it). What is still missing is
structural: the separable M_p N_p / cos^2(theta_d) form loses light off the specular cone and,
with shifted lobes, on the side theta_r < 0 (0.75 - 0.9 at -80 .. -30 deg; Chiang's fibre keeps
0.96 - 0.997). Per event that is 3 - 25 %.

Swatch white furnace (many events): non-absorbing fibres of the Cycles light_blonde scene under
uniform radiance 1, no sun, the 64 x 64 crop at 16 spp, red channel (`cargo test --release
--test cycles_forward diagnose_swatch_furnace -- --ignored --nocapture`); rays from the surface
entry point in every row:

| residual p >= 3 | k_G | path | dual | single |
|---|---|---|---|---|
| no | 0.5 | 0.358 | 0.420 | 0.034 |
| yes (default) | 0.5 | 0.399 | 0.460 | 0.036 |
| no | 1 | 0.462 | 0.566 | 0.046 |
| yes | 1 | 0.511 | 0.616 | 0.048 |

With rays from the fibre axis, three lobes and k_G 0.5: path 0.40, dual 0.38. Chiang's
fibre on the same geometry with the same entry-point rays: 0.89. An energy-conserving fibre
gives 1. So with the defaults the path furnace is 0.40, made of the entry-point origins x 0.9
(rays that started at an axis inside another strand passed through it and escaped) and the
residual x 1.11; k_G = 1 on top would give x 1.28 more (0.51). k_G = 1 is not the default: with
it the fitter misses black hair in tests/fit_renders.rs (truth rho_e 0.5, rho_p 0.1: fit 0.056 /
0.744 with std 1 and no dark-hair warning; with k_G 0.5 all six fits there pass), so raising it
waits for the fitter. Dual reads 21 % above path in the furnace (5 % below with rays from the
axis): its ambient visibility is calibrated from the surface points, and its forward-scattering
transmittance d_f a_f^n grows with the fibre's energy; under a directional light the dual vs
path tests (docs/reference.md, \"Dual against path\") are the measure of its accuracy.
";

/// The furnace integrand assembled by hand above is the model's own S: integrate `eval`
/// directly over the sphere for one cell and compare, at a core row and at rows near the
/// axis where the normalisation acts.
#[test]
fn furnace_of_eval_matches_factorised_quadrature() {
    let m = model_beta(7.5);
    for tr_deg in [30.0, -88.0, 89.5] {
        let tr = f64::to_radians(tr_deg);
        let (nt, np) = (360, 256);
        let dth = PI / nt as f64;
        let dphi = 2.0 * PI / np as f64;
        let mut direct = 0.0;
        for k in 0..nt {
            let ti = -FRAC_PI_2 + (k as f64 + 0.5) * dth;
            for j in 0..np {
                let phi = -PI + (j as f64 + 0.5) * dphi;
                let s = m.eval(
                    &FiberAngles {
                        theta_i: ti,
                        theta_r: tr,
                        phi,
                    },
                    0.0,
                );
                direct += s * ti.cos().powi(2) * dth * dphi;
            }
        }
        let fact = furnace_direct(&m, tr, nt, np / 2);
        assert!((direct - fact).abs() < 1e-6, "{tr_deg}: {direct} vs {fact}");
    }
}

/// The paper's own normalisation (M a unit-area Gaussian in theta_h) would double the furnace:
/// our M_p without the energy scale integrates to 1 over theta_i. With it, M_p is that density
/// times d(theta_i) d(theta_r).
#[test]
fn longitudinal_is_a_unit_density_in_theta_i() {
    let m = Marschner::new(FiberParams::default());
    for lobe in Lobe::ALL {
        for &(tr, v) in &[(0.0, 0.0), (0.3, 0.0), (-0.4, 0.01), (0.2, 0.05)] {
            let n = 40000;
            let lo = -8.0;
            let d = 16.0 / n as f64;
            let area: f64 = (0..n)
                .map(|k| m.longitudinal_unscaled(lobe, lo + (k as f64 + 0.5) * d, tr, v) * d)
                .sum();
            assert!(
                (area - 1.0).abs() < 1e-9,
                "{lobe:?} tr {tr} v {v}: area {area}"
            );
        }
        for &(ti, tr, v) in &[
            (0.3, -0.2, 0.0),
            (-1.2, 0.9, 0.01),
            (1.5, -1.57, 0.2),
            (1.57, 1.57, 0.0),
        ] {
            let a = m.longitudinal(lobe, ti, tr, v);
            let b =
                m.longitudinal_unscaled(lobe, ti, tr, v) * m.energy_scale(ti) * m.energy_scale(tr);
            assert!((a - b).abs() <= 1e-15 * b, "{lobe:?} {ti} {tr}: {a} vs {b}");
        }
        // Peak at theta_h = alpha_p; extra variance lowers and widens it.
        let a = m.lobe_shift(lobe);
        let peak = m.longitudinal(lobe, a, a, 0.0);
        assert!(peak > m.longitudinal(lobe, a + 0.01, a, 0.0));
        assert!(peak > m.longitudinal(lobe, a - 0.01, a, 0.0));
        assert!(m.longitudinal(lobe, a, a, 0.01) < peak);
        // The half-Gaussian of width beta in theta_h at its peak: 1/(2 beta sqrt(2 pi)).
        let b = m.lobe_width(lobe);
        assert!((peak - 0.5 / (b * (2.0 * PI).sqrt())).abs() < 1e-12 * peak);
    }
}

/// The energy scale d: in (0, 1]; exactly 1 (the paper's form untouched) over
/// theta in [-80, 45] deg for the default fibre, whose furnace stays below 1 there (with the
/// residual lobe p >= 3 the paper's form exceeds 1 from ~49 deg on, by <= 2.5 %); below 1 near the
/// axis, where the paper's form exceeds 1 (1.88 at -90 deg, 1.24 at +90 deg); finite and
/// positive for unvalidated parameters. S itself: equal to the paper's form wherever d = 1.
#[test]
fn energy_scale_acts_only_where_the_furnace_exceeds_one() {
    let m = Marschner::new(FiberParams::default());
    let (sweeps, raw_max) = m.energy_table_stats();
    // 1.88 at -90 deg without the residual lobe, 1.99 with it.
    assert!(raw_max > 1.8 && raw_max < 2.05, "raw albedo max {raw_max}");
    assert!(sweeps < 100, "Sinkhorn sweeps {sweeps}");
    for k in 0..=1800 {
        let t = f64::to_radians(-90.0 + 0.1 * k as f64);
        let d = m.energy_scale(t);
        assert!(d > 0.0 && d <= 1.0, "d({t}) = {d}");
        if t >= f64::to_radians(-80.0) && t <= f64::to_radians(45.0) {
            assert_eq!(d, 1.0, "d({}) = {d}", t.to_degrees());
        }
        if t > 0.0 && t <= f64::to_radians(80.0) {
            assert!(d > 0.97, "d({}) = {d}", t.to_degrees());
        }
    }
    assert!(m.energy_scale(-FRAC_PI_2) < 0.6 && m.energy_scale(FRAC_PI_2) < 0.9);
    // Out-of-range angles read as the axis; NaN gives a finite value.
    assert_eq!(m.energy_scale(-3.0), m.energy_scale(-FRAC_PI_2));
    assert!(m.energy_scale(f64::NAN).is_finite());
    // S equals the paper's form (M without d) in the core, bit for bit.
    for ti in (-8..=4).map(|k| deg(10.0 * k as f64)) {
        for tr in (-8..=3).map(|k| deg(10.0 * k as f64 + 1.0)) {
            for phi in [0.0, 0.7, 2.0, PI - 0.1] {
                let a = FiberAngles {
                    theta_i: ti,
                    theta_r: tr,
                    phi,
                };
                let l = m.lobes(&a, 0.3);
                let td = a.theta_d();
                for lobe in Lobe::ALL {
                    let p = lobe.index();
                    let paper = m.longitudinal_unscaled(lobe, ti, tr, 0.0)
                        * m.azimuthal(lobe, td, phi, 0.3)
                        / td.cos().powi(2);
                    assert!(
                        (l[p] - paper).abs() <= 1e-12 * paper.max(1e-300),
                        "{lobe:?} {a:?}: {} vs {paper}",
                        l[p]
                    );
                }
            }
        }
    }
    // Unvalidated parameters: no panic, finite scale.
    for p in [
        FiberParams {
            beta_r: 0.0,
            ..FiberParams::default()
        },
        FiberParams {
            eta: f64::NAN,
            ..FiberParams::default()
        },
        FiberParams {
            beta_r: f64::INFINITY,
            alpha_r: 3.0,
            ..FiberParams::default()
        },
    ] {
        let m = Marschner::new(p);
        for t in [-FRAC_PI_2, -0.3, 0.0, 1.0, FRAC_PI_2] {
            let d = m.energy_scale(t);
            assert!(d.is_finite() && d > 0.0 && d <= 1.0, "{p:?}: d({t}) = {d}");
        }
    }
}

/// The model's own azimuthal energies (h-integrals, used to build the energy table) agree with
/// the azimuthal integrals of N computed by quadrature in phi, for round and eccentric fibres
/// and over theta_d in [0, 90] deg.
#[test]
fn azimuthal_energies_match_phi_integrals() {
    for (eta, ecc) in [(1.55, 1.0), (1.3, 1.0), (2.0, 1.0), (1.55, 0.85)] {
        let m = Marschner::new(FiberParams {
            eta,
            eccentricity: ecc,
            ..FiberParams::default()
        });
        for k in 0..=30 {
            let td = f64::to_radians(3.0 * k as f64);
            let e = m.azimuthal_energies(td);
            let r = n_integrals(&m, td, 0.0, 4096);
            for p in 0..3 {
                assert!(
                    (e[p] - r[p]).abs() < 1e-4,
                    "eta {eta} ecc {ecc} theta_d {td} lobe {p}: {} vs {}",
                    e[p],
                    r[p]
                );
            }
            assert_eq!(m.azimuthal_energies(-td), e, "even in theta_d");
        }
    }
}

/// int N_p dphi over [-pi, pi] = 1/2 int A(p, h) dh over [-1, 1] (change of variables through
/// the root formula), for R and TT, with and without absorption. A is computed here from the
/// Fresnel factor and the chord 2 cos(gamma_t)/cos(theta_t) independently of the model.
#[test]
fn azimuthal_integrals_match_h_average_of_attenuation() {
    let m = Marschner::new(FiberParams::default());
    let eta: f64 = 1.55;
    for &td_deg in &[0.0, 20.0, 45.0, 70.0, 85.0] {
        let td = f64::to_radians(td_deg);
        let eta_p = (eta * eta - td.sin().powi(2)).sqrt() / td.cos();
        let cos_tt = (1.0 - (td.sin() / eta).powi(2)).sqrt();
        for &sigma in &[0.0, 0.5, 3.0] {
            let n = 20000;
            let d = 2.0 * PI / n as f64;
            let (mut nr, mut ntt) = (0.0, 0.0);
            for k in 0..n {
                let phi = -PI + (k as f64 + 0.5) * d;
                nr += m.azimuthal(Lobe::R, td, phi, sigma) * d;
                ntt += m.azimuthal(Lobe::TT, td, phi, sigma) * d;
            }
            let ar = h_average(|g| fresnel_at(td, g));
            let att = h_average(|g| {
                let f = fresnel_at(td, g);
                let st = g.sin() / eta_p;
                let chord = 2.0 * (1.0 - st * st).sqrt() / cos_tt;
                (1.0 - f).powi(2) * (-sigma * chord).exp()
            });
            assert!(
                (nr - ar).abs() < 1e-5,
                "R td {td_deg} sigma {sigma}: {nr} vs {ar}"
            );
            assert!(
                (ntt - att).abs() < 2e-5,
                "TT td {td_deg} sigma {sigma}: {ntt} vs {att}"
            );
        }
    }
}

/// TRT: the caustic treatment replaces the singular part by a glint, so its energy is only
/// approximately 1/2 int (1-F)^2 F dh while eta' < 2 + Delta eta' (theta_d below ~50 deg for
/// eta = 1.55), and exactly that above. The fade alone removes most of the lobe (the TRT lobe
/// spans only |phi| < ~0.36 rad at theta_d = 0, the fade width w_c is 0.26 rad); the default
/// glint (k_G = 0.5) gives back about half of it, k_G = 1 about all of it.
#[test]
fn trt_energy_is_close_to_its_h_average() {
    // The TRT lobe alone (the residual p >= 3 shares its slot by default: tested below).
    let with_k = |k: f64| {
        Marschner::with_residual(
            FiberParams {
                glint_scale: k,
                ..FiberParams::default()
            },
            false,
        )
    };
    let energy = |m: &Marschner, td: f64| {
        let n = 40000;
        let d = 2.0 * PI / n as f64;
        (0..n)
            .map(|k| m.azimuthal(Lobe::TRT, td, -PI + (k as f64 + 0.5) * d, 0.0) * d)
            .sum::<f64>()
    };
    let (m0, m05, m1) = (with_k(0.0), with_k(0.5), with_k(1.0));
    for &td_deg in &[0.0, 15.0, 30.0, 40.0, 60.0, 75.0] {
        let td = f64::to_radians(td_deg);
        let exact = h_average(|g| {
            let f = fresnel_at(td, g);
            (1.0 - f).powi(2) * f
        });
        let (e0, e05, e1) = (energy(&m0, td), energy(&m05, td), energy(&m1, td));
        println!(
            "TRT energy at theta_d {td_deg}: k_G 0 {e0:.5}, 0.5 {e05:.5}, 1 {e1:.5}; 1/2 int A dh {exact:.5}"
        );
        let eta_p = (1.55f64.powi(2) - td.sin().powi(2)).sqrt() / td.cos();
        if eta_p >= 2.3 {
            for e in [e0, e05, e1] {
                assert!(
                    (e - exact).abs() < 1e-5,
                    "no caustic at eta' {eta_p}: {e} vs {exact}"
                );
            }
        } else {
            assert!(
                e0 < exact && e0 < e05 && e05 < e1,
                "{e0} {e05} {e1} {exact}"
            );
            assert!(
                (0.4..1.0).contains(&(e05 / exact)),
                "k_G 0.5: {e05} vs {exact}"
            );
            assert!((e1 / exact - 1.0).abs() < 0.25, "k_G 1: {e1} vs {exact}");
        }
    }
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// The paper's Fresnel factor: perpendicular polarisation with eta', parallel with eta'', both
/// with the refraction angle of eta' (sin gamma_t = sin gamma_i / eta').
fn fresnel_bravais(eta: f64, theta_d: f64, gamma: f64) -> f64 {
    let s2 = theta_d.sin().powi(2);
    let eta_p = (eta * eta - s2).sqrt() / theta_d.cos();
    let eta_pp = eta * eta * theta_d.cos() / (eta * eta - s2).sqrt();
    let cos_i = gamma.cos();
    let cos_t = (1.0 - (gamma.sin() / eta_p).powi(2)).sqrt();
    let rs = (cos_i - eta_p * cos_t) / (cos_i + eta_p * cos_t);
    let rp = (eta_pp * cos_i - cos_t) / (eta_pp * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

#[test]
fn fresnel_equals_bravais_form() {
    use melanin_physics::marschner::fresnel_dielectric;
    // Hand value at normal incidence: ((eta - 1)/(eta + 1))^2.
    assert!((fresnel_dielectric(1.55, 1.0) - (0.55f64 / 2.55).powi(2)).abs() < 1e-15);
    assert_eq!(fresnel_dielectric(1.55, 0.0), 1.0);
    for &eta in &[1.33, 1.55, 1.8] {
        for td in (0..18).map(|k| deg(5.0 * k as f64)) {
            for g in (0..=40).map(|k| -FRAC_PI_2 + PI * k as f64 / 40.0) {
                let a = fresnel_dielectric(eta, td.cos() * g.cos());
                let b = fresnel_bravais(eta, td, g);
                assert!((a - b).abs() < 1e-12, "eta {eta} td {td} g {g}: {a} vs {b}");
            }
        }
    }
}

/// No NaN or Inf, no negative value, over a dense sweep that includes theta = +-90 deg exactly,
/// phi outside [-pi, pi], sigma_a from 0 to 1e3, beta_R down to 0.5 deg and eccentric fibres.
#[test]
fn finite_and_non_negative_everywhere() {
    let mut thetas: Vec<f64> = (-12..=12).map(|k| deg(7.5 * k as f64)).collect();
    thetas.extend([
        deg(89.999),
        deg(-89.999),
        deg(0.001),
        FRAC_PI_2 - 1e-12,
        -FRAC_PI_2 + 1e-12,
    ]);
    let mut phis: Vec<f64> = (-16..=16).map(|k| PI * k as f64 / 16.0).collect();
    phis.extend([-7.0, 4.0, 10.0, 100.0, -1e3, 1e-12, -1e-12]);
    let sigmas = [[0.0, 1e-6, 0.1], [1.0, 10.0, 80.0], [1e3, 0.0, 1e3]];
    let mut count = 0usize;
    for &beta in &[0.5, 7.5, 15.0] {
        for &ecc in &[1.0, 0.85] {
            let m = Marschner::new(FiberParams {
                beta_r: deg(beta),
                eccentricity: ecc,
                ..FiberParams::default()
            });
            m.params.validate().unwrap();
            for &ti in &thetas {
                for &tr in &thetas {
                    for &phi in &phis {
                        let a = FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi,
                        };
                        for s in sigmas {
                            let l = m.lobes_rgb(&a, s);
                            for lobe in l {
                                for v in lobe {
                                    assert!(
                                        v.is_finite() && v >= 0.0,
                                        "S = {v} at beta {beta} ecc {ecc} ti {ti} tr {tr} phi {phi} sigma {s:?}"
                                    );
                                    count += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(count > 500_000);
}

/// The azimuthal and longitudinal pieces on their own, at the edges of their domains.
#[test]
fn pieces_finite_at_domain_edges() {
    let m = Marschner::new(FiberParams {
        beta_r: deg(0.5),
        ..FiberParams::default()
    });
    for td in [-FRAC_PI_2, FRAC_PI_2, 0.0, deg(46.87), 2.0] {
        for phi in (-64..=64).map(|k| PI * k as f64 / 64.0) {
            for lobe in Lobe::ALL {
                for s in [0.0, 80.0, 1e3, -1.0] {
                    let n = m.azimuthal(lobe, td, phi, s);
                    assert!(
                        n.is_finite() && n >= 0.0,
                        "{lobe:?} td {td} phi {phi} s {s}: {n}"
                    );
                }
            }
        }
    }
    for lobe in Lobe::ALL {
        for v in [0.0, 1e-3, 10.0, -1.0, f64::NAN] {
            let x = m.longitudinal(lobe, FRAC_PI_2, FRAC_PI_2, v);
            assert!(x.is_finite() && x >= 0.0);
        }
    }
    // beta = 0 bypassing validate: guarded, finite.
    let m0 = Marschner::new(FiberParams {
        beta_r: 0.0,
        ..FiberParams::default()
    });
    assert!(m0.longitudinal(Lobe::R, -0.1, 0.0, 0.0).is_finite());
    assert!(m0
        .eval(
            &FiberAngles {
                theta_i: -0.17,
                theta_r: 0.0,
                phi: 0.0
            },
            0.0
        )
        .is_finite());
    // Directions: along the tangent, opposite, zero vectors.
    let t = DVec3::Y;
    for (wi, wo) in [
        (DVec3::Y, DVec3::Y),
        (DVec3::Y, -DVec3::Y),
        (-DVec3::Y, DVec3::Y),
        (DVec3::ZERO, DVec3::Z),
        (DVec3::Z, DVec3::new(f64::NAN, 0.0, 1.0)),
    ] {
        for v in m.eval_rgb(wi, wo, t, [0.0, 1.0, 1e3]) {
            assert!(v.is_finite() && v >= 0.0, "{wi} {wo}: {v}");
        }
    }
    assert!(m
        .eval_rgb(DVec3::Z, DVec3::Z, DVec3::ZERO, [0.0; 3])
        .iter()
        .all(|v| v.is_finite()));
}

/// The TRT lobe at the singular points of the caustic (where dphi/dh = 0 for the cubic) stays
/// finite, and N_TRT is continuous where the caustics merge (eta' = 2) and where the merged
/// caustic has faded out (eta' = 2 + Delta eta').
#[test]
fn trt_caustic_is_finite_and_continuous() {
    let m = Marschner::new(FiberParams::default());
    let eta: f64 = 1.55;
    let td_for = |eta_p: f64| {
        ((eta_p * eta_p - eta * eta) / (eta_p * eta_p - 1.0))
            .sqrt()
            .asin()
    };
    for td in (0..=45).map(|k| deg(k as f64)) {
        let eta_p = (eta * eta - td.sin().powi(2)).sqrt() / td.cos();
        let c = (1.0 / eta_p).asin();
        let (a, b) = (-16.0 * c / PI.powi(3), 12.0 * c / PI - 2.0);
        if b > 0.0 {
            let g = (-b / (3.0 * a)).sqrt();
            let phi_max = b * g + a * g * g * g;
            for phi in [phi_max, -phi_max] {
                let n = m.azimuthal(Lobe::TRT, td, phi, 0.0);
                assert!(n.is_finite() && n >= 0.0, "td {td} phi {phi}: {n}");
            }
        }
    }
    for eta_p in [2.0, 2.3] {
        let td = td_for(eta_p);
        for phi in (-40..=40).map(|k| 0.6 * k as f64 / 40.0) {
            let lo = m.azimuthal(Lobe::TRT, td - 1e-7, phi, 0.0);
            let hi = m.azimuthal(Lobe::TRT, td + 1e-7, phi, 0.0);
            assert!(
                (lo - hi).abs() < 1e-4 * (1.0 + lo.abs()),
                "eta' {eta_p} phi {phi}: {lo} vs {hi}"
            );
        }
    }
}

#[test]
fn symmetric_in_phi_and_reciprocal() {
    let m = Marschner::new(FiberParams::default());
    let me = Marschner::new(FiberParams {
        eccentricity: 0.88,
        ..FiberParams::default()
    });
    for model in [&m, &me] {
        for ti in (-8..=8).map(|k| deg(11.0 * k as f64)) {
            for tr in (-8..=8).map(|k| deg(11.0 * k as f64 + 3.0)) {
                for phi in (0..=24).map(|k| PI * k as f64 / 24.0 - 1e-9) {
                    let s = [0.0, 0.7, 5.0];
                    let a = model.lobes_rgb(
                        &FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi,
                        },
                        s,
                    );
                    let b = model.lobes_rgb(
                        &FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi: -phi,
                        },
                        s,
                    );
                    let c = model.lobes_rgb(
                        &FiberAngles {
                            theta_i: tr,
                            theta_r: ti,
                            phi,
                        },
                        s,
                    );
                    for p in 0..3 {
                        for ch in 0..3 {
                            let tol = 1e-9 * (1.0 + a[p][ch].abs());
                            assert!(
                                (a[p][ch] - b[p][ch]).abs() < tol,
                                "phi symmetry {p} {ti} {tr} {phi}"
                            );
                            assert!(
                                (a[p][ch] - c[p][ch]).abs() < tol,
                                "reciprocity {p} {ti} {tr} {phi}"
                            );
                        }
                    }
                }
            }
        }
    }
    // Through directions: swapping light and view.
    let t = DVec3::new(0.2, 1.0, -0.1);
    for (wi, wo) in [
        (DVec3::new(0.3, 0.5, 1.0), DVec3::new(-0.7, -0.2, 0.4)),
        (DVec3::new(1.0, -0.9, 0.0), DVec3::new(0.1, 0.1, 1.0)),
    ] {
        let a = m.eval_rgb(wi, wo, t, [0.2, 0.5, 1.5]);
        let b = m.eval_rgb(wo, wi, t, [0.2, 0.5, 1.5]);
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() < 1e-9 * a[c].max(1e-300), "{a:?} {b:?}");
        }
    }
}

/// R never enters the fibre: it does not depend on sigma_a. TT and TRT fall monotonically as
/// sigma_a grows. The RGB path equals three single-channel calls.
#[test]
fn absorption_acts_on_tt_and_trt_only() {
    let m = Marschner::new(FiberParams::default());
    let sig = [0.0, 1e-6, 0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 80.0, 1e3];
    for ti in (-6..=6).map(|k| deg(14.0 * k as f64)) {
        for tr in (-6..=6).map(|k| deg(14.0 * k as f64 + 1.0)) {
            for phi in (0..=12).map(|k| PI * k as f64 / 12.0) {
                let a = FiberAngles {
                    theta_i: ti,
                    theta_r: tr,
                    phi,
                };
                let l0 = m.lobes(&a, 0.0);
                let mut prev = l0;
                for &s in &sig[1..] {
                    let l = m.lobes(&a, s);
                    assert_eq!(l[0], l0[0], "R depends on sigma_a at {a:?}");
                    for p in 1..3 {
                        assert!(l[p] <= prev[p], "lobe {p} grew with sigma_a at {a:?}");
                        if prev[p] > 1e-250 && s <= 10.0 {
                            assert!(l[p] < prev[p], "lobe {p} flat in sigma_a at {a:?} s {s}");
                        }
                    }
                    prev = l;
                }
                let rgb = m.lobes_rgb(&a, [0.3, 1.0, 2.5]);
                for (c, s) in [0.3, 1.0, 2.5].into_iter().enumerate() {
                    let one = m.lobes(&a, s);
                    for p in 0..3 {
                        assert!((rgb[p][c] - one[p]).abs() <= 1e-15 * one[p].abs());
                    }
                }
            }
        }
    }
    // f64 keeps black hair's transmission (the f32 trap of docs/reference.md, "Known traps"): sigma_a = 80 per radius.
    let tt = m.azimuthal(Lobe::TT, 0.0, PI, 80.0);
    assert!(tt > 0.0 && tt < 1e-60, "{tt}");
}

#[test]
fn angles_from_directions() {
    let y = DVec3::Y;
    // Light and view perpendicular to each other and to the fibre.
    let a = FiberAngles::from_directions(DVec3::Z, DVec3::X, y);
    assert!(a.theta_i.abs() < 1e-15 && a.theta_r.abs() < 1e-15);
    assert!(
        (a.phi - FRAC_PI_2).abs() < 1e-15,
        "right-handed about the tangent: {}",
        a.phi
    );
    let b = FiberAngles::from_directions(DVec3::X, DVec3::Z, y);
    assert!((b.phi + FRAC_PI_2).abs() < 1e-15);
    // theta sign follows the tangent; lengths do not matter.
    let a = FiberAngles::from_directions(
        DVec3::new(0.0, 3.0, 3.0),
        DVec3::new(0.0, -0.1, 0.1 * 3f64.sqrt()),
        y,
    );
    assert!((a.theta_i - deg(45.0)).abs() < 1e-14);
    assert!((a.theta_r - deg(-30.0)).abs() < 1e-14);
    assert!((a.theta_h() - deg(7.5)).abs() < 1e-14 && (a.theta_d() - deg(-37.5)).abs() < 1e-14);
    assert!(a.phi.abs() < 1e-14);
    let f = FiberAngles::from_directions(DVec3::new(0.0, 3.0, 3.0), DVec3::Z, -y);
    assert!((f.theta_i + deg(45.0)).abs() < 1e-14);
    // Backward-forward: view opposite to the light, |phi| = pi, wrapped into [-pi, pi).
    let a = FiberAngles::from_directions(DVec3::Z, -DVec3::Z, y);
    assert!((a.phi.abs() - PI).abs() < 1e-15 && a.phi < PI);
    // Along the tangent: theta = 90 deg, phi defined as 0.
    let a = FiberAngles::from_directions(y, DVec3::Z, y);
    assert!((a.theta_i - FRAC_PI_2).abs() < 1e-15 && a.phi == 0.0);
    // Degenerate input.
    assert!(FiberAngles::try_from_directions(DVec3::Z, DVec3::Z, DVec3::ZERO).is_err());
    assert!(FiberAngles::try_from_directions(DVec3::ZERO, DVec3::Z, y)
        .unwrap_err()
        .message()
        .contains("light"));
    // phi outside [-pi, pi] is wrapped before use.
    let m = Marschner::new(FiberParams::default());
    for phi in [0.3, 2.0, -2.9] {
        let a = FiberAngles {
            theta_i: 0.2,
            theta_r: -0.1,
            phi,
        };
        let b = FiberAngles {
            phi: phi + 2.0 * PI,
            ..a
        };
        let c = FiberAngles {
            phi: phi - 6.0 * PI,
            ..a
        };
        let (sa, sb, sc) = (m.eval(&a, 0.4), m.eval(&b, 0.4), m.eval(&c, 0.4));
        assert!(
            (sa - sb).abs() < 1e-12 * sa && (sa - sc).abs() < 1e-12 * sa,
            "{sa} {sb} {sc}"
        );
    }
}

/// Cuticle tilt: fibre along +y (root -> tip), view from +z. The R lobe over light directions
/// in the y-z plane peaks at theta_h = alpha_R (theta_i = 2 alpha_R < 0, light from the root
/// side); with the light at +z the highlight is seen toward the root (view tilted to -y). TT
/// and TRT shift the other way.
#[test]
fn r_highlight_moves_toward_the_root() {
    let m = Marschner::new(FiberParams::default());
    let alpha = m.params.alpha_r;
    assert!(alpha < 0.0);
    let argmax = |f: &dyn Fn(f64) -> f64| {
        (0..=12000)
            .map(|k| deg(-60.0 + 0.01 * k as f64))
            .map(|t| (t, f(t)))
            .fold((0.0, -1.0), |b, x| if x.1 > b.1 { x } else { b })
            .0
    };
    let wo = DVec3::Z;
    let t = DVec3::Y;
    let lobe_of = |wi: DVec3, wo: DVec3, lobe: usize| {
        m.lobes(&FiberAngles::from_directions(wi, wo, t), 0.0)[lobe]
    };
    let ti = argmax(&|th| lobe_of(DVec3::new(0.0, th.sin(), th.cos()), wo, 0));
    assert!(
        (0.5 * ti - alpha).abs() < deg(0.5),
        "R peak at theta_h {} deg",
        (0.5 * ti).to_degrees()
    );
    assert!(ti < 0.0, "light from the root side (-y)");
    let tr = argmax(&|th| lobe_of(DVec3::Z, DVec3::new(0.0, th.sin(), th.cos()), 0));
    assert!(
        tr < deg(-9.0) && tr.sin() < 0.0,
        "highlight seen toward the root: {}",
        tr.to_degrees()
    );
    // M itself (the paper's Gaussian, before the energy scale d, which is < 1 from theta ~ 24
    // deg on) peaks exactly at theta_h = alpha_p, for any split between theta_i and theta_r.
    for lobe in Lobe::ALL {
        let a = m.lobe_shift(lobe);
        let at = |ti: f64| m.longitudinal_unscaled(lobe, ti, 2.0 * a - ti, 0.0);
        assert!((at(0.3) - at(-0.2)).abs() < 1e-12);
    }
    assert!(m.lobe_shift(Lobe::TT) > 0.0 && m.lobe_shift(Lobe::TRT) > 0.0);
    // TRT (back side, phi = 0) peaks on the tip side.
    let trt = argmax(&|th| lobe_of(DVec3::new(0.0, th.sin(), th.cos()), wo, 2));
    assert!(trt > 0.0, "TRT peak at theta_i {}", trt.to_degrees());
}

#[test]
fn eccentricity_one_is_the_round_fibre_and_average_is_consistent() {
    let round = Marschner::new(FiberParams::default());
    for phi_h in [0.0, 0.4, 1.3, 2.9] {
        assert_eq!(round.eta_star(phi_h), round.params.eta);
        for td in [0.0, 0.5, 1.2] {
            for phi in [0.0, 0.2, -0.31, 1.0] {
                let a = round.azimuthal_oriented(Lobe::TRT, td, phi, phi_h, 0.3);
                let b = round.azimuthal(Lobe::TRT, td, phi, 0.3);
                assert_eq!(a, b);
            }
        }
    }
    let ell = Marschner::new(FiberParams {
        eccentricity: 0.9,
        ..FiberParams::default()
    });
    let (e1, e2) = (ell.eta_star(0.0), ell.eta_star(FRAC_PI_2));
    assert!((e1 - (2.0 * 0.55 * 0.81 - 1.55 + 2.0)).abs() < 1e-14);
    assert!((e2 - (2.0 * 0.55 / 0.81 - 1.55 + 2.0)).abs() < 1e-14);
    for td in [0.0, 0.4] {
        // R and TT stay round.
        for lobe in [Lobe::R, Lobe::TT] {
            assert_eq!(
                ell.azimuthal(lobe, td, 2.5, 0.2),
                round.azimuthal(lobe, td, 2.5, 0.2)
            );
        }
        // The built-in orientation average agrees with a dense average over phi_h, in energy.
        let n_phi = 2000;
        let n_h = 256;
        let dphi = 2.0 * PI / n_phi as f64;
        let (mut built, mut dense) = (0.0, 0.0);
        for k in 0..n_phi {
            let phi = -PI + (k as f64 + 0.5) * dphi;
            built += ell.azimuthal(Lobe::TRT, td, phi, 0.0) * dphi;
            let mut acc = 0.0;
            for j in 0..n_h {
                let ph = PI * (j as f64 + 0.5) / n_h as f64;
                acc += ell.azimuthal_oriented(Lobe::TRT, td, phi, ph, 0.0);
            }
            dense += acc / n_h as f64 * dphi;
        }
        assert!(
            (built / dense - 1.0).abs() < 0.02,
            "td {td}: {built} vs {dense}"
        );
    }
}

/// Time per `eval_rgb` (directions to RGB S) and per `Marschner::new`, printed:
/// `cargo test --release -p melanin-physics --test marschner timing -- --ignored --nocapture`.
#[test]
#[ignore = "prints timings, asserts nothing (timing is not a test); run with --ignored --nocapture"]
fn timing_eval_rgb() {
    for ecc in [1.0, 0.9] {
        let m = Marschner::new(FiberParams {
            eccentricity: ecc,
            ..FiberParams::default()
        });
        let n = 200_000;
        let dirs: Vec<(DVec3, DVec3)> = (0..1024)
            .map(|k| {
                let a = k as f64 * 0.6180339887;
                let b = k as f64 * 0.41421356;
                (
                    DVec3::new(a.cos(), (3.0 * a).sin(), a.sin()),
                    DVec3::new(b.sin(), (2.0 * b).cos(), b.cos()),
                )
            })
            .collect();
        let t = DVec3::new(0.1, 1.0, 0.05);
        // The machine is shared: report the fastest of several runs.
        let (mut ns, mut ns1, mut acc) = (f64::MAX, f64::MAX, 0.0);
        for _ in 0..8 {
            let start = std::time::Instant::now();
            for k in 0..n {
                let (wi, wo) = dirs[k & 1023];
                let s = m.eval_rgb(wi, wo, t, [0.4, 0.8, 1.6]);
                acc += s[0] + s[1] + s[2];
            }
            ns = ns.min(start.elapsed().as_nanos() as f64 / n as f64);
            let start = std::time::Instant::now();
            for k in 0..n {
                let (wi, wo) = dirs[k & 1023];
                acc += m.eval(&FiberAngles::from_directions(wi, wo, t), 0.8);
            }
            ns1 = ns1.min(start.elapsed().as_nanos() as f64 / n as f64);
        }
        println!("eccentricity {ecc}: eval_rgb {ns:.0} ns, eval (1 channel) {ns1:.0} ns  (checksum {acc:.3})");
    }
    // Building the model (its energy-normalisation table), best of 20.
    for (ecc, beta) in [(1.0, 0.5), (1.0, 7.5), (1.0, 15.0), (0.9, 7.5)] {
        let p = FiberParams {
            eccentricity: ecc,
            beta_r: deg(beta),
            ..FiberParams::default()
        };
        let best = (0..20)
            .map(|_| {
                let start = std::time::Instant::now();
                let m = Marschner::new(p);
                let t = start.elapsed().as_secs_f64();
                assert!(m.energy_scale(0.0) > 0.0);
                t
            })
            .fold(f64::MAX, f64::min);
        println!(
            "Marschner::new, eccentricity {ecc}, beta_R {beta} deg: {:.2} ms",
            best * 1e3
        );
    }
}

/// Hand-computed values at theta_d = 0 (eta' = eta = 1.55): N_R(phi = 0) = F(0)/4 with
/// F(0) = ((eta - 1)/(eta + 1))^2; N_TT(phi = pi) comes from the ray through the centre
/// (h = 0, one root), A = (1 - F(0))^2 exp(-2 sigma_a), dphi/dh = 6c/pi - 2, c = asin(1/eta);
/// S_R at theta_i = theta_r = alpha_R, phi = 0 is M_R N_R with M_R = 1/(2 beta sqrt(2 pi)).
#[test]
fn hand_computed_values() {
    let m = Marschner::new(FiberParams::default());
    let eta: f64 = 1.55;
    let f0 = ((eta - 1.0) / (eta + 1.0)).powi(2);
    assert!((m.azimuthal(Lobe::R, 0.0, 0.0, 3.0) - f0 / 4.0).abs() < 1e-15);
    let c = (1.0 / eta).asin();
    for sigma in [0.0f64, 0.3, 2.0] {
        let expect = (1.0 - f0).powi(2) * (-2.0 * sigma).exp() / (2.0 * (6.0 * c / PI - 2.0).abs());
        let got = m.azimuthal(Lobe::TT, 0.0, PI, sigma);
        assert!((got - expect).abs() < 1e-12 * expect, "{got} vs {expect}");
    }
    let a = m.params.alpha_r;
    let s = m.lobes(
        &FiberAngles {
            theta_i: a,
            theta_r: a,
            phi: 0.0,
        },
        0.0,
    );
    let expect = 0.5 / (m.params.beta_r * (2.0 * PI).sqrt()) * f0 / 4.0;
    assert!((s[0] - expect).abs() < 1e-14, "{} vs {expect}", s[0]);
}

/// A low index (eta' < 1/sin(60 deg) = 1.155) gives TT three roots and a caustic of its own,
/// which the model does not fade; the root formula still conserves the h-average (the clamp of
/// 1/|dphi/dh| at the caustic only costs a sliver).
#[test]
fn low_index_tt_caustic_still_conserves() {
    let m = Marschner::new(FiberParams {
        eta: 1.1,
        ..FiberParams::default()
    });
    m.params.validate().unwrap();
    let n = 200_000;
    let d = 2.0 * PI / n as f64;
    let e: f64 = (0..n)
        .map(|k| m.azimuthal(Lobe::TT, 0.0, -PI + (k as f64 + 0.5) * d, 0.0) * d)
        .sum();
    let exact =
        h_average(|g| (1.0 - melanin_physics::marschner::fresnel_dielectric(1.1, g.cos())).powi(2));
    assert!((e / exact - 1.0).abs() < 2e-3, "{e} vs {exact}");
}

/// The light a fibre sends toward the viewer falls monotonically as eumelanin (or pheomelanin)
/// grows, in every channel and for every geometry: sigma_a = 33 (rho_e^2 sigma_e + rho_p^2
/// sigma_p) grows with rho, and TT and TRT fall with sigma_a while R does not change.
#[test]
fn fibre_radiance_falls_as_melanin_grows() {
    use melanin_physics::absorption::sigma_a_rho;
    let m = Marschner::new(FiberParams::default());
    let t = DVec3::Y;
    let views = [
        (DVec3::new(0.0, 0.2, 1.0), DVec3::new(0.1, -0.1, 1.0)),
        (DVec3::new(0.0, 0.3, -1.0), DVec3::new(0.2, 0.0, 1.0)),
        (DVec3::new(1.0, -0.5, 0.2), DVec3::new(-0.3, 0.4, 1.0)),
        (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.1, 0.0)),
    ];
    for (wi, wo) in views {
        for rho_p in [0.0, 0.2] {
            let mut prev = m.eval_rgb(wi, wo, t, sigma_a_rho(0.0, rho_p));
            for k in 1..=40 {
                let s = m.eval_rgb(wi, wo, t, sigma_a_rho(k as f64 / 40.0, rho_p));
                for c in 0..3 {
                    assert!(
                        s[c] <= prev[c],
                        "channel {c} grew at rho_e {} ({wi}, {wo})",
                        k as f64 / 40.0
                    );
                }
                prev = s;
            }
            // R alone is left at full eumelanin: positive, colourless.
            let r = m.lobes_rgb(
                &FiberAngles::from_directions(wi, wo, t),
                sigma_a_rho(1.0, rho_p),
            )[0];
            assert!(r[0] == r[1] && r[1] == r[2]);
        }
        let s0 = m.eval_rgb(wi, wo, t, sigma_a_rho(0.0, 0.0));
        let s1 = m.eval_rgb(wi, wo, t, sigma_a_rho(0.5, 0.0));
        assert!(s1[0] < s0[0], "no effect of melanin at ({wi}, {wo})");
    }
}

/// The residual lobe of the paths p >= 3 (marschner.rs, "Residual lobe"): non-negative and
/// finite, uniform in phi (so symmetric in phi), reciprocal, falling with sigma_a, the TRT slot's
/// difference between the models with and without it, and at sigma_a = 0 exactly the smooth
/// fibre's energy of the orders p >= 3, 1/2 int (1-F) F^2 dh. With it the white albedo of the
/// default fibre is >= 0.94 at theta_r in [0, 60] deg (measured 0.948 / 0.982 / 1.0 at 0 / 30 /
/// 60 deg; 0.942 / 0.974 / 0.985 without it; 0.968 at 0 deg with k_G = 1 as well).
#[test]
fn residual_lobe_properties() {
    let on = Marschner::new(FiberParams::default());
    let off = Marschner::with_residual(FiberParams::default(), false);
    assert!(on.has_residual() && !off.has_residual());
    for k in 0..=18 {
        let td = deg(5.0 * k as f64 - 0.01 * (k == 18) as u8 as f64);
        let smooth = smooth_orders(td)[3];
        let n0 = on.azimuthal_residual(td, 0.0);
        assert!(
            (2.0 * PI * n0 - smooth).abs() < 1e-4 * smooth + 1e-9,
            "theta_d {td}: 2 pi N_res {} vs smooth p >= 3 energy {smooth}",
            2.0 * PI * n0
        );
        assert_eq!(off.azimuthal_residual(td, 0.0), 0.0);
        let mut last = f64::INFINITY;
        for sigma in [0.0, 0.1, 0.5, 2.0, 10.0, 80.0] {
            let n = on.azimuthal_residual(td, sigma);
            assert!(
                n.is_finite() && n >= 0.0 && n <= last,
                "theta_d {td} sigma {sigma}: {n} after {last}"
            );
            last = n;
            for phi in [-3.0, -1.0, 0.0, 0.4, 2.5, PI - 1e-9] {
                let d = on.azimuthal(Lobe::TRT, td, phi, sigma)
                    - off.azimuthal(Lobe::TRT, td, phi, sigma);
                assert!(
                    (d - n).abs() < 1e-12 * (1.0 + n),
                    "theta_d {td} phi {phi} sigma {sigma}: slot difference {d} vs {n}"
                );
            }
        }
    }
    for ti in (-8..=8).map(|k| deg(11.0 * k as f64)) {
        for tr in (-8..=8).map(|k| deg(11.0 * k as f64 + 3.0)) {
            let s = |ti: f64, tr: f64, phi: f64| {
                on.residual(
                    &FiberAngles {
                        theta_i: ti,
                        theta_r: tr,
                        phi,
                    },
                    0.4,
                )
            };
            let a = s(ti, tr, 0.3);
            assert!(a.is_finite() && a >= 0.0);
            assert!(
                (a - s(ti, tr, -0.3)).abs() <= 1e-12 * a && (a - s(ti, tr, 2.9)).abs() <= 1e-12 * a,
                "phi"
            );
            assert!(
                (a - s(tr, ti, 0.3)).abs() <= 1e-12 * a,
                "reciprocity {ti} {tr}"
            );
            // The residual's share of the TRT slot of `lobes`.
            let l = on.lobes(
                &FiberAngles {
                    theta_i: ti,
                    theta_r: tr,
                    phi: 0.3,
                },
                0.4,
            );
            assert!(
                a <= l[2] * (1.0 + 1e-12),
                "residual {a} above the TRT slot {}",
                l[2]
            );
        }
    }
    for tr in [0.0, 30.0, 45.0, 60.0] {
        let a = furnace_direct(&on, deg(tr), 900, 240);
        assert!(
            (0.94..=1.002).contains(&a),
            "white albedo {a} at theta_r {tr} deg"
        );
    }
}
