//! An overlay a person can check by eye: the photo in grey (darkened, so that the drawing
//! stands out), the predicted limbs as faint blue dots, where the search placed them as yellow
//! dots, the fitted limbs as lines two pixels wide (green for the first limb, cyan for the
//! second) with the bar named beside its middle (`1+` is leg 1, side +1), and each bar not
//! found drawn in red where it was predicted, with its name and a cross at its middle.
//!
//! [`zoomed_crop`]: a small square of a photo, its grey levels stretched and each pixel drawn
//! as a `zoom × zoom` block, with polylines over it at the upscaled resolution, so that a
//! fraction of a pixel between a measured and a predicted limb can be seen.

use image::{Rgb, RgbImage};
use nalgebra::Vector2;

use crate::PhotoMeasurement;

const PREDICTED: [u8; 3] = [60, 120, 255];
const LOCATED: [u8; 3] = [255, 220, 0];
const FIRST_LIMB: [u8; 3] = [0, 255, 0];
const SECOND_LIMB: [u8; 3] = [0, 220, 255];
const MISSING: [u8; 3] = [255, 40, 40];
const LABEL: [u8; 3] = [255, 255, 255];
/// How far from the bar's middle its name is written, px (beyond the limb, along the normal).
const LABEL_OFFSET_PX: f64 = 14.0;

fn put(image: &mut RgbImage, p: Vector2<f64>, colour: [u8; 3]) {
    let (x, y) = (p.x.round(), p.y.round());
    if x >= 0.0 && y >= 0.0 && (x as u32) < image.width() && (y as u32) < image.height() {
        image.put_pixel(x as u32, y as u32, Rgb(colour));
    }
}

/// A line from `a` to `b`, `width` px wide (1 or 2), in half-pixel steps.
fn line(image: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, colour: [u8; 3], width: u32) {
    let steps = ((b - a).norm() * 2.0).ceil().clamp(1.0, 1e5) as usize;
    for k in 0..=steps {
        let p = a + (b - a) * (k as f64 / steps as f64);
        put(image, p, colour);
        if width > 1 {
            put(image, p + Vector2::new(1.0, 0.0), colour);
            put(image, p + Vector2::new(0.0, 1.0), colour);
        }
    }
}

/// A polyline through `points`, `width` px wide.
fn polyline(image: &mut RgbImage, points: &[Vector2<f64>], colour: [u8; 3], width: u32) {
    for w in points.windows(2) {
        line(image, w[0], w[1], colour, width);
    }
    if let [only] = points {
        put(image, *only, colour);
    }
}

/// 3×5 glyphs of the characters a bar's name uses, rows top first, bit 2 the left column.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        '-' => [0b000, 0b000, 0b111, 0b000, 0b000],
        _ => [0b111, 0b101, 0b101, 0b101, 0b111],
    }
}

/// `text` centred at `at`, each glyph pixel a 2×2 block, on a black outline.
fn label(image: &mut RgbImage, at: Vector2<f64>, text: &str, colour: [u8; 3]) {
    const SCALE: f64 = 2.0;
    let width = text.chars().count() as f64 * 4.0 * SCALE - SCALE;
    let origin = at - Vector2::new(width / 2.0, 2.5 * SCALE);
    for pass in [[0u8, 0, 0], colour] {
        for (i, c) in text.chars().enumerate() {
            for (row, bits) in glyph(c).iter().enumerate() {
                for column in 0..3 {
                    if bits & (0b100 >> column) == 0 {
                        continue;
                    }
                    let cell = origin + Vector2::new((i * 4 + column) as f64, row as f64) * SCALE;
                    let reach = if pass == colour { 0..2 } else { -1..3 };
                    for dy in reach.clone() {
                        for dx in reach.clone() {
                            put(image, cell + Vector2::new(dx as f64, dy as f64), pass);
                        }
                    }
                }
            }
        }
    }
}

/// A bar's name as drawn: leg number and side sign (`1+`).
fn name(leg: usize, side: legcal_model::Side) -> String {
    format!("{}{}", leg + 1, if side.sign() > 0.0 { '+' } else { '-' })
}

