//! What every figure streamrl draws (the report's learning curves, the soak's health plot) shares: the
//! font its text is set in.
//!
//! Text is drawn with the DejaVu Sans font bundled in `assets/fonts/` through plotters' `ab_glyph`
//! backend, so plots render the same on any machine without system fonts or fontconfig.

use std::sync::OnceLock;

use anyhow::bail;
use plotters::style::FontStyle;

/// Family name the bundled font is registered under.
pub(crate) const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Register the bundled font with plotters (once); every figure calls it before it draws text.
pub(crate) fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()) {
        Ok(())
    } else {
        bail!("the bundled font assets/fonts/DejaVuSans.ttf did not load")
    }
}
