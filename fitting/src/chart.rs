//! A colour chart in the photo as the exposure reference: its patches' reference colours, the
//! spec key `exposure.chart`, and the calibration it gives (the linear value of albedo 1 per
//! channel, i.e. exposure and white balance, and the colour residual of every patch).
//!
//! A chart patch is a Lambertian surface facing the camera, lit like a grey card: under the
//! fitter's convention (a light of unit irradiance, the ambient as a radiance ratio) a patch of
//! linear albedo a_c reads `X_c a_c (cos_l / pi + ambient)`, so the per-channel value of albedo
//! 1, `G_c`, stands for a grey card's `mean_c / albedo`, and the chart sets the exposure exactly
//! as a card does, from 24 patches instead of one.
use crate::photo::Photo;
use crate::response::{fit_response, ResponseError, ResponseFit, Sample};
use crate::spec::SpecError;
use serde_json::Value;

/// The X-Rite (Macbeth) ColorChecker Classic, 24 patches in the order the chart is printed,
/// row by row, dark skin first, black 2 last: the sRGB (IEC 61966-2-1, D65) 8-bit values as
/// commonly published for the chart (BabelColor's tables and the Wikipedia article
/// "ColorChecker", derived from the manufacturer's L*a*b* D50 data).
pub const COLORCHECKER24: [(&str, [u8; 3]); 24] = [
    ("dark skin", [115, 82, 68]),
    ("light skin", [194, 150, 130]),
    ("blue sky", [98, 122, 157]),
    ("foliage", [87, 108, 67]),
    ("blue flower", [133, 128, 177]),
    ("bluish green", [103, 189, 170]),
    ("orange", [214, 126, 44]),
    ("purplish blue", [80, 91, 166]),
    ("moderate red", [193, 90, 99]),
    ("purple", [94, 60, 108]),
    ("yellow green", [157, 188, 64]),
    ("orange yellow", [224, 163, 46]),
    ("blue", [56, 61, 150]),
    ("green", [70, 148, 73]),
    ("red", [175, 54, 60]),
    ("yellow", [231, 199, 31]),
    ("magenta", [187, 86, 149]),
    ("cyan", [8, 133, 161]),
    ("white 9.5", [243, 243, 242]),
    ("neutral 8", [200, 200, 200]),
    ("neutral 6.5", [160, 160, 160]),
    ("neutral 5", [122, 122, 121]),
    ("neutral 3.5", [85, 85, 85]),
    ("black 2", [52, 52, 52]),
];

/// A patch code at or above this (in [0, 1]) is left out: the top codes of a display-referred
/// photo are the shoulder of its tone curve or clipped, where one code stands for a wide range
/// of light (and a clipped channel for any brighter value).
pub const CODE_CLIP: f64 = 0.98;
/// A patch code below this is left out: 2.5 codes of 255, where quantisation and sensor noise
/// are tens of percent of the value.
pub const CODE_NOISE_FLOOR: f64 = 0.01;
/// A patch channel with more than this share of its pixels clipped is left out: a flat patch
/// whose noise reaches the top of the range lies at the clip itself, and the mean of its
/// unclipped pixels reads low (one pixel in a hundred allows for ringing at a rect's edge).
pub const CLIPPED_SHARE: f64 = 0.01;
/// Warning thresholds of the chart residual: mean and single-patch Delta E00.
pub const WARN_MEAN_DE: f64 = 3.0;
pub const WARN_PATCH_DE: f64 = 6.0;

/// One patch of a chart: name, pixel rect [x, y, w, h] and reference sRGB-8 colour.
#[derive(Clone, Debug, PartialEq)]
pub struct ChartPatch {
    pub name: String,
    pub rect: [usize; 4],
    pub srgb8: [u8; 3],
}

impl ChartPatch {
    /// The reference colour as linear albedo per channel (the sRGB decoding of its 8-bit code).
    pub fn albedo(&self) -> [f64; 3] {
        self.srgb8
            .map(|c| crate::photo::srgb_to_linear(c as f64 / 255.0))
    }
}

/// A chart of the spec: its kind ("colorchecker24" or "custom") and its patches.
#[derive(Clone, Debug, PartialEq)]
pub struct Chart {
    pub kind: &'static str,
    pub patches: Vec<ChartPatch>,
}

