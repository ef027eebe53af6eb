//! Melanin along every strand: per scalp region, rho_e(t) and rho_p(t) as a constant or as
//! knots over t (piecewise linear or monotone cubic), times a seeded per-strand jitter, and the
//! absorption sigma_a at (strand, t) by the melanin model's formula (d'Eon et al. 2011;
//! Nagasawa et al. 2018, section 3.3; see [`crate::absorption::sigma_a_rho`]).
//!
//! JSON forms of a curve (scene files):
//!
//! * `0.3`: a constant;
//! * `{"knots": [[0, 0.4], [1, 0.1]], "interp": "linear"}` (interp `"linear"`, the default, or
//!   `"monotone_cubic"`): knots (t, rho) with t strictly increasing in [0, 1] and rho in [0, 1].
//!   Outside the first and last knot the curve is constant at the end values.
//!
//! A region: `{"name": "front", "eumelanin": 0.3, "pheomelanin": {"knots": ...}, "jitter": 0.1}`
//! (`pheomelanin` defaults to 0, `jitter` to 0).

use crate::absorption::sigma_a_rho;
use crate::generate::splitmix64;
use crate::scalp::ScalpMap;
use crate::strands::{GeometryError, HairModel};
use melanin_physics::fit_file::{check_knots, check_rho};
use serde::{Deserialize, Serialize};

/// How knots are joined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Interp {
    #[default]
    Linear,
    /// Piecewise cubic Hermite with Fritsch-Carlson tangents (Fritsch & Carlson 1980, SIAM J.
    /// Numer. Anal. 17(2)): monotone between knots wherever the data are, and never outside
    /// the range of its two neighbouring knots, so rho stays in [0, 1].
    MonotoneCubic,
}

/// A melanin amount as a function of t in [0, 1] (0 root, 1 tip).
#[derive(Clone, Debug, PartialEq)]
pub enum Curve {
    Constant(f64),
    /// Knots (t, value), joined by straight lines.
    Linear(Vec<(f64, f64)>),
    /// Knots (t, value), joined by a monotone cubic (see [`Interp::MonotoneCubic`]).
    MonotoneCubic(Vec<(f64, f64)>),
}

impl Curve {
    /// Err (naming `name`) unless the value or every knot value is finite in [0, 1] and knot
    /// t values are finite, in [0, 1] and strictly increasing, with at least one knot: the
    /// rules of fit results' curves ([`melanin_physics::fit_file::check_knots`]).
    pub fn validate(&self, name: &str) -> Result<(), GeometryError> {
        match self {
            Curve::Constant(v) => check_rho(name, *v),
            Curve::Linear(k) | Curve::MonotoneCubic(k) => check_knots(name, k.iter().copied()),
        }
        .map_err(GeometryError::Invalid)
    }

    /// The value at t (clamped to [0, 1]; NaN is taken as 0).
    pub fn eval(&self, t: f64) -> f64 {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self {
            Curve::Constant(v) => *v,
            Curve::Linear(k) => eval_knots(k, t, None),
            Curve::MonotoneCubic(k) => {
                let m = monotone_tangents(k);
                eval_knots(k, t, Some(&m))
            }
        }
    }

    /// The smallest and largest value the curve takes over [0, 1] (its knot range: both
    /// interpolations stay within it).
    pub fn range(&self) -> (f64, f64) {
        match self {
            Curve::Constant(v) => (*v, *v),
            Curve::Linear(k) | Curve::MonotoneCubic(k) => k
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(_, v)| {
                    (lo.min(v), hi.max(v))
                }),
        }
    }
}

/// Evaluates knots at t (already clamped), linear when `tangents` is None, else cubic Hermite.
fn eval_knots(k: &[(f64, f64)], t: f64, tangents: Option<&[f64]>) -> f64 {
    match k.len() {
        0 => 0.0,
        1 => k[0].1,
        n => {
            if t <= k[0].0 {
                return k[0].1;
            }
            if t >= k[n - 1].0 {
                return k[n - 1].1;
            }
            let i = k.partition_point(|&(x, _)| x <= t).clamp(1, n - 1) - 1;
            let (t0, y0) = k[i];
            let (t1, y1) = k[i + 1];
            let h = t1 - t0;
            let s = (t - t0) / h;
            match tangents {
                None => y0 + (y1 - y0) * s,
                Some(m) => {
                    let s2 = s * s;
                    let s3 = s2 * s;
                    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
                    let h10 = s3 - 2.0 * s2 + s;
                    let h01 = -2.0 * s3 + 3.0 * s2;
                    let h11 = s3 - s2;
                    h00 * y0 + h10 * h * m[i] + h01 * y1 + h11 * h * m[i + 1]
                }
            }
        }
    }
}

