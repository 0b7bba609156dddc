//! The report's camera section as pictures (inline SVG, written by hand): the board views'
//! RMS reprojection errors, the corner residuals as a scatter, the projection uncertainty
//! across the image as a heat map with the board corners over it (the coverage), and the
//! difference of two half-calibrations across the image (the cross-validation), with the
//! sentence that says whether more boards would help.
//!
//! Every number drawn as text carries a `class` naming what it is (`view-rms`, `legend-min`,
//! `legend-max`, `scatter-rms`), so that a test can read the pictures back.

use std::fmt::Write;

use crate::html::{bars_svg, escape, BarRow};

/// A cross-validation difference at most this many times the one the halves' own uncertainty
/// predicts is read as noise: the two halves agree as well as their data allows. (A ratio of 1
/// is expected; 2 leaves room for the first-order covariance being a little optimistic.)
pub const NOISE_RATIO: f64 = 2.0;

/// One board photo.
#[derive(Clone, Debug)]
pub struct ViewBar {
    /// The photo.
    pub image: String,
    /// RMS reprojection error of its corners at the final model (px); `None` when rejected.
    pub rms_px: Option<f64>,
}

/// A value per cell of a grid over the image (row by row from the top-left).
#[derive(Clone, Debug)]
pub struct HeatMap {
    /// Cells across.
    pub columns: usize,
    /// Cells down.
    pub rows: usize,
    /// Side of a cell, px.
    pub cell_px: f64,
    /// The value at each cell's centre (px); NaN where it cannot be computed (the pixel does
    /// not unproject).
    pub values_px: Vec<f64>,
}

impl HeatMap {
    /// Smallest and largest finite value, px.
    pub fn range(&self) -> Option<(f64, f64)> {
        let finite = self.values_px.iter().copied().filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        (lo <= hi).then_some((lo, hi))
    }
}

/// The two half-calibrations compared.
#[derive(Clone, Debug)]
pub struct CrossValidationView {
    /// Views in each half.
    pub views: [usize; 2],
    /// `|d(q)|` across the image, the rotation fitted over the covered area (px).
    pub map: HeatMap,
    /// RMS over the covered area (px).
    pub rms_px: f64,
    /// The RMS difference the halves' own covariances predict over that area (px).
    pub predicted_rms_px: f64,
}

/// Everything the camera section draws.
#[derive(Clone, Debug)]
pub struct CameraSection {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// The board photos, worst first (rejected ones first of all); empty when the camera was
    /// read from a file that lists none.
    pub views: Vec<ViewBar>,
    /// The used views' corners (px) and their residuals, projected minus detected (px); empty
    /// when the camera was not calibrated here.
    pub residuals: Vec<([f64; 2], [f64; 2])>,
    /// The projection uncertainty (`√λmax`, px) across the image, when the intrinsics have a
    /// covariance.
    pub uncertainty: Option<HeatMap>,
    /// The uncertainty at the image centre and at its worst corner (px), as camera.json gives it.
    pub uncertainty_centre_corner_px: Option<(f64, f64)>,
    /// The cross-validation, or why there is none.
    pub cross_validation: Result<CrossValidationView, String>,
}

