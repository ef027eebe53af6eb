//! Exports of a fit (`melanin-fit/1`) for other renderers: a Blender Python script that builds
//! Principled Hair BSDF materials, pbrt-v4 `hair` materials, Mitsuba 3 `hair` BSDFs.
//!
//! Every export starts with a header comment that states the units and conversions used, where
//! the fibre parameters came from and the fit's warnings. The conventions (docs/guide/export.md):
//!
//! * t runs along the strand, 0 at the root and 1 at the tip: Cycles' Hair Info Intercept (arc
//!   length over strand length);
//! * rho_e, rho_p are the fit's melanin amounts in [0, 1], piecewise linear in t between the knots
//!   and constant outside them (as `melanin render --params` reads them);
//! * sigma_a = 33 (rho_e^2 (0.419, 0.697, 1.37) + rho_p^2 (0.187, 0.4, 1.05)) per unit fibre
//!   RADIUS, linear RGB: the unit of Cycles, pbrt and Mitsuba 3 alike;
//! * the pigment concentrations of pbrt and Mitsuba are c = 33 rho^2 with the same two spectra,
//!   so they give the same sigma_a.
//!
//! Blender's node graph reproduces rho(t) exactly from Intercept. pbrt-v4 and Mitsuba 3 have no
//! texture coordinate that runs root to tip along a multi-segment curve (pbrt's u restarts in
//! every cubic segment; Mitsuba's v runs over all segments of a shape), so there a curve that
//! is not flat is carried as [`Piece`]s: one material per interval of t, for strands split at
//! the pieces' t.
//!
//! The FIT.json is read with [`melanin_render::scene::FitMelanin`], the reader of
//! `melanin render --params` (through [`melanin_physics::fit_file`], the curves' types the
//! fitter writes), so the exports see exactly the curves the renderer sees.

pub mod blender;
pub mod mitsuba;
pub mod pbrt;

use melanin_physics::absorption::{sigma_a_rho, to_pbrt, Melanin, Pbrt};
use melanin_physics::chiang::longitudinal::variance_from_roughness;
use melanin_physics::chiang::ChiangParams;
use melanin_physics::fiber_config::FiberConfig;
use melanin_render::scene::FitMelanin;
use melanin_render::strand_melanin::Curve;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A failed export: bad input (exit code 2 in the CLI) or a failed write (exit code 1). The
/// message names the file, key or value.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// The FIT.json or an option is at fault.
    #[error("{0}")]
    Input(String),
    /// The output could not be written (nothing was replaced).
    #[error("{0}")]
    Write(String),
}

/// The renderers there are exports for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// A Python script for Blender 3.4+ (Cycles' Principled Hair BSDF).
    Blender,
    /// pbrt-v4 scene text: `MakeNamedMaterial` blocks of type `hair`.
    Pbrt,
    /// Mitsuba 3 `hair` BSDFs as a Python dict (`mi.load_dict`) or as XML.
    Mitsuba,
}

impl Target {
    /// The names `--to` accepts, in the order of the enum.
    pub const NAMES: [&'static str; 3] = ["blender", "pbrt", "mitsuba"];

    /// The target's name as `--to` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Target::Blender => "blender",
            Target::Pbrt => "pbrt",
            Target::Mitsuba => "mitsuba",
        }
    }
}

impl std::str::FromStr for Target {
    type Err = ExportError;
    /// A name of [`Target::NAMES`]; any other is [`ExportError::Input`].
    fn from_str(s: &str) -> Result<Target, ExportError> {
        match s {
            "blender" => Ok(Target::Blender),
            "pbrt" => Ok(Target::Pbrt),
            "mitsuba" => Ok(Target::Mitsuba),
            other => Err(ExportError::Input(format!(
                "--to {other}: not an export target (valid: {})",
                Target::NAMES.join(", ")
            ))),
        }
    }
}

/// One scalp region of the fit: its melanin curves over t.
#[derive(Clone, Debug, PartialEq)]
pub struct FitRegion {
    pub name: String,
    /// rho_e(t), in [0, 1].
    pub eumelanin: Curve,
    /// rho_p(t), in [0, 1].
    pub pheomelanin: Curve,
}

