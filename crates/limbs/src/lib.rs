//! Limb edges of every bar in a leg photo, and the bars' axes in the camera frame.
//!
//! Per photo ([`measure_photo`]): predict each bar from the prior ([`predict`]), find the bars
//! on the photo's gradient, coarse to fine ([`search`]), fit the intensity profile across each
//! bar at every station for sub-pixel limb points ([`profile`], [`fine`]), fit each limb's
//! plane through the optical centre in undistorted coordinates, and turn each parallelogram's
//! limb planes into its bars' axes ([`axis`]). The method: `docs/math/limbs.md`.

pub mod axis;
pub mod fine;
pub mod overlay;
pub mod predict;
pub mod profile;
pub mod search;

use legcal_lens::Camera;
use legcal_model::{Joints, Side};
use nalgebra::{Matrix6, Vector2, Vector3};

use crate::fine::{fit_limb_line, limb_pair, LimbLine, Photo, StationFit};
pub use crate::predict::{BarPrediction, Prior, Station};
pub use crate::search::SearchRange;

/// Why a photo cannot be measured at all (a bar that is not found is reported in
/// [`PhotoMeasurement::missing`], not as an error).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LimbsError {
    #[error(
        "the photo has {pixels} pixels, the camera {width}×{height}; was it taken by this camera?"
    )]
    PhotoSize {
        pixels: usize,
        width: u32,
        height: u32,
    },
    #[error("the prior kinematics cannot place the plate for these encoders: {0}")]
    PriorUnreachable(String),
}

/// Fewest fitted stations for a bar to count as found.
pub const MIN_STATIONS: usize = 12;
/// Farthest a measured axis may pass from the prior's prediction at the bar's middle, m (the
/// paper's a priori values are up to 83 mm off; depth errors of a bar are ~10 mm).
pub const PRIOR_DISTANCE_M: f64 = 0.2;
/// Largest angle between a measured axis and the prior's, degrees.
pub const PRIOR_ANGLE_DEG: f64 = 12.0;

/// One bar as measured.
#[derive(Clone, Debug)]
pub struct BarMeasurement {
    /// 0-based leg.
    pub leg: usize,
    pub side: Side,
    pub u: Vector3<f64>,
    pub point: Vector3<f64>,
    pub covariance: Matrix6<f64>,
    /// The two limb lines (normals oriented towards the bar).
    pub limbs: [LimbLine; 2],
    /// RMS of the edge points' distances to their limb lines, px.
    pub edge_rms_px: f64,
    pub n_points: usize,
}

impl BarMeasurement {
    /// The bar as `axes.json` holds it: axis, covariance, edge figures and both limb lines.
    pub fn observation(&self) -> legcal_dataset::BarObservation {
        legcal_dataset::BarObservation {
            leg: self.leg,
            side: self.side,
            axis_in_cam: legcal_model::Line3 {
                point: nalgebra::Point3::from(self.point),
                dir: self.u,
            },
            cov: Some(self.covariance),
            edge_rms_px: Some(self.edge_rms_px),
            n_points: Some(self.n_points as u64),
            limbs: Some(self.limbs.clone().map(|l| legcal_dataset::LimbObservation {
                normal: l.normal,
                cov: l.covariance,
                ends: l.ends,
                n_points: l.points_used as u64,
                rms_px: l.rms_px,
            })),
        }
    }
}

/// What one photo gave.
#[derive(Clone, Debug, Default)]
pub struct PhotoMeasurement {
    pub bars: Vec<BarMeasurement>,
    /// The predicted stations of every bar (for overlays).
    pub predicted: Vec<BarPrediction>,
    /// Where the search placed them.
    pub located: Vec<Vec<Station>>,
    /// Bars not found, with the reason.
    pub missing: Vec<(usize, Side, String)>,
}

/// The point of the polyline of a bar's station centres nearest to `p`.
fn nearest_on_bar(p: &Vector2<f64>, stations: &[Station]) -> Vector2<f64> {
    stations
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].centre, w[1].centre);
            let d = b - a;
            let t = ((p - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            a + d * t
        })
        .min_by(|a, b| (a - p).norm_squared().total_cmp(&(b - p).norm_squared()))
        .unwrap_or(Vector2::repeat(f64::INFINITY))
}

