//! How the comparison image shows linear values: the camera response that maps the photo's
//! linear units (white = 1) to display code values, applied last, to the photo crop and to the
//! strand re-render alike.
//!
//! The fitter reads every photo either as sRGB-encoded (8/16-bit files, decoded with the exact
//! IEC 61966-2-1 curve) or as linear (float files), so the display encoding is sRGB for both.
//! A response fitted to a photo (a tone curve measured from a chart) belongs here as another
//! variant: [`DisplayResponse::for_fit`] picks it from the fit state.
use crate::fit::FitState;
use crate::photo::linear_to_srgb;

/// A map from linear photo values to display values in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DisplayResponse {
    /// The sRGB transfer curve (IEC 61966-2-1), values clamped to [0, 1] first.
    Srgb,
}

impl DisplayResponse {
    /// The response a fit's photo is shown with.
    pub fn for_fit(_state: &FitState) -> DisplayResponse {
        DisplayResponse::Srgb
    }

    /// The display value in [0, 1] of a linear value (non-finite values show as 0).
    pub fn encode(self, linear: f64) -> f64 {
        match self {
            DisplayResponse::Srgb => linear_to_srgb(linear),
        }
    }

    /// 8-bit display code values of a linear RGB colour.
    pub fn encode8(self, rgb: [f64; 3]) -> [u8; 3] {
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
}