impl FitRegion {
    /// The melanin amounts at t (clamped to [0, 1]), as `melanin render --params` evaluates them.
    pub fn melanin_at(&self, t: f64) -> Melanin {
        Melanin {
            eumelanin: self.eumelanin.eval(t),
            pheomelanin: self.pheomelanin.eval(t),
        }
    }
}

/// The fibre parameters the exports give to the renderers (all three take Chiang et al. 2016's
/// model under its pbrt names), and how they were obtained.
#[derive(Clone, Debug, PartialEq)]
pub struct RendererFibre {
    /// IOR, longitudinal roughness beta_m, azimuthal roughness beta_n, cuticle tilt alpha
    /// (radians; positive moves the R highlight toward the root in Cycles, pbrt and Mitsuba).
    pub params: ChiangParams,
    /// Header lines saying where the numbers come from (the fit's record, a mapping from the
    /// Marschner fibre, or defaults).
    pub notes: Vec<String>,
}

/// A fit as the exports read it.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportFit {
    /// The FIT.json read (named in headers and errors).
    pub path: PathBuf,
    /// The regions, sorted by name.
    pub regions: Vec<FitRegion>,
    pub fibre: RendererFibre,
    /// The fit's `warnings`, repeated in every header.
    pub warnings: Vec<String>,
}

impl ExportFit {
    /// Reads and parses a FIT.json.
    pub fn load(path: &Path) -> Result<ExportFit, ExportError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ExportError::Input(format!("{}: cannot read the fit: {e}", path.display()))
        })?;
        ExportFit::parse(&text, path)
    }

    /// Parses a FIT.json (`path` names it in errors). The melanin curves are read by
    /// [`FitMelanin::parse`] (schema `melanin-fit/1`, values in [0, 1], t increasing); besides
    /// them only the optional `fiber` and `warnings` keys are read. At least one region is
    /// required.
    pub fn parse(text: &str, path: &Path) -> Result<ExportFit, ExportError> {
        let at = |m: String| ExportError::Input(format!("{}: {m}", path.display()));
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            let hint = if ["NaN", "Infinity"].iter().any(|w| text.contains(w)) {
                " (NaN and Infinity are not JSON numbers)"
            } else {
                ""
            };
            at(format!("not valid JSON: {e}{hint}"))
        })?;
        let fit = FitMelanin::parse(text, path).map_err(|e| ExportError::Input(e.to_string()))?;
        if fit.regions.is_empty() {
            return Err(at(
                "\"regions\" is empty: the fit has no region to export".into()
            ));
        }
        let mut regions: Vec<FitRegion> = fit
            .regions
            .into_iter()
            .map(|(name, eumelanin, pheomelanin)| FitRegion {
                name,
                eumelanin,
                pheomelanin,
            })
            .collect();
        regions.sort_by(|a, b| a.name.cmp(&b.name));
        let config = match v.get("fiber") {
            None => None,
            Some(f) => Some(FiberConfig::from_json(f).map_err(|e| at(format!("fiber: {e}")))?),
        };
        let warnings = match v.get("warnings") {
            None => Vec::new(),
            Some(serde_json::Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, w)| {
                    w.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| at(format!("warnings[{i}] must be a string, got {w}")))
                })
                .collect::<Result<_, _>>()?,
            Some(other) => {
                return Err(at(format!(
                    "\"warnings\" must be an array of strings, got {other}"
                )))
            }
        };
        Ok(ExportFit {
            path: path.to_path_buf(),
            regions,
            fibre: renderer_fibre(config.as_ref()),
            warnings,
        })
    }

    /// The region called `name`, or an error listing the regions there are.
    pub fn region(&self, name: &str) -> Result<&FitRegion, ExportError> {
        self.regions.iter().find(|r| r.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.regions.iter().map(|r| r.name.as_str()).collect();
            ExportError::Input(format!(
                "{}: no region \"{name}\" (regions: {})",
                self.path.display(),
                names.join(", ")
            ))
        })
    }
}

