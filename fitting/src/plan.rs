//! The fit planner: what a fit can leave out, decided from the spec
//! and the photo before the fit, and applied through the fitter's existing inputs (the spec and
//! the [`PixelPhysics`] it tabulates).
//!
//! * **Regions with no pixels**: a region whose area holds no usable pixel (outside the photo's
//!   hair, all clipped) cannot be fitted; the fitter would stop with an error. The plan drops it
//!   (and says so) and fits the others.
//! * **Knots outside the observed t-range**: a knot farther than half a knot spacing from the
//!   t-range the region's pixels cover only follows its neighbours (the fitter warns). The plan
//!   moves the region's root and tip points to the ends of its observed range, so the same
//!   number of knots (fewer when every region is partial: as many as were identifiable) spans
//!   what the photo shows; [`FitPlan::map_back`] returns the knots to the strand's t.
//! * **Global multiple scattering of very dark hair** ([`CutPhysics`]): in the surrogate's deep
//!   layers (n >= 1 fibres toward the light) the light arrives only through other fibres, with
//!   Zinke's transmittance d_f a_f^n. Where that is below [`DEEP_CUT`] in every channel (dark
//!   sigma_a, or many fibres) the table entry is 0 instead of an evaluation of the model.
//!   Off by default: `melanin bench` measures no saving from it (the light tables take a few
//!   ms of a fit), and the plan says so; the bench still measures it.
//!
//! TT under front light, a render-side skip (`DualScattering::direct_lobes`), is not a
//! fit-side option: the fitter evaluates the model only to build its surrogate tables (a few ms
//! of a fit, where the deep-layer cut above saves nothing measurable), so leaving a lobe out
//! would save nothing and bias the fit. `melanin bench` measures the time and the error of
//! every skip here.
use crate::binning::t_of;
use crate::fit::FitState;
use crate::photo::Photo;
use crate::physics::RenderPhysics;
use crate::spec::{region_pixels, FitSpec, SpecError};
use crate::surrogate::PixelPhysics;
use glam::DVec3;
use melanin_physics::marschner::FiberAngles;

/// Deep-layer transmittance below which the layer's response is left at 0: the response is then
/// at most DEEP_CUT times the largest spread lobe (a few per steradian), against a lit layer's
/// R lobe of 0.05 to 0.5 per steradian.
pub const DEEP_CUT: f64 = 1e-4;

/// What the planner may change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitPlanOptions {
    pub drop_empty_regions: bool,
    pub remap_knots: bool,
    pub deep_cut: bool,
}

impl Default for FitPlanOptions {
    fn default() -> Self {
        // The deep-layer cut is off by default: `melanin bench` measures no saving from it (the
        // light tables it thins take a few ms of a fit), and a skip that saves nothing only
        // adds error.
        FitPlanOptions {
            drop_empty_regions: true,
            remap_knots: true,
            deep_cut: false,
        }
    }
}

/// The plan of a fit.
#[derive(Clone, Debug)]
pub struct FitPlan {
    /// The spec to fit: regions dropped, root and tip points moved, knots.
    pub spec: FitSpec,
    /// Dropped regions: (name, why).
    pub dropped: Vec<(String, String)>,
    /// Per region of `spec`: the t-range of the original root -> tip that the fit's [0, 1]
    /// covers ((0, 1) when unchanged).
    pub t_map: Vec<(f64, f64)>,
    /// Observed t-range per region of `spec`, on the original root -> tip.
    pub observed: Vec<(f64, f64)>,
    /// Knots before and after.
    pub knots_before: usize,
    pub knots: usize,
    /// Unidentifiable knots of the original spec, per region of `spec`.
    pub unidentifiable: Vec<usize>,
    pub deep_cut: Option<f64>,
}

/// The fitter's rule for an identifiable knot (fit/warnings.rs): within half a spacing of the
/// observed range.
fn identifiable(k: usize, knots: usize, t0: f64, t1: f64) -> bool {
    if knots <= 1 {
        return true;
    }
    let h = 0.5 / (knots - 1) as f64;
    let t = k as f64 / (knots - 1) as f64;
    t >= t0 - h && t <= t1 + h
}