/// Parses `exposure.chart`: `{"kind": "colorchecker24", "patches": [[x, y, w, h], ...]}` (24
/// rects in the chart's order) or `{"patches": [{"rect": [x, y, w, h], "srgb8": [r, g, b],
/// "name": "..."}, ...]}` (any chart; `name` optional).
pub fn parse_chart(v: &Value) -> Result<Chart, SpecError> {
    let key = "exposure.chart";
    let m = v
        .as_object()
        .ok_or_else(|| SpecError(format!("key `{key}`: {v} is not an object")))?;
    if let Some(k) = m.keys().find(|k| *k != "kind" && *k != "patches") {
        return Err(SpecError(format!(
            "key `{key}`: unknown key `{k}` (expected `kind`, `patches`)"
        )));
    }
    let patches = m
        .get("patches")
        .ok_or_else(|| SpecError(format!("key `{key}.patches`: missing")))?;
    let list = patches
        .as_array()
        .ok_or_else(|| SpecError(format!("key `{key}.patches`: {patches} is not an array")))?;
    if list.is_empty() {
        return Err(SpecError(format!("key `{key}.patches`: empty")));
    }
    let rect_of = |i: usize, r: &Value| -> Result<[usize; 4], SpecError> {
        let q: [i64; 4] = serde_json::from_value(r.clone()).map_err(|_| {
            SpecError(format!(
                "key `{key}.patches[{i}]`: {r} is not [x, y, w, h] integers"
            ))
        })?;
        if q.iter().any(|&v| v < 0) || q[2] == 0 || q[3] == 0 {
            return Err(SpecError(format!(
                "key `{key}.patches[{i}]`: {q:?}: x, y must be >= 0 and w, h > 0"
            )));
        }
        Ok([q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize])
    };
    match m.get("kind") {
        Some(Value::String(k)) if k == "colorchecker24" => {
            if list.len() != COLORCHECKER24.len() {
                return Err(SpecError(format!(
                    "key `{key}.patches`: {} rects, the colorchecker24 chart has 24 (in the chart's order, dark skin first, black 2 last)",
                    list.len()
                )));
            }
            let mut out = Vec::new();
            for (i, (r, (name, srgb8))) in list.iter().zip(COLORCHECKER24).enumerate() {
                if r.is_object() {
                    return Err(SpecError(format!(
                        "key `{key}.patches[{i}]`: with `kind` \"colorchecker24\" each patch is a rect [x, y, w, h] (the reference colours are built in)"
                    )));
                }
                out.push(ChartPatch {
                    name: name.to_string(),
                    rect: rect_of(i, r)?,
                    srgb8,
                });
            }
            Ok(Chart {
                kind: "colorchecker24",
                patches: out,
            })
        }
        Some(other) => Err(SpecError(format!(
            "key `{key}.kind`: {other} is not \"colorchecker24\" (for another chart leave `kind` out and give each patch's `rect` and `srgb8`)"
        ))),
        None => {
            let mut out = Vec::new();
            for (i, p) in list.iter().enumerate() {
                let label = format!("{key}.patches[{i}]");
                let o = p.as_object().ok_or_else(|| {
                    SpecError(format!(
                        "key `{label}`: {p} is not {{\"rect\": [x, y, w, h], \"srgb8\": [r, g, b]}} (plain rects need `kind` \"colorchecker24\")"
                    ))
                })?;
                if let Some(k) = o
                    .keys()
                    .find(|k| *k != "rect" && *k != "srgb8" && *k != "name")
                {
                    return Err(SpecError(format!(
                        "key `{label}`: unknown key `{k}` (expected `rect`, `srgb8`, `name`)"
                    )));
                }
                let r = o
                    .get("rect")
                    .ok_or_else(|| SpecError(format!("key `{label}.rect`: missing")))?;
                let c = o
                    .get("srgb8")
                    .ok_or_else(|| SpecError(format!("key `{label}.srgb8`: missing")))?;
                let srgb8: [u8; 3] = serde_json::from_value(c.clone()).map_err(|_| {
                    SpecError(format!(
                        "key `{label}.srgb8`: {c} is not [r, g, b] integers in 0..=255"
                    ))
                })?;
                let name = match o.get("name") {
                    None => format!("patch {i}"),
                    Some(Value::String(s)) if !s.trim().is_empty() => s.clone(),
                    Some(n) => {
                        return Err(SpecError(format!(
                            "key `{label}.name`: {n} is not a non-empty string"
                        )))
                    }
                };
                out.push(ChartPatch {
                    name,
                    rect: rect_of(i, r)?,
                    srgb8,
                });
            }
            Ok(Chart {
                kind: "custom",
                patches: out,
            })
        }
    }
}

