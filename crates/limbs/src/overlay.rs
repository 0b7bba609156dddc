//! An overlay a person can check by eye: the photo in grey, the predicted limbs in blue, where
//! the search placed them in yellow, and the fitted edge points in green (first limb) and
//! magenta (second).

use image::{Rgb, RgbImage};
use nalgebra::Vector2;

use crate::PhotoMeasurement;

fn put(image: &mut RgbImage, p: Vector2<f64>, colour: [u8; 3]) {
    let (x, y) = (p.x.round(), p.y.round());
    if x >= 0.0 && y >= 0.0 && (x as u32) < image.width() && (y as u32) < image.height() {
        image.put_pixel(x as u32, y as u32, Rgb(colour));
    }
}

/// Draws the measurement over the grey photo.
pub fn draw(grey: &[u8], width: u32, height: u32, measured: &PhotoMeasurement) -> RgbImage {
    let mut image = RgbImage::from_fn(width, height, |x, y| {
        let v = grey[(y * width + x) as usize] / 2 + 40;
        Rgb([v, v, v])
    });
    let mut limbs_of = |stations: &[crate::Station], colour: [u8; 3]| {
        for s in stations {
            put(&mut image, s.centre - s.normal * s.half_width, colour);
            put(&mut image, s.centre + s.normal * s.half_width, colour);
        }
    };
    for bar in &measured.predicted {
        limbs_of(&bar.stations, [60, 120, 255]);
    }
    for stations in &measured.located {
        limbs_of(stations, [255, 220, 0]);
    }
    for bar in &measured.bars {
        for (k, limb) in bar.limbs.iter().enumerate() {
            let colour = if k == 0 { [0, 255, 0] } else { [255, 0, 255] };
            for p in &limb.points_px {
                put(&mut image, *p, colour);
            }
        }
    }
    image
}