/// Chiang's longitudinal roughness beta_m whose R-lobe standard deviation sqrt(v) equals
/// 2 beta_R (radians), the width of Marschner's R lobe in theta_i (docs/reference.md, "Parameter
/// mapping"); clamped to Chiang's range [0.01, 1]. v(beta_m) is increasing, so bisection.
pub fn beta_m_from_marschner(beta_r: f64) -> f64 {
    let target = 2.0 * beta_r;
    let width = |b: f64| variance_from_roughness(b).sqrt();
    if target.is_nan() || target <= width(0.01) {
        return 0.01;
    }
    if target >= width(1.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.01, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if width(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The Chiang parameters for the fit's fibre record (`None`: the fit carries none).
///
/// * Chiang: taken as they are.
/// * Marschner: IOR = eta; beta_m from beta_R by [`beta_m_from_marschner`]; alpha = -alpha_R
///   (Marschner's tilt has the opposite sign), clamped to Chiang's +-30 deg; beta_n 0.3, the
///   default, since Marschner's smooth fibre has no azimuthal roughness. The glint, caustic
///   and eccentricity parameters have no counterpart.
/// * None: Chiang's defaults (IOR 1.55, beta_m 0.3, beta_n 0.3, alpha 2 deg).
pub fn renderer_fibre(config: Option<&FiberConfig>) -> RendererFibre {
    let defaults = ChiangParams::default();
    match config {
        None => RendererFibre {
            params: defaults,
            notes: vec![
                "FIT.json has no \"fiber\" record (results written before fits recorded their fibre):".into(),
                "  Chiang 2016 defaults are used (the fibre of the bundled Cycles scenes).".into(),
            ],
        },
        Some(FiberConfig::Chiang(p)) => RendererFibre {
            params: *p,
            notes: vec!["The fit's own fibre: Chiang et al. 2016, the model of these renderers; parameters as fitted with.".into()],
        },
        Some(FiberConfig::Marschner(m)) => {
            let limit = 30f64.to_radians();
            let params = ChiangParams {
                eta: m.eta.clamp(1.0 + 1e-9, 4.0),
                // Six digits are more than the mapping means.
                beta_m: (beta_m_from_marschner(m.beta_r) * 1e6).round() / 1e6,
                beta_n: defaults.beta_n,
                alpha: (-m.alpha_r).clamp(-limit, limit),
                tilt_side: defaults.tilt_side,
            };
            RendererFibre {
                params,
                notes: vec![
                    format!(
                        "The fit used the Marschner 2003 fibre (eta {}, alpha_R {:.4} deg, beta_R {:.4} deg); these renderers",
                        fmt_num(m.eta),
                        m.alpha_r.to_degrees(),
                        m.beta_r.to_degrees()
                    ),
                    "  take Chiang 2016's, so its parameters are mapped (docs/reference.md, \"Parameter mapping\"):".into(),
                    "  beta_m from beta_R (d'Eon's sqrt(v) = 2 beta_R), alpha = -alpha_R, beta_n 0.3 (Marschner has".into(),
                    "  no azimuthal roughness); the glint, caustic and eccentricity parameters have no counterpart.".into(),
                    "  The melanin was fitted with another fibre: Marschner's loses energy that Chiang's keeps, so".into(),
                    "  light hair renders brighter here than in the fit's own re-render.".into(),
                ],
            }
        }
    }
}

/// An interval of t carried by one material where a renderer cannot vary melanin along a
/// strand: the curve's values at the interval's middle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// The interval [t0, t1] of t.
    pub t0: f64,
    pub t1: f64,
    /// rho_e and rho_p at (t0 + t1) / 2.
    pub melanin: Melanin,
    /// The largest |rho(t) - rho(middle)| over the interval and both pigments: how far the
    /// piece is from the curve, in melanin amounts.
    pub deviation: f64,
}

impl Piece {
    /// The piece's pbrt / Mitsuba concentrations, 33 rho^2.
    pub fn concentrations(&self) -> Pbrt {
        to_pbrt(self.melanin)
    }

    /// The piece's sigma_a, per unit fibre radius.
    pub fn sigma_a(&self) -> [f64; 3] {
        sigma_a_rho(self.melanin.eumelanin, self.melanin.pheomelanin)
    }
}

/// Smallest `--piece-tolerance` accepted: finer would split a strand into thousands of pieces.
pub const MIN_PIECE_TOLERANCE: f64 = 1e-3;

/// The default `--piece-tolerance`, in melanin amounts: a quarter to a half of a fit's
/// typical std (0.01 - 0.02).
pub const DEFAULT_PIECE_TOLERANCE: f64 = 0.005;

/// The pieces of a region's curves: the knots of both curves (and 0 and 1) cut [0, 1] into
/// intervals where both are linear; an interval over which rho changes by `d` (the larger of
/// the two pigments) is cut into ceil(d / (2 tolerance)) equal pieces, so every piece is within
/// `tolerance` of the curve; neighbouring pieces with equal values are merged (a flat curve is
/// one piece over [0, 1]).
pub fn pieces(region: &FitRegion, tolerance: f64) -> Vec<Piece> {
    let mut cuts: Vec<f64> = vec![0.0, 1.0];
    for c in [&region.eumelanin, &region.pheomelanin] {
        if let Curve::Linear(k) | Curve::MonotoneCubic(k) = c {
            cuts.extend(k.iter().map(|&(t, _)| t.clamp(0.0, 1.0)));
        }
    }
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    let mut out: Vec<Piece> = Vec::new();
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let change = [&region.eumelanin, &region.pheomelanin]
            .iter()
            .map(|c| (c.eval(b) - c.eval(a)).abs())
            .fold(0.0, f64::max);
        let n = ((change / (2.0 * tolerance)) - 1e-9).ceil().max(1.0) as usize;
        for i in 0..n {
            let t0 = a + (b - a) * i as f64 / n as f64;
            let t1 = if i + 1 == n {
                b
            } else {
                a + (b - a) * (i + 1) as f64 / n as f64
            };
            let m = region.melanin_at(0.5 * (t0 + t1));
            // Both curves are linear on [a, b]: the deviation is largest at the ends.
            let deviation = [t0, t1]
                .iter()
                .map(|&t| {
                    let r = region.melanin_at(t);
                    (r.eumelanin - m.eumelanin)
                        .abs()
                        .max((r.pheomelanin - m.pheomelanin).abs())
                })
                .fold(0.0, f64::max);
            match out.last_mut() {
                Some(last) if last.melanin == m && deviation == 0.0 && last.deviation == 0.0 => {
                    last.t1 = t1
                }
                _ => out.push(Piece {
                    t0,
                    t1,
                    melanin: m,
                    deviation,
                }),
            }
        }
    }
    out
}

/// How the exports are made, beyond the fit itself.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportOptions {
    /// Blender: objects to assign the materials to: (region, object name); a region of `None`
    /// means every region's material (into the object's material slots, in region order).
    pub objects: Vec<(Option<String>, String)>,
    /// Blender: use the "Melanin concentration" parametrisation (Melanin, Melanin Redness)
    /// instead of "Absorption coefficient".
    pub blender_melanin: bool,
    /// pbrt / Mitsuba: the largest deviation of a piece from the curve, in melanin amounts.
    pub piece_tolerance: f64,
    /// Mitsuba: XML instead of a Python dict.
    pub mitsuba_xml: bool,
}

