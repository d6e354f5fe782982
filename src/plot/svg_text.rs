//! Text in the SVG figures as glyph outlines of the embedded DejaVu Sans.
//!
//! plotters' SVG backend writes `<text font-family="sans-serif">`, which a
//! viewer draws with whatever font it has: the SVG would not carry the font
//! the PNG is drawn with. [`OutlinedText`] wraps a backend and draws every
//! text as filled `<path>` outlines of the glyphs (what matplotlib does by
//! default, `svg.fonttype = "path"`): the glyphs the figure uses are embedded
//! in it, placed exactly as plotters places them in the PNG, and the file
//! needs no font at all. (Embedding the two TrueType files as data URIs would
//! add about 2 MB to every figure.)
//!
//! Each text is first drawn by the inner backend as a unique marker, so it
//! keeps its place in the drawing order; [`OutlinedText::finish`] then swaps
//! each marker's `<text>` element for its outlines.

use ab_glyph::{Font, FontRef, GlyphId, OutlineCurve, ScaleFont};
use plotters::prelude::DrawingBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, FontStyle,
};
use std::cell::RefCell;
use std::fmt::Write;
use std::rc::Rc;

/// The outlines of each text, in drawing order, shared with the caller.
pub type Outlines = Rc<RefCell<Vec<String>>>;

/// A backend that hands every text to the inner backend as a marker and
/// keeps the text's glyph outlines (an SVG `<path>`) to put in its place.
pub struct OutlinedText<B> {
    inner: B,
    outlines: Outlines,
    regular: FontRef<'static>,
    bold: FontRef<'static>,
}

/// The marker of text number `i`.
fn marker(i: usize) -> String {
    format!("@@pointwise-text-{i}@@")
}

impl<B: DrawingBackend> OutlinedText<B> {
    /// Wraps `inner`; the outlines collect in `outlines`.
    pub fn new(inner: B, outlines: Outlines) -> Result<Self, String> {
        let font = |bytes: &'static [u8]| {
            FontRef::try_from_slice(bytes).map_err(|e| format!("embedded font: {e}"))
        };
        Ok(Self {
            inner,
            outlines,
            regular: font(dejavu::sans::regular())?,
            bold: font(dejavu::sans::bold())?,
        })
    }

    /// The SVG `svg` with each text marker's `<text>` element replaced by its
    /// outlines. Fails when a marker is missing (it would leave text out).
    pub fn finish(svg: &str, outlines: &Outlines) -> Result<String, String> {
        let mut out = svg.to_string();
        for (i, path) in outlines.borrow().iter().enumerate() {
            let m = marker(i);
            let at = out
                .find(&m)
                .ok_or_else(|| format!("text {i} is missing from the SVG"))?;
            let start = out[..at]
                .rfind("<text")
                .ok_or_else(|| format!("text {i} is not in a <text> element"))?;
            let end = out[at..]
                .find("</text>")
                .map(|e| at + e + "</text>".len())
                .ok_or_else(|| format!("text {i}'s <text> element is not closed"))?;
            out.replace_range(start..end, path);
        }
        Ok(out)
    }

    /// The `<path>` of `text` as plotters' bitmap text drawing places it
    /// (the layout of `DrawingBackend::draw_text` and of plotters' ab_glyph
    /// font, to the pixel), or `None` for text without visible glyphs.
    fn outline<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<Option<String>, String> {
        let font = match style.style() {
            FontStyle::Bold => &self.bold,
            _ => &self.regular,
        };
        let size = style.size();
        let ((min_x, min_y), (max_x, max_y)) = style.layout_box(text).map_err(|e| e.to_string())?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        } - min_x;
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        } - min_y;
        let transform = style.transform();
        let place = |x: f32, y: f32| -> (f32, f32) {
            let (x, y) = (x + dx as f32, y + dy as f32);
            let (x, y) = match transform {
                plotters_backend::FontTransform::None => (x, y),
                plotters_backend::FontTransform::Rotate90 => (-y, x),
                plotters_backend::FontTransform::Rotate180 => (-x, -y),
                plotters_backend::FontTransform::Rotate270 => (y, -x),
            };
            (pos.0 as f32 + x, pos.1 as f32 + y)
        };
        let scaled = font.as_scaled(size as f32);
        let (h, v) = (scaled.h_scale_factor(), scaled.v_scale_factor());
        let mut d = String::new();
        let mut pen_x = 0f32;
        let mut previous: Option<GlyphId> = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(p) = previous {
                pen_x += scaled.kern(p, id);
            }
            previous = Some(id);
            if let Some(outline) = font.outline(id) {
                // plotters puts a glyph's pixel box at the truncated pen
                // position (dropping its left side bearing) and its top at
                // half the size plus the box's top above the baseline.
                let box_left = (outline.bounds.min.x * h).floor();
                let box_top = (outline.bounds.min.y * -v).floor();
                let x0 = pen_x.trunc() - box_left;
                let y0 = ((size as f32) / 2.0 + box_top).trunc() - box_top;
                let at = |p: ab_glyph::Point| place(x0 + p.x * h, y0 - p.y * v);
                let mut last_end: Option<ab_glyph::Point> = None;
                for curve in &outline.curves {
                    let (start, end) = match curve {
                        OutlineCurve::Line(a, b) => (*a, *b),
                        OutlineCurve::Quad(a, _, b) => (*a, *b),
                        OutlineCurve::Cubic(a, _, _, b) => (*a, *b),
                    };
                    if last_end != Some(start) {
                        if last_end.is_some() {
                            d.push('Z');
                        }
                        let (x, y) = at(start);
                        let _ = write!(d, "M{x:.2} {y:.2}");
                    }
                    match curve {
                        OutlineCurve::Line(_, b) => {
                            let (x, y) = at(*b);
                            let _ = write!(d, "L{x:.2} {y:.2}");
                        }
                        OutlineCurve::Quad(_, c1, b) => {
                            let ((cx, cy), (x, y)) = (at(*c1), at(*b));
                            let _ = write!(d, "Q{cx:.2} {cy:.2} {x:.2} {y:.2}");
                        }
                        OutlineCurve::Cubic(_, c1, c2, b) => {
                            let ((ax, ay), (bx, by), (x, y)) = (at(*c1), at(*c2), at(*b));
                            let _ = write!(d, "C{ax:.2} {ay:.2} {bx:.2} {by:.2} {x:.2} {y:.2}");
                        }
                    }
                    last_end = Some(end);
                }
                if last_end.is_some() {
                    d.push('Z');
                }
            }
            pen_x += scaled.h_advance(id);
        }
        if d.is_empty() {
            return Ok(None);
        }
        let BackendColor { alpha, rgb } = style.color();
        let (r, g, b) = rgb;
        let opacity = if alpha < 1.0 {
            format!(" fill-opacity=\"{alpha:.3}\"")
        } else {
            String::new()
        };
        let title = text
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        Ok(Some(format!(
            "<path fill=\"#{r:02X}{g:02X}{b:02X}\"{opacity} d=\"{d}\"><title>{title}</title></path>"
        )))
    }
}

impl<B: DrawingBackend> DrawingBackend for OutlinedText<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if style.color().alpha == 0.0 {
            return Ok(());
        }
        let outline = self
            .outline(text, style, pos)
            .map_err(|e| DrawingErrorKind::FontError(e.into()))?;
        let Some(path) = outline else {
            return Ok(());
        };
        let i = self.outlines.borrow().len();
        self.outlines.borrow_mut().push(path);
        self.inner.draw_text(&marker(i), style, pos)
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.inner.estimate_text_size(text, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        (iw, ih): (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, (iw, ih), src)
    }
}
