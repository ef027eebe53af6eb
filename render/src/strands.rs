//! Hair strands as polylines: arc-length parameter t, bounds, transforms, validation and the
//! root scalp-UV projections used when a file carries no UV.
//!
//! Frame and units: whatever the source uses (the Cycles swatch is in millimetres; generated
//! heads are in millimetres by default). Axis convention for everything that needs one
//! (root UVs, generators): **+y up, +z toward the front of the head (the face, toward a viewer
//! looking at the face), +x = the viewer's right** (the subject's left), the camera-space
//! convention of docs/reference.md, "Units and conventions".
//!
//! Root UV convention (shared by [`HairModel::assign_spherical_uv`], the head generator of
//! `generate.rs` and the scalp textures of `scalp.rs`), for a root direction
//! d = (sin(theta) sin(phi), cos(theta), sin(theta) cos(phi)) about a centre:
//!
//! * `u = 0.5 + phi / (2 pi)` with phi = atan2(d.x, d.z) in (-pi, pi]: u = 0.5 at the front
//!   (+z), 0.75 toward +x, 0.25 toward -x, and the seam u = 0 = 1 at the back (-z), so a front
//!   region never straddles the seam;
//! * `v = theta / pi` with theta the polar angle from +y: v = 0 at the crown, 0.5 at the
//!   equator, 1 at the bottom.
//!
//! In a scalp texture, u runs along the image columns (left to right) and v along the rows
//! (top to bottom).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::PathBuf;

/// Errors of the geometry modules (files, formats, specs). Every message names the file, key
/// or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its content is not valid for its format.
    #[error("{}: {message}", path.display())]
    Format { path: PathBuf, message: String },
    /// A value (spec, model, argument) is out of its domain.
    #[error("{0}")]
    Invalid(String),
}

impl GeometryError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        GeometryError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        GeometryError::Format {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// One hair fibre: a polyline from root (`points[0]`) to tip, of constant radius.
#[derive(Clone, Debug, PartialEq)]
pub struct Strand {
    /// Polyline vertices, root first, in scene units.
    pub points: Vec<DVec3>,
    /// Fibre radius in scene units (half the diameter; the .hair "thickness" is a diameter).
    pub radius: f64,
    /// Root position on the scalp texture, each in [0, 1] (see the module docs).
    pub root_uv: [f64; 2],
}

impl Strand {
    /// A strand with root UV (0, 0); assign UVs afterwards if the scene uses a scalp map.
    pub fn new(points: Vec<DVec3>, radius: f64) -> Strand {
        Strand {
            points,
            radius,
            root_uv: [0.0, 0.0],
        }
    }

    /// Cumulative arc length at every point (0 at the root, [`Strand::length`] at the tip).
    pub fn cumulative_lengths(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.points.len());
        let mut acc = 0.0;
        for (i, p) in self.points.iter().enumerate() {
            if i > 0 {
                acc += p.distance(self.points[i - 1]);
            }
            out.push(acc);
        }
        out
    }

    /// Total arc length of the polyline, in scene units.
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| w[0].distance(w[1])).sum()
    }

    /// t at every point: arc length from the root / total length, so 0 at the root and exactly 1 at
    /// the tip (Cycles' "Intercept", docs/reference.md, "Units and conventions"). A zero-length strand
    /// (which [`HairModel::sanitize`] removes) gets t = 0 everywhere rather than NaN.
    pub fn t_at_points(&self) -> Vec<f64> {
        let cum = self.cumulative_lengths();
        let total = cum.last().copied().unwrap_or(0.0);
        if total <= 0.0 || !total.is_finite() {
            return vec![0.0; cum.len()];
        }
        let n = cum.len();
        cum.into_iter()
            .enumerate()
            // The last value is set to exactly 1 so a tip lookup never lands at 1 - ulp.
            .map(|(i, c)| if i + 1 == n { 1.0 } else { c / total })
            .collect()
    }

    /// The point at parameter t (arc-length fraction, clamped to [0, 1]) by linear
    /// interpolation along the polyline.
    pub fn point_at_t(&self, t: f64) -> DVec3 {
        let ts = self.t_at_points();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self.points.len() {
            0 => DVec3::ZERO,
            1 => self.points[0],
            _ => {
                let k = ts.partition_point(|&x| x <= t).clamp(1, ts.len() - 1);
                let (t0, t1) = (ts[k - 1], ts[k]);
                let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
                self.points[k - 1].lerp(self.points[k], f)
            }
        }
    }

    /// The root point (the first vertex); the origin for an empty strand.
    pub fn root(&self) -> DVec3 {
        self.points.first().copied().unwrap_or(DVec3::ZERO)
    }
}

