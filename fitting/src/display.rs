//! How the comparison image shows linear values: the camera response that maps the photo's
//! linear units (white = 1) to display code values, applied last, to the photo crop and to the
//! strand re-render alike.
//!
//! A photo read as sRGB-encoded (8/16-bit files, decoded with the exact IEC 61966-2-1 curve) or
//! as linear (float files) is shown through the sRGB curve. A photo linearised by a camera
//! response fitted to a chart (`photo_encoding` "chart") is shown through that response's
//! inverse, so the crop looks as the photo does and the re-render is drawn as that camera would
//! have drawn it. [`DisplayResponse::for_fit`] picks the response from the fit state.
use crate::fit::FitState;
use crate::photo::linear_to_srgb;
use crate::response::Response;

/// A map from linear photo values to display values in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub enum DisplayResponse {
    /// The sRGB transfer curve (IEC 61966-2-1), values clamped to [0, 1] first.
    Srgb,
    /// The inverse of the camera response the photo was linearised with: the code a linear
    /// value had in the photo ([`Response::code`]).
    Camera(Response),
}

impl DisplayResponse {
    /// The response a fit's photo is shown with.
    pub fn for_fit(state: &FitState) -> DisplayResponse {
        match &state.response {
            Some(r) => DisplayResponse::Camera(r.clone()),
            None => DisplayResponse::Srgb,
        }
    }

    /// The display value in [0, 1] of a linear value (non-finite values show as 0).
    pub fn encode(&self, linear: f64) -> f64 {
        if !linear.is_finite() {
            return 0.0;
        }
        match self {
            DisplayResponse::Srgb => linear_to_srgb(linear),
            DisplayResponse::Camera(r) => r.code(linear.max(0.0)).clamp(0.0, 1.0),
        }
    }

    /// 8-bit display code values of a linear RGB colour.
    pub fn encode8(&self, rgb: [f64; 3]) -> [u8; 3] {
        rgb.map(|c| (self.encode(c) * 255.0).round() as u8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_response_is_the_srgb_curve_and_clamps() {
        let r = DisplayResponse::Srgb;
        assert_eq!(r.encode8([0.0, 1.0, 2.0]), [0, 255, 255]);
        // 0.214041 linear is 0.5 encoded (the IEC curve's hand value).
        assert!((r.encode(0.214041) - 0.5).abs() < 1e-6);
        assert_eq!(r.encode(f64::NAN), 0.0);
    }

    #[test]
    fn camera_response_shows_a_linear_value_at_its_code() {
        // Close to a gamma-2.2 camera.
        let r = Response::through(&[0.01, 0.99], &[0.01f64.powf(2.2), 0.99f64.powf(2.2)]);
        let d = DisplayResponse::Camera(r.clone());
        for code in [0.05, 0.2, 0.5, 0.9] {
            let lin = r.linear(code);
            assert!((d.encode(lin) - code).abs() < 1e-6, "{code}");
        }
        assert_eq!(d.encode(f64::NAN), 0.0);
        // Above what the top code stands for: the top.
        assert_eq!(d.encode(2.0 * r.linear(1.0)), 1.0);
        // Monotone.
        let mut last = -1.0;
        for i in 0..=100 {
            let v = d.encode(i as f64 / 100.0);
            assert!(v >= last);
            last = v;
        }
    }
}
