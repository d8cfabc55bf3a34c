//! The one bundled font, registered with plotters' `ab_glyph` text backend.
//!
//! plotters is built without `font-kit` (no system fonts, no fontconfig), so text can only be
//! drawn after a TTF has been registered under the family name that styles ask for. Every
//! public drawing entry point of [`crate::render`] calls [`ensure_font`]; calling it again is
//! free.

use plotters::style::{register_font, FontStyle};
use std::sync::Once;

/// Family name under which the bundled font is registered; use it in text styles.
pub const FONT: &str = "sans-serif";

/// DejaVu Sans (license in `assets/fonts/DejaVu-LICENSE.txt`), compiled into the binary so that
/// figures never depend on the host's fonts and text layout is the same on every machine.
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

static REGISTER: Once = Once::new();

/// Register the bundled font as [`FONT`] (normal style; plotters falls back to it for bold and
/// italic), once per process. Without this every text draw fails with a font error.
pub fn ensure_font() {
    REGISTER.call_once(|| {
        // The bytes are a fixed, known-good TTF compiled into the binary; a parse failure is a
        // packaging bug that the unit test below catches, so there is nothing to recover here.
        // Text draws would then report a font error through the normal error path.
        let _ = register_font(FONT, FontStyle::Normal, DEJAVU_SANS);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::style::{FontDesc, FontFamily};

    #[test]
    fn bundled_font_registers_and_lays_out_text() {
        ensure_font();
        ensure_font();
        let font = FontDesc::new(FontFamily::SansSerif, 20.0, FontStyle::Normal);
        let (w, h) = font
            .box_size("V = 42")
            .expect("text layout with the bundled font");
        assert!(w > 20 && h > 5, "unexpected text box {w}x{h}");
    }
}