/// A transform applied to a whole model: `p' = R (s p) + translate`, with R the rotation of
/// `rotate_deg` = (x, y, z) Euler angles in degrees applied about x first, then y, then z (all
/// about the fixed world axes). The uniform scale also scales every radius, so a model in
/// centimetres becomes one in millimetres with `scale: 10`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Transform {
    pub scale: f64,
    pub rotate_deg: [f64; 3],
    pub translate: [f64; 3],
}

impl Default for Transform {
    fn default() -> Self {
        Transform {
            scale: 1.0,
            rotate_deg: [0.0; 3],
            translate: [0.0; 3],
        }
    }
}

impl Transform {
    /// The rotation matrix R = Rz Ry Rx.
    pub fn rotation(&self) -> DMat3 {
        let [x, y, z] = self.rotate_deg.map(f64::to_radians);
        DMat3::from_rotation_z(z) * DMat3::from_rotation_y(y) * DMat3::from_rotation_x(x)
    }

    /// Checks the scale is finite and positive and the angles and offsets finite.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(GeometryError::Invalid(format!(
                "transform.scale must be finite and > 0, got {}",
                self.scale
            )));
        }
        if self
            .rotate_deg
            .iter()
            .chain(self.translate.iter())
            .any(|v| !v.is_finite())
        {
            return Err(GeometryError::Invalid(
                "transform.rotate_deg and transform.translate must be finite".into(),
            ));
        }
        Ok(())
    }

    /// Applies the transform to one point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation() * (self.scale * p) + DVec3::from(self.translate)
    }
}

/// What [`HairModel::sanitize`] removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SanitizeReport {
    /// Strands kept.
    pub kept: usize,
    /// Strands dropped for a NaN or infinite coordinate.
    pub dropped_non_finite: usize,
    /// Strands dropped for fewer than two distinct points or zero length.
    pub dropped_degenerate: usize,
    /// Strands dropped for a radius that is not finite and > 0.
    pub dropped_bad_radius: usize,
    /// Repeated consecutive points removed from kept strands (zero-length segments have no
    /// tangent, so a renderer must never see them).
    pub merged_points: usize,
}

impl SanitizeReport {
    /// Total strands dropped.
    pub fn dropped(&self) -> usize {
        self.dropped_non_finite + self.dropped_degenerate + self.dropped_bad_radius
    }
}

/// A set of strands: a swatch, a head, a file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HairModel {
    pub strands: Vec<Strand>,
}

