//! The far-field azimuthal factors Nbar_p(theta_r, phi; sigma_a) of Chiang's model from tables
//! built once per model: the cell rule of [`super::azimuthal`] is accurate but costs 65 - 100
//! nodes, each with several exponentials, per evaluation (~25 us), and sigma_a changes with
//! every call and channel. With the tables an RGB evaluation of the far field costs less than
//! Marschner's (physics/examples/fiber_eval_timing.rs).
//!
//! # What is tabulated (over |theta_r| in [0, pi/2] x |phi| in [0, pi]; Nbar is even in both)
//! * R: Nbar_0 itself (no absorption).
//! * TT and TRT: the absorption enters only through T = exp(-sigma_a 2 x / cos(theta_t)),
//!   x = cos(gamma_t) in [x_min, 1], x_min = sqrt(1 - 1/eta^2) (TRT: T^2). So Nbar_p is the
//!   Laplace transform of a positive measure mu_p over x (the h-distribution of the light the
//!   lobe sends to phi, weighted by its sigma_a-free factor, (1-F)^2 or (1-F)^2 F):
//!   Nbar_p = int exp(-p sigma_a 2 x / cos theta_t) d mu_p(x). The table holds its first four
//!   moments in u = (x - x_c) / x_w in [-1, 1]; an evaluation interpolates them and integrates
//!   by the 2-point Gauss rule of the interpolated moments ([`gauss2`]: the nodes of the
//!   orthogonal polynomial of degree 2, positive weights; one node at the mean where the
//!   variance vanishes). It is exact for sigma_a = 0 (the 0th moment) and its relative error
//!   is ~(sigma_a delta)^4 / 24 for a measure spread over delta in the exponent's argument
//!   (delta ~ 0.5 sigma_a for TT): small where the lobe matters and far below 1e-4 absolute
//!   where it does not. Positive weights make every Nbar_p a positive sum of decreasing
//!   exponentials: non-increasing in sigma_a by construction, whatever the interpolation
//!   error.
//! * The residual lobe p >= 3 is uniform in phi and needs no phi axis: ln(R / cos theta) on
//!   90 rows in theta and a sigma_a axis uniform in sqrt(sigma_a) up to 64, monotone cubic
//!   (Fritsch-Carlson, [`crate::monotone`]) along sigma_a, linear in sigma_a beyond the last
//!   node, the two rows blended linearly in logs: again non-increasing in sigma_a by
//!   construction. (R vanishes like 1 - F ~ cos theta at grazing views; the ratio does not.)
//!
//! Interpolation over (theta, phi): Catmull-Rom in both, with ghost nodes from the symmetries
//! (even in theta at 0, even in phi at 0 and pi) and the quadratic through the last three rows
//! past theta = pi/2. TT and TRT vanish like (1 - F)^2 ~ cos^2(theta) at grazing views, with a
//! large cubic correction that a uniform grid does not follow; their moments are stored divided
//! by cos^2(theta) (a function with a finite, nearly linear limit there) and multiplied back.
//! Node spacing follows the logistic scale s (the narrowest feature of Nbar in phi and, as the
//! exit azimuths move with theta, in theta). Uniform Catmull-Rom weights integrate to 1 per
//! node over a period, so the interpolated lobes integrate over phi to the values of the node
//! rows, whose lobes sum to 1 at sigma_a = 0: the far-field furnace stays 1 up to the theta
//! interpolation (~2e-4). Accuracy against a brute-force h-average
//! (`physics/tests/chiang.rs`, far_field_matches_brute_force): at most 0.55 of the tolerance
//! 1e-3 relative + 1e-4 absolute for beta_n in {0.1, 0.3, 0.9}, theta_r in [-89, 89] deg and
//! sigma_a in {0, 0.1, 1, 10}.
use super::attenuation::{self, Section};
use super::azimuthal::{CellRule, TrimmedLogistic};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Values per node of the (theta, phi) table: N_R, then the four moments of TT and of TRT.
const VALUES: usize = 9;