/// Draws the measurement over the grey photo.
pub fn draw(grey: &[u8], width: u32, height: u32, measured: &PhotoMeasurement) -> RgbImage {
    let mut image = RgbImage::from_fn(width, height, |x, y| {
        let v = grey[(y * width + x) as usize] / 2 + 30;
        Rgb([v, v, v])
    });
    let dots = |image: &mut RgbImage, stations: &[crate::Station], colour: [u8; 3]| {
        for s in stations {
            put(image, s.centre - s.normal * s.half_width, colour);
            put(image, s.centre + s.normal * s.half_width, colour);
        }
    };
    for bar in &measured.predicted {
        dots(&mut image, &bar.stations, PREDICTED);
    }
    for stations in &measured.located {
        dots(&mut image, stations, LOCATED);
    }
    for (bar, _) in &measured.missing {
        let Some(predicted) = measured
            .predicted
            .iter()
            .find(|p| p.leg == bar.leg && p.side == bar.side)
        else {
            continue;
        };
        let stations = &predicted.stations;
        for sign in [-1.0, 1.0] {
            let limb: Vec<Vector2<f64>> = stations
                .iter()
                .map(|s| s.centre + s.normal * (sign * s.half_width))
                .collect();
            polyline(&mut image, &limb, MISSING, 1);
        }
        if let Some(middle) = stations.get(stations.len() / 2) {
            let c = middle.centre;
            for d in [Vector2::new(1.0, 1.0), Vector2::new(1.0, -1.0)] {
                line(&mut image, c - d * 6.0, c + d * 6.0, MISSING, 2);
            }
            let at = c + middle.normal * (middle.half_width + LABEL_OFFSET_PX);
            label(&mut image, at, &name(bar.leg, bar.side), MISSING);
        }
    }
    for bar in &measured.bars {
        for (k, limb) in bar.limbs.iter().enumerate() {
            let colour = if k == 0 { FIRST_LIMB } else { SECOND_LIMB };
            polyline(&mut image, &limb.points_px, colour, 2);
        }
        let [first, second] = &bar.limbs;
        let (Some(a), Some(b)) = (
            first.points_px.get(first.points_px.len() / 2),
            second.points_px.get(second.points_px.len() / 2),
        ) else {
            continue;
        };
        let outwards = (b - a).try_normalize(1e-9).unwrap_or(Vector2::x());
        let at = b + outwards * LABEL_OFFSET_PX;
        label(&mut image, at, &name(bar.leg, bar.side), LABEL);
    }
    image
}

/// Colour of the measured limbs in a [`zoomed_crop`] (the overlay's first limb's green).
pub const MEASURED_LIMB: [u8; 3] = FIRST_LIMB;
/// Colour of the predicted limbs in a [`zoomed_crop`] (magenta).
pub const PREDICTED_LIMB: [u8; 3] = [255, 0, 255];

