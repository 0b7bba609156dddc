//! Each photo's worst bar, and a zoomed crop of it a person can check: the bar whose measured
//! limb end lies farthest from the refined model's limb line (the largest |limb residual| of
//! the refinement, the bar's edge offset included when the widths are free), a square of
//! `2·CROP_HALF_PX + 1` photo pixels around that end, upscaled `CROP_ZOOM` times, with the
//! measured limbs (green: the lines fitted to the edge points, between their end points, in the
//! photo's pixels) and the predicted ones (magenta: the refined parameters, camera pose,
//! effective radius and intrinsics, and with the widths free the bar's edge offset in that
//! photo, its taper left out) drawn over it: the limb lines the refinement measured the
//! residual against.

use std::path::Path;

use legcal_dataset::Photo;
use legcal_lens::Camera;
use legcal_limbs::overlay::{zoomed_crop, MEASURED_LIMB, PREDICTED_LIMB};
use legcal_limbs::{predict::predict, Prior};
use legcal_model::{Bar, LegGeometry};
use legcal_refine::Refined;
use nalgebra::{Point3, Vector2};
use rayon::prelude::*;

use crate::look::{overlay_name, read_photo};

/// Half the side of a crop, photo px (a crop is 41 px square).
pub const CROP_HALF_PX: u32 = 20;
/// How many times a crop is upscaled (41 px → 164 px).
pub const CROP_ZOOM: u32 = 4;
/// The folder of the crops inside the overlays' folder.
pub const CROP_FOLDER: &str = "worst-bar";

/// A photo's worst bar.
#[derive(Clone, Debug)]
pub struct WorstBar {
    /// The photo.
    pub image: String,
    /// The bar.
    pub bar: Bar,
    /// Its limb (1 or 2, the order of `axes.json`) with the largest end residual.
    pub limb: usize,
    /// Which end of that limb (0: first, 1: last edge point).
    pub end: usize,
    /// That residual: the end's signed distance from the predicted limb (px, positive towards
    /// the bar).
    pub residual_px: f64,
    /// Whether the refinement down-weighted that limb as an outlier.
    pub downweighted: bool,
    /// The bar's edge offset in this photo with the widths free (px, outwards), else 0.
    pub offset_px: f64,
    /// The crop's file name in `overlays/worst-bar/`, when it was written.
    pub crop: Option<String>,
}

/// The bar with the largest |limb end residual| of each photo the refinement used, in the
/// order of `refined.photos` (worst photo first).
pub fn worst_bars(refined: &Refined) -> Vec<WorstBar> {
    refined
        .photos
        .iter()
        .filter_map(|photo| {
            refined
                .limbs
                .iter()
                .filter(|l| l.image == photo.image)
                .flat_map(|l| (0..2).map(move |end| (l, end, l.ends_px[end])))
                .filter(|(_, _, r)| r.is_finite())
                .max_by(|a, b| a.2.abs().total_cmp(&b.2.abs()))
                .map(|(l, end, r)| WorstBar {
                    image: l.image.clone(),
                    bar: l.bar,
                    limb: l.limb,
                    end,
                    residual_px: r,
                    downweighted: l.weight < 1.0,
                    offset_px: refined
                        .width_offsets
                        .iter()
                        .find(|o| o.image == l.image && o.bar == l.bar)
                        .map_or(0.0, |o| o.offset_px),
                    crop: None,
                })
        })
        .collect()
}

/// A limb observation's segment as a polyline in the photo (px), about 2 px a step.
fn measured_limb(camera: &Camera, ends: &[Vector2<f64>; 2]) -> Vec<Vector2<f64>> {
    let pixel = |p: Vector2<f64>| camera.project(&Point3::new(p.x, p.y, 1.0));
    let (Some(a), Some(b)) = (pixel(ends[0]), pixel(ends[1])) else {
        return Vec::new();
    };
    let steps = ((b - a).norm() / 2.0).ceil().clamp(1.0, 4000.0) as usize;
    (0..=steps)
        .filter_map(|k| pixel(ends[0] + (ends[1] - ends[0]) * (k as f64 / steps as f64)))
        .collect()
}