/// The tabulated far field of one model.
#[derive(Clone, Debug)]
pub struct FarFieldTable {
    n_t: usize,
    n_p: usize,
    inv_dt: f64,
    inv_dp: f64,
    /// (n_t + 3) x (n_p + 3) nodes with one ghost on each side, row-major.
    nodes: Vec<[f64; VALUES]>,
    /// x = x_c + x_w u.
    x_c: f64,
    x_w: f64,
    eta: f64,
    residual: ResidualTable,
    /// The arguments it was built with: rows, columns and cells, and the offset falloff.
    built: (usize, usize, usize, f64),
}

/// Grid sizes of a table for the logistic scale `s`: (theta rows, phi columns, cells of the
/// rule the nodes are computed with). Nodes s/2 apart (Catmull-Rom of a feature of width s),
/// within [48, 160] rows and [48, 320] columns; [`cells_for`] cells, at most 384. The caps
/// bind below s ~ 0.02 (beta_n ~ 0.09): for smoother fibres the table no longer resolves the
/// logistic and the far field is smoothed over ~0.01 rad (still positive, monotone in
/// sigma_a and energy conserving); the build takes ~0.1 s at beta_n = 0.3 and ~1 s at the
/// caps (two cores).
pub fn grid_for(s: f64) -> (usize, usize, usize) {
    let rows = ((FRAC_PI_2 / (0.5 * s)).ceil() as usize).clamp(48, 160);
    let cols = ((PI / (0.5 * s)).ceil() as usize).clamp(48, 320);
    (rows, cols, cells_for(s).min(384))
}

/// Cells of a far-field [`CellRule`] for the logistic scale `s`: 2.3 / s, at least 64 (at most
/// [`super::azimuthal::MAX_CELLS`]). The rule's error is second order in the cell width, and
/// largest at the TRT caustic for narrow lobes and at grazing gamma otherwise; measured against
/// a 20 000-point reference: at most 0.34 of the tolerance 1e-3 relative + 1e-4 absolute for
/// beta_n = 0.1 (96 cells), 0.21 for 0.3 and 0.03 for 0.9 (64 cells).
pub fn cells_for(s: f64) -> usize {
    ((2.3 / s).ceil() as usize).clamp(64, super::azimuthal::MAX_CELLS)
}

/// The tables built so far, by (eta, s, rows, cols, cells, falloff) (a few models share them:
/// the table does not depend on beta_m or alpha). Most recently used first, at most CACHE_SIZE.
static CACHE: std::sync::Mutex<Vec<(Key, std::sync::Arc<FarFieldTable>)>> =
    std::sync::Mutex::new(Vec::new());
const CACHE_SIZE: usize = 8;
type Key = (u64, u64, usize, usize, usize, u64);

/// The table of [`FarFieldTable::new`] (offset falloff 0: every offset h equally weighted, the
/// far field proper), from the cache when one with the same arguments was built before.
pub fn cached(
    eta: f64,
    tl: &TrimmedLogistic,
    rows: usize,
    cols: usize,
    cells: usize,
) -> std::sync::Arc<FarFieldTable> {
    cached_weighted(eta, tl, rows, cols, cells, 0.0)
}

/// [`cached`] for the table of [`FarFieldTable::new_weighted`] with offset falloff `falloff`.
pub fn cached_weighted(
    eta: f64,
    tl: &TrimmedLogistic,
    rows: usize,
    cols: usize,
    cells: usize,
    falloff: f64,
) -> std::sync::Arc<FarFieldTable> {
    let key = (
        eta.to_bits(),
        tl.scale().to_bits(),
        rows,
        cols,
        cells,
        falloff.to_bits(),
    );
    // A poisoned lock only means another thread panicked while holding it; the list is still
    // a valid cache.
    let lookup = |c: &mut Vec<(Key, std::sync::Arc<FarFieldTable>)>| {
        let at = c.iter().position(|(k, _)| *k == key)?;
        let hit = c.remove(at);
        c.insert(0, hit.clone());
        Some(hit.1)
    };
    if let Some(t) = lookup(&mut CACHE.lock().unwrap_or_else(|e| e.into_inner())) {
        return t;
    }
    let table = std::sync::Arc::new(FarFieldTable::new_weighted(
        eta, tl, rows, cols, cells, falloff,
    ));
    let mut c = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if lookup(&mut c).is_none() {
        c.insert(0, (key, table.clone()));
        c.truncate(CACHE_SIZE);
    }
    table
}