/// The square of `grey` (`width × height`) of side `2·half_px + 1` px centred on the pixel
/// nearest `centre` (clamped inside the photo), its grey levels stretched to its own darkest
/// and brightest, upscaled `zoom` times by nearest neighbour, with each polyline (photo px)
/// drawn one pixel wide over it in its colour. `None` when the photo is smaller than the square.
pub fn zoomed_crop(
    grey: &[u8],
    (width, height): (u32, u32),
    centre: Vector2<f64>,
    half_px: u32,
    zoom: u32,
    polylines: &[(Vec<Vector2<f64>>, [u8; 3])],
) -> Option<RgbImage> {
    let side = 2 * half_px + 1;
    if width < side || height < side || grey.len() < (width * height) as usize || zoom == 0 {
        return None;
    }
    let clamp = |c: f64, size: u32| -> u32 {
        let c = if c.is_finite() { c.round() } else { 0.0 };
        (c.max(half_px as f64) as u32).min(size - 1 - half_px) - half_px
    };
    let (x0, y0) = (clamp(centre.x, width), clamp(centre.y, height));
    let at = |x: u32, y: u32| grey[((y0 + y) * width + x0 + x) as usize];
    let (mut lo, mut hi) = (u8::MAX, u8::MIN);
    for y in 0..side {
        for x in 0..side {
            lo = lo.min(at(x, y));
            hi = hi.max(at(x, y));
        }
    }
    let span = (hi.saturating_sub(lo)).max(1) as f64;
    let mut image = RgbImage::from_fn(side * zoom, side * zoom, |x, y| {
        let v = ((at(x / zoom, y / zoom) - lo) as f64 / span * 255.0).round() as u8;
        Rgb([v, v, v])
    });
    // Photo pixel p covers [p − ½, p + ½]: its block's centre is (p − origin + ½)·zoom − ½.
    let origin = Vector2::new(x0 as f64, y0 as f64);
    let to_crop =
        |p: &Vector2<f64>| (p - origin).add_scalar(0.5) * zoom as f64 - Vector2::repeat(0.5);
    for (points, colour) in polylines {
        let upscaled: Vec<Vector2<f64>> = points.iter().map(to_crop).collect();
        polyline(&mut image, &upscaled, *colour, 1);
    }
    Some(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_label_is_drawn_where_asked_and_only_there() {
        let mut image = RgbImage::new(60, 30);
        label(&mut image, Vector2::new(30.0, 15.0), "1+", LABEL);
        let lit: Vec<(u32, u32)> = image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == LABEL)
            .map(|(x, y, _)| (x, y))
            .collect();
        assert!(!lit.is_empty());
        // Within the text's box: 2 glyphs of 3 columns and a gap, 2 px a cell, 5 rows.
        assert!(
            lit.iter()
                .all(|&(x, y)| (22..=38).contains(&x) && (10..=20).contains(&y)),
            "{lit:?}"
        );
    }

    #[test]
    fn a_crop_is_zoomed_and_its_lines_land_on_the_pixels_they_cross() {
        // A 40×30 ramp; a crop of 7×7 px around (20, 15), 4× zoomed.
        let (w, h) = (40u32, 30u32);
        let grey: Vec<u8> = (0..w * h).map(|i| (i % w) as u8 * 5).collect();
        let vertical = vec![Vector2::new(20.0, 12.0), Vector2::new(20.0, 18.0)];
        let crop = zoomed_crop(
            &grey,
            (w, h),
            Vector2::new(20.2, 14.8),
            3,
            4,
            &[(vertical, PREDICTED_LIMB)],
        )
        .unwrap();
        assert_eq!(crop.dimensions(), (28, 28));
        // Photo column 20 is crop column 3: its block is x 12..16, the line at its centre.
        assert_eq!(crop.get_pixel(14, 14).0, PREDICTED_LIMB);
        assert_ne!(crop.get_pixel(20, 14).0, PREDICTED_LIMB);
        // The grey levels stretched: the crop's darkest column black, its brightest white.
        assert_eq!(crop.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(crop.get_pixel(27, 0).0, [255, 255, 255]);
        // Near the border the square is moved inside; a photo too small gives none.
        assert!(zoomed_crop(&grey, (w, h), Vector2::new(-5.0, 1e9), 3, 4, &[]).is_some());
        assert!(zoomed_crop(&grey, (w, h), Vector2::zeros(), 20, 4, &[]).is_none());
    }

    #[test]
    fn lines_reach_both_ends_and_leave_the_image_without_panicking() {
        let mut image = RgbImage::new(20, 20);
        line(
            &mut image,
            Vector2::new(2.0, 2.0),
            Vector2::new(17.0, 9.0),
            MISSING,
            2,
        );
        assert_eq!(image.get_pixel(2, 2).0, MISSING);
        assert_eq!(image.get_pixel(17, 9).0, MISSING);
        line(
            &mut image,
            Vector2::new(-50.0, 5.0),
            Vector2::new(80.0, 5.0),
            FIRST_LIMB,
            1,
        );
        polyline(&mut image, &[Vector2::new(1e9, 1e9)], SECOND_LIMB, 2);
    }
}
