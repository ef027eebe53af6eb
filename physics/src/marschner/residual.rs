//! The residual lobe of the paths p >= 3: its h-average by 16-point Gauss-Legendre quadrature and
//! the (theta_d, sigma_a) table that looks it up (module doc of [`super`], "Residual lobe").
use super::section::Section;
use std::f64::consts::FRAC_PI_2;

/// Gauss-Legendre rule on gamma in [0, pi/2] (nodes, weights), 16 points: the h-average of the
/// residual lobe's attenuation, a smooth function of gamma (no roots, no caustic) that turns
/// steeply only where the Fresnel factor rises toward grazing gamma (8 points were 7.5 % off
/// there, 12 points 0.6 %, 16 points 5e-5). Checked against a 4000-point midpoint rule in
/// `residual_rule_is_accurate`.
pub(super) const RESIDUAL_GL: [(f64, f64); 16] = {
    pub(super) const X: [f64; 8] = [
        0.095_012_509_837_637_44,
        0.281_603_550_779_258_9,
        0.458_016_777_657_227_4,
        0.617_876_244_402_643_8,
        0.755_404_408_355_003,
        0.865_631_202_387_831_8,
        0.944_575_023_073_232_6,
        0.989_400_934_991_649_9,
    ];
    pub(super) const W: [f64; 8] = [
        0.189_450_610_455_068_47,
        0.182_603_415_044_923_6,
        0.169_156_519_395_002_42,
        0.149_595_988_816_576_82,
        0.124_628_971_255_533_95,
        0.095_158_511_682_492_9,
        0.062_253_523_938_647_776,
        0.027_152_459_411_751_85,
    ];
    let q = FRAC_PI_2 / 2.0;
    let mut out = [(0.0, 0.0); 16];
    let mut i = 0;
    while i < 8 {
        out[2 * i] = (q * (1.0 - X[i]), q * W[i]);
        out[2 * i + 1] = (q * (1.0 + X[i]), q * W[i]);
        i += 1;
    }
    out
};

impl Section {
    /// The h-average of the residual attenuation, 1/2 int_{-1}^{1} A_res(h) dh with
    /// A_res = sum_{p >= 3} (1-F)^2 F^(p-1) T^p = (1-F)^2 F^2 T^3 / (1 - F T) (module doc,
    /// "Residual lobe"), per channel. Even in h, so int_0^{pi/2} A_res(sin g) cos g dg.
    #[inline]
    pub(super) fn residual_mean<const C: usize>(&self, sigma: &[f64; C]) -> [f64; C] {
        residual_sum(&self.residual_nodes(), sigma)
    }

    /// Per node of [`RESIDUAL_GL`]: the sigma_a-free factor (1-F)^2 F^2 w cos(gamma), F and the
    /// chord length.
    #[inline]
    pub(super) fn residual_nodes(&self) -> [(f64, f64, f64); 16] {
        let mut out = [(0.0, 0.0, 0.0); 16];
        for (o, &(g, w)) in out.iter_mut().zip(RESIDUAL_GL.iter()) {
            let (sg, cg) = g.sin_cos();
            let f = self.fresnel(cg);
            *o = ((1.0 - f) * (1.0 - f) * f * f * w * cg, f, self.chord(sg));
        }
        out
    }
}

/// The residual h-average from its nodes ([`Section::residual_nodes`]), per channel.
#[inline]
pub(super) fn residual_sum<const C: usize>(
    nodes: &[(f64, f64, f64); 16],
    sigma: &[f64; C],
) -> [f64; C] {
    let mut out = [0.0; C];
    for &(geo, f, len) in nodes.iter() {
        for (o, s) in out.iter_mut().zip(sigma) {
            let t = (-s * len).exp();
            // F T < 1 always (F < 1 for |gamma| < pi/2 off grazing theta_d, T <= 1); the
            // floor guards F -> 1 at theta_d = +-pi/2 with sigma_a = 0, where (1-F)^2
            // vanishes faster than 1 - F T.
            *o += geo * t * t * t / (1.0 - f * t).max(1e-300);
        }
    }
    out
}