impl FarFieldTable {
    /// The table for index `eta` and the trimmed logistic `tl` on `rows` x `cols` nodes, each
    /// computed with a [`CellRule`] of `cells` cells.
    pub fn new(
        eta: f64,
        tl: &TrimmedLogistic,
        rows: usize,
        cols: usize,
        cells: usize,
    ) -> FarFieldTable {
        FarFieldTable::new_weighted(eta, tl, rows, cols, cells, 0.0)
    }

    /// [`FarFieldTable::new`] for the R, TT and TRT lobes averaged over the offset h with the
    /// density v(h) = (1 - falloff h^2) / (1 - falloff / 3) instead of uniformly (v integrates
    /// to 1 over [-1, 1] / 2, so the white furnace of these lobes stays 1 for falloff in
    /// [0, 1]). The fibres a camera sees in dense hair are partly covered by the fibres in
    /// front, which hide their edges more often than their middles: the visible offsets
    /// follow such a density, not the uniform one (`melanin_fitting::physics`). The residual
    /// lobe p >= 3 keeps the uniform average. `falloff` 0 is [`FarFieldTable::new`] bit for bit.
    pub fn new_weighted(
        eta: f64,
        tl: &TrimmedLogistic,
        rows: usize,
        cols: usize,
        cells: usize,
        falloff: f64,
    ) -> FarFieldTable {
        let (n_t, n_p) = (rows.max(4), cols.max(4));
        let dt = FRAC_PI_2 / n_t as f64;
        let dp = PI / n_p as f64;
        let x_min = (1.0 - 1.0 / (eta * eta)).max(0.0).sqrt();
        let (x_c, x_w) = (0.5 * (1.0 + x_min), 0.5 * (1.0 - x_min));
        let w = n_p + 3;
        // One row of nodes per theta, built in parallel (independent rows).
        use rayon::prelude::*;
        let rows_built: Vec<Vec<[f64; VALUES]>> = (0..=n_t)
            .into_par_iter()
            .map(|i| {
                // The last row is the limit theta -> pi/2 of the scaled moments: evaluated
                // 1e-7 rad before it, where 1 - F ~ 1e-7 still has 9 digits.
                let theta = if i == n_t {
                    FRAC_PI_2 - 1e-7
                } else {
                    i as f64 * dt
                };
                let (s, c) = theta.sin_cos();
                let rule = CellRule::new(&Section::new(eta, s, c), cells);
                let n = rule.nodes();
                let u: Vec<f64> = (0..n).map(|j| (rule.cos_gt[j] - x_c) / x_w).collect();
                // TT and TRT vanish like (1 - F)^2 ~ cos^2(theta) at grazing views, with a
                // large cubic correction; their moments are stored divided by cos^2(theta),
                // which leaves a function linear there.
                let inv_c2 = 1.0 / (c * c);
                // The density of the visible offsets relative to the uniform one (1 for
                // falloff 0, exactly).
                let vis: Vec<f64> = (0..n)
                    .map(|j| (1.0 - falloff * rule.offset(j).powi(2)) / (1.0 - falloff / 3.0))
                    .collect();
                let a1: Vec<f64> = (0..n)
                    .map(|j| vis[j] * (1.0 - rule.f[j]).powi(2) * inv_c2)
                    .collect();
                let a2: Vec<f64> = (0..n).map(|j| a1[j] * rule.f[j]).collect();
                let r0: Vec<f64> = (0..n).map(|j| vis[j] * rule.f[j]).collect();
                let mut row = vec![[0.0; VALUES]; w];
                for k in 0..=n_p {
                    let wt = rule.weights(tl, k as f64 * dp, [true; 3]);
                    let e = &mut row[k + 1];
                    for j in 0..n {
                        e[0] += wt[0][j] * r0[j];
                        let (mut p1, mut p2) = (wt[1][j] * a1[j], wt[2][j] * a2[j]);
                        for m in 0..4 {
                            e[1 + m] += p1;
                            e[5 + m] += p2;
                            p1 *= u[j];
                            p2 *= u[j];
                        }
                    }
                }
                // Ghost columns: Nbar is even in phi about 0 and about pi.
                row[0] = row[2];
                row[n_p + 2] = row[n_p];
                row
            })
            .collect();
        let mut nodes = vec![[0.0; VALUES]; (n_t + 3) * w];
        for (i, row) in rows_built.into_iter().enumerate() {
            nodes[(i + 1) * w..(i + 2) * w].copy_from_slice(&row);
        }
        // Ghost rows: even in theta about 0; past pi/2, where the model is not defined, the
        // quadratic through the last three rows (R is linear in cos(theta) there, and so are
        // the scaled moments).
        for k in 0..w {
            nodes[k] = nodes[2 * w + k];
            let (a, b, c) = (
                nodes[(n_t + 1) * w + k],
                nodes[n_t * w + k],
                nodes[(n_t - 1) * w + k],
            );
            let mut g = [0.0; VALUES];
            for v in 0..VALUES {
                g[v] = 3.0 * a[v] - 3.0 * b[v] + c[v];
            }
            nodes[(n_t + 2) * w + k] = g;
        }
        FarFieldTable {
            n_t,
            n_p,
            inv_dt: 1.0 / dt,
            inv_dp: 1.0 / dp,
            nodes,
            x_c,
            x_w,
            eta,
            residual: ResidualTable::new(eta, cells.min(256)),
            built: (rows, cols, cells, falloff),
        }
    }