impl Chart {
    /// The first patch whose rect is not inside a `w` x `h` photo, as an error naming it.
    pub fn check_inside(&self, w: usize, h: usize) -> Result<(), SpecError> {
        for (i, p) in self.patches.iter().enumerate() {
            let r = p.rect;
            if r[0] + r[2] > w || r[1] + r[3] > h {
                return Err(SpecError(format!(
                    "key `exposure.chart.patches[{i}]` (\"{}\") {:?} lies outside the {w}x{h} photo",
                    p.name, r
                )));
            }
        }
        Ok(())
    }
}

/// One patch as measured, per channel: the mean of the pixels unclipped in that channel, how
/// many those are and how many are clipped in it.
pub type PatchMeasure = crate::photo::ChannelMeans;

/// Measures every patch of the chart in the photo as decoded (codes or linear values).
pub fn measure(photo: &Photo, chart: &Chart) -> Vec<PatchMeasure> {
    chart
        .patches
        .iter()
        .map(|p| photo.rect_channel_means(inset(p.rect)))
        .collect()
}

/// The central part of a patch's rect that is measured: a sixth of its size off each side
/// (none below 3 px). A patch's edge mixes with its neighbour and the chart's frame, through
/// the lens's blur, a hand-drawn rect and JPEG's 8 x 8 blocks and halved chroma.
pub fn inset(r: [usize; 4]) -> [usize; 4] {
    let (dx, dy) = (r[2] / 6, r[3] / 6);
    [r[0] + dx, r[1] + dy, r[2] - 2 * dx, r[3] - 2 * dy]
}

/// Whether channel c of a measured patch is usable: at most [`CLIPPED_SHARE`] of its pixels
/// clipped in that channel, and (where the photo has codes) its code inside
/// [[`CODE_NOISE_FLOOR`], [`CODE_CLIP`]).
fn usable(m: &PatchMeasure, c: usize, code: Option<f64>) -> bool {
    let total = m.pixels[c] + m.clipped[c];
    if m.pixels[c] == 0 || (m.clipped[c] as f64) > CLIPPED_SHARE * total as f64 {
        return false;
    }
    match code {
        Some(p) => (CODE_NOISE_FLOOR..CODE_CLIP).contains(&p),
        None => true,
    }
}

/// Fits the camera response to the chart in a photo decoded to codes (`Transfer::Code`): the
/// patch means are codes in [0, 1]. Errors name the key and, for a chart out of order, the
/// patches.
#[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
pub fn fit_chart_response(codes: &Photo, chart: &Chart) -> Result<ResponseFit, SpecError> {
    let meas = measure(codes, chart);
    let mut samples = Vec::new();
    for (i, (p, m)) in chart.patches.iter().zip(&meas).enumerate() {
        let a = p.albedo();
        for c in 0..3 {
            if usable(m, c, Some(m.mean[c])) {
                samples.push(Sample {
                    code: m.mean[c],
                    albedo: a[c],
                    channel: c,
                    patch: i,
                });
            }
        }
    }
    let ch = ["red", "green", "blue"];
    fit_response(&samples).map_err(|e| {
        SpecError(match e {
            ResponseError::TooFew { usable, needed } => format!(
                "key `photo_encoding` \"chart\": only {usable} patch channels of `exposure.chart` are usable (not clipped, codes in [{CODE_NOISE_FLOOR}, {CODE_CLIP})); the response needs {needed}"
            ),
            ResponseError::TooNarrow { lo, hi } => format!(
                "key `photo_encoding` \"chart\": the usable patches of `exposure.chart` span codes {lo:.3} to {hi:.3} only; the response needs a chart from dark to light (a factor of {} at least)",
                crate::response::MIN_CODE_SPAN
            ),
            ResponseError::NotMonotone {
                channel,
                brighter,
                darker,
            } => format!(
                "key `exposure.chart`: the patches do not follow their reference colours: in {} \"{}\" (albedo {:.3}) reads darker (code {:.3}) than \"{}\" (albedo {:.3}, code {:.3}); check the patch order and rects",
                ch[channel],
                chart.patches[brighter.patch].name,
                brighter.albedo,
                brighter.code,
                chart.patches[darker.patch].name,
                darker.albedo,
                darker.code
            ),
        })
    })
}