/// Distance from `p` to the polyline of a bar's station centres.
fn distance_to_bar(p: &Vector2<f64>, stations: &[Station]) -> f64 {
    (nearest_on_bar(p, stations) - p).norm()
}

/// The median of `values` (the upper one of an even count); 0 for none.
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

/// A straight line `y = a + b x` through points: Siegel's repeated-median line (for each
/// point the median of its slopes to the others, the slope the median of those, then the
/// median intercept: up to half the points may be outliers, at an end of the stretch too),
/// then least squares on the points within 3 robust σ of the line, repeated while that set
/// changes; the median when there are fewer than 4 points.
fn robust_line(points: &[(f64, f64)]) -> impl Fn(f64) -> f64 {
    let (mut a, mut b) = (median(points.iter().map(|p| p.1).collect()), 0.0);
    if points.len() >= 4 {
        b = median(
            points
                .iter()
                .map(|p| {
                    median(
                        points
                            .iter()
                            .filter(|q| q.0 != p.0)
                            .map(|q| (q.1 - p.1) / (q.0 - p.0))
                            .collect(),
                    )
                })
                .collect(),
        );
        a = median(points.iter().map(|p| p.1 - b * p.0).collect());
        let mut keep: Vec<bool> = Vec::new();
        for _ in 0..4 {
            let residuals: Vec<f64> = points.iter().map(|p| (p.1 - a - b * p.0).abs()).collect();
            let limit = (3.0 * 1.4826 * median(residuals.clone())).max(0.02);
            let next: Vec<bool> = residuals.iter().map(|r| *r <= limit).collect();
            let used: Vec<&(f64, f64)> = points
                .iter()
                .zip(&next)
                .filter(|(_, k)| **k)
                .map(|(p, _)| p)
                .collect();
            if next == keep || used.len() < 4 {
                break;
            }
            let n = used.len() as f64;
            let mx = used.iter().map(|p| p.0).sum::<f64>() / n;
            let my = used.iter().map(|p| p.1).sum::<f64>() / n;
            let sxx = used.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
            let sxy = used.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>();
            b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            a = my - b * mx;
            keep = next;
        }
    }
    move |x| a + b * x
}

/// The stations of bar `b` clear of the other legs' bars (crossings are left out), each with
/// the floor beside it towards the other bar of its parallelogram (`room_px` of
/// [`StationFit`]: the two often run a few px apart over the whole bar).
fn clear_stations<'a>(
    b: usize,
    predicted: &[BarPrediction],
    located: &'a [Vec<Station>],
) -> Vec<(usize, &'a Station, [f64; 2])> {
    let partner = (0..predicted.len())
        .find(|&o| o != b && predicted[o].leg == predicted[b].leg && !located[o].is_empty());
    located[b]
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            located.iter().enumerate().all(|(o, other)| {
                o == b
                    || Some(o) == partner
                    || other.is_empty()
                    || distance_to_bar(&s.centre, other)
                        > s.half_width + other[other.len() / 2].half_width + 8.0
            })
        })
        .map(|(k, s)| {
            let mut room = [f64::INFINITY; 2];
            if let Some(o) = partner {
                let other = &located[o];
                let nearest = nearest_on_bar(&s.centre, other);
                let side = usize::from((nearest - s.centre).dot(&s.normal) > 0.0);
                room[side] =
                    (nearest - s.centre).norm() - s.half_width - other[other.len() / 2].half_width;
            }
            (k, s, room)
        })
        .collect()
}