    /// The rows, columns and cells the table was built with, and its offset falloff
    /// ([`FarFieldTable::new_weighted`]).
    pub fn built_with(&self) -> (usize, usize, usize, f64) {
        self.built
    }

    /// Nbar_k (R, TT, TRT, residual) per channel at the view angle `theta` with sine `sr`,
    /// azimuth `phi`; lobes whose flag is false are left at 0.
    pub fn eval<const C: usize>(
        &self,
        theta: f64,
        sr: f64,
        phi: f64,
        sigma: &[f64; C],
        lobes: [bool; 4],
    ) -> [[f64; C]; 4] {
        let mut out = [[0.0; C]; 4];
        if lobes[0] || lobes[1] || lobes[2] {
            let e = self.interpolate(theta, phi);
            if lobes[0] {
                out[0] = [e[0].max(0.0); C];
            }
            // Exponent per unit sigma_a of the node x: 2 x / cos(theta_t) (TT), twice that
            // (TRT); cos(theta_t) >= sqrt(1 - 1/eta^2) > 0.
            let k = 2.0 / (1.0 - sr * sr / (self.eta * self.eta)).sqrt();
            // The stored moments are divided by cos^2(theta) (`new`).
            let c2 = (1.0 - sr * sr).max(0.0);
            for (lobe, first, p) in [(1, 1, 1.0), (2, 5, 2.0)] {
                if !lobes[lobe] {
                    continue;
                }
                let mu = [
                    e[first] * c2,
                    e[first + 1] * c2,
                    e[first + 2] * c2,
                    e[first + 3] * c2,
                ];
                let rule = gauss2(&mu);
                for c in 0..C {
                    let s = sigma[c].max(0.0) * p * k;
                    let mut acc = 0.0;
                    for &(u, w) in &rule {
                        let x = self.x_c + self.x_w * u;
                        acc += w * crate::sampling::exp_neg(-s * x);
                    }
                    out[lobe][c] = acc;
                }
            }
        }
        if lobes[3] {
            let cos_t = (1.0 - sr * sr).max(0.0).sqrt();
            for c in 0..C {
                out[3][c] = self.residual.eval(theta, cos_t, sigma[c]) / TAU;
            }
        }
        out
    }

