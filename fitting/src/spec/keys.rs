//! Parsers of the spec's light, exposure and model keys, and of colours and number lists.
use super::*;

pub(super) fn parse_light(v: &Value) -> Result<Light, SpecError> {
    match v {
        Value::String(s) if s == "auto" => Ok(Light::Auto),
        Value::Object(m) => {
            if let Some(k) = m.keys().find(|k| *k != "direction" && *k != "flash") {
                return err(format!("key `light`: unknown key `{k}` (expected `direction` or `flash`)"));
            }
            match (m.get("direction"), m.get("flash")) {
                (Some(d), None) => {
                    let a: [f64; 3] = serde_json::from_value(d.clone()).map_err(|_| {
                        SpecError(format!("key `light.direction`: {d} is not an array of 3 numbers"))
                    })?;
                    let d = DVec3::from_array(a);
                    if !d.is_finite() || d.length() < 1e-9 {
                        return err(format!("key `light.direction`: {a:?} is not a nonzero finite vector"));
                    }
                    let d = d.normalize();
                    if d.z <= 0.0 {
                        // The hair seen by the camera would be lit from behind only; the model
                        // of the pixel (front-lit volume) does not hold there.
                        return err(format!(
                            "key `light.direction`: {a:?} points away from the camera (z <= 0); \
                             the light must be on the camera's side of the hair"
                        ));
                    }
                    Ok(Light::Direction(d))
                }
                (None, Some(Value::Bool(true))) => Ok(Light::Flash),
                (None, Some(f)) => err(format!("key `light.flash`: {f} (only `true` is meaningful)")),
                _ => err("key `light`: give exactly one of `direction` or `flash`"),
            }
        }
        other => err(format!(
            "key `light`: {other} is not \"auto\", {{\"direction\": [x, y, z]}} or {{\"flash\": true}}"
        )),
    }
}

pub(super) fn parse_exposure(v: &Value) -> Result<Exposure, SpecError> {
    match v {
        Value::String(s) if s == "auto" => Ok(Exposure::Auto),
        Value::Object(m) => {
            if let Some(k) = m
                .keys()
                .find(|k| *k != "value" && *k != "reference" && *k != "chart")
            {
                return err(format!("key `exposure`: unknown key `{k}` (expected `value`, `reference` or `chart`)"));
            }
            if let Some(c) = m.get("chart") {
                if m.len() > 1 {
                    return err("key `exposure`: give exactly one of `value`, `reference` or `chart`");
                }
                return Ok(Exposure::Chart(parse_chart(c)?));
            }
            match (m.get("value"), m.get("reference")) {
                (Some(e), None) => match e.as_f64() {
                    Some(x) if x.is_finite() && x > 0.0 => Ok(Exposure::Value(x)),
                    _ => err(format!("key `exposure.value`: {e} is not a positive number")),
                },
                (None, Some(Value::Object(r))) => {
                    if let Some(k) = r.keys().find(|k| *k != "rect" && *k != "albedo") {
                        return err(format!("key `exposure.reference`: unknown key `{k}` (expected `rect`, `albedo`)"));
                    }
                    let rect = r.get("rect").ok_or_else(|| SpecError("key `exposure.reference.rect`: missing".into()))?;
                    let q: [i64; 4] = serde_json::from_value(rect.clone()).map_err(|_| {
                        SpecError(format!("key `exposure.reference.rect`: {rect} is not [x, y, w, h] integers"))
                    })?;
                    if q.iter().any(|&v| v < 0) || q[2] == 0 || q[3] == 0 {
                        return err(format!("key `exposure.reference.rect`: {q:?}: x, y >= 0 and w, h > 0"));
                    }
                    let a = r.get("albedo").and_then(|a| a.as_f64());
                    match a {
                        Some(a) if a > 0.0 && a <= 1.0 => Ok(Exposure::Reference {
                            rect: [q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize],
                            albedo: a,
                        }),
                        _ => err(format!(
                            "key `exposure.reference.albedo`: {} is not a number in (0, 1]",
                            r.get("albedo").map(|v| v.to_string()).unwrap_or("missing".into())
                        )),
                    }
                }
                (None, Some(o)) => err(format!("key `exposure.reference`: {o} is not an object")),
                _ => err("key `exposure`: give exactly one of `value`, `reference` or `chart`"),
            }
        }
        other => err(format!(
            "key `exposure`: {other} is not \"auto\", {{\"value\": E}}, {{\"reference\": {{...}}}} or {{\"chart\": {{...}}}}"
        )),
    }
}