impl HairModel {
    /// Axis-aligned bounds (min, max) of all points, grown by each strand's radius so the
    /// box holds the fibres' cylinders. (0, 0) for a model without points.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for s in &self.strands {
            let r = DVec3::splat(if s.radius.is_finite() {
                s.radius.max(0.0)
            } else {
                0.0
            });
            for p in &s.points {
                lo = lo.min(*p - r);
                hi = hi.max(*p + r);
            }
        }
        if lo.x > hi.x {
            (DVec3::ZERO, DVec3::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// Number of vertices over all strands.
    pub fn point_count(&self) -> usize {
        self.strands.iter().map(|s| s.points.len()).sum()
    }

    /// Applies `t` to every point and scales every radius by `t.scale`. Root UVs are left as
    /// they are: for a model whose UVs were projected (files without UVs), call
    /// [`HairModel::assign_uv`] again after turning it to the +z-front convention.
    pub fn transform(&mut self, t: &Transform) -> Result<(), GeometryError> {
        t.validate()?;
        let r = t.rotation();
        let tr = DVec3::from(t.translate);
        for s in &mut self.strands {
            for p in &mut s.points {
                *p = r * (t.scale * *p) + tr;
            }
            s.radius *= t.scale;
        }
        Ok(())
    }

    /// Sets every strand's radius (scene units); Err unless finite and > 0.
    pub fn set_radius(&mut self, radius: f64) -> Result<(), GeometryError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(GeometryError::Invalid(format!(
                "strand radius must be finite and > 0, got {radius}"
            )));
        }
        for s in &mut self.strands {
            s.radius = radius;
        }
        Ok(())
    }

    /// Removes what would break a renderer downstream: strands with a non-finite coordinate,
    /// a bad radius, or fewer than two distinct points; and repeated consecutive points
    /// (a segment shorter than 1e-9 of its strand's length) inside kept strands. Root UVs that
    /// are not finite are reset to (0, 0). Returns the counts; never panics.
    pub fn sanitize(&mut self) -> SanitizeReport {
        let mut rep = SanitizeReport::default();
        let strands = std::mem::take(&mut self.strands);
        for mut s in strands {
            if s.points.iter().any(|p| !p.is_finite()) {
                rep.dropped_non_finite += 1;
                continue;
            }
            if !(s.radius.is_finite() && s.radius > 0.0) {
                rep.dropped_bad_radius += 1;
                continue;
            }
            let total = s.length();
            if !(total > 0.0 && total.is_finite()) {
                rep.dropped_degenerate += 1;
                continue;
            }
            let eps = 1e-9 * total;
            let before = s.points.len();
            let mut kept: Vec<DVec3> = Vec::with_capacity(before);
            for p in s.points {
                match kept.last() {
                    Some(q) if q.distance(p) <= eps => {}
                    _ => kept.push(p),
                }
            }
            rep.merged_points += before - kept.len();
            s.points = kept;
            if s.points.len() < 2 {
                rep.dropped_degenerate += 1;
                continue;
            }
            if !(s.root_uv[0].is_finite() && s.root_uv[1].is_finite()) {
                s.root_uv = [0.0, 0.0];
            }
            self.strands.push(s);
        }
        rep.kept = self.strands.len();
        rep
    }

    /// Strict check: Err naming the first bad strand if any strand has a non-finite point, a
    /// bad radius, fewer than two points, a segment of zero (or underflowing) length, a segment
    /// or total length that overflows, or a root UV outside [0, 1];
    /// Err if the model is empty.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if self.strands.is_empty() {
            return Err(GeometryError::Invalid("hair model has no strands".into()));
        }
        for (i, s) in self.strands.iter().enumerate() {
            if s.points.len() < 2 {
                return Err(GeometryError::Invalid(format!(
                    "strand {i} has {} point(s), needs at least 2",
                    s.points.len()
                )));
            }
            if let Some(k) = s.points.iter().position(|p| !p.is_finite()) {
                return Err(GeometryError::Invalid(format!(
                    "strand {i} point {k} is not finite: {:?}",
                    s.points[k]
                )));
            }
            if !(s.radius.is_finite() && s.radius > 0.0) {
                return Err(GeometryError::Invalid(format!(
                    "strand {i} radius must be finite and > 0, got {}",
                    s.radius
                )));
            }
            // A segment must have a direction: a length that is 0 (equal points, or closer
            // than ~1e-154 so the length underflows) or overflows to inf has none.
            for (k, w) in s.points.windows(2).enumerate() {
                let len = w[0].distance(w[1]);
                if len == 0.0 {
                    return Err(GeometryError::Invalid(format!(
                        "strand {i} has a zero-length segment at point {k}"
                    )));
                }
                if !len.is_finite() {
                    return Err(GeometryError::Invalid(format!(
                        "strand {i} segment {k} length is not finite (coordinates too large)"
                    )));
                }
            }
            if !s.length().is_finite() {
                return Err(GeometryError::Invalid(format!(
                    "strand {i} length is not finite (coordinates too large)"
                )));
            }
            if !s.root_uv.iter().all(|c| (0.0..=1.0).contains(c)) {
                return Err(GeometryError::Invalid(format!(
                    "strand {i} root_uv {:?} is outside [0, 1]",
                    s.root_uv
                )));
            }
        }
        Ok(())
    }

    /// The head centre used by [`HairModel::assign_spherical_uv`]: the least-squares sphere
    /// through the roots (the algebraic fit |p|^2 = 2 c.p + d, solved by normal equations),
    /// or the mean of the roots when that fit is ill-posed: fewer than 4 roots, roots nearly
    /// coplanar or collinear (thinnest principal extent under 5% of the widest, as for a flat
    /// swatch), or a fitted radius or centre offset over 10x the roots' rms spread. Returns (centre, true if the sphere fit was used).
    pub fn fitted_head_centre(&self) -> (DVec3, bool) {
        let roots: Vec<DVec3> = self
            .strands
            .iter()
            .filter(|s| !s.points.is_empty())
            .map(|s| s.points[0])
            .filter(|p| p.is_finite())
            .collect();
        if roots.is_empty() {
            return (DVec3::ZERO, false);
        }
        let mean = roots.iter().copied().sum::<DVec3>() / roots.len() as f64;
        if roots.len() < 4 {
            return (mean, false);
        }
        let spread = (roots.iter().map(|p| p.distance_squared(mean)).sum::<f64>()
            / roots.len() as f64)
            .sqrt();
        if spread <= 0.0 {
            return (mean, false);
        }
        // A sphere through nearly coplanar roots is decided by their noise: require the
        // thinnest principal extent to be at least 5% of the widest (eigenvalue ratio 0.0025).
        let mut cov = [[0.0f64; 3]; 3];
        for p in &roots {
            let q = (*p - mean).to_array();
            for i in 0..3 {
                for j in 0..3 {
                    cov[i][j] += q[i] * q[j];
                }
            }
        }
        let ev = symmetric3_eigenvalues(cov);
        if ev.iter().any(|e| e.is_nan()) || ev[0] < 0.0025 * ev[2] {
            return (mean, false);
        }
        // Work in coordinates centred on the mean and scaled by the spread so the 4x4 system
        // is well-scaled whatever the units.
        let mut a = [[0.0f64; 4]; 4];
        let mut b = [0.0f64; 4];
        for p in &roots {
            let q = (*p - mean) / spread;
            let row = [2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0];
            let rhs = q.length_squared();
            for i in 0..4 {
                for j in 0..4 {
                    a[i][j] += row[i] * row[j];
                }
                b[i] += row[i] * rhs;
            }
        }
        match solve4(a, b) {
            Some(x) => {
                let c = DVec3::new(x[0], x[1], x[2]);
                let r2 = x[3] + c.length_squared();
                if r2 > 0.0 && r2.sqrt() < 10.0 && c.length() < 10.0 {
                    (mean + c * spread, true)
                } else {
                    (mean, false)
                }
            }
            None => (mean, false),
        }
    }

    /// Sets every strand's root UV by the spherical projection of the module docs about
    /// [`HairModel::fitted_head_centre`]. Use for head models read from files without UVs.
    pub fn assign_spherical_uv(&mut self) {
        let (c, _) = self.fitted_head_centre();
        for s in &mut self.strands {
            s.root_uv = spherical_uv(s.root() - c);
        }
    }

    /// Sets root UVs for a flat swatch: u = root x mapped linearly over the roots' x range,
    /// v = root z (depth) mapped over the roots' z range (0.5 when the range is empty). This
    /// suits swatches whose root line runs along x, like the generator's and the Cycles one.
    pub fn assign_planar_uv(&mut self) {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for s in &self.strands {
            lo = lo.min(s.root());
            hi = hi.max(s.root());
        }
        let map = |x: f64, a: f64, b: f64| {
            if b > a {
                ((x - a) / (b - a)).clamp(0.0, 1.0)
            } else {
                0.5
            }
        };
        for s in &mut self.strands {
            let r = s.root();
            s.root_uv = [map(r.x, lo.x, hi.x), map(r.z, lo.z, hi.z)];
        }
    }

    /// Applies a [`UvProjection`].
    pub fn assign_uv(&mut self, projection: UvProjection) {
        match projection {
            UvProjection::Spherical => self.assign_spherical_uv(),
            UvProjection::Planar => self.assign_planar_uv(),
        }
    }
}

