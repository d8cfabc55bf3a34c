//! Writing a figure as `<stem>.svg` and `<stem>.png` from one piece of drawing code.
//!
//! A figure is anything that implements [`Draw`]: it draws itself into a plotters drawing
//! area of any backend. [`write_figure`] draws it once into an [`SVGBackend`] writing to a
//! `String` and once into a [`BitMapBackend`] over an RGB buffer, then writes both files via a
//! temporary file and a rename, so an interrupted run leaves either the old figure or the new
//! one, never half a file. It returns the SVG text and an FNV-1a hash of the raw RGB buffer:
//! both are deterministic, which is what the snapshot tests compare (the PNG encoder's bytes
//! are not part of the contract).
//!
//! Why a trait and not a closure: the drawing code must be generic over the backend (two
//! different backend types), and Rust closures cannot be generic.

use super::{drawing_error, font::ensure_font};
use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// Something that can draw itself into a drawing area of any plotters backend.
pub trait Draw {
    /// Draw into `area`, which covers the whole figure (already filled white by the caller).
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// What [`write_figure`] wrote.
#[derive(Clone, Debug)]
pub struct FigureOutput {
    /// Path of the SVG file.
    pub svg_path: PathBuf,
    /// Path of the PNG file.
    pub png_path: PathBuf,
    /// The SVG text (identical to the file's content).
    pub svg: String,
    /// FNV-1a 64-bit hash of the raw RGB raster (row-major, 3 bytes a pixel).
    pub rgb_hash: u64,
    /// Figure size in pixels (width, height).
    pub size: (u32, u32),
}

/// Draw `fig` into an SVG document of `size` pixels and return its text.
pub fn render_svg<F: Draw + ?Sized>(fig: &F, size: (u32, u32)) -> Result<String> {
    ensure_font();
    check_size(size)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawing_error("SVG background"))?;
        fig.draw(&root)?;
        root.present().map_err(drawing_error("SVG document"))?;
    }
    Ok(svg)
}

/// Draw `fig` into an RGB raster of `size` pixels (row-major, 3 bytes a pixel).
pub fn render_rgb<F: Draw + ?Sized>(fig: &F, size: (u32, u32)) -> Result<Vec<u8>> {
    ensure_font();
    check_size(size)?;
    let mut rgb = vec![255u8; 3 * size.0 as usize * size.1 as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(drawing_error("raster background"))?;
        fig.draw(&root)?;
        root.present().map_err(drawing_error("raster"))?;
    }
    Ok(rgb)
}

/// Draw `fig` and write `<stem>.svg` and `<stem>.png` (creating the parent directory). Each file
/// is written to a temporary name in the same directory and renamed into place. `stem` may
/// contain dots: the extensions are appended, not substituted.
pub fn write_figure<F: Draw + ?Sized>(
    stem: &Path,
    size: (u32, u32),
    fig: &F,
) -> Result<FigureOutput> {
    let named = |e: Error| match e {
        Error::Numerical(msg) => Error::Numerical(format!("figure {}: {msg}", stem.display())),
        other => other,
    };
    let svg = render_svg(fig, size).map_err(named)?;
    let rgb = render_rgb(fig, size).map_err(named)?;
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let svg_path = with_suffix(stem, ".svg");
    let png_path = with_suffix(stem, ".png");
    write_atomic(&svg_path, svg.as_bytes())?;
    write_png_atomic(&png_path, size, &rgb).map_err(named)?;
    Ok(FigureOutput {
        svg_path,
        png_path,
        svg,
        rgb_hash: fnv1a64(&rgb),
        size,
    })
}

/// FNV-1a, 64 bits: a small, stable, dependency-free content hash (not cryptographic) for
/// snapshot tests and provenance records.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// `path` with `suffix` appended to its last component (`fig.v2` + `.svg` = `fig.v2.svg`).
pub(crate) fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s: OsString = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// A temporary sibling of `path` whose name ends with `ext` (the PNG encoder picks the format
/// from the extension), unique to this process and call.
fn temp_sibling(path: &Path, ext: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = format!(".{name}.tmp-{}-{n}{ext}", std::process::id());
    path.with_file_name(tmp)
}

/// Write `bytes` to `path` through a temporary file and a rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path, ".part");
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Encode the RGB buffer as PNG (plotters' bitmap encoder) into a temporary file, then rename.
fn write_png_atomic(path: &Path, size: (u32, u32), rgb: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path, ".png");
    let encoded = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        let image = BitMapElement::with_ref((0, 0), size, rgb)
            .ok_or_else(|| Error::Numerical("PNG: raster buffer has the wrong size".into()))?;
        root.draw(&image).map_err(drawing_error("PNG raster"))?;
        root.present().map_err(drawing_error("PNG file"))
    })();
    if let Err(e) = encoded {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

fn check_size((w, h): (u32, u32)) -> Result<()> {
    if w == 0 || h == 0 || w > 20_000 || h > 20_000 {
        return Err(Error::param(
            "figure size",
            format!("{w}x{h}"),
            "must be 1..=20000 pixels each way",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A figure with a filled rectangle, a line and text: exercises every backend path.
    struct Sample;

    impl Draw for Sample {
        fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
            area.draw(&Rectangle::new(
                [(10, 10), (60, 40)],
                RGBColor(0, 114, 178).filled(),
            ))
            .map_err(drawing_error("sample rectangle"))?;
            area.draw(&PathElement::new(
                vec![(0, 79), (119, 0)],
                BLACK.stroke_width(2),
            ))
            .map_err(drawing_error("sample line"))?;
            area.draw(&Text::new(
                "pollen",
                (64, 50),
                (super::super::font::FONT, 14).into_font(),
            ))
            .map_err(drawing_error("sample text"))?;
            Ok(())
        }
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pollen-render-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    #[test]
    fn fnv1a64_matches_reference_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn suffix_is_appended_not_substituted() {
        assert_eq!(
            with_suffix(Path::new("out/fig.v0.8"), ".svg"),
            PathBuf::from("out/fig.v0.8.svg")
        );
    }

    #[test]
    fn writes_both_files_atomically_and_deterministically() {
        let dir = temp_dir("figure");
        let stem = dir.join("sub").join("sample.a");
        let out = write_figure(&stem, (120, 80), &Sample).expect("figure written");
        assert_eq!(out.svg_path, dir.join("sub/sample.a.svg"));
        let on_disk = std::fs::read_to_string(&out.svg_path).expect("svg file");
        assert_eq!(on_disk, out.svg);
        assert!(out.svg.contains("pollen") && out.svg.ends_with("</svg>\n"));
        let png = std::fs::read(&out.png_path).expect("png file");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // No temporary files are left behind.
        let names: Vec<_> = std::fs::read_dir(dir.join("sub"))
            .expect("listing")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        // Same input, same bytes.
        let again = write_figure(&stem, (120, 80), &Sample).expect("figure rewritten");
        assert_eq!(again.svg, out.svg);
        assert_eq!(again.rgb_hash, out.rgb_hash);
        assert_eq!(
            out.rgb_hash,
            fnv1a64(&render_rgb(&Sample, (120, 80)).expect("raster"))
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn rejects_empty_size() {
        assert!(render_svg(&Sample, (0, 10)).is_err());
    }
}
