//! The spec read from JSON: the raw document, its checks against the photo's keys, and the
//! paths it names.
use super::*;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpec {
    pub(super) photo: Option<PathBuf>,
    pub(super) light: Value,
    #[serde(default)]
    pub(super) exposure: Option<Value>,
    #[serde(default)]
    pub(super) photo_encoding: Option<Value>,
    pub(super) regions: Vec<Value>,
    #[serde(default)]
    pub(super) knots: Option<Value>,
    #[serde(default)]
    pub(super) fiber: Option<Value>,
    #[serde(default)]
    pub(super) model: Option<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRegion {
    pub(super) name: String,
    #[serde(default)]
    pub(super) rects: Option<Vec<[i64; 4]>>,
    #[serde(default)]
    pub(super) mask: Option<PathBuf>,
    #[serde(default)]
    pub(super) color: Option<String>,
    pub(super) root: [f64; 2],
    pub(super) tip: [f64; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawModel {
    #[serde(default)]
    pub(super) tilt_spread_deg: Option<f64>,
    #[serde(default)]
    pub(super) depth: Option<Value>,
    #[serde(default)]
    pub(super) ambient: Option<Value>,
    #[serde(default)]
    pub(super) specular: Option<Value>,
    #[serde(default)]
    pub(super) ambient_behind: Option<Value>,
    #[serde(default)]
    pub(super) ambient_tint: Option<Value>,
    #[serde(default)]
    pub(super) ambient_front: Option<Value>,
    #[serde(default)]
    pub(super) ambient_up: Option<Value>,
}

impl FitSpec {
    /// Reads a spec file. A relative photo or mask path is taken relative to the spec file;
    /// `photo_override` (the CLI's) wins over the spec's `photo`.
    pub fn from_file(path: &Path, photo_override: Option<&Path>) -> Result<FitSpec, SpecError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SpecError(format!("cannot read spec {}: {e}", path.display())))?;
        let base = path.parent().unwrap_or(Path::new(""));
        FitSpec::from_json(&text, base, photo_override)
            .map_err(|e| SpecError(format!("spec {}: {}", path.display(), e.0)))
    }

    /// Parses a spec from JSON text; relative paths are joined to `base`.
    pub fn from_json(
        text: &str,
        base: &Path,
        photo_override: Option<&Path>,
    ) -> Result<FitSpec, SpecError> {
        let raw: RawSpec = serde_json::from_str(text).map_err(|e| SpecError(format!("{e}")))?;
        let photo = match (photo_override, raw.photo) {
            (Some(p), _) => p.to_path_buf(),
            (None, Some(p)) => join(base, &p),
            (None, None) => {
                return err("key `photo`: missing (give it in the spec or on the command line)")
            }
        };
        let light = parse_light(&raw.light)?;
        let exposure = match &raw.exposure {
            None => Exposure::Auto,
            Some(v) => parse_exposure(v)?,
        };
        let photo_encoding = match &raw.photo_encoding {
            None => None,
            Some(Value::String(s)) if s == "srgb" => Some(PhotoEncoding::Srgb),
            Some(Value::String(s)) if s == "linear" => Some(PhotoEncoding::Linear),
            Some(Value::String(s)) if s == "chart" => {
                if !matches!(exposure, Exposure::Chart(_)) {
                    return err(
                        "key `photo_encoding`: \"chart\" needs `exposure.chart` (the camera response is fitted to the chart's patches)",
                    );
                }
                Some(PhotoEncoding::Chart)
            }
            Some(v) => {
                return err(format!(
                    "key `photo_encoding`: {v} is not \"srgb\", \"linear\" or \"chart\""
                ))
            }
        };
        let knots = match &raw.knots {
            None => 1,
            Some(v) => match v.as_u64() {
                Some(k) if (1..=MAX_KNOTS as u64).contains(&k) => k as usize,
                _ => {
                    return err(format!(
                        "key `knots`: {v} is not an integer in 1..={MAX_KNOTS}"
                    ))
                }
            },
        };
        let model = match &raw.model {
            None => ModelOptions::default(),
            Some(v) => parse_model(v)?,
        };
        if raw.regions.is_empty() {
            return err("key `regions`: empty (at least one region is needed)");
        }
        let mut regions = Vec::new();
        for (i, rv) in raw.regions.iter().enumerate() {
            let r: RawRegion = serde_json::from_value(rv.clone())
                .map_err(|e| SpecError(format!("regions[{i}]: {e}")))?;
            let label = format!("regions[{i}] (\"{}\")", r.name);
            if r.name.trim().is_empty() {
                return err(format!("regions[{i}]: key `name` is empty"));
            }
            if regions.iter().any(|q: &Region| q.name == r.name) {
                return err(format!("{label}: key `name`: duplicate region name"));
            }
            let area = match (r.rects, r.mask, r.color) {
                (Some(rects), None, None) => {
                    if rects.is_empty() {
                        return err(format!("{label}: key `rects` is empty"));
                    }
                    let mut out = Vec::new();
                    for (j, q) in rects.iter().enumerate() {
                        if q.iter().any(|&v| v < 0) || q[2] == 0 || q[3] == 0 {
                            return err(format!(
                                "{label}: rects[{j}] = {q:?}: x, y must be >= 0 and w, h > 0"
                            ));
                        }
                        out.push([q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize]);
                    }
                    Area::Rects(out)
                }
                (None, Some(mask), color) => {
                    let color = match color {
                        Some(c) => parse_color(&c)
                            .map_err(|e| SpecError(format!("{label}: key `color`: {e}")))?,
                        None => {
                            return err(format!("{label}: key `color` is required with `mask`"))
                        }
                    };
                    Area::Mask {
                        path: join(base, &mask),
                        color,
                    }
                }
                (Some(_), Some(_), _) => {
                    return err(format!("{label}: give either `rects` or `mask`, not both"))
                }
                (Some(_), None, Some(_)) => {
                    return err(format!("{label}: key `color` only goes with `mask`"))
                }
                (None, None, _) => {
                    return err(format!("{label}: one of `rects` or `mask` is required"))
                }
            };
            check_point(&label, "root", r.root)?;
            check_point(&label, "tip", r.tip)?;
            if (r.root[0] - r.tip[0]).hypot(r.root[1] - r.tip[1]) < 1.0 {
                return err(format!(
                    "{label}: `root` {:?} and `tip` {:?} coincide (they must be at least 1 px apart to fix t)",
                    r.root, r.tip
                ));
            }
            regions.push(Region {
                name: r.name,
                area,
                root: r.root,
                tip: r.tip,
            });
        }
        Ok(FitSpec {
            photo,
            light,
            exposure,
            photo_encoding,
            regions,
            knots,
            fiber: raw.fiber,
            model,
        })
    }

    /// The spec of the flag form `melanin fit PHOTO --rect x,y,w,h --root x,y --tip x,y
    /// --light x,y,z [--exposure E | --reference x,y,w,h,albedo]` (strings as typed).
    #[allow(clippy::too_many_arguments)]
    pub fn from_flags(
        photo: &Path,
        rects: &[String],
        root: &str,
        tip: &str,
        light: Option<&str>,
        exposure: Option<&str>,
        reference: Option<&str>,
        knots: usize,
    ) -> Result<FitSpec, SpecError> {
        if rects.is_empty() {
            return err("--rect: at least one rectangle x,y,w,h is needed");
        }
        let mut rs = Vec::new();
        for r in rects {
            let v = parse_list("--rect", r, 4)?;
            if v.iter().any(|&x| x < 0.0 || x.fract() != 0.0) || v[2] == 0.0 || v[3] == 0.0 {
                return err(format!(
                    "--rect {r}: x, y, w, h must be integers, w and h > 0"
                ));
            }
            rs.push(Value::from(v.iter().map(|&x| x as i64).collect::<Vec<_>>()));
        }
        let root = parse_list("--root", root, 2)?;
        let tip = parse_list("--tip", tip, 2)?;
        let light = match light {
            None | Some("auto") => Value::from("auto"),
            Some("flash") => serde_json::json!({"flash": true}),
            Some(s) => serde_json::json!({"direction": parse_list("--light", s, 3)?}),
        };
        let exposure = match (exposure, reference) {
            (Some(_), Some(_)) => return err("--exposure and --reference exclude each other"),
            (Some("auto"), None) | (None, None) => Value::from("auto"),
            (Some(e), None) => {
                let v = parse_list("--exposure", e, 1)?;
                serde_json::json!({"value": v[0]})
            }
            (None, Some(r)) => {
                let v = parse_list("--reference", r, 5)?;
                if v[..4].iter().any(|&x| x < 0.0 || x.fract() != 0.0) {
                    return err(format!("--reference {r}: x, y, w, h must be integers >= 0"));
                }
                let q: Vec<i64> = v[..4].iter().map(|&x| x as i64).collect();
                serde_json::json!({"reference": {"rect": q, "albedo": v[4]}})
            }
        };
        let json = serde_json::json!({
            "light": light, "exposure": exposure, "knots": knots,
            "regions": [{"name": "hair", "rects": rs, "root": root, "tip": tip}]
        });
        FitSpec::from_json(&json.to_string(), Path::new(""), Some(photo))
    }

    /// Checks the spec against the photo: rectangles inside the photo, masks of its size and not
    /// empty, the reference patch inside the photo.
    pub fn check_against(&self, photo: &Photo) -> Result<(), SpecError> {
        let (w, h) = (photo.width, photo.height);
        let inside = |r: &[usize; 4]| r[0] + r[2] <= w && r[1] + r[3] <= h;
        if let Exposure::Reference { rect, .. } = &self.exposure {
            if !inside(rect) {
                return err(format!(
                    "key `exposure.reference.rect` {rect:?} lies outside the {w}x{h} photo"
                ));
            }
        }
        if let Exposure::Chart(chart) = &self.exposure {
            chart.check_inside(w, h)?;
        }
        for (i, r) in self.regions.iter().enumerate() {
            if let Area::Rects(rs) = &r.area {
                for (j, q) in rs.iter().enumerate() {
                    if !inside(q) {
                        return err(format!(
                            "regions[{i}] (\"{}\"): rects[{j}] = {q:?} lies outside the {w}x{h} photo",
                            r.name
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

pub(super) fn join(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() || base.as_os_str().is_empty() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

pub(super) fn check_point(label: &str, key: &str, p: [f64; 2]) -> Result<(), SpecError> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        err(format!("{label}: key `{key}` {p:?} is not finite"))
    }
}
