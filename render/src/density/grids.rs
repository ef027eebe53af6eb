//! The grids of expected fibre crossings toward several directions ([`DensityGrids`]): built
//! from the moments by one sweep per direction (over the voxels a region's lookups need, or all),
//! the Poisson visibility calibration against exact shadow rays, and the trilinear lookups.
use super::layout::{GridLayout, VoxelBox};
use super::moments::FibreMoments;
use super::sweep::sweep;
use glam::DVec3;

/// Expected fibre crossings toward several directions, interleaved per voxel so that one
/// trilinear lookup serves all of them.
#[derive(Clone, Debug)]
pub struct DensityGrids {
    pub layout: GridLayout,
    /// Unit directions toward the lights (or environment directions).
    pub directions: Vec<DVec3>,
    /// n at voxel centres: n[voxel * k + j] for direction j of k.
    n: Vec<f32>,
    /// Per direction, the visibility calibration of [`DensityGrids::calibrate_visibility`].
    kappa: Vec<f64>,
    /// Per direction, the index of the direction of the set nearest its opposite.
    opposite: Vec<usize>,
}

impl DensityGrids {
    /// Builds the grids of expected crossings toward each of `directions` (from hair to light;
    /// any lengths).
    pub fn build(moments: &FibreMoments, directions: &[DVec3]) -> DensityGrids {
        let full = moments.layout.full_box();
        DensityGrids::build_in(moments, directions, full)
    }

    /// The grids exact at lookups that read only voxels of `needed` (see
    /// [`GridLayout::lookup_box`]); each direction is swept over [`GridLayout::upstream_box`]
    /// only, and the moments must be exact there ([`DensityGrids::moments_region`]).
    pub fn build_in(
        moments: &FibreMoments,
        directions: &[DVec3],
        needed: VoxelBox,
    ) -> DensityGrids {
        use rayon::prelude::*;
        let layout = moments.layout;
        let dirs: Vec<DVec3> = directions.iter().map(|d| d.normalize()).collect();
        let k = dirs.len();
        // Each direction's values over `needed` only, in its voxel order (x fastest).
        let regions: Vec<VoxelBox> = dirs
            .iter()
            .map(|&w| layout.upstream_box(needed, w))
            .collect();
        let all = regions.iter().fold(needed, |a, &r| a.union(r));
        let planes = moments.sigma_planes(&dirs, all, true);
        let fields: Vec<Vec<f32>> = dirs
            .par_iter()
            .zip(&planes)
            .zip(&regions)
            .map(|((&w, sigma), &region)| sweep(&layout, sigma, w, region, needed))
            .collect();
        // Interleaved over `needed` only (lookups read nothing else; the rest stays 0), voxel
        // by voxel so that the writes are contiguous.
        let mut n = vec![0f32; layout.voxel_count() * k];
        let mut i = 0;
        for kk in needed.lo[2]..=needed.hi[2] {
            for jj in needed.lo[1]..=needed.hi[1] {
                let row = layout.index(needed.lo[0], jj, kk);
                for v in row..=row + (needed.hi[0] - needed.lo[0]) {
                    for (o, f) in n[v * k..(v + 1) * k].iter_mut().zip(&fields) {
                        *o = f[i];
                    }
                    i += 1;
                }
            }
        }
        let opposite = nearest_opposites(&dirs);
        DensityGrids {
            layout,
            directions: dirs,
            n,
            kappa: vec![1.0; k],
            opposite,
        }
    }

    /// The voxels where the moments must be exact for [`DensityGrids::build_in`] toward
    /// `directions` to be exact in `needed`.
    pub fn moments_region(layout: &GridLayout, directions: &[DVec3], needed: VoxelBox) -> VoxelBox {
        directions.iter().fold(needed, |acc, &w| {
            acc.union(layout.upstream_box(needed, w.normalize()))
        })
    }