/// One patch of the calibration: its linear albedo as measured (the photo's linear value over
/// the gains), the reference, their Delta E00 (CIEDE2000, CIELAB D65 with albedo 1 as white),
/// and whether it entered the gains.
#[derive(Clone, Debug, PartialEq)]
pub struct PatchResult {
    pub name: String,
    pub measured: [f64; 3],
    pub reference: [f64; 3],
    pub delta_e00: f64,
    pub used: bool,
}

/// What the chart said about the photo.
#[derive(Clone, Debug, PartialEq)]
pub struct ChartCalibration {
    pub kind: &'static str,
    /// Linear value of albedo 1 per channel in the photo's linear units (exposure times white
    /// balance; the value a white card would read under the same light).
    pub gains: [f64; 3],
    pub patches: Vec<PatchResult>,
    /// Mean and largest Delta E00 over the patches used.
    pub mean_delta_e00: f64,
    pub max_delta_e00: f64,
    pub warnings: Vec<String>,
}

/// The gains and residuals of the chart in a linear photo. `code_of` gives a linear value's
/// code in the photo file (None for float files, which have no code range); it decides which
/// patch channels are usable.
pub fn calibrate(
    photo: &Photo,
    chart: &Chart,
    code_of: impl Fn(f64) -> Option<f64>,
) -> Result<ChartCalibration, SpecError> {
    let meas = measure(photo, chart);
    let refs: Vec<[f64; 3]> = chart.patches.iter().map(|p| p.albedo()).collect();
    let mut ok = vec![[false; 3]; meas.len()];
    let mut sum = [0.0; 3];
    let mut n = [0usize; 3];
    for (i, m) in meas.iter().enumerate() {
        for c in 0..3 {
            let y = m.mean[c];
            // A reference of albedo 0 in a channel (a custom chart's pure colour) says
            // nothing about that channel's gain.
            if y > 0.0 && refs[i][c] > 1e-4 && usable(m, c, code_of(y)) {
                ok[i][c] = true;
                sum[c] += (y / refs[i][c]).ln();
                n[c] += 1;
            }
        }
    }
    if let Some(c) = (0..3).find(|&c| n[c] == 0) {
        return Err(SpecError(format!(
            "key `exposure.chart`: no patch is usable in the {} channel (all clipped, black, or outside codes [{CODE_NOISE_FLOOR}, {CODE_CLIP})): the chart cannot set the exposure",
            ["red", "green", "blue"][c]
        )));
    }
    // Least squares in ln: ln G_c is the mean of ln(y / a) over the usable patches.
    let gains = [0, 1, 2].map(|c| (sum[c] / n[c] as f64).exp());
    let mut patches = Vec::new();
    for (i, m) in meas.iter().enumerate() {
        let measured = [0, 1, 2].map(|c| (m.mean[c] / gains[c]).max(0.0));
        patches.push(PatchResult {
            name: chart.patches[i].name.clone(),
            measured,
            reference: refs[i],
            delta_e00: crate::compare::delta_e00(measured, refs[i]),
            used: ok[i].iter().all(|&u| u),
        });
    }
    let used: Vec<&PatchResult> = patches.iter().filter(|p| p.used).collect();
    let (mean_de, max_de) = if used.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (
            used.iter().map(|p| p.delta_e00).sum::<f64>() / used.len() as f64,
            used.iter().map(|p| p.delta_e00).fold(0.0f64, f64::max),
        )
    };
    let mut warnings = Vec::new();
    let left_out: Vec<String> = patches
        .iter()
        .zip(&ok)
        .filter(|(_, o)| !o.iter().all(|&u| u))
        .map(|(p, o)| {
            let chans: Vec<&str> = (0..3)
                .filter(|&c| !o[c])
                .map(|c| ["R", "G", "B"][c])
                .collect();
            format!("\"{}\" ({})", p.name, chans.join(""))
        })
        .collect();
    if !left_out.is_empty() {
        warnings.push(format!(
            "chart: {} patch(es) left out in some channel (clipped, black, or a code outside [{CODE_NOISE_FLOOR}, {CODE_CLIP})): {}",
            left_out.len(),
            left_out.join(", ")
        ));
    }
    let bad: Vec<String> = used
        .iter()
        .filter(|p| p.delta_e00 > WARN_PATCH_DE)
        .map(|p| format!("\"{}\" {:.1}", p.name, p.delta_e00))
        .collect();
    if mean_de > WARN_MEAN_DE || !bad.is_empty() {
        let mut worst: Vec<&&PatchResult> = used.iter().collect();
        worst.sort_by(|a, b| b.delta_e00.total_cmp(&a.delta_e00));
        let named: Vec<String> = if bad.is_empty() {
            worst
                .iter()
                .take(3)
                .map(|p| format!("\"{}\" {:.1}", p.name, p.delta_e00))
                .collect()
        } else {
            bad
        };
        warnings.push(format!(
            "chart residual large: Delta E00 mean {mean_de:.1}, max {max_de:.1} (worst: {}); the chart does not match the photo's decoding (try `photo_encoding` \"chart\"), or the patch rects or order are off, or the chart is lit unevenly",
            named.join(", ")
        ));
    }
    Ok(ChartCalibration {
        kind: chart.kind,
        gains,
        patches,
        mean_delta_e00: mean_de,
        max_delta_e00: max_de,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn cc_rects() -> Vec<Value> {
        (0..24).map(|i| json!([i * 4, 0, 4, 4])).collect()
    }

    #[test]
    fn colorchecker_parses_with_built_in_colours() {
        let c = parse_chart(&json!({"kind": "colorchecker24", "patches": cc_rects()})).unwrap();
        assert_eq!(c.patches.len(), 24);
        assert_eq!(c.patches[0].name, "dark skin");
        assert_eq!(c.patches[23].srgb8, [52, 52, 52]);
        assert_eq!(c.patches[5].rect, [20, 0, 4, 4]);
        // Neutral 8 (200) decodes to linear 0.578.
        assert!((c.patches[19].albedo()[1] - 0.5776).abs() < 1e-3);
        assert!(c.check_inside(96, 4).is_ok());
        let e = c.check_inside(95, 4).unwrap_err().0;
        assert!(e.contains("patches[23]") && e.contains("black 2"), "{e}");
    }

    #[test]
    fn bad_charts_name_the_key() {
        let mut short = cc_rects();
        short.pop();
        for (v, needle) in [
            (json!({"kind": "colorchecker24", "patches": short}), "24"),
            (json!({"kind": "macbeth", "patches": cc_rects()}), "kind"),
            (json!({"patches": cc_rects()}), "patches[0]"),
            (
                json!({"patches": [{"rect": [0, 0, 2, 2], "srgb8": [300, 0, 0]}]}),
                "patches[0].srgb8",
            ),
            (
                json!({"patches": [{"rect": [0, 0, 0, 2], "srgb8": [3, 0, 0]}]}),
                "patches[0]",
            ),
            (
                json!({"patches": [{"rect": [0, 0, 2, 2], "rgb": [3, 0, 0]}]}),
                "`rgb`",
            ),
            (json!({"patches": []}), "patches"),
            (json!({"kind": "colorchecker24"}), "patches"),
            (
                json!({"kind": "colorchecker24", "patches": cc_rects(), "x": 1}),
                "`x`",
            ),
        ] {
            let e = parse_chart(&v).unwrap_err().0;
            assert!(
                e.contains("exposure.chart") && e.contains(needle),
                "{e} should name {needle}"
            );
        }
        let c = parse_chart(
            &json!({"patches": [{"rect": [0, 0, 2, 2], "srgb8": [200, 100, 50], "name": "tan"}]}),
        )
        .unwrap();
        assert_eq!((c.kind, c.patches[0].name.as_str()), ("custom", "tan"));
    }

    /// A linear photo of a chart: one 4 x 4 patch per chart patch, albedo times gains.
    fn chart_photo(gains: [f64; 3]) -> (Photo, Chart) {
        let c = parse_chart(&json!({"kind": "colorchecker24", "patches": cc_rects()})).unwrap();
        let (w, h) = (96, 4);
        let mut rgb = vec![[0.0f32; 3]; w * h];
        for (i, p) in c.patches.iter().enumerate() {
            let a = p.albedo();
            for y in 0..4 {
                for x in 0..4 {
                    rgb[y * w + i * 4 + x] = [0, 1, 2].map(|k| (a[k] * gains[k]) as f32);
                }
            }
        }
        (Photo::from_linear(w, h, rgb), c)
    }

    /// The calibration's gains equal the photo's within 1e-5 (relative).
    fn assert_gains(cal: &ChartCalibration, gains: [f64; 3]) {
        for (got, want) in cal.gains.iter().zip(gains) {
            assert!((got / want - 1.0).abs() < 1e-5, "{:?}", cal.gains);
        }
    }

    #[test]
    fn calibration_recovers_gains_and_warns_on_a_bad_chart() {
        let gains = [0.9, 0.7, 0.5];
        let (photo, chart) = chart_photo(gains);
        let cal = calibrate(&photo, &chart, |_| None).unwrap();
        assert_gains(&cal, gains);
        assert!(cal.max_delta_e00 < 0.01, "{}", cal.max_delta_e00);
        assert!(cal.warnings.is_empty(), "{:?}", cal.warnings);
        // The chart read through the wrong decoding (linear values taken as sRGB codes and
        // decoded again): a large residual, and a warning naming patches.
        let mut wrong = photo.clone();
        for p in &mut wrong.rgb {
            *p = p.map(|v| crate::photo::srgb_to_linear(v as f64) as f32);
        }
        let cal = calibrate(&wrong, &chart, |_| None).unwrap();
        assert!(cal.mean_delta_e00 > WARN_MEAN_DE, "{}", cal.mean_delta_e00);
        let w = cal.warnings.join(" ");
        assert!(w.contains("chart residual large") && w.contains('"'), "{w}");
        // Codes below the noise floor are left out (here the linear values are the codes):
        // yellow's blue (albedo 0.014 times gain 0.5) and cyan's red (0.0024 times 0.9).
        let cal = calibrate(&photo, &chart, Some).unwrap();
        let out: Vec<&str> = cal
            .patches
            .iter()
            .filter(|p| !p.used)
            .map(|p| p.name.as_str())
            .collect();
        assert_eq!(out, ["yellow", "cyan"]);
        // So are codes above the clip level, and named.
        let cal = calibrate(&photo, &chart, |y| Some(4.0 * y)).unwrap();
        let w = cal.warnings.join(" ");
        assert!(!cal.patches[18].used && w.contains("white 9.5"), "{w}");
    }

    #[test]
    fn patch_edges_and_channels_clipped_in_part_are_left_out() {
        // 24 patches of 12 x 12 px in a row; each patch's outer 2 px ring holds its left
        // neighbour's colour (the bleed of a soft lens or JPEG's halved chroma).
        let gains = [0.8, 0.7, 0.6];
        let rects: Vec<Value> = (0..24).map(|i| json!([i * 12, 0, 12, 12])).collect();
        let chart = parse_chart(&json!({"kind": "colorchecker24", "patches": rects})).unwrap();
        let (w, h) = (288, 12);
        let lin = |i: usize| {
            let a = chart.patches[i].albedo();
            [0, 1, 2].map(|k| (a[k] * gains[k]) as f32)
        };
        let mut rgb = vec![[0.0f32; 3]; w * h];
        for i in 0..24 {
            for y in 0..12 {
                for x in 0..12 {
                    let edge = !(2..10).contains(&x) || !(2..10).contains(&y);
                    rgb[y * w + i * 12 + x] = lin(if edge && i > 0 { i - 1 } else { i });
                }
            }
        }
        let mut photo = Photo::from_linear(w, h, rgb);
        let cal = calibrate(&photo, &chart, |_| None).unwrap();
        assert_gains(&cal, gains);
        assert!(cal.max_delta_e00 < 0.01, "{}", cal.max_delta_e00);
        // "orange" (patch 6) with a fifth of its centre clipped in red: its red is out (the
        // rest reads low), its green and blue still count.
        for y in 2..4 {
            for x in 2..10 {
                photo.clipped[y * w + 6 * 12 + x] = 0b001;
            }
        }
        let cal = calibrate(&photo, &chart, |_| None).unwrap();
        assert!(!cal.patches[6].used);
        let w = cal.warnings.join(" ");
        assert!(w.contains("\"orange\" (R)"), "{w}");
        assert_gains(&cal, gains);
        assert_eq!(inset([10, 20, 12, 6]), [12, 21, 8, 4]);
        assert_eq!(inset([0, 0, 5, 5]), [0, 0, 5, 5]);
    }
}