/// Plans a fit of `spec` to `photo`.
pub fn plan_fit(
    spec: &FitSpec,
    photo: &Photo,
    opts: &FitPlanOptions,
) -> Result<FitPlan, SpecError> {
    spec.check_against(photo)?;
    let mut out = spec.clone();
    out.regions.clear();
    let mut dropped = Vec::new();
    let mut observed = Vec::new();
    let w = photo.width;
    for reg in &spec.regions {
        // One region at a time: the fitter refuses a region without usable pixels ("every one
        // of its pixels is clipped", "empty region"); other errors (an unreadable mask) stay
        // errors.
        let one = FitSpec {
            regions: vec![reg.clone()],
            ..spec.clone()
        };
        let p = match region_pixels(&one, photo) {
            Ok(mut v) => v.remove(0),
            Err(e)
                if opts.drop_empty_regions
                    && (e.0.contains("clipped") || e.0.contains("empty region")) =>
            {
                let why =
                    e.0.split_once(": ")
                        .map_or(e.0.clone(), |(_, m)| m.to_string());
                dropped.push((reg.name.clone(), why));
                continue;
            }
            Err(e) => return Err(e),
        };
        let (mut t0, mut t1) = (1.0f64, 0.0f64);
        for &i in &p.pixels {
            let t = t_of(
                reg.root,
                reg.tip,
                (i as usize % w) as f64 + 0.5,
                (i as usize / w) as f64 + 0.5,
            );
            t0 = t0.min(t);
            t1 = t1.max(t);
        }
        observed.push((t0, t1.max(t0)));
        out.regions.push(reg.clone());
    }
    if out.regions.is_empty() {
        return Err(SpecError("plan: no region has a usable pixel".into()));
    }
    let k = spec.knots;
    let unidentifiable: Vec<usize> = observed
        .iter()
        .map(|&(a, b)| (0..k).filter(|&j| !identifiable(j, k, a, b)).count())
        .collect();
    let mut t_map = vec![(0.0, 1.0); out.regions.len()];
    let mut knots = k;
    if opts.remap_knots && k > 1 && unidentifiable.iter().any(|&u| u > 0) {
        for (r, reg) in out.regions.iter_mut().enumerate() {
            let (a, b) = observed[r];
            // Leave a region alone when its range is a sliver (the fit holds one value there).
            if unidentifiable[r] == 0 || b - a < 1e-3 {
                continue;
            }
            let (root, tip) = (reg.root, reg.tip);
            let at = |t: f64| {
                [
                    root[0] + t * (tip[0] - root[0]),
                    root[1] + t * (tip[1] - root[1]),
                ]
            };
            // Root and tip must stay at least 1 px apart (spec rule).
            if ((tip[0] - root[0]) * (b - a)).hypot((tip[1] - root[1]) * (b - a)) < 1.0 {
                continue;
            }
            reg.root = at(a);
            reg.tip = at(b);
            t_map[r] = (a, b);
        }
        if unidentifiable.iter().all(|&u| u > 0) {
            knots = unidentifiable
                .iter()
                .map(|&u| k - u)
                .max()
                .unwrap_or(k)
                .max(1);
        }
        out.knots = knots;
    }
    Ok(FitPlan {
        spec: out,
        dropped,
        t_map,
        observed,
        knots_before: k,
        knots,
        unidentifiable,
        deep_cut: opts.deep_cut.then_some(DEEP_CUT),
    })
}

impl FitPlan {
    /// True when the plan changes nothing but the physics cut.
    pub fn spec_unchanged(&self) -> bool {
        self.dropped.is_empty()
            && self.knots == self.knots_before
            && self.t_map.iter().all(|&m| m == (0.0, 1.0))
    }

    /// Returns the fitted knots (and observed t-ranges) to the original strand t.
    pub fn map_back(&self, state: &mut FitState) {
        for (r, reg) in state.regions.iter_mut().enumerate() {
            let (a, b) = self.t_map[r];
            if (a, b) == (0.0, 1.0) {
                continue;
            }
            for t in &mut reg.knots_t {
                *t = a + *t * (b - a);
            }
            reg.t_min = a + reg.t_min * (b - a);
            reg.t_max = a + reg.t_max * (b - a);
        }
    }

    /// The decisions in words (`--explain`): each skip or keep, why, the error bound it stays
    /// within and the estimated saving. [`PlannedFit`] runs exactly this plan.
    pub fn explain(&self) -> String {
        let mut s = String::from("fit plan:\n");
        for (n, why) in &self.dropped {
            s += &format!(
                "  skip region \"{n}\": {why}; error bound 0 for the other regions (each region's melanin is fitted from its own pixels); saving: the fit runs instead of stopping with an error\n"
            );
        }
        for (r, reg) in self.spec.regions.iter().enumerate() {
            let (a, b) = self.observed[r];
            let u = self.unidentifiable[r];
            if self.t_map[r] != (0.0, 1.0) {
                s += &format!(
                    "  skip knots outside the observed t-range of region \"{}\": observed t in [{a:.2}, {b:.2}], {u} of {} knots lie beyond half a knot spacing of it; its {} knots now span the observed range (root and tip moved, knots mapped back to the strand's t in the result); error bound: none on the observed range (the photo does not constrain the curve beyond it, where the result holds the end values)\n",
                    reg.name, self.knots_before, self.knots
                );
            } else {
                s += &format!("  keep all {} knots of region \"{}\": observed t in [{a:.2}, {b:.2}], every knot identifiable\n", self.knots_before, reg.name);
            }
        }
        if self.knots != self.knots_before {
            s += &format!(
                "  knots per curve {} -> {} (every region is partial): {} fewer parameters per curve for the solver and the uncertainty\n",
                self.knots_before,
                self.knots,
                self.knots_before - self.knots
            );
        }
        if let Some(e) = self.deep_cut {
            s += &format!(
                "  skip global multiple scattering of very dark hair in the surrogate: deep layers (n >= 1 fibres toward the light) left at 0 where d_f a_f^n < {e:.0e} in every channel; error bound: such an entry is below {e:.0e} of the largest spread lobe (a lit layer's R lobe is 0.05 to 0.5 per sr); est. saving: within the timing noise (melanin bench)\n"
            );
        } else {
            s += &format!(
                "  keep global multiple scattering of very dark hair in the surrogate: its deep layers where d_f a_f^n < {DEEP_CUT:.0e} are negligible, but leaving them out saves no measurable time (melanin bench: the light tables take a few ms of a fit)\n"
            );
        }
        s
    }
}