/// How root UVs are made for a model whose source has none.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UvProjection {
    /// [`HairModel::assign_spherical_uv`] (heads).
    #[default]
    Spherical,
    /// [`HairModel::assign_planar_uv`] (flat swatches).
    Planar,
}

/// The root UV of a direction d from the head centre (module docs): u = 0.5 + atan2(x, z)/2pi,
/// v = acos(y/|d|)/pi, both in [0, 1]. The zero vector maps to (0.5, 0).
pub fn spherical_uv(d: DVec3) -> [f64; 2] {
    let len = d.length();
    if !(len > 0.0 && len.is_finite()) {
        return [0.5, 0.0];
    }
    // On the axis the azimuth is undefined (and atan2 of signed zeros gives +-pi): use 0.
    let phi = if d.x == 0.0 && d.z == 0.0 {
        0.0
    } else {
        d.x.atan2(d.z)
    };
    // clamp: rounding can put y/len a hair outside [-1, 1], where acos is NaN.
    let theta = (d.y / len).clamp(-1.0, 1.0).acos();
    [
        (0.5 + phi / (2.0 * PI)).clamp(0.0, 1.0),
        (theta / PI).clamp(0.0, 1.0),
    ]
}

/// The unit direction of a root UV: the inverse of [`spherical_uv`].
pub fn spherical_direction(uv: [f64; 2]) -> DVec3 {
    let phi = (uv[0] - 0.5) * 2.0 * PI;
    let theta = uv[1] * PI;
    DVec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        theta.sin() * phi.cos(),
    )
}

