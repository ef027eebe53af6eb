//! Closest hits: the hit record ([`Hit`]), the closest fibre entry along a ray with its
//! (t, strand, segment) tie rule (`intersect`), and the closest entry into a strand's tube
//! from outside (`intersect_tube`).
use super::exclusion::Exclude;
use super::Bvh;
use glam::DVec3;

/// A closest-hit record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the entry into the fibre (distance when the direction is unit).
    pub distance: f64,
    pub strand: usize,
    /// Segment index within the strand (points `seg` and `seg + 1`).
    pub segment: usize,
    /// Parameter of the closest axis point along the segment, in [0, 1].
    pub s: f64,
    /// t along the strand (arc length / length), interpolated from the segment's end points.
    pub t: f64,
    /// Unit tangent, root -> tip.
    pub tangent: DVec3,
    /// Entry point on the fibre surface: the origin of shadow rays, fibre counts and scattered
    /// rays (as in Cycles). In interpenetrating hair the axis point often lies inside another
    /// strand, which would then count as an occluder (docs/reference.md, "Known traps").
    pub point: DVec3,
    /// The point on the fibre axis closest to the entry point: where the far-field fibre model
    /// takes its frame (tangent) and t.
    pub axis_point: DVec3,
}

impl Bvh {
    /// Closest fibre entry along o + t dir with t in (tmin, tmax). `dir` need not be unit (t is
    /// then in units of |dir|).
    ///
    /// Tie rule: among capsules entered at exactly the same t the one with the smaller
    /// (strand, segment) wins, so the result is the minimum of (t_in, strand, segment) over the
    /// capsules entered and does not depend on the traversal order. (Consecutive capsules of a
    /// strand share an end sphere: a ray through the joint's sphere enters both at the same t,
    /// and then the segment nearer the root wins.) [`Bvh::intersect_bundle`] follows the same
    /// rule and returns the same hits.
    pub fn intersect(
        &self,
        o: DVec3,
        dir: DVec3,
        tmin: f64,
        tmax: f64,
        exclude: Option<Exclude>,
    ) -> Option<Hit> {
        let mut best_t = tmax;
        let mut best: Option<u32> = None;
        self.traverse(o, dir, tmin, &mut best_t, |pi, t_lim| {
            let c = &self.prims[pi];
            let (t_in, _) = c.interval(o, dir)?;
            // (The rule of `closer`, with the best's key looked up only at a tie.)
            if t_in <= tmin
                || !(t_in < t_lim
                    || (t_in == t_lim
                        && best.is_some_and(|b| c.key() < self.prims[b as usize].key())))
            {
                return None;
            }
            if let Some(e) = exclude {
                if c.strand as usize == e.strand && t_in <= e.t_exit {
                    return None;
                }
            }
            best = Some(pi as u32);
            Some(t_in)
        });
        Some(self.hit_record(best? as usize, o, dir, best_t))
    }

    /// Closest entry into a strand's TUBE along o + t dir, t in (tmin, tmax): like
    /// [`Bvh::intersect`], but an entry into a capsule at a point strictly inside a neighbouring
    /// capsule of the same strand (within two segments: the inner surfaces where a polyline's
    /// capsules overlap) is no hit, and the query goes on past it. Together with `intersect`'s
    /// rule (a capsule containing the origin is not seen) a ray sees a fibre only where it
    /// enters the strand's tube from outside, as Cycles' thick curves do. The path tracer uses
    /// it for scattered and shadow rays alike.
    pub fn intersect_tube(
        &self,
        o: DVec3,
        dir: DVec3,
        tmin: f64,
        tmax: f64,
        exclude: Option<Exclude>,
    ) -> Option<Hit> {
        let mut t0 = tmin;
        // Each pass moves past one inner surface; more than a few in a row happen only for a
        // ray running along a strand, which the cap ends as a miss of that strand's joints.
        for _ in 0..64 {
            let h = self.intersect(o, dir, t0, tmax, exclude)?;
            if !self.inside_neighbour_capsule(h.strand, h.segment, h.point) {
                return Some(h);
            }
            t0 = h.distance;
        }
        None
    }

    /// Whether `p` is strictly inside a capsule of `strand` within two segments of `seg` (other
    /// than `seg` itself), with a relative margin of 1e-9 of the radius for rounding.
    fn inside_neighbour_capsule(&self, strand: usize, seg: usize, p: DVec3) -> bool {
        let g = &self.geometry;
        let pts = g.strand_points(strand);
        if pts.len() < 2 {
            return false;
        }
        let r = g.radius[strand];
        let (lo, hi) = (seg.saturating_sub(2), (seg + 2).min(pts.len() - 2));
        (lo..=hi).filter(|&k| k != seg).any(|k| {
            let (a, d) = (pts[k], pts[k + 1] - pts[k]);
            let s = ((p - a).dot(d) / d.length_squared().max(1e-300)).clamp(0.0, 1.0);
            (p - (a + d * s)).length() < r * (1.0 - 1e-9)
        })
    }

    /// The hit record of capsule `pi` entered at `t` along o + t dir.
    pub(super) fn hit_record(&self, pi: usize, o: DVec3, dir: DVec3, t_hit: f64) -> Hit {
        let c = &self.prims[pi];
        let point = o + dir * t_hit;
        let s = ((point - c.p0).dot(c.d) / c.d.length_squared().max(1e-300)).clamp(0.0, 1.0);
        let strand = c.strand as usize;
        let seg = c.seg as usize;
        let base = self.geometry.offsets[strand] + seg;
        let t = self.geometry.t[base] * (1.0 - s) + self.geometry.t[base + 1] * s;
        Hit {
            distance: t_hit,
            strand,
            segment: seg,
            s,
            t,
            tangent: self.geometry.tangent(strand, seg, s),
            point,
            axis_point: c.p0 + c.d * s,
        }
    }
}

/// The closest-hit order of [`Bvh::intersect`] and [`Bvh::intersect_bundle`]: entry `t` of a
/// capsule with tie key `key` beats the best so far (`best_t`, and `best_key` None while there is
/// none: then `best_t` is the open upper limit) when it is smaller, or equal with a smaller key.
#[inline]
pub(super) fn closer(t: f64, key: u64, best_t: f64, best_key: Option<u64>) -> bool {
    t < best_t || (t == best_t && best_key.is_some_and(|b| key < b))
}