impl Default for ExportOptions {
    fn default() -> ExportOptions {
        ExportOptions {
            objects: Vec::new(),
            blender_melanin: false,
            piece_tolerance: DEFAULT_PIECE_TOLERANCE,
            mitsuba_xml: false,
        }
    }
}

impl ExportOptions {
    /// Ok, or an error naming the option at fault: the tolerance in [MIN_PIECE_TOLERANCE, 1],
    /// object assignments to regions the fit has and to non-empty names.
    pub fn validate(&self, fit: &ExportFit) -> Result<(), ExportError> {
        let tol = self.piece_tolerance;
        if !(tol.is_finite() && (MIN_PIECE_TOLERANCE..=1.0).contains(&tol)) {
            return Err(ExportError::Input(format!(
                "--piece-tolerance {tol}: must be a melanin amount in [{MIN_PIECE_TOLERANCE}, 1]"
            )));
        }
        for (region, object) in &self.objects {
            if object.is_empty() {
                return Err(ExportError::Input(
                    "--object: the object name is empty".into(),
                ));
            }
            if let Some(r) = region {
                fit.region(r)?;
            }
        }
        Ok(())
    }
}

/// The export of `fit` for `target`, as text (the file's whole content).
pub fn export(
    fit: &ExportFit,
    target: Target,
    options: &ExportOptions,
) -> Result<String, ExportError> {
    options.validate(fit)?;
    Ok(match target {
        Target::Blender => blender::script(fit, options),
        Target::Pbrt => pbrt::scene_text(fit, options),
        Target::Mitsuba => mitsuba::bsdfs(fit, options),
    })
}