/// A fit run through its plan (`melanin fit --explain`, `melanin bench`): the plan's spec and
/// physics for `run_fit`, and [`PlannedFit::finish`] to return the result to the original
/// strand t. Whatever [`FitPlan::explain`] prints is what this runs.
pub struct PlannedFit<'a> {
    pub plan: FitPlan,
    inner: &'a RenderPhysics,
    cut: Option<CutPhysics<'a>>,
}

impl<'a> PlannedFit<'a> {
    /// Plans the fit of `spec` to `photo` (see [`plan_fit`]).
    pub fn new(
        spec: &FitSpec,
        photo: &Photo,
        physics: &'a RenderPhysics,
        opts: &FitPlanOptions,
    ) -> Result<PlannedFit<'a>, SpecError> {
        let plan = plan_fit(spec, photo, opts)?;
        let cut = plan.deep_cut.map(|eps| CutPhysics {
            inner: physics,
            eps,
        });
        Ok(PlannedFit {
            plan,
            inner: physics,
            cut,
        })
    }
    /// The spec to fit.
    pub fn spec(&self) -> &FitSpec {
        &self.plan.spec
    }
    /// The physics to fit with (the deep-layer cut when planned).
    pub fn physics(&self) -> &dyn PixelPhysics {
        match &self.cut {
            Some(c) => c,
            None => self.inner,
        }
    }
    /// Maps the fitted knots back to the original strand t.
    pub fn finish(&self, state: &mut FitState) {
        self.plan.map_back(state);
    }
}

/// The fitter's physics with the deep-layer cut of the module doc.
pub struct CutPhysics<'a> {
    pub inner: &'a RenderPhysics,
    pub eps: f64,
}

impl CutPhysics<'_> {
    /// True when every channel's transmittance through `n` fibres is below eps.
    fn negligible(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: &[f64], n: f64) -> bool {
        if n.is_nan() || n < 1.0 {
            return false;
        }
        let ds = &self.inner.dual;
        let a = FiberAngles::from_directions(wi, wo, tangent);
        sigma_a
            .iter()
            .all(|&s| ds.d_f * ds.table.averages(a.theta_i, s).a_f.powf(n) < self.eps)
    }
}

impl PixelPhysics for CutPhysics<'_> {
    fn shade(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: f64, n_fibres: f64) -> f64 {
        if self.negligible(wi, wo, tangent, &[sigma_a], n_fibres) {
            return 0.0;
        }
        self.inner.shade(wi, wo, tangent, sigma_a, n_fibres)
    }
    fn shade3(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> [f64; 3] {
        if self.negligible(wi, wo, tangent, &sigma_a, n_fibres) {
            return [0.0; 3];
        }
        self.inner.shade3(wi, wo, tangent, sigma_a, n_fibres)
    }
    fn shade_r(&self, wi: DVec3, wo: DVec3, tangent: DVec3) -> f64 {
        self.inner.shade_r(wi, wo, tangent)
    }
}

