//! The fit spec: which pixels are hair of which region, where each region's
//! roots and tips lie (that fixes t), the light, how the exposure is known, the number of knots
//! per curve, and optional fibre and model overrides.
//!
//! JSON form (every object rejects unknown keys; errors name the key):
//! ```json
//! {
//!   "photo": "swatch.png",
//!   "light": {"direction": [0.0, 0.5, 0.866]},
//!   "exposure": {"reference": {"rect": [10, 10, 40, 40], "albedo": 0.18}},
//!   "regions": [
//!     {"name": "front", "rects": [[x, y, w, h]], "root": [x0, y0], "tip": [x1, y1]},
//!     {"name": "back", "mask": "mask.png", "color": "#ff0000", "root": [x0, y0], "tip": [x1, y1]}
//!   ],
//!   "knots": 4
//! }
//! ```
//! `exposure` may instead be `{"chart": {"kind": "colorchecker24", "patches": [[x, y, w, h], ...]}}`
//! or `{"chart": {"patches": [{"rect": [x, y, w, h], "srgb8": [r, g, b]}, ...]}}` (see
//! [`crate::chart`]); `photo_encoding` is `"srgb"`, `"linear"` or `"chart"` (default: sRGB for
//! integer files, linear for float files).
//! Pixel coordinates: x right, y down, origin top-left. `light.direction` is in camera space
//! (x right, y up, z toward the camera), from the hair toward the light.
use crate::chart::{parse_chart, Chart};
use crate::photo::{Decode, Photo};
use glam::DVec3;
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

mod keys;
mod parse;
mod pixels;
mod types;

pub use keys::*;
use parse::*;
pub use pixels::*;
pub use types::*;

#[cfg(test)]
mod tests;