/// Eigenvalues of a symmetric 3x3 matrix in increasing order (the trigonometric closed form of
/// Smith 1961, "Eigenvalues of a symmetric 3 x 3 matrix", CACM 4(4)).
fn symmetric3_eigenvalues(a: [[f64; 3]; 3]) -> [f64; 3] {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    if p1 == 0.0 {
        let mut d = [a[0][0], a[1][1], a[2][2]];
        d.sort_by(f64::total_cmp);
        return d;
    }
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = |i: usize, j: usize| (a[i][j] - if i == j { q } else { 0.0 }) / p;
    let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
        - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
        + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
    // clamp: rounding can put det/2 just outside [-1, 1], where acos is NaN.
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let hi = q + 2.0 * p * phi.cos();
    let lo = q + 2.0 * p * (phi + 2.0 * PI / 3.0).cos();
    [lo, 3.0 * q - hi - lo, hi]
}

/// Gaussian elimination with partial pivoting; None when a pivot is below 1e-10 of the
/// largest (a singular or nearly singular system).
fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> Option<[f64; 4]> {
    let scale = a
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for col in 0..4 {
        let piv = (col..4).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-10 * scale {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..4 {
            let f = a[row][col] / a[col][col];
            let pivot_row = a[col];
            for (x, p) in a[row].iter_mut().zip(pivot_row).skip(col) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 4];
    for row in (0..4).rev() {
        let mut s = b[row];
        for k in row + 1..4 {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}
