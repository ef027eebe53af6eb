//! The angles of a light/view pair about a fibre, the lobe slots every fibre model fills, and
//! the dielectric Fresnel factor the models share.
//!
//! theta is the angle of a direction to the fibre's normal plane (sin theta = w . u with the
//! tangent u pointing root -> tip), phi the relative azimuth phi_r - phi_i about u; directions
//! point away from the fibre.
use crate::error::ParamError;
use crate::sampling::orthonormal_basis;
use glam::DVec3;
use std::f64::consts::{PI, TAU};

/// The three single-scattering lobes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Lobe {
    /// Surface reflection (p = 0).
    R,
    /// Two transmissions (p = 1).
    TT,
    /// Transmission, internal reflection, transmission (p = 2). By default
    /// (`Marschner::new`) the TRT slot of every `[f64; 3]` lobe array also carries the residual
    /// lobe of the paths p >= 3, which shares TRT's M_p (module doc, "Residual lobe");
    /// `Marschner::residual` and `Marschner::azimuthal_residual` give it alone.
    TRT,
}

impl Lobe {
    pub const ALL: [Lobe; 3] = [Lobe::R, Lobe::TT, Lobe::TRT];

    /// 0, 1, 2 for R, TT, TRT (the index into `[f64; 3]` lobe arrays).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Number of internal path segments p (0, 1, 2).
    pub fn p(self) -> u32 {
        self as u32
    }

    pub fn name(self) -> &'static str {
        match self {
            Lobe::R => "R",
            Lobe::TT => "TT",
            Lobe::TRT => "TRT",
        }
    }
}

/// Wraps an angle to [-pi, pi). Non-finite input stays non-finite.
pub fn wrap_angle(phi: f64) -> f64 {
    if (-PI..PI).contains(&phi) {
        phi
    } else {
        (phi + PI).rem_euclid(TAU) - PI
    }
}

/// Angles of a light/view pair in the fibre frame (radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiberAngles {
    /// Angle of the light direction to the normal plane, in [-pi/2, pi/2].
    pub theta_i: f64,
    /// Angle of the view direction to the normal plane, in [-pi/2, pi/2].
    pub theta_r: f64,
    /// Relative azimuth phi_r - phi_i about the tangent (right-handed), in [-pi, pi).
    pub phi: f64,
}

impl FiberAngles {
    /// The angles of light direction `wi` and view direction `wo` (both pointing away from the
    /// fibre) about the fibre `tangent` (root -> tip). Lengths are arbitrary.
    ///
    /// A direction along the tangent has no azimuth; its phi is taken as 0. Degenerate input
    /// (a zero or non-finite vector) gives all-zero angles; use
    /// [`FiberAngles::try_from_directions`] to be told instead.
    pub fn from_directions(wi: DVec3, wo: DVec3, tangent: DVec3) -> FiberAngles {
        Self::try_from_directions(wi, wo, tangent).unwrap_or(FiberAngles {
            theta_i: 0.0,
            theta_r: 0.0,
            phi: 0.0,
        })
    }

    /// As [`FiberAngles::from_directions`], with an error for zero or non-finite vectors.
    pub fn try_from_directions(
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
    ) -> Result<FiberAngles, ParamError> {
        let unit = |v: DVec3, name: &str| {
            v.try_normalize().ok_or_else(|| {
                ParamError(format!(
                    "{name} {v} is zero or not finite: it has no direction"
                ))
            })
        };
        let u = unit(tangent, "fibre tangent")?;
        let wi = unit(wi, "light direction")?;
        let wo = unit(wo, "view direction")?;
        let si = wi.dot(u);
        let so = wo.dot(u);
        // Rounding can put |w . u| a hair above 1 for a direction along the tangent.
        let theta_i = si.clamp(-1.0, 1.0).asin();
        let theta_r = so.clamp(-1.0, 1.0).asin();
        let pi = wi - u * si;
        let po = wo - u * so;
        // atan2(0, 0) = 0: a direction along the tangent gets phi = 0.
        let phi = wrap_angle(u.dot(pi.cross(po)).atan2(pi.dot(po)));
        Ok(FiberAngles {
            theta_i,
            theta_r,
            phi,
        })
    }

    /// theta_h = (theta_i + theta_r) / 2.
    pub fn theta_h(&self) -> f64 {
        0.5 * (self.theta_i + self.theta_r)
    }

    /// theta_d = (theta_r - theta_i) / 2.
    pub fn theta_d(&self) -> f64 {
        0.5 * (self.theta_r - self.theta_i)
    }
}

/// Unpolarised reflectance of a dielectric interface of relative index `eta` (> 1) for light
/// from outside at cos(incidence) = `cos_i` in [0, 1] (Fresnel equations).
#[inline]
pub fn fresnel_dielectric(eta: f64, cos_i: f64) -> f64 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// A local frame about the fibre: u the tangent, v the view direction's projection on the
/// normal plane (azimuth 0), w = u x v.
#[derive(Clone, Copy, Debug)]
pub struct FiberFrame {
    pub u: DVec3,
    pub v: DVec3,
    pub w: DVec3,
    /// theta_r of the view direction.
    pub theta_o: f64,
}

impl FiberFrame {
    pub fn new(u: DVec3, wo: DVec3) -> FiberFrame {
        let u = u.normalize();
        let perp = wo - u * wo.dot(u);
        let v = if perp.length_squared() > 1e-24 {
            perp.normalize()
        } else {
            orthonormal_basis(u).0
        };
        FiberFrame {
            u,
            v,
            w: u.cross(v),
            theta_o: wo.dot(u).clamp(-1.0, 1.0).asin(),
        }
    }

    /// The direction with longitudinal angle theta and relative azimuth phi = phi_o - phi_i.
    pub fn direction(&self, theta: f64, phi: f64) -> DVec3 {
        let phi_i = -phi;
        self.u * theta.sin() + (self.v * phi_i.cos() + self.w * phi_i.sin()) * theta.cos()
    }

    /// (theta_i, phi) of a unit direction in this frame.
    pub fn angles(&self, wi: DVec3) -> (f64, f64) {
        let theta = wi.dot(self.u).clamp(-1.0, 1.0).asin();
        let phi_i = wi.dot(self.w).atan2(wi.dot(self.v));
        (theta, wrap(-phi_i))
    }
}

/// phi wrapped to [-pi, pi) by the remainder always (unlike [`wrap_angle`], which returns an
/// angle already in range unchanged): the frame's angles keep the exact rounding they were
/// tested with.
fn wrap(phi: f64) -> f64 {
    (phi + PI).rem_euclid(2.0 * PI) - PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_angles_round_trip() {
        let u = DVec3::new(0.2, 1.0, 0.1).normalize();
        let wo = DVec3::new(0.3, 0.2, 1.0).normalize();
        let f = FiberFrame::new(u, wo);
        let (t, p) = f.angles(wo);
        assert!((t - f.theta_o).abs() < 1e-12 && p.abs() < 1e-12);
        for &(t, p) in &[(0.3, 1.0), (-1.2, -2.5), (0.0, 3.0)] {
            let (t2, p2) = f.angles(f.direction(t, p));
            assert!(
                (t - t2).abs() < 1e-12 && (wrap(p - p2)).abs() < 1e-12,
                "{t} {p} -> {t2} {p2}"
            );
        }
    }
}
