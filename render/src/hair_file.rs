//! Cem Yuksel's binary HAIR format (`.hair`, cemyuksel.com/research/hairmodels), read and write.
//!
//! Layout, little endian:
//!
//! | bytes | field |
//! | --- | --- |
//! | 0..4 | magic `HAIR` |
//! | 4..8 | u32 hair_count (strands) |
//! | 8..12 | u32 point_count (all strands) |
//! | 12..16 | u32 flags: bit 0 segments array, 1 points, 2 thickness, 3 transparency, 4 colour |
//! | 16..20 | u32 default segments per strand (used when there is no segments array) |
//! | 20..24 | f32 default thickness: a DIAMETER (used when there is no thickness array) |
//! | 24..28 | f32 default transparency |
//! | 28..40 | f32[3] default colour |
//! | 40..128 | char[88] info (free text, NUL padded) |
//!
//! Then the arrays whose flag is set, in this order: u16 segments[hair_count] (points of a
//! strand = segments + 1), f32 points[point_count][3], f32 thickness[point_count],
//! f32 transparency[point_count], f32 colour[point_count][3].
//!
//! We keep points and thickness. A [`Strand`] has one radius, so with a thickness array the
//! strand radius is half the mean of its points' thicknesses. Transparency and colour arrays
//! are checked for size and skipped (melanin gives the colour). The format stores no root UV:
//! [`read_hair`] assigns the spherical projection of `strands.rs` (call
//! [`HairModel::assign_planar_uv`] for a swatch). Trailing bytes after the last array are
//! allowed and ignored (the reference reader ignores them too).

use crate::strands::{GeometryError, HairModel, SanitizeReport, Strand};
use glam::DVec3;
use std::path::Path;

const HEADER_LEN: usize = 128;
const FLAG_SEGMENTS: u32 = 1;
const FLAG_POINTS: u32 = 2;
const FLAG_THICKNESS: u32 = 4;
const FLAG_TRANSPARENCY: u32 = 8;
const FLAG_COLOUR: u32 = 16;

/// The header fields of a .hair file.
#[derive(Clone, Debug, PartialEq)]
pub struct HairHeader {
    pub hair_count: u32,
    pub point_count: u32,
    pub flags: u32,
    pub default_segments: u32,
    /// A diameter, in file units.
    pub default_thickness: f32,
    pub default_transparency: f32,
    pub default_colour: [f32; 3],
    /// The info text up to its first NUL (lossy UTF-8).
    pub info: String,
}

/// A .hair file as read: the model (sanitized), the header and what sanitizing removed.
#[derive(Clone, Debug)]
pub struct HairFile {
    pub model: HairModel,
    pub header: HairHeader,
    pub report: SanitizeReport,
}

/// Reads a .hair file into a [`HairModel`] (see [`read_hair_file`]).
pub fn read_hair(path: impl AsRef<Path>) -> Result<HairModel, GeometryError> {
    read_hair_file(path).map(|f| f.model)
}

/// Reads a .hair file: every flag combination with a points array; radius = thickness / 2;
/// root UVs by [`HairModel::assign_spherical_uv`]. Strands with a NaN point or zero length
/// are dropped and counted in the report; Err if none are left.
pub fn read_hair_file(path: impl AsRef<Path>) -> Result<HairFile, GeometryError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| GeometryError::io(path, e))?;
    parse_hair(&bytes, path)
}