/// Writes the crop of `worst` in `photo` into `dir`; its file name, or why not.
fn write_crop(
    dataset: &Path,
    dir: &Path,
    (camera, refined_camera): (&Camera, &Camera),
    prior: &Prior,
    photo: &Photo,
    worst: &WorstBar,
) -> Result<String, String> {
    let observed = photo
        .bar(worst.bar.leg, worst.bar.side)
        .and_then(|b| b.limbs.as_ref())
        .ok_or("no limb lines recorded for the bar")?;
    let measured: Vec<Vec<Vector2<f64>>> = observed
        .iter()
        .map(|limb| measured_limb(camera, &limb.ends))
        .collect();
    let worst_end = observed
        .get(worst.limb.saturating_sub(1))
        .and_then(|limb| {
            let p = limb.ends[worst.end.min(1)];
            camera.project(&Point3::new(p.x, p.y, 1.0))
        })
        .ok_or("the limb's worst end does not project")?;
    let predicted = predict(refined_camera, prior, &photo.q).map_err(|e| e.to_string())?;
    let stations = predicted
        .iter()
        .find(|b| b.leg == worst.bar.leg && b.side == worst.bar.side)
        .map(|b| b.stations.clone())
        .unwrap_or_default();
    let mut lines: Vec<(Vec<Vector2<f64>>, [u8; 3])> = [-1.0, 1.0]
        .iter()
        .map(|sign| {
            let limb = stations
                .iter()
                .map(|s| s.centre + s.normal * (sign * (s.half_width + worst.offset_px)))
                .collect();
            (limb, PREDICTED_LIMB)
        })
        .collect();
    lines.extend(measured.into_iter().map(|l| (l, MEASURED_LIMB)));
    let grey = read_photo(&dataset.join(&photo.image), camera)?;
    let crop = zoomed_crop(
        grey.as_raw(),
        (grey.width(), grey.height()),
        worst_end,
        CROP_HALF_PX,
        CROP_ZOOM,
        &lines,
    )
    .ok_or("the photo is smaller than a crop")?;
    let name = overlay_name(&photo.image, "png");
    crop.save(dir.join(&name))
        .map_err(|e| format!("{}: {e}", dir.join(&name).display()))?;
    Ok(name)
}

/// Writes the crop of each photo's worst bar into `dir` (created), predicted from `refined`
/// with `legs` and the camera refined from `camera` (the board calibration); sets each `crop`
/// written, and returns a warning per crop that could not be.
pub fn write_crops(
    dataset: &Path,
    dir: &Path,
    camera: &Camera,
    legs: &LegGeometry,
    refined: &Refined,
    photos: &[Photo],
    worst: &mut [WorstBar],
) -> Vec<String> {
    if let Err(e) = std::fs::create_dir_all(dir) {
        return vec![format!(
            "{}: worst-bar crops not written ({e})",
            dir.display()
        )];
    }
    let prior = Prior {
        params: refined.params,
        legs: LegGeometry {
            bar_radius: refined.radius_m,
            ..legs.clone()
        },
        cam_from_base: refined.cam_from_base,
        refined: true,
    };
    let refined_camera = refined.camera(camera);
    let outcomes: Vec<Result<String, String>> = worst
        .par_iter()
        .map(|w| {
            let photo = photos
                .iter()
                .find(|p| p.image == w.image)
                .ok_or("not among the measured photos")?;
            write_crop(dataset, dir, (camera, &refined_camera), &prior, photo, w)
        })
        .collect();
    let mut warnings = Vec::new();
    for (w, outcome) in worst.iter_mut().zip(outcomes) {
        match outcome {
            Ok(name) => w.crop = Some(name),
            Err(why) => warnings.push(format!("{}: worst-bar crop not written ({why})", w.image)),
        }
    }
    warnings
}