/// Fritsch-Carlson tangents of the knots (secant end slopes): see [`crate::monotone`].
fn monotone_tangents(k: &[(f64, f64)]) -> Vec<f64> {
    let (x, y): (Vec<f64>, Vec<f64>) = k.iter().copied().unzip();
    crate::monotone::slopes(&x, &y, crate::monotone::EndSlope::Secant)
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct KnotsJson {
    knots: Vec<[f64; 2]>,
    #[serde(default)]
    interp: Interp,
}

impl Serialize for Curve {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (k, interp) = match self {
            Curve::Constant(v) => return s.serialize_f64(*v),
            Curve::Linear(k) => (k, Interp::Linear),
            Curve::MonotoneCubic(k) => (k, Interp::MonotoneCubic),
        };
        KnotsJson {
            knots: k.iter().map(|&(t, v)| [t, v]).collect(),
            interp,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Curve {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let v = serde_json::Value::deserialize(d)?;
        let curve = match &v {
            serde_json::Value::Number(n) => Curve::Constant(
                n.as_f64().ok_or_else(|| D::Error::custom(format!("melanin value {n} is not a number")))?,
            ),
            serde_json::Value::Object(_) => {
                let k: KnotsJson = serde_json::from_value(v.clone())
                    .map_err(|e| D::Error::custom(format!("melanin curve: {e}")))?;
                let knots = k.knots.into_iter().map(|[t, v]| (t, v)).collect();
                match k.interp {
                    Interp::Linear => Curve::Linear(knots),
                    Interp::MonotoneCubic => Curve::MonotoneCubic(knots),
                }
            }
            other => {
                return Err(D::Error::custom(format!(
                    "melanin curve must be a number or {{\"knots\": [[t, rho], ...], \"interp\": ...}}, got {other}"
                )))
            }
        };
        curve.validate("melanin curve").map_err(D::Error::custom)?;
        Ok(curve)
    }
}

fn zero_curve() -> Curve {
    Curve::Constant(0.0)
}

/// The melanin of one scalp region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionMelanin {
    /// The region's name in the scalp table (any name when there is no scalp map).
    pub name: String,
    /// rho_e(t), eumelanin amount in [0, 1].
    pub eumelanin: Curve,
    /// rho_p(t), pheomelanin amount in [0, 1].
    #[serde(default = "zero_curve")]
    pub pheomelanin: Curve,
    /// Relative per-strand jitter j in [0, 1): each strand's amounts are multiplied by
    /// 1 + j u, u uniform in [-1, 1] (see [`strand_jitter`]).
    #[serde(default)]
    pub jitter: f64,
}

impl RegionMelanin {
    /// A region with constant amounts and no jitter.
    pub fn constant(name: &str, rho_e: f64, rho_p: f64) -> RegionMelanin {
        RegionMelanin {
            name: name.into(),
            eumelanin: Curve::Constant(rho_e),
            pheomelanin: Curve::Constant(rho_p),
            jitter: 0.0,
        }
    }

    /// Err naming the region and key at fault.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if self.name.is_empty() {
            return Err(GeometryError::Invalid(
                "a melanin region has an empty name".into(),
            ));
        }
        self.eumelanin
            .validate(&format!("regions.{}.eumelanin", self.name))?;
        self.pheomelanin
            .validate(&format!("regions.{}.pheomelanin", self.name))?;
        if !(self.jitter.is_finite() && (0.0..1.0).contains(&self.jitter)) {
            return Err(GeometryError::Invalid(format!(
                "regions.{}.jitter must be in [0, 1), got {}",
                self.name, self.jitter
            )));
        }
        Ok(())
    }

    /// (rho_e(t), rho_p(t)) without jitter.
    pub fn rho(&self, t: f64) -> (f64, f64) {
        (self.eumelanin.eval(t), self.pheomelanin.eval(t))
    }
}

/// The per-strand random number u in [-1, 1], a pure function of (seed, strand) (splitmix64 of
/// both), so renders are reproducible and independent of the order strands are shaded in.
pub fn strand_jitter(seed: u64, strand: usize) -> f64 {
    let h = splitmix64(seed ^ splitmix64(strand as u64 ^ 0xa076_1d64_78bd_642f));
    // 53 random bits to [0, 1], then to [-1, 1].
    let x = (h >> 11) as f64 / ((1u64 << 53) - 1) as f64;
    2.0 * x - 1.0
}

/// rho jittered by the factor 1 + jitter u. The clamp to [0, 1] guards the model's domain of
/// rho when the factor pushes a large amount over 1 (it cannot go below 0 for jitter < 1).
pub fn jittered(rho: f64, jitter: f64, u: f64) -> f64 {
    (rho * (1.0 + jitter * u)).clamp(0.0, 1.0)
}