/// Measures one photo (grey levels, row-major) with the calibrated camera.
pub fn measure_photo(
    pixels: &[f32],
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
    range: &SearchRange,
) -> Result<PhotoMeasurement, LimbsError> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if pixels.len() != w * h {
        return Err(LimbsError::PhotoSize {
            pixels: pixels.len(),
            width: camera.width,
            height: camera.height,
        });
    }
    let predicted = predict::predict(camera, prior, q)?;
    let gradients = search::Gradients::new(pixels, w, h);
    let centre = Vector2::new(camera.cx, camera.cy);
    let located = search::locate(&gradients, &predicted, range, centre);
    let photo = Photo {
        pixels,
        width: w,
        height: h,
    };
    let r = prior.legs.bar_radius;
    let mut out = PhotoMeasurement {
        predicted: predicted.clone(),
        located: located.clone(),
        ..PhotoMeasurement::default()
    };
    // Each bar's stations clear of the other legs, with the floor beside them towards the
    // other bar of its parallelogram; the first profile pass, blur and light angle free, at
    // every 5th station of the bar (by its place on the bar, so that one station more or less
    // in the clear changes no other).
    let clears: Vec<_> = (0..located.len())
        .map(|b| {
            if located[b].len() < MIN_STATIONS {
                Vec::new() // reported below without a profile
            } else {
                clear_stations(b, &predicted, &located)
            }
        })
        .collect();
    let first_pass = |clear: &[(usize, &Station, [f64; 2])], blur_px: f64| {
        clear
            .iter()
            .filter(|(k, _, _)| k % 5 == 0)
            .filter_map(|(k, s, room)| {
                let how = StationFit {
                    room_px: *room,
                    blur_px,
                    ..StationFit::default()
                };
                limb_pair(&photo, s, &how).ok().map(|p| {
                    let ratio = (p.points[1] - p.points[0]).norm() / (2.0 * s.half_width);
                    (*k, p.sigma, p.theta, ratio)
                })
            })
            .collect::<Vec<_>>()
    };
    let mut firsts: Vec<_> = clears.iter().map(|c| first_pass(c, 1.0)).collect();
    // A bar whose every station is close beside the other (the parallelogram seen nearly
    // edge-on) gets a second chance with the photo's blur, the median of the other bars',
    // where 1 px was taken.
    let blurs: Vec<f64> = firsts.iter().flatten().map(|f| f.1).collect();
    if blurs.len() >= 3 {
        let blur = median(blurs);
        if blur < 1.0 {
            for (first, clear) in firsts.iter_mut().zip(&clears) {
                if first.len() < 3 {
                    *first = first_pass(clear, blur);
                }
            }
        }
    }
    // Limb lines of each bar.
    let mut lines: Vec<Option<[LimbLine; 2]>> = Vec::with_capacity(predicted.len());
    for (b, stations) in located.iter().enumerate() {
        let reason = |text: String| (predicted[b].leg, predicted[b].side, text);
        if stations.len() < MIN_STATIONS {
            out.missing.push(reason(format!(
                "outside the photo or too short in it ({} stations predicted)",
                stations.len()
            )));
            lines.push(None);
            continue;
        }
        let (clear, first) = (&clears[b], &firsts[b]);
        if first.len() < 3 {
            out.missing.push(reason(format!(
                "no bar profile found ({} of {} stations clear of other legs)",
                clear.len(),
                stations.len()
            )));
            lines.push(None);
            continue;
        }
        // The bar's blur (one value) and light angle (it turns along the bar with the viewing
        // direction: a robust straight line over the stations), then every station with
        // those held.
        let sigma = median(first.iter().map(|f| f.1).collect());
        // A station whose blur disagrees with the bar's is no clean profile (a joint, an
        // occluder, the photo's edge): its light angle is left out too (seed 21's
        // legs/0001.png leg 3 +1 had one at σ 3.1 px among 0.72–0.78, its angle −0.13 rad
        // among 0.00 ± 0.01, at the end of the bar where it tilted the angle's line).
        let spread = median(first.iter().map(|f| (f.1 - sigma).abs()).collect()) * 1.4826;
        let limit = (3.0 * spread).max(0.15 * sigma);
        let angles: Vec<(f64, f64)> = first
            .iter()
            .filter(|f| (f.1 - sigma).abs() <= limit)
            .map(|f| (f.0 as f64, f.2))
            .collect();
        let theta_at = robust_line(&angles);
        // The held fits start from the first pass's width (the search places the limbs where
        // the gradient peaks, inside a shaded bar's silhouette).
        let ratio = median(first.iter().map(|f| f.3).collect());
        let pairs: Vec<_> = clear
            .iter()
            .filter_map(|(k, s, room)| {
                let how = StationFit {
                    shape: Some((sigma, theta_at(*k as f64))),
                    width_start: ratio,
                    room_px: *room,
                    ..StationFit::default()
                };
                limb_pair(&photo, s, &how).ok()
            })
            .collect();
        if pairs.len() < MIN_STATIONS {
            out.missing.push(reason(format!(
                "only {} stations fitted (of {} clear)",
                pairs.len(),
                clear.len()
            )));
            lines.push(None);
            continue;
        }
        let edge = |k: usize| -> Vec<(Vector2<f64>, f64)> {
            pairs.iter().map(|p| (p.points[k], p.std_px[k])).collect()
        };
        let (Some(mut l0), Some(mut l1)) = (
            fit_limb_line(camera, &edge(0)),
            fit_limb_line(camera, &edge(1)),
        ) else {
            out.missing
                .push(reason("limb lines could not be fitted".into()));
            lines.push(None);
            continue;
        };
        // Orient both normals towards the bar: positive on the ray through its middle.
        let middle = pairs[pairs.len() / 2];
        let Some(mid) = camera.undistort_normalized((middle.points[0] + middle.points[1]) / 2.0)
        else {
            lines.push(None);
            continue;
        };
        let ray = Vector3::new(mid.x, mid.y, 1.0);
        for line in [&mut l0, &mut l1] {
            if line.normal.dot(&ray) < 0.0 {
                line.normal = -line.normal;
            }
        }
        lines.push(Some([l0, l1]));
    }
    // Axes, parallelogram by parallelogram.
    for leg in 0..4 {
        let index = |side: Side| {
            predicted
                .iter()
                .position(|p| p.leg == leg && p.side == side)
        };
        let (Some(plus), Some(minus)) = (index(Side::Plus), index(Side::Minus)) else {
            continue;
        };
        let hint = predicted[plus].u_in_cam;
        let pair = [
            lines[plus].as_ref().map(|l| [&l[0], &l[1]]),
            lines[minus].as_ref().map(|l| [&l[0], &l[1]]),
        ];
        let results = axis::axes(&pair, r, &hint);
        for (k, (b, side)) in [(plus, Side::Plus), (minus, Side::Minus)]
            .into_iter()
            .enumerate()
        {
            let (Some((axis, covariance)), Some(limbs)) = (results[k], lines[b].clone()) else {
                if lines[b].is_some() {
                    out.missing
                        .push((leg, side, "the limb planes are parallel".into()));
                }
                continue;
            };
            let n_points = limbs[0].points_used + limbs[1].points_used;
            let edge_rms_px = ((limbs[0].rms_px.powi(2) * limbs[0].points_used as f64
                + limbs[1].rms_px.powi(2) * limbs[1].points_used as f64)
                / n_points as f64)
                .sqrt();
            // A gross check against the prior: the measured axis must pass within
            // `PRIOR_DISTANCE_M` of the predicted one at the bar's middle and point within
            // `PRIOR_ANGLE_DEG` of it; else the search took something else for the bar (a cable
            // on the floor has a bar's width in the photo but not its depth).
            let prediction = &predicted[b];
            let middle = prediction.top_in_cam + prediction.u_in_cam * (prior.params.l / 2.0);
            let offset = middle.coords - axis.point;
            let distance = (offset - axis.u * offset.dot(&axis.u)).norm();
            let angle = axis
                .u
                .dot(&prediction.u_in_cam)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            if distance > PRIOR_DISTANCE_M || angle > PRIOR_ANGLE_DEG {
                out.missing.push((
                    leg,
                    side,
                    format!(
                        "left out: the measured axis is {:.0} mm and {angle:.1}° from the prior's; something else was taken for the bar",
                        distance * 1e3
                    ),
                ));
                continue;
            }
            out.bars.push(BarMeasurement {
                leg,
                side,
                u: axis.u,
                point: axis.point,
                covariance,
                limbs,
                edge_rms_px,
                n_points,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outlier_at_the_end_does_not_tilt_the_robust_line() {
        // The sample's legs/0010.png leg 4 −1: light angles along the bar with
        // one at the clamp (1.5 rad) at its first station and one off at its last.
        let points = [
            (5.0, 1.5),
            (10.0, -0.422),
            (15.0, -0.428),
            (20.0, -0.471),
            (25.0, -0.485),
            (30.0, -0.393),
            (35.0, -0.459),
            (40.0, -0.468),
            (45.0, -0.722),
        ];
        let line = robust_line(&points);
        for x in [5.0, 25.0, 45.0] {
            assert!((line(x) + 0.45).abs() < 0.05, "at {x}: {}", line(x));
        }
    }
}