/// A fitted curve at t, linear between knots at arbitrary t (constant beyond the ends).
pub fn curve_at(knots_t: &[f64], values: &[f64], t: f64) -> f64 {
    if values.len() == 1 || t <= knots_t[0] {
        return values[0];
    }
    for i in 1..knots_t.len() {
        if t <= knots_t[i] {
            let u = (t - knots_t[i - 1]) / (knots_t[i] - knots_t[i - 1]).max(1e-12);
            return values[i - 1] + u * (values[i] - values[i - 1]);
        }
    }
    values[values.len() - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use melanin_physics::fiber::FiberParams;

    #[test]
    fn identifiable_follows_the_fitters_half_spacing_rule() {
        // 4 knots at 0, 1/3, 2/3, 1 (half spacing 1/6); observed [0, 0.5].
        let ok: Vec<bool> = (0..4).map(|k| identifiable(k, 4, 0.0, 0.5)).collect();
        assert_eq!(ok, vec![true, true, true, false]);
        assert!(identifiable(0, 1, 0.4, 0.5));
    }

    #[test]
    fn curve_at_interpolates_between_uneven_knots() {
        let t = [0.2, 0.4, 1.0];
        let v = [0.1, 0.3, 0.0];
        assert_eq!(curve_at(&t, &v, 0.0), 0.1);
        assert!((curve_at(&t, &v, 0.3) - 0.2).abs() < 1e-12);
        assert!((curve_at(&t, &v, 0.7) - 0.15).abs() < 1e-12);
        assert_eq!(curve_at(&t, &v, 1.5), 0.0);
    }

    #[test]
    fn deep_cut_zeroes_only_where_transmittance_is_negligible() {
        let ph = RenderPhysics::with_resolution(
            FiberParams::default(),
            melanin_physics::dual_scattering::TableResolution {
                n_theta: 31,
                n_sigma: 24,
                n_theta_d: 16,
                n_phi: 40,
                n_window: 10,
                n_theta_r: 90,
                ..Default::default()
            },
        );
        let cut = CutPhysics {
            inner: &ph,
            eps: DEEP_CUT,
        };
        let wi = DVec3::new(0.3, 0.5, 0.81).normalize();
        let u = DVec3::new(0.0, -1.0, 0.0);
        // Lit layer and light hair: untouched.
        for (s, n) in [
            ([0.2, 0.4, 0.8], 0.0),
            ([0.2, 0.4, 0.8], 2.0),
            ([60.0, 60.0, 60.0], 0.0),
        ] {
            assert_eq!(
                cut.shade3(wi, DVec3::Z, u, s, n),
                ph.shade3(wi, DVec3::Z, u, s, n)
            );
        }
        // Black hair behind 3 fibres: cut, and the full model agrees it is negligible.
        let s = [30.0, 50.0, 79.0];
        assert_eq!(cut.shade3(wi, DVec3::Z, u, s, 3.0), [0.0; 3]);
        let full = ph.shade3(wi, DVec3::Z, u, s, 3.0);
        let lit = ph.shade3(wi, DVec3::Z, u, s, 0.0);
        for c in 0..3 {
            assert!(full[c] <= 1e-3 * lit[c], "{full:?} vs lit {lit:?}");
        }
    }
    #[test]
    fn plan_drops_clipped_regions_and_moves_knots_into_the_observed_range() {
        // 40 x 100 photo; region "top" covers rows 0..40 of a root (y 0) -> tip (y 100) line,
        // region "gone" a clipped patch.
        let (w, h) = (40usize, 100usize);
        let mut rgb = vec![[0.1f32; 3]; w * h];
        for y in 80..90 {
            for x in 0..10 {
                rgb[y * w + x] = [f32::NAN; 3];
            }
        }
        let photo = Photo::from_linear(w, h, rgb);
        let spec = FitSpec::from_json(
            r#"{"photo": "x.png", "light": {"direction": [0, 0, 1]}, "exposure": {"value": 1}, "knots": 4,
                "regions": [{"name": "top", "rects": [[10, 0, 20, 40]], "root": [20, 0], "tip": [20, 100]},
                            {"name": "gone", "rects": [[0, 80, 10, 10]], "root": [5, 80], "tip": [5, 90]}]}"#,
            std::path::Path::new(""),
            None,
        )
        .unwrap();
        let plan = plan_fit(&spec, &photo, &FitPlanOptions::default()).unwrap();
        assert_eq!(plan.dropped.len(), 1);
        assert_eq!(plan.dropped[0].0, "gone");
        assert_eq!(plan.spec.regions.len(), 1);
        let (a, b) = plan.observed[0];
        assert!(a < 0.01 && (b - 0.395).abs() < 0.01, "observed {a} {b}");
        // Knots 0, 1/3 identifiable (1/3 - 1/6 < 0.4), 2/3 and 1 not: 2 knots over [0, 0.395].
        assert_eq!(plan.unidentifiable, vec![2]);
        assert_eq!(plan.knots, 2);
        let r = &plan.spec.regions[0];
        assert!(
            (r.tip[1] - 100.0 * b).abs() < 1e-9 && (r.root[1] - 100.0 * a).abs() < 1e-9,
            "{:?} {:?}",
            r.root,
            r.tip
        );
        assert!(plan.explain().contains("skip region \"gone\""));
        // Without the drop the region's error is the fitter's.
        let e = plan_fit(
            &spec,
            &photo,
            &FitPlanOptions {
                drop_empty_regions: false,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.0.contains("clipped"), "{e}");
    }
}