/// Writes `text` to `path` atomically (a temporary file beside it, then a rename): an existing
/// file is only ever replaced by a complete export.
pub fn write(path: &Path, text: &str) -> Result<(), ExportError> {
    melanin_render::atomic_file::write_bytes(path, text.as_bytes()).map_err(|e| {
        ExportError::Write(format!("{}: cannot write the export: {e}", path.display()))
    })
}

/// A number as the exports print it: the shortest text that reads back to the same f64.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0.0".into();
    }
    let s = format!("{v}");
    if s.contains('e') || s.contains('.') {
        s
    } else {
        s + ".0"
    }
}

/// `s` on one line: newlines and other control characters become spaces (header comments,
/// material names).
pub fn one_line(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

/// A material name made of letters, digits, `_`, `-` and `.` only: other characters become
/// `_` (pbrt's quoted strings and XML ids take it as is).
pub fn safe_name(s: &str) -> String {
    let n: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "_-.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if n.is_empty() {
        "_".into()
    } else {
        n
    }
}

/// `melanin_REGION` for every region, with a `_N` suffix where two regions' safe names collide.
pub fn material_names(fit: &ExportFit) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in &fit.regions {
        let base = format!("melanin_{}", safe_name(&r.name));
        let mut name = base.clone();
        let mut k = 2;
        while names.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        names.push(name);
    }
    names
}

/// The header every export starts with, as lines without a comment marker: source, units,
/// target-specific conversions (`conversions`), the fibre and its provenance, the fit's
/// warnings, and each region's knots with their sigma_a.
pub fn header_lines(fit: &ExportFit, target: Target, conversions: &[String]) -> Vec<String> {
    let p = &fit.fibre.params;
    let mut l: Vec<String> = vec![
        format!("melanin export for {} of {} (schema melanin-fit/1).", target.name(), one_line(&fit.path.display().to_string())),
        String::new(),
        "Units and conventions:".into(),
        "  t: along the strand, 0 at the root, 1 at the tip (Cycles' Hair Info Intercept: arc length / length).".into(),
        "  rho_e, rho_p: the fit's eumelanin and pheomelanin amounts in [0, 1], linear in t between the knots,".into(),
        "    constant outside them.".into(),
        "  sigma_a = 33 (rho_e^2 (0.419, 0.697, 1.37) + rho_p^2 (0.187, 0.4, 1.05)), linear RGB, per unit".into(),
        "    fibre RADIUS (the unit of Cycles, pbrt and Mitsuba 3).".into(),
    ];
    l.extend(conversions.iter().cloned());
    l.push(String::new());
    l.push(format!(
        "Fibre (Chiang 2016): eta {}, beta_m {}, beta_n {}, alpha {} deg (positive: R highlight toward the root).",
        fmt_num(p.eta),
        fmt_num(p.beta_m),
        fmt_num(p.beta_n),
        fmt_num(round_deg(p.alpha))
    ));
    l.extend(fit.fibre.notes.iter().cloned());
    l.push(String::new());
    if fit.warnings.is_empty() {
        l.push("The fit has no warnings.".into());
    } else {
        l.push("Warnings of the fit:".into());
        for w in &fit.warnings {
            l.push(format!("  {}", one_line(w)));
        }
    }
    l.push(String::new());
    for r in &fit.regions {
        l.push(format!(
            "Region \"{}\": knots (t: rho_e, rho_p -> sigma_a):",
            one_line(&r.name)
        ));
        for t in knot_ts(r) {
            let m = r.melanin_at(t);
            let s = sigma_a_rho(m.eumelanin, m.pheomelanin);
            let mut line = String::new();
            let _ = write!(
                line,
                "  t {}: {}, {} -> ({}, {}, {})",
                fmt_sig(t),
                fmt_sig(m.eumelanin),
                fmt_sig(m.pheomelanin),
                fmt_sig(s[0]),
                fmt_sig(s[1]),
                fmt_sig(s[2])
            );
            l.push(line);
        }
    }
    l
}