/// Melanin of every strand of a model: its region and its jitter factor.
#[derive(Clone, Debug)]
pub struct StrandMelanin {
    regions: Vec<RegionMelanin>,
    strand_region: Vec<usize>,
    /// 1 + jitter u per strand.
    strand_factor: Vec<f64>,
}

impl StrandMelanin {
    /// From explicit region indices per strand. Err if a region is invalid, names repeat, or an
    /// index is out of range.
    pub fn new(
        regions: Vec<RegionMelanin>,
        strand_region: Vec<usize>,
        seed: u64,
    ) -> Result<StrandMelanin, GeometryError> {
        if regions.is_empty() {
            return Err(GeometryError::Invalid("no melanin regions given".into()));
        }
        for (i, r) in regions.iter().enumerate() {
            r.validate()?;
            if regions[..i].iter().any(|o| o.name == r.name) {
                return Err(GeometryError::Invalid(format!(
                    "melanin region {:?} is listed twice",
                    r.name
                )));
            }
        }
        if let Some((i, &r)) = strand_region
            .iter()
            .enumerate()
            .find(|(_, &r)| r >= regions.len())
        {
            return Err(GeometryError::Invalid(format!(
                "strand {i} has region index {r}, but there are {} regions",
                regions.len()
            )));
        }
        let strand_factor = strand_region
            .iter()
            .enumerate()
            .map(|(i, &r)| 1.0 + regions[r].jitter * strand_jitter(seed, i))
            .collect();
        Ok(StrandMelanin {
            regions,
            strand_region,
            strand_factor,
        })
    }

    /// For a model: with a scalp map, each strand's region is the map's region at its root UV
    /// and every map region must have a melanin region of the same name (extra melanin regions
    /// are an error too, as they usually mean a typo); without one there must be exactly one
    /// melanin region, used for all strands.
    pub fn for_model(
        model: &HairModel,
        regions: Vec<RegionMelanin>,
        scalp: Option<&ScalpMap>,
        seed: u64,
    ) -> Result<StrandMelanin, GeometryError> {
        let strand_region = match scalp {
            None => {
                if regions.len() != 1 {
                    return Err(GeometryError::Invalid(format!(
                        "{} melanin regions but no scalp map to choose between them: give one \
                         region or a scalp map",
                        regions.len()
                    )));
                }
                vec![0; model.strands.len()]
            }
            Some(map) => {
                let names = map.region_names();
                let mut to_melanin = Vec::with_capacity(names.len());
                for n in names {
                    let j = regions.iter().position(|r| &r.name == n).ok_or_else(|| {
                        GeometryError::Invalid(format!(
                            "scalp region {n:?} has no melanin region (melanin regions: {:?})",
                            regions.iter().map(|r| &r.name).collect::<Vec<_>>()
                        ))
                    })?;
                    to_melanin.push(j);
                }
                if let Some(r) = regions.iter().find(|r| !names.contains(&r.name)) {
                    return Err(GeometryError::Invalid(format!(
                        "melanin region {:?} is not a scalp region (scalp regions: {names:?})",
                        r.name
                    )));
                }
                map.assign(model)?
                    .into_iter()
                    .map(|r| to_melanin[r])
                    .collect()
            }
        };
        StrandMelanin::new(regions, strand_region, seed)
    }

    pub fn regions(&self) -> &[RegionMelanin] {
        &self.regions
    }

    pub fn strand_count(&self) -> usize {
        self.strand_region.len()
    }

    /// The melanin region index of a strand. Panics if `strand` >= [`Self::strand_count`]
    /// (a caller bug, not an input error).
    pub fn region_of_strand(&self, strand: usize) -> usize {
        self.strand_region[strand]
    }

    /// (rho_e, rho_p) of a strand at t, jittered and clamped to [0, 1]. Panics if `strand` is
    /// out of range.
    pub fn rho(&self, strand: usize, t: f64) -> (f64, f64) {
        let r = &self.regions[self.strand_region[strand]];
        let f = self.strand_factor[strand];
        // Clamp: the factor can push an amount near 1 above the model's domain.
        let (e, p) = r.rho(t);
        ((e * f).clamp(0.0, 1.0), (p * f).clamp(0.0, 1.0))
    }

    /// sigma_a (per unit fibre radius, linear RGB) of a strand at t: the melanin model's
    /// 33 (rho_e^2 sigma_e + rho_p^2 sigma_p) at the jittered amounts.
    pub fn sigma_a(&self, strand: usize, t: f64) -> [f64; 3] {
        let (e, p) = self.rho(strand, t);
        sigma_a_rho(e, p)
    }
}