pub(super) fn parse_model(v: &Value) -> Result<ModelOptions, SpecError> {
    let raw: RawModel =
        serde_json::from_value(v.clone()).map_err(|e| SpecError(format!("key `model`: {e}")))?;
    let mut m = ModelOptions::default();
    if let Some(t) = raw.tilt_spread_deg {
        if !(0.0..=60.0).contains(&t) {
            return err(format!(
                "key `model.tilt_spread_deg`: {t} is not in [0, 60]"
            ));
        }
        m.tilt_spread = t.to_radians();
    }
    if let Some(d) = raw.depth {
        m.depth = match &d {
            Value::String(s) if s == "fit" => Depth::Fit,
            Value::String(s) if s == "auto" => Depth::Auto,
            Value::Number(n) => match n.as_f64() {
                Some(x) if (0.0..=20.0).contains(&x) => Depth::Fixed(x),
                _ => return err(format!("key `model.depth`: {d} is not in [0, 20]")),
            },
            _ => {
                return err(format!(
                    "key `model.depth`: {d} is not a number, \"auto\" or \"fit\""
                ))
            }
        };
    }
    if let Some(a) = raw.ambient {
        m.ambient = match fixed_or_fit("model.ambient", &a, 10.0)? {
            Some(x) => Ambient::Fixed(x),
            None => Ambient::Fit,
        };
    }
    if let Some(a) = raw.specular {
        m.specular = match fixed_or_fit("model.specular", &a, 10.0)? {
            Some(x) => Specular::Fixed(x),
            None => Specular::Fit,
        };
    }
    if let Some(b) = raw.ambient_behind {
        m.behind_fibres = match &b {
            Value::Bool(true) => BEHIND_FIBRES,
            Value::Bool(false) => 0.0,
            Value::Number(n) => match n.as_f64() {
                Some(x) if (0.0..=200.0).contains(&x) => x,
                _ => {
                    return err(format!(
                        "key `model.ambient_behind`: {b} is not in [0, 200]"
                    ))
                }
            },
            _ => {
                return err(format!(
                    "key `model.ambient_behind`: {b} is not true, false or a number of fibres"
                ))
            }
        };
    }
    if let Some(v) = raw.ambient_tint {
        m.ambient_tint = match &v {
            Value::String(s) if s == "fit" => Given::Fit,
            Value::Array(a) => {
                let c: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                if c.len() != 3 || a.len() != 3 || c.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                    return err(format!(
                        "key `model.ambient_tint`: {v} is not three positive numbers [r, g, b]"
                    ));
                }
                let g = c[1];
                if c.iter().any(|x| !(1e-2..=1e2).contains(&(x / g))) {
                    return err(format!(
                        "key `model.ambient_tint`: {v}: a channel is more than 100 times another"
                    ));
                }
                Given::Fixed([c[0] / g, 1.0, c[2] / g])
            }
            _ => {
                return err(format!(
                    "key `model.ambient_tint`: {v} is not [r, g, b] or \"fit\""
                ))
            }
        };
    }
    m.ambient_front = given_in(
        "model.ambient_front",
        raw.ambient_front,
        -2.0,
        1.0,
        m.ambient_front,
    )?;
    m.ambient_up = given_in("model.ambient_up", raw.ambient_up, -1.0, 1.0, m.ambient_up)?;
    Ok(m)
}

/// A model key that is a number in [lo, hi] or "fit"; `default` when absent.
pub(super) fn given_in(
    key: &str,
    v: Option<Value>,
    lo: f64,
    hi: f64,
    default: Given<f64>,
) -> Result<Given<f64>, SpecError> {
    match v {
        None => Ok(default),
        Some(Value::String(s)) if s == "fit" => Ok(Given::Fit),
        Some(Value::Number(n)) => match n.as_f64() {
            Some(x) if (lo..=hi).contains(&x) => Ok(Given::Fixed(x)),
            _ => err(format!("key `{key}`: {n} is not in [{lo}, {hi}]")),
        },
        Some(v) => err(format!("key `{key}`: {v} is not a number or \"fit\"")),
    }
}

/// A model key that is a number in [0, max] (Some) or "fit" (None).
pub(super) fn fixed_or_fit(key: &str, v: &Value, max: f64) -> Result<Option<f64>, SpecError> {
    match v {
        Value::String(s) if s == "fit" => Ok(None),
        Value::Number(n) => match n.as_f64() {
            Some(x) if (0.0..=max).contains(&x) => Ok(Some(x)),
            _ => err(format!("key `{key}`: {v} is not in [0, {max}]")),
        },
        _ => err(format!("key `{key}`: {v} is not a number or \"fit\"")),
    }
}

/// Parses "#rrggbb" (or "rrggbb").
pub fn parse_color(s: &str) -> Result<[u8; 3], SpecError> {
    let h = s.strip_prefix('#').unwrap_or(s);
    if h.len() != 6 || !h.chars().all(|c| c.is_ascii_hexdigit()) {
        return err(format!("\"{s}\" is not a colour #rrggbb"));
    }
    let b = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).expect("checked hex");
    Ok([b(0), b(2), b(4)])
}

/// Parses a comma-separated list of `n` finite numbers (a CLI flag value).
pub fn parse_list(flag: &str, s: &str, n: usize) -> Result<Vec<f64>, SpecError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => err(format!("{flag} {s}: expected {n} comma-separated numbers")),
    }
}