/// Degrees of `radians`, rounded to 12 digits (2 deg comes back from radians as 2.0000000000000004).
pub fn round_deg(radians: f64) -> f64 {
    (radians.to_degrees() * 1e12).round() / 1e12
}

/// A number for a comment: 6 significant digits, trailing zeros dropped.
pub fn fmt_sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let d = (5 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.d$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The knot positions of a region (both curves; 0 for a constant curve), sorted.
pub fn knot_ts(r: &FitRegion) -> Vec<f64> {
    let mut ts: Vec<f64> = Vec::new();
    for c in [&r.eumelanin, &r.pheomelanin] {
        match c {
            Curve::Constant(_) => ts.push(0.0),
            Curve::Linear(k) | Curve::MonotoneCubic(k) => ts.extend(k.iter().map(|&(t, _)| t)),
        }
    }
    ts.sort_by(f64::total_cmp);
    ts.dedup();
    ts
}

/// The knots of a curve as (t, value) pairs; a constant is one knot at t = 0.
pub fn knots(c: &Curve) -> Vec<(f64, f64)> {
    match c {
        Curve::Constant(v) => vec![(0.0, *v)],
        Curve::Linear(k) | Curve::MonotoneCubic(k) => k.clone(),
    }
}

/// A region's materials where melanin cannot vary along a strand (pbrt, Mitsuba).
#[derive(Clone, Debug, PartialEq)]
pub struct RegionPieces {
    /// The region's name in the fit.
    pub region: String,
    /// `melanin_REGION` (made safe and unique).
    pub base: String,
    /// (material name, piece), root to tip: one piece named `base` for a flat region, else
    /// `base_pNN`.
    pub pieces: Vec<(String, Piece)>,
}

/// The [`RegionPieces`] of every region, in the fit's order.
pub fn piece_materials(fit: &ExportFit, tolerance: f64) -> Vec<RegionPieces> {
    fit.regions
        .iter()
        .zip(material_names(fit))
        .map(|(r, base)| {
            let ps = pieces(r, tolerance);
            let named = if ps.len() == 1 {
                vec![(base.clone(), ps[0])]
            } else {
                let width = (ps.len() - 1).to_string().len().max(2);
                ps.iter()
                    .enumerate()
                    .map(|(i, p)| (format!("{base}_p{i:0width$}"), *p))
                    .collect()
            };
            RegionPieces {
                region: r.name.clone(),
                base,
                pieces: named,
            }
        })
        .collect()
}

/// The header lines that describe the pieces of a region (pbrt and Mitsuba).
pub fn piece_lines(name: &str, material: &str, pieces: &[Piece]) -> Vec<String> {
    if pieces.len() == 1 {
        return vec![format!(
            "Region \"{}\": flat, one material \"{material}\" for the whole strand.",
            one_line(name)
        )];
    }
    let worst = pieces.iter().map(|p| p.deviation).fold(0.0, f64::max);
    vec![format!(
        "Region \"{}\": {} pieces \"{material}_pNN\" (each piece's t range is given with it); each is within {} of rho(t).",
        one_line(name),
        pieces.len(),
        fmt_sig(worst)
    )]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(e: Curve, p: Curve) -> FitRegion {
        FitRegion {
            name: "r".into(),
            eumelanin: e,
            pheomelanin: p,
        }
    }

    #[test]
    fn marschner_width_maps_to_chiang_roughness() {
        // docs/reference.md: Cycles' Roughness 0.3 is beta_R = 8.333 deg.
        let b = beta_m_from_marschner(8.333f64.to_radians());
        assert!((b - 0.3).abs() < 1e-3, "{b}");
        assert_eq!(beta_m_from_marschner(0.0), 0.01);
        assert_eq!(beta_m_from_marschner(10.0), 1.0);
    }

    #[test]
    fn marschner_tilt_changes_sign() {
        let f = renderer_fibre(Some(&FiberConfig::default_for("marschner").unwrap()));
        assert!(
            (f.params.alpha.to_degrees() - 5.0).abs() < 1e-12,
            "{:?}",
            f.params
        );
        assert_eq!(f.params.beta_n, 0.3);
        assert!(f.notes.iter().any(|n| n.contains("Marschner")));
        let d = renderer_fibre(None);
        assert_eq!(d.params, ChiangParams::default());
    }

    #[test]
    fn pieces_stay_within_the_tolerance_everywhere() {
        let r = region(
            Curve::Linear(vec![(0.0, 0.4), (0.5, 0.3), (1.0, 0.1)]),
            Curve::Constant(0.08),
        );
        for tol in [0.005, 0.02, 0.3] {
            let ps = pieces(&r, tol);
            assert_eq!(ps[0].t0, 0.0);
            assert_eq!(ps.last().unwrap().t1, 1.0);
            for w in ps.windows(2) {
                assert_eq!(w[0].t1, w[1].t0);
            }
            for i in 0..=1000 {
                let t = i as f64 / 1000.0;
                let p = ps.iter().find(|p| p.t0 <= t && t <= p.t1).unwrap();
                let m = r.melanin_at(t);
                let d = (m.eumelanin - p.melanin.eumelanin)
                    .abs()
                    .max((m.pheomelanin - p.melanin.pheomelanin).abs());
                assert!(
                    d <= tol + 1e-12 && d <= p.deviation + 1e-12,
                    "t {t}: {d} > {tol}"
                );
            }
        }
        // 0.1 over [0, 0.5] and 0.2 over [0.5, 1] at 0.005: 10 + 20 pieces.
        assert_eq!(pieces(&r, 0.005).len(), 30);
    }

    #[test]
    fn a_flat_curve_is_one_piece() {
        let r = region(
            Curve::Linear(vec![(0.0, 0.2), (0.5, 0.2), (1.0, 0.2)]),
            Curve::Constant(0.1),
        );
        let ps = pieces(&r, 0.005);
        assert_eq!(ps.len(), 1, "{ps:?}");
        assert_eq!((ps[0].t0, ps[0].t1, ps[0].deviation), (0.0, 1.0, 0.0));
    }

    #[test]
    fn names_are_safe_and_unique() {
        assert_eq!(safe_name("front left\"x"), "front_left_x");
        let fit = ExportFit {
            path: "f.json".into(),
            regions: vec![
                region(Curve::Constant(0.1), Curve::Constant(0.1)),
                FitRegion {
                    name: "r".into(),
                    ..region(Curve::Constant(0.1), Curve::Constant(0.1))
                },
            ],
            fibre: renderer_fibre(None),
            warnings: vec![],
        };
        assert_eq!(material_names(&fit), vec!["melanin_r", "melanin_r_2"]);
        assert_eq!(fmt_num(2.0), "2.0");
        assert_eq!(fmt_num(0.0), "0.0");
        assert_eq!(fmt_num(0.0349), "0.0349");
        assert_eq!(fmt_sig(2.2518144000000007), "2.25181");
    }

    #[test]
    fn bad_fits_name_the_key() {
        let p = Path::new("F.json");
        let cases = [
            (
                r#"{"schema": "melanin-fit/2", "regions": {}}"#,
                "melanin-fit/2",
            ),
            (r#"{"schema": "melanin-fit/1", "regions": {}}"#, "empty"),
            (
                r#"{"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0], "value": [0.1]}}}}"#,
                "regions.a.pheomelanin",
            ),
            (
                r#"{"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0, 1], "value": [0.1, null]}, "pheomelanin": {"t": [0], "value": [0]}}}}"#,
                "value[1]",
            ),
            (
                r#"{"schema": "melanin-fit/1", "regions": {"a": {"eumelanin": {"t": [0], "value": [NaN]}}}}"#,
                "NaN",
            ),
            (
                r#"{"schema": "melanin-fit/1", "fiber": {"model": "kajiya"}, "regions": {"a": {"eumelanin": {"t": [0], "value": [0.1]}, "pheomelanin": {"t": [0], "value": [0]}}}}"#,
                "fiber",
            ),
            (
                r#"{"schema": "melanin-fit/1", "warnings": "x", "regions": {"a": {"eumelanin": {"t": [0], "value": [0.1]}, "pheomelanin": {"t": [0], "value": [0]}}}}"#,
                "warnings",
            ),
        ];
        for (text, key) in cases {
            let e = ExportFit::parse(text, p).unwrap_err();
            assert!(matches!(e, ExportError::Input(_)), "{e:?}");
            assert!(
                e.to_string().contains(key) && e.to_string().contains("F.json"),
                "{text}: {e}"
            );
        }
    }
}