    /// The Catmull-Rom interpolation of the node values at (|theta|, |phi|).
    #[inline]
    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
    fn interpolate(&self, theta: f64, phi: f64) -> [f64; VALUES] {
        let t = (theta.abs() * self.inv_dt).min(self.n_t as f64);
        let i = (t as usize).min(self.n_t - 1);
        let wt = catmull_rom(t - i as f64);
        let p = (crate::angles::wrap_angle(phi).abs() * self.inv_dp).min(self.n_p as f64);
        let k = (p as usize).min(self.n_p - 1);
        let wp = catmull_rom(p - k as f64);
        let w = self.n_p + 3;
        let mut out = [0.0; VALUES];
        for a in 0..4 {
            let row = &self.nodes[(i + a) * w + k..(i + a) * w + k + 4];
            let mut r = [0.0; VALUES];
            for b in 0..4 {
                for v in 0..VALUES {
                    r[v] += wp[b] * row[b][v];
                }
            }
            for v in 0..VALUES {
                out[v] += wt[a] * r[v];
            }
        }
        out
    }
}

/// Catmull-Rom weights of the nodes -1, 0, 1, 2 at t in [0, 1].
#[inline]
fn catmull_rom(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// The 2-point Gauss rule [(node, weight); 2] of a measure on [-1, 1] from its moments
/// mu_0 .. mu_3: with mean m, variance v and third central moment k, the nodes are
/// m + (k/v -+ sqrt(k^2/v^2 + 4 v)) / 2 (the roots of the orthogonal polynomial
/// y^2 - (k/v) y - v of the centred variable) and the weights y_2 / (y_2 - y_1),
/// -y_1 / (y_2 - y_1), both positive because the roots have opposite signs. A measure with
/// mu_0 <= 0 (interpolation undershoot in a lobe's tail) gives no weight; one with (nearly)
/// no spread gives its mean with all the weight. Nodes are clamped into [-1, 1], where the
/// moments of an interpolated table may put them a little outside.
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` is true for NaN too, on purpose
pub fn gauss2(mu: &[f64; 4]) -> [(f64, f64); 2] {
    if !(mu[0] > 0.0) {
        return [(0.0, 0.0); 2];
    }
    let inv = 1.0 / mu[0];
    let m = mu[1] * inv;
    let m2 = mu[2] * inv;
    let v = m2 - m * m;
    // Below 1e-12 the variance is rounding (a single-point measure) or undershoot.
    if !(v > 1e-12) {
        return [(m.clamp(-1.0, 1.0), mu[0]), (0.0, 0.0)];
    }
    let k = mu[3] * inv - 3.0 * m * m2 + 2.0 * m * m * m;
    let a = k / v;
    let disc = (a * a + 4.0 * v).sqrt();
    let (y1, y2) = (0.5 * (a - disc), 0.5 * (a + disc));
    let p1 = y2 / (y2 - y1);
    [
        ((m + y1).clamp(-1.0, 1.0), mu[0] * p1),
        ((m + y2).clamp(-1.0, 1.0), mu[0] * (1.0 - p1)),
    ]
}

/// The residual lobe's h-average R(theta, sigma_a) = 1/2 int A_3 dh (module doc), stored as
/// ln(R / cos(theta)) - shift: R vanishes like 1 - F ~ cos(theta) at grazing views, and the
/// ratio has a finite, smooth limit there (the last row is evaluated 1e-7 rad before pi/2),
/// so the rows can be blended in logs; the shift (the largest value) makes every stored
/// value <= 0 for the fast exp.
#[derive(Clone, Debug)]
struct ResidualTable {
    rows: usize,
    inv_dt: f64,
    /// e^shift.
    scale: f64,
    /// ln(R / cos theta) - shift per row on the sigma_a nodes sigma_k = SIGMA_MAX (k / COLS)^2,
    /// k = 0 ..= COLS, and its Fritsch-Carlson slopes in the node index.
    ln_r: Vec<f64>,
    slope: Vec<f64>,
}

impl ResidualTable {
    const ROWS: usize = 90;
    const COLS: usize = 64;
    const SIGMA_MAX: f64 = 64.0;

    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
    fn new(eta: f64, cells: usize) -> ResidualTable {
        let rows = Self::ROWS;
        let cols = Self::COLS;
        let dt = FRAC_PI_2 / rows as f64;
        let mut ln_r = vec![0.0; (rows + 1) * (cols + 1)];
        for i in 0..=rows {
            let theta = if i == rows {
                FRAC_PI_2 - 1e-7
            } else {
                i as f64 * dt
            };
            let (s, c) = theta.sin_cos();
            let rule = CellRule::new(&Section::new(eta, s, c), cells);
            let tau = rule.measure();
            let row = &mut ln_r[i * (cols + 1)..(i + 1) * (cols + 1)];
            for (k, v) in row.iter_mut().enumerate() {
                let sigma = Self::SIGMA_MAX * (k as f64 / cols as f64).powi(2);
                let mut r = 0.0;
                for j in 0..rule.nodes() {
                    let t = attenuation::transmittance(sigma, rule.len[j]);
                    r += tau[j] * attenuation::from_fresnel_and_transmittance(rule.f[j], t)[3];
                }
                // The floor keeps the log finite where the residual underflows (black hair
                // at the largest sigma_a node); 1e-300 is 0 for every use of R.
                *v = (r / c).max(1e-300).ln();
            }
        }
        let shift = ln_r.iter().cloned().fold(f64::MIN, f64::max);
        ln_r.iter_mut().for_each(|v| *v -= shift);
        let mut slope = vec![0.0; (rows + 1) * (cols + 1)];
        for i in 0..=rows {
            let row = &ln_r[i * (cols + 1)..(i + 1) * (cols + 1)];
            let sl =
                crate::monotone::slopes_uniform(row, 1.0, crate::monotone::EndSlope::ThreePoint);
            slope[i * (cols + 1)..(i + 1) * (cols + 1)].copy_from_slice(&sl);
        }
        ResidualTable {
            rows,
            inv_dt: 1.0 / dt,
            scale: shift.exp(),
            ln_r,
            slope,
        }
    }

    /// ln(R / cos theta) - shift on row i at sigma_a (>= 0): monotone cubic Hermite in the
    /// node index k = COLS sqrt(sigma_a / SIGMA_MAX), beyond the last node linear in sigma_a
    /// with the end slope (ln R of black hair falls linearly in sigma_a).
    #[inline]
    fn row(&self, i: usize, sigma: f64, x: f64) -> f64 {
        let cols = Self::COLS;
        let base = i * (cols + 1);
        if x >= cols as f64 {
            // d ln R / d sigma at the end: (d ln R / dk) (dk / d sigma), dk/dsigma =
            // COLS^2 / (2 SIGMA_MAX k) at k = COLS.
            let d = self.slope[base + cols] * cols as f64 / (2.0 * Self::SIGMA_MAX);
            self.ln_r[base + cols] + d.min(0.0) * (sigma - Self::SIGMA_MAX)
        } else {
            let k = x as usize;
            let t = x - k as f64;
            let (y0, y1) = (self.ln_r[base + k], self.ln_r[base + k + 1]);
            let (m0, m1) = (self.slope[base + k], self.slope[base + k + 1]);
            let t2 = t * t;
            let t3 = t2 * t;
            (2.0 * t3 - 3.0 * t2 + 1.0) * y0
                + (t3 - 2.0 * t2 + t) * m0
                + (-2.0 * t3 + 3.0 * t2) * y1
                + (t3 - t2) * m1
        }
    }

    /// R(theta, sigma_a) at the view angle |`theta`| with cosine `cos_t`: the two rows about
    /// it blended linearly in logs (a positive blend of functions non-increasing in sigma_a).
    #[inline]
    fn eval(&self, theta: f64, cos_t: f64, sigma: f64) -> f64 {
        let sigma = if sigma > 0.0 { sigma } else { 0.0 };
        let t = (theta.abs() * self.inv_dt).min(self.rows as f64);
        let i = (t as usize).min(self.rows - 1);
        let f = t - i as f64;
        let x = Self::COLS as f64 * (sigma / Self::SIGMA_MAX).sqrt();
        let l = (1.0 - f) * self.row(i, sigma, x) + f * self.row(i + 1, sigma, x);
        cos_t * self.scale * crate::sampling::exp_neg(l)
    }
}