/// The viridis colour map at five stops, interpolated linearly (dark blue → yellow).
fn colour(t: f64) -> String {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = if t.is_nan() {
        0.0
    } else {
        t.clamp(0.0, 1.0) * 4.0
    };
    let k = (x.floor() as usize).min(3);
    let f = x - k as f64;
    let c: Vec<u8> = (0..3)
        .map(|i| (STOPS[k][i] * (1.0 - f) + STOPS[k + 1][i] * f).round() as u8)
        .collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Colours a heat map's cells take (the map is drawn as one path per colour).
const COLOUR_LEVELS: usize = 48;

/// Width of the image as drawn in the maps, px of the page.
const MAP_WIDTH: f64 = 480.0;

/// A heat map over the image with a colour legend (its range as text: `legend-min`,
/// `legend-max`), and `dots` (image px) drawn over it. The colours follow the logarithm of the
/// value: an uncertainty grows by tens of times from the centre to the corners, and a linear
/// scale would paint everything but the corners one colour.
pub fn heat_map_svg(
    map: &HeatMap,
    width: u32,
    height: u32,
    dots: &[[f64; 2]],
    title: &str,
) -> String {
    let scale = MAP_WIDTH / width as f64;
    let (map_h, top, legend_x) = (height as f64 * scale, 22.0, MAP_WIDTH + 16.0);
    let (lo, hi) = map.range().unwrap_or((0.0, 0.0));
    let floor = (hi * 1e-6).max(f64::MIN_POSITIVE);
    let (log_lo, log_hi) = (lo.max(floor).ln(), hi.max(floor).ln());
    let span = (log_hi - log_lo).max(1e-12);
    let shade_of = |v: f64| ((v.max(floor).ln() - log_lo) / span).clamp(0.0, 1.0);
    let mut svg = format!(
        r#"<svg width="{:.0}" height="{:.0}" xmlns="http://www.w3.org/2000/svg"><rect width="100%" height="100%" fill="white"/><text x="0" y="14" font-size="12">{}</text><g transform="translate(0,{top})">"#,
        legend_x + 90.0,
        map_h + top + 24.0,
        escape(title)
    );
    // The cells as one path per colour level (in cell units, scaled), inside a nested <svg>
    // that clips the last row and column where the image is not a whole number of cells.
    let cell = map.cell_px * scale;
    let mut levels = vec![String::new(); COLOUR_LEVELS + 1];
    for (i, v) in map.values_px.iter().enumerate() {
        let level = if v.is_finite() {
            (shade_of(*v) * (COLOUR_LEVELS - 1) as f64).round() as usize
        } else {
            COLOUR_LEVELS
        };
        let _ = write!(
            levels[level],
            "M{} {}h1v1h-1z",
            i % map.columns,
            i / map.columns
        );
    }
    let _ = write!(
        svg,
        r#"<svg width="{MAP_WIDTH}" height="{map_h:.1}" shape-rendering="crispEdges"><g transform="scale({cell:.4})">"#
    );
    for (level, d) in levels.iter().enumerate().filter(|(_, d)| !d.is_empty()) {
        let fill = if level == COLOUR_LEVELS {
            "#dddddd".to_string()
        } else {
            colour(level as f64 / (COLOUR_LEVELS - 1) as f64)
        };
        let _ = write!(svg, r#"<path class="cells" fill="{fill}" d="{d}"/>"#);
    }
    svg.push_str("</g></svg>");
    if !dots.is_empty() {
        svg.push_str(r##"<path stroke="#ffffff" stroke-opacity="0.55" stroke-width="1.8" stroke-linecap="round" d=""##);
        for d in dots {
            let _ = write!(svg, "M{:.1} {:.1}h0", d[0] * scale, d[1] * scale);
        }
        svg.push_str(r#""/>"#);
    }
    let _ = write!(
        svg,
        r##"<rect x="0" y="0" width="{MAP_WIDTH}" height="{map_h:.1}" fill="none" stroke="#444"/>"##
    );
    // The legend: ten steps from the largest value (top) to the smallest, and the geometric
    // middle of the two at half height.
    let step_h = map_h / 10.0;
    for k in 0..10 {
        let _ = write!(
            svg,
            r#"<rect x="{legend_x}" y="{:.1}" width="14" height="{:.1}" fill="{}"/>"#,
            k as f64 * step_h,
            step_h + 0.3,
            colour(1.0 - (k as f64 + 0.5) / 10.0)
        );
    }
    let _ = write!(
        svg,
        r#"<text class="legend-max" x="{:.0}" y="10" font-size="11">{hi:.3}</text><text class="legend-min" x="{:.0}" y="{map_h:.0}" font-size="11">{lo:.3}</text><text x="{:.0}" y="{:.0}" font-size="11">{:.3} px</text></g></svg>"#,
        legend_x + 18.0,
        legend_x + 18.0,
        legend_x + 18.0,
        map_h / 2.0 + 4.0,
        ((log_lo + log_hi) / 2.0).exp()
    );
    svg
}

/// The corner residuals `(dx, dy)` as a scatter (px), with a circle at their RMS length
/// (`scatter-rms`) and the axes' reach as text.
pub fn residual_scatter_svg(residuals: &[([f64; 2], [f64; 2])]) -> String {
    let side = 300.0;
    let half = side / 2.0;
    let mut lengths: Vec<f64> = residuals
        .iter()
        .map(|(_, r)| r[0].hypot(r[1]))
        .filter(|l| l.is_finite())
        .collect();
    if lengths.is_empty() {
        return String::new();
    }
    let rms = (lengths.iter().map(|l| l * l).sum::<f64>() / lengths.len() as f64).sqrt();
    lengths.sort_by(f64::total_cmp);
    let reach = lengths[(lengths.len() * 99 / 100).min(lengths.len() - 1)].max(1e-3) * 1.1;
    let scale = (half - 20.0) / reach;
    let mut svg = format!(
        r##"<svg width="{side}" height="{:.0}" xmlns="http://www.w3.org/2000/svg"><rect width="100%" height="100%" fill="white"/><g transform="translate({half},{half})"><line x1="-{half}" y1="0" x2="{half}" y2="0" stroke="#bbb"/><line x1="0" y1="-{half}" x2="0" y2="{half}" stroke="#bbb"/><path stroke="#4a78b5" stroke-opacity="0.8" stroke-width="2.2" stroke-linecap="round" d=""##,
        side + 20.0
    );
    for (_, r) in residuals {
        if r[0].is_finite() && r[1].is_finite() {
            let _ = write!(
                svg,
                "M{:.1} {:.1}h0",
                (r[0] * scale).clamp(-half, half),
                (r[1] * scale).clamp(-half, half)
            );
        }
    }
    let _ = write!(
        svg,
        r##""/><circle cx="0" cy="0" r="{:.1}" fill="none" stroke="#c0504d" stroke-width="1.5"/></g><text x="{:.0}" y="{:.0}" font-size="11" text-anchor="end">+{reach:.3} px (x)</text><text x="4" y="12" font-size="11">−{reach:.3} px (y)</text><text x="4" y="{:.0}" font-size="11" fill="#c0504d">RMS <tspan class="scatter-rms">{rms:.3}</tspan> px, {} corners</text></svg>"##,
        rms * scale,
        side - 4.0,
        half - 4.0,
        side + 14.0,
        lengths.len()
    );
    svg
}

/// Whether more boards of the same kind would help, in words, from the cross-validation.
pub fn cross_validation_verdict(rms_px: f64, predicted_rms_px: f64) -> String {
    let ratio = rms_px / predicted_rms_px;
    if ratio <= NOISE_RATIO {
        format!(
            "The two halves differ by {rms_px:.3} px RMS over the area the boards covered, {ratio:.1}× what their own uncertainty predicts ({predicted_rms_px:.3} px): they differ by noise alone, so more boards of the same kind would shrink the difference and the uncertainty with it (as one over the square root of the number of boards: four times the boards, half the uncertainty)."
        )
    } else {
        format!(
            "The two halves differ by {rms_px:.3} px RMS over the area the boards covered, {ratio:.1}× what their own uncertainty predicts ({predicted_rms_px:.3} px): more than noise, so the lens model does not fit these boards (too few distortion terms, a board that is not flat, a detector bias) and more boards of the same kind would not help; try the rational distortion model or a flatter board."
        )
    }
}

/// The section's pictures and sentences, in reading order.
pub fn write_section(page: &mut String, section: &CameraSection) {
    if !section.views.is_empty() {
        let rows: Vec<BarRow> = section
            .views
            .iter()
            .map(|v| BarRow {
                label: v.image.clone(),
                value: v.rms_px,
                highlight: false,
            })
            .collect();
        let _ = write!(
            page,
            "<h3>Board views, worst first (RMS reprojection error, px; grey: rejected)</h3>{}",
            bars_svg(&rows, "view-rms")
        );
    }
    if !section.residuals.is_empty() {
        let _ = write!(
            page,
            "<h3>Corner residuals</h3><p>Each corner of the used views, projected minus detected (px). A round cloud centred on zero is noise; a shifted or elongated one is a bias of the model or the detector.</p>{}",
            residual_scatter_svg(&section.residuals)
        );
    }
    let dots: Vec<[f64; 2]> = section.residuals.iter().map(|(c, _)| *c).collect();
    if let Some(map) = &section.uncertainty {
        let centre_corner = section
            .uncertainty_centre_corner_px
            .map_or(String::new(), |(centre, corner)| {
                format!(" At the image centre {centre:.3} px, at the worst image corner {corner:.3} px (the map's cells are 32 px: their centres stop short of the corners).")
            });
        let _ = write!(
            page,
            "<h3>Projection uncertainty across the image</h3><p>The standard deviation (√λ<sub>max</sub>, px) of where a point projects, from the intrinsics' covariance (the board poses estimated with them), after the rotation that best aligns perturbed models over the covered area (mrcal's method; with a rotation only, it is the same at any distance). White dots: the board corners used, the coverage.{centre_corner}</p>{}",
            heat_map_svg(map, section.width, section.height, &dots, "projection uncertainty, px (log colour scale)")
        );
    }
    match &section.cross_validation {
        Ok(cv) => {
            let _ = write!(
                page,
                "<h3>Cross-validation: two halves of the boards</h3><p>The intrinsics calibrated on alternate board photos ({} and {} views) and compared across the image (px), the rotation fitted over the covered area (white dots: the board corners). {}</p>{}",
                cv.views[0],
                cv.views[1],
                escape(&cross_validation_verdict(cv.rms_px, cv.predicted_rms_px)),
                heat_map_svg(&cv.map, section.width, section.height, &dots, "difference of the two halves' projections, px (log colour scale)")
            );
        }
        Err(why) => {
            let _ = write!(page, "<p>No cross-validation: {}.</p>", escape(why));
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn texts<'a>(doc: &'a roxmltree::Document, class: &str) -> Vec<&'a str> {
        doc.descendants()
            .filter(|n| n.attribute("class") == Some(class))
            .filter_map(|n| n.text())
            .collect()
    }

    #[test]
    fn a_heat_map_is_valid_svg_and_its_legend_is_the_maps_range() {
        let map = HeatMap {
            columns: 4,
            rows: 3,
            cell_px: 32.0,
            values_px: vec![
                0.1,
                0.2,
                0.3,
                0.4,
                0.5,
                f64::NAN,
                0.7,
                0.8,
                0.9,
                1.0,
                1.1,
                1.234,
            ],
        };
        let svg = heat_map_svg(&map, 128, 96, &[[10.0, 10.0]], "a <title> & more");
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(texts(&doc, "legend-min"), ["0.100"]);
        assert_eq!(texts(&doc, "legend-max"), ["1.234"]);
        let cells: usize = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("cells"))
            .map(|n| n.attribute("d").unwrap().matches('z').count())
            .sum();
        assert_eq!(
            cells, 12,
            "every cell drawn once, the one without a value too"
        );
    }

    #[test]
    fn the_scatter_shows_the_residuals_rms() {
        let residuals = vec![([0.0, 0.0], [0.3, 0.4]), ([5.0, 5.0], [0.0, -0.5])];
        let svg = residual_scatter_svg(&residuals);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(texts(&doc, "scatter-rms"), ["0.500"]);
    }

    #[test]
    fn the_verdict_tells_noise_from_a_model_that_does_not_fit() {
        assert!(cross_validation_verdict(0.05, 0.04).contains("would shrink"));
        assert!(cross_validation_verdict(0.5, 0.04).contains("would not help"));
    }

    #[test]
    fn colours_run_from_the_first_stop_to_the_last() {
        assert_eq!(colour(0.0), "#440154");
        assert_eq!(colour(1.0), "#fde725");
        assert_eq!(colour(f64::NAN), "#440154");
    }
}