/// The residual lobe's h-average R(theta_d, sigma_a) = 1/2 int A_res(h) dh tabulated once per model
/// (docs/reference.md, "Dual scattering": a precomputed table where the physics allows; R is smooth in
/// both arguments, even in theta_d, and has no roots or caustics), as ln R on nodes uniform in
/// |theta_d| over [0, TD_MAX] and in v = ln(1 + sigma_a / SIGMA_0) over [0, ln(1 + SIGMA_MAX /
/// SIGMA_0)], bicubic Catmull-Rom. Why these variables: near grazing gamma F -> 1 and the
/// factor 1/(1 - F T) makes R fall on a sigma_a scale of (1 - F)/chord ~ 0.01 at small
/// sigma_a, while for large sigma_a ln R falls linearly in sigma_a; v resolves the first and
/// ln R makes the second smooth (a relative error of ln R's interpolation is a relative error
/// of R). Ghost nodes: the mirror image before theta_d = 0 (R is even), a quadratic
/// extrapolation before v = 0, two computed nodes after each end. The nodes are the direct
/// 16-point quadrature's values (`Section::residual_mean`). Outside the domain (|theta_d| >
/// TD_MAX or sigma_a > SIGMA_MAX) the model uses the direct quadrature. Error bound (test
/// `residual_table_matches_the_quadrature`, over the whole domain at 4 x 4 points per cell,
/// eta 1.3, 1.55, 2): |R_table - R| <= 1e-4 R(theta_d, 0) everywhere and <= 1e-3 R where
/// R >= 1e-6 R(theta_d, 0). TD_MAX = 1.3 (74.5 deg): closer to grazing the Fresnel factor of
/// the outer nodes steepens R in theta_d beyond what 48 rows resolve (1.5 gave 4.5e-3).
#[derive(Clone, Debug)]
pub(super) struct ResidualTable {
    /// ln R, rows (theta_d) x cols (v) with the ghost nodes: (N_TD + 4) x (N_V + 4), row-major.
    pub(super) values: Vec<f64>,
}

impl ResidualTable {
    pub(super) const TD_MAX: f64 = 1.3;
    pub(super) const N_TD: usize = 48;
    pub(super) const SIGMA_0: f64 = 0.01;
    pub(super) const SIGMA_MAX: f64 = 100.0;
    pub(super) const N_V: usize = 80;
    pub(super) const COLS: usize = Self::N_V + 4;
    /// The error bound over the domain, asserted by the test: |R_table - R| <= BOUND_ABS
    /// R(theta_d, 0) everywhere (measured 4.6e-5), and <= BOUND_REL R where R >= 1e-6
    /// R(theta_d, 0) (measured 4.1e-4).
    #[cfg(test)]
    pub(super) const BOUND_ABS: f64 = 1e-4;
    #[cfg(test)]
    pub(super) const BOUND_REL: f64 = 1e-3;

    pub(super) fn v_max() -> f64 {
        (Self::SIGMA_MAX / Self::SIGMA_0).ln_1p()
    }

    pub(super) fn build(eta: f64) -> ResidualTable {
        let h_td = Self::TD_MAX / Self::N_TD as f64;
        let h_v = Self::v_max() / Self::N_V as f64;
        let mut values = Vec::with_capacity((Self::N_TD + 4) * Self::COLS);
        let sigmas: Vec<f64> = (1..Self::COLS)
            .map(|j| Self::SIGMA_0 * ((j - 1) as f64 * h_v).exp_m1())
            .collect();
        for i in 0..Self::N_TD + 4 {
            let td = ((i as f64 - 1.0) * h_td).abs().min(FRAC_PI_2);
            let nodes = Section::new(eta, td).residual_nodes();
            let row: Vec<f64> = sigmas
                .iter()
                .map(|&s| residual_sum(&nodes, &[s])[0].max(1e-300).ln())
                .collect();
            values.push(3.0 * row[0] - 3.0 * row[1] + row[2]);
            values.extend_from_slice(&row);
        }
        ResidualTable { values }
    }

    /// R at (|theta_d|, sigma_a >= 0) per channel, or None outside the domain.
    #[inline]
    pub(super) fn lookup<const C: usize>(
        &self,
        theta_d: f64,
        sigma: &[f64; C],
    ) -> Option<[f64; C]> {
        let td = theta_d.abs();
        if td.is_nan()
            || td > Self::TD_MAX
            || sigma.iter().any(|&s| s.is_nan() || s > Self::SIGMA_MAX)
        {
            return None;
        }
        let u = td * (Self::N_TD as f64 / Self::TD_MAX);
        let i0 = (u as usize).min(Self::N_TD);
        let wi = catmull_rom(u - i0 as f64);
        let inv_h_v = Self::N_V as f64 / Self::v_max();
        let mut out = [0.0; C];
        for (o, &s) in out.iter_mut().zip(sigma) {
            let v = (s.max(0.0) / Self::SIGMA_0).ln_1p() * inv_h_v;
            let j0 = (v as usize).min(Self::N_V);
            let wj = catmull_rom(v - j0 as f64);
            let mut acc = 0.0;
            for (a, &w_a) in wi.iter().enumerate() {
                let row = &self.values[(i0 + a) * Self::COLS + j0..][..4];
                acc += w_a * (wj[0] * row[0] + wj[1] * row[1] + wj[2] * row[2] + wj[3] * row[3]);
            }
            *o = acc.exp();
        }
        Some(out)
    }
}

/// Catmull-Rom weights of the four nodes around t in [0, 1] (from the node before to the
/// second after).
#[inline]
pub(super) fn catmull_rom(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}