/// Parses the bytes of a .hair file; `path` only names the source in errors.
pub fn parse_hair(bytes: &[u8], path: &Path) -> Result<HairFile, GeometryError> {
    let err = |m: String| GeometryError::format(path, m);
    if bytes.len() < HEADER_LEN {
        return Err(err(format!(
            "truncated .hair file: {} bytes, the header alone is {HEADER_LEN}",
            bytes.len()
        )));
    }
    if &bytes[0..4] != b"HAIR" {
        return Err(err(format!(
            "not a .hair file: magic is {:?}, expected \"HAIR\"",
            String::from_utf8_lossy(&bytes[0..4])
        )));
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let f32_at =
        |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let info_raw = &bytes[40..128];
    let info_end = info_raw
        .iter()
        .position(|&c| c == 0)
        .unwrap_or(info_raw.len());
    let header = HairHeader {
        hair_count: u32_at(4),
        point_count: u32_at(8),
        flags: u32_at(12),
        default_segments: u32_at(16),
        default_thickness: f32_at(20),
        default_transparency: f32_at(24),
        default_colour: [f32_at(28), f32_at(32), f32_at(36)],
        info: String::from_utf8_lossy(&info_raw[..info_end]).into_owned(),
    };
    let n = header.hair_count as u64;
    let np = header.point_count as u64;
    let flags = header.flags;
    if flags & FLAG_POINTS == 0 {
        return Err(err(format!(
            "flags {flags:#x} have no points array (bit 1): nothing to render"
        )));
    }
    if flags & !0x1f != 0 {
        return Err(err(format!(
            "flags {flags:#x} set unknown bits (only bits 0-4 are defined): not a HAIR file or a newer variant"
        )));
    }
    if n == 0 {
        return Err(err("hair_count is 0: the file holds no strands".into()));
    }

    // Array sizes in bytes, in file order; u64 so absurd counts cannot overflow.
    let seg_bytes = if flags & FLAG_SEGMENTS != 0 { 2 * n } else { 0 };
    let pts_bytes = 12 * np;
    let thick_bytes = if flags & FLAG_THICKNESS != 0 {
        4 * np
    } else {
        0
    };
    let transp_bytes = if flags & FLAG_TRANSPARENCY != 0 {
        4 * np
    } else {
        0
    };
    let col_bytes = if flags & FLAG_COLOUR != 0 { 12 * np } else { 0 };
    let needed = HEADER_LEN as u64 + seg_bytes + pts_bytes + thick_bytes + transp_bytes + col_bytes;
    if (bytes.len() as u64) < needed {
        return Err(err(format!(
            "truncated .hair file: header says {n} strands and {np} points with flags {flags:#x}, \
             which need {needed} bytes, but the file has {}",
            bytes.len()
        )));
    }

    if flags & FLAG_SEGMENTS == 0 {
        // Checked before anything is allocated, so a huge hair_count cannot allocate: once it
        // matches point_count, the file length above bounds it.
        let implied = n.checked_mul(header.default_segments as u64 + 1);
        if implied != Some(np) {
            return Err(err(format!(
                "point_count is {np} but {n} strands x (default_segments {} + 1) points differ",
                header.default_segments
            )));
        }
    }

    let mut off = HEADER_LEN;
    let segments: Vec<u32> = if flags & FLAG_SEGMENTS != 0 {
        let v = (0..n as usize)
            .map(|i| u16::from_le_bytes([bytes[off + 2 * i], bytes[off + 2 * i + 1]]) as u32)
            .collect();
        off += seg_bytes as usize;
        v
    } else {
        vec![header.default_segments; n as usize]
    };
    let total_points: u64 = segments.iter().map(|&s| s as u64 + 1).sum();
    if total_points != np {
        return Err(err(format!(
            "point_count is {np} but the segment counts ({}) add up to {total_points} points",
            if flags & FLAG_SEGMENTS != 0 {
                "from the segments array".to_string()
            } else {
                format!("{n} strands x default {} + 1", header.default_segments)
            }
        )));
    }
    let pts_off = off;
    off += pts_bytes as usize;
    let thick_off = (flags & FLAG_THICKNESS != 0).then_some(off);

    let default_radius = header.default_thickness as f64 / 2.0;
    if thick_off.is_none() && !(default_radius.is_finite() && default_radius > 0.0) {
        return Err(err(format!(
            "no thickness array and default_thickness is {} (must be a finite diameter > 0)",
            header.default_thickness
        )));
    }

    let mut model = HairModel {
        strands: Vec::with_capacity(n as usize),
    };
    let mut k = 0usize; // running point index
    for &seg in &segments {
        let m = seg as usize + 1;
        let points: Vec<DVec3> = (k..k + m)
            .map(|j| {
                let o = pts_off + 12 * j;
                DVec3::new(f32_at(o) as f64, f32_at(o + 4) as f64, f32_at(o + 8) as f64)
            })
            .collect();
        let radius = match thick_off {
            Some(to) => {
                (k..k + m).map(|j| f32_at(to + 4 * j) as f64).sum::<f64>() / (2.0 * m as f64)
            }
            None => default_radius,
        };
        model.strands.push(Strand::new(points, radius));
        k += m;
    }
    let report = model.sanitize();
    if model.strands.is_empty() {
        return Err(err(format!(
            "no usable strand: all {n} are degenerate or non-finite ({report:?})"
        )));
    }
    model.assign_spherical_uv();
    Ok(HairFile {
        model,
        header,
        report,
    })
}

/// Writes `model` as a .hair file, atomically ([`crate::atomic_file`]). Flags are segments +
/// points, plus a thickness array when the strands' radii differ (else default_thickness =
/// 2 x the common radius). Points are stored as f32. Root UVs are not stored (the format has
/// no field for them). Err for an empty or invalid model, a strand of over 65 536 points, or one
/// that f32 cannot hold (a coordinate or diameter beyond f32::MAX, all points equal in f32).
pub fn write_hair(path: impl AsRef<Path>, model: &HairModel) -> Result<(), GeometryError> {
    let path = path.as_ref();
    let bytes = encode_hair(model, "melanin")?;
    write_atomic(path, &bytes)
}

/// Encodes `model` in the HAIR format (see [`write_hair`]); `info` is truncated to 87 bytes.
pub fn encode_hair(model: &HairModel, info: &str) -> Result<Vec<u8>, GeometryError> {
    if model.strands.is_empty() {
        return Err(GeometryError::Invalid(
            "cannot write a .hair file with no strands".into(),
        ));
    }
    for (i, s) in model.strands.iter().enumerate() {
        if s.points.len() < 2 || s.points.len() > u16::MAX as usize + 1 {
            return Err(GeometryError::Invalid(format!(
                "strand {i} has {} points; the HAIR format holds 2 to 65536 per strand",
                s.points.len()
            )));
        }
        if s.points.iter().any(|p| !p.is_finite()) || !(s.radius.is_finite() && s.radius > 0.0) {
            return Err(GeometryError::Invalid(format!(
                "strand {i} has a non-finite point or a radius that is not > 0"
            )));
        }
        // What is written is f32: it must stay finite, and the strand must keep a length
        // (else the reader drops it, and our own file would not read back).
        let written: Vec<DVec3> = s.points.iter().map(|p| p.as_vec3().as_dvec3()).collect();
        if let Some(k) = written.iter().position(|p| !p.is_finite()) {
            return Err(GeometryError::Invalid(format!(
                "strand {i} point {k} {:?} is beyond the f32 range of the HAIR format",
                s.points[k]
            )));
        }
        if !(written.windows(2).any(|w| w[0] != w[1])) {
            return Err(GeometryError::Invalid(format!(
                "strand {i} has zero length (all its points are equal in f32)"
            )));
        }
        if !((2.0 * s.radius) as f32).is_finite() {
            return Err(GeometryError::Invalid(format!(
                "strand {i} radius {} is beyond the f32 range of the HAIR format",
                s.radius
            )));
        }
    }
    let n = model.strands.len();
    let np: usize = model.point_count();
    if n > u32::MAX as usize || np > u32::MAX as usize {
        return Err(GeometryError::Invalid(format!(
            "{n} strands / {np} points do not fit the format's u32 counts"
        )));
    }
    let r0 = model.strands[0].radius;
    let uniform = model.strands.iter().all(|s| s.radius == r0);
    let mut flags = FLAG_SEGMENTS | FLAG_POINTS;
    if !uniform {
        flags |= FLAG_THICKNESS;
    }
    let mut out = Vec::with_capacity(HEADER_LEN + 2 * n + 16 * np);
    out.extend_from_slice(b"HAIR");
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(np as u32).to_le_bytes());
    out.extend_from_slice(&flags.to_le_bytes());
    let default_segments = (model.strands[0].points.len() - 1) as u32;
    out.extend_from_slice(&default_segments.to_le_bytes());
    out.extend_from_slice(&f32_diameter(r0).to_le_bytes());
    out.extend_from_slice(&0f32.to_le_bytes());
    for _ in 0..3 {
        out.extend_from_slice(&0f32.to_le_bytes());
    }
    let mut info_bytes = [0u8; 88];
    let ib = info.as_bytes();
    let len = ib.len().min(87);
    info_bytes[..len].copy_from_slice(&ib[..len]);
    out.extend_from_slice(&info_bytes);
    debug_assert_eq!(out.len(), HEADER_LEN);
    for s in &model.strands {
        out.extend_from_slice(&((s.points.len() - 1) as u16).to_le_bytes());
    }
    for s in &model.strands {
        for p in &s.points {
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
    }
    if !uniform {
        for s in &model.strands {
            let d = f32_diameter(s.radius);
            for _ in &s.points {
                out.extend_from_slice(&d.to_le_bytes());
            }
        }
    }
    Ok(out)
}

/// The f32 thickness (a diameter) written for a radius > 0: 2 r rounded to f32, but at least
/// f32's smallest subnormal, so a radius below 7e-46 is not written as 0 (which no reader
/// accepts) but as the smallest diameter the format holds.
fn f32_diameter(radius: f64) -> f32 {
    ((2.0 * radius) as f32).max(f32::from_bits(1))
}

/// Writes `bytes` atomically ([`crate::atomic_file::write_bytes`]), so a reader never sees a
/// half-written file.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), GeometryError> {
    crate::atomic_file::write_bytes(path, bytes).map_err(|e| GeometryError::io(path, e))
}