    /// Fits, per direction j, the factor kappa_j of the Poisson visibility exp(-kappa_j n) to
    /// exact shadow rays from `points` (fibre surface points given as (point, strand, segment),
    /// typically the camera's first hits): kappa_j makes the mean of exp(-kappa_j n_grid) equal
    /// the fraction of points whose exact count toward j (own fibre excluded) is zero.
    ///
    /// Why: fibres are lumpy (strands in clumps, gaps between layers), so at a given mean count
    /// more points see the light unobstructed than a Poisson medium would let through, and
    /// exp(-n) of the grid's mean underestimates visibility (Jensen). Rendering then takes
    /// exp(-kappa_j n_grid) as the unobstructed share toward j, and spreads the rest, 1 - that,
    /// over a Poisson count of mean n_grid given at least one fibre (`crate::integrator`, ambient).
    pub fn calibrate_visibility(
        &mut self,
        bvh: &crate::bvh::Bvh,
        points: &[(DVec3, usize, usize)],
    ) {
        let k = self.directions.len();
        if points.is_empty() || k == 0 {
            return;
        }
        let mut grid_n = vec![vec![0.0; points.len()]; k];
        let mut zero = vec![0usize; k];
        let mut tmp = vec![0.0; k];
        for (i, &(x, s, seg)) in points.iter().enumerate() {
            self.crossings(x, &mut tmp);
            for j in 0..k {
                grid_n[j][i] = tmp[j];
                let w = self.directions[j];
                let ex = bvh.self_exclusion(s, seg, x, w);
                if !bvh.occluded(x, w, 0.0, f64::INFINITY, Some(ex)) {
                    zero[j] += 1;
                }
            }
        }
        let m = points.len() as f64;
        self.kappa = (0..k)
            .map(|j| {
                let target = zero[j] as f64 / m;
                // exp_neg (relative error ~2e-10, kappa moves by less than that) instead of the
                // library exp: 50 bisection steps x the points x the directions of them.
                let mean_vis = |kap: f64| {
                    grid_n[j]
                        .iter()
                        .map(|n| crate::sampling::exp_neg(-kap * n))
                        .sum::<f64>()
                        / m
                };
                // mean_vis falls monotonically from 1 (kappa 0); bisection on [0, 4], the upper
                // end allowing a grid that underestimates by 4x.
                if target >= 1.0 {
                    return 0.0;
                }
                if mean_vis(4.0) >= target {
                    return 4.0;
                }
                let (mut lo, mut hi) = (0.0, 4.0);
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if mean_vis(mid) > target {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            })
            .collect();
    }

    /// The per-direction factors of [`DensityGrids::calibrate_visibility`] (1 before).
    pub fn kappa(&self) -> &[f64] {
        &self.kappa
    }

    /// Per direction j, the index of the direction of the set nearest -directions[j] (the
    /// largest -d_i . d_j; the lowest index on ties).
    pub fn opposite(&self) -> &[usize] {
        &self.opposite
    }

    pub fn len(&self) -> usize {
        self.directions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.directions.is_empty()
    }

    /// Expected number of fibres crossed from p toward each direction (trilinear in the voxel
    /// centres; clamped to the grid, which holds all fibres), written to `out[..len()]`.
    pub fn crossings(&self, p: DVec3, out: &mut [f64]) {
        let k = self.directions.len();
        out[..k].iter_mut().for_each(|v| *v = 0.0);
        let l = &self.layout;
        let c = l.coords(p);
        let max = DVec3::new(
            l.dims[0] as f64 - 1.0,
            l.dims[1] as f64 - 1.0,
            l.dims[2] as f64 - 1.0,
        );
        let c = c.clamp(DVec3::ZERO, max);
        // c >= 0 here, so truncation is floor (and avoids a libm call per lookup).
        let base = DVec3::new(c.x as u64 as f64, c.y as u64 as f64, c.z as u64 as f64)
            .min(max - DVec3::ONE)
            .max(DVec3::ZERO);
        let f = c - base;
        let (i, j0, k0) = (base.x as usize, base.y as usize, base.z as usize);
        for dk in 0..2 {
            for dj in 0..2 {
                for di in 0..2 {
                    let (ii, jj, kk) = (
                        (i + di).min(l.dims[0] - 1),
                        (j0 + dj).min(l.dims[1] - 1),
                        (k0 + dk).min(l.dims[2] - 1),
                    );
                    let wx = if di == 0 { 1.0 - f.x } else { f.x };
                    let wy = if dj == 0 { 1.0 - f.y } else { f.y };
                    let wz = if dk == 0 { 1.0 - f.z } else { f.z };
                    let w = wx * wy * wz;
                    if w == 0.0 {
                        continue;
                    }
                    let base = l.index(ii, jj, kk) * k;
                    for (o, &x) in out[..k].iter_mut().zip(&self.n[base..base + k]) {
                        *o += w * x as f64;
                    }
                }
            }
        }
    }

    /// Expected crossings toward direction `j` only.
    pub fn crossings_toward(&self, p: DVec3, j: usize) -> f64 {
        let k = self.directions.len();
        if k <= 64 {
            let mut tmp = [0.0; 64];
            self.crossings(p, &mut tmp);
            tmp[j]
        } else {
            let mut tmp = vec![0.0; k];
            self.crossings(p, &mut tmp);
            tmp[j]
        }
    }
}

/// Per direction, the index of the direction nearest its opposite (see
/// [`DensityGrids::opposite`]).
fn nearest_opposites(dirs: &[DVec3]) -> Vec<usize> {
    dirs.iter()
        .map(|&d| {
            let mut best = (0, f64::NEG_INFINITY);
            for (i, &e) in dirs.iter().enumerate() {
                let c = -d.dot(e);
                if c > best.1 {
                    best = (i, c);
                }
            }
            best.0
        })
        .collect()
}
