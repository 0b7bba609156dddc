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

use crate::fine::{
    fit_limb_line, limb_pair, partner_matters, LimbLine, LimbPair, Partner, Photo, StationFit,
    MIN_FLOOR_PX,
};
use crate::predict::STATION_SPACING_PX;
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

/// A first-pass profile fit at a bar's station: the station's index, the fitted blur (px) and
/// light angle (rad), the fitted width over the searched one and the fitted centre's offset
/// from the searched one along the station's normal (px).
#[derive(Clone, Copy, Debug)]
struct FirstFit {
    k: usize,
    sigma: f64,
    theta: f64,
    ratio: f64,
    offset_px: f64,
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

/// The other bar of a parallelogram beside a station, as the search placed it: on which side
/// of the station, how far its centre line is from the station's centre, and its searched
/// half-width, px; or, `behind` the bar, as the prediction placed it (a second look's).
#[derive(Clone, Copy, Debug)]
struct Beside {
    side: usize,
    distance_px: f64,
    half_width_px: f64,
    behind: bool,
}

impl Beside {
    /// The partner's near limb with its searched half-width taken `ratio` times (a predicted
    /// one's as predicted: the limbs' own, not the gradient's peaks).
    fn partner(&self, ratio: f64) -> Partner {
        let half_width_px = self.half_width_px * if self.behind { 1.0 } else { ratio };
        Partner {
            side: self.side,
            limb_px: self.distance_px - half_width_px,
            half_width_px,
            behind: self.behind,
        }
    }
}

/// Whether a bar and the other of its parallelogram overlap in the photo at more than half of
/// the bar's stations in `clear` (one behind the other, the leg seen edge-on); and at how
/// many.
fn overlapping(clear: &[(usize, &Station, Option<Beside>)]) -> (bool, usize) {
    let count = clear
        .iter()
        .filter(|(_, s, beside)| {
            beside.is_some_and(|b| b.partner(1.0).limb_px < s.half_width + MIN_FLOOR_PX)
        })
        .count();
    (count > clear.len() / 2, count)
}

/// The other bar of bar `b`'s parallelogram.
fn partner_of(predicted: &[BarPrediction], b: usize) -> Option<usize> {
    (0..predicted.len()).find(|&o| o != b && predicted[o].leg == predicted[b].leg)
}

/// The stations of bar `b` clear of the other legs' bars (crossings are left out), each with
/// the other bar of its parallelogram beside it (the two often run a few px apart over the
/// whole bar), `behind` it where the other is placed as predicted behind it; `boxes` are the
/// bars' [`bounding_boxes`].
fn clear_stations<'a>(
    b: usize,
    predicted: &[BarPrediction],
    located: &'a [Vec<Station>],
    boxes: &[[Vector2<f64>; 2]],
    behind: bool,
) -> Vec<(usize, &'a Station, Option<Beside>)> {
    let partner = partner_of(predicted, b).filter(|&o| !located[o].is_empty());
    // A station farther from a bar's bounding box than the room it needs is farther from the
    // bar (most are; the polyline's distance was 3 % of the limb stage).
    let box_distance = |p: &Vector2<f64>, [low, high]: &[Vector2<f64>; 2]| {
        (low - p).sup(&(p - high)).sup(&Vector2::zeros()).norm()
    };
    located[b]
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            located.iter().enumerate().all(|(o, other)| {
                if o == b || Some(o) == partner || other.is_empty() {
                    return true;
                }
                let room = s.half_width + other[other.len() / 2].half_width + 8.0;
                box_distance(&s.centre, &boxes[o]) > room
                    || distance_to_bar(&s.centre, other) > room
            })
        })
        .map(|(k, s)| {
            let beside = partner.map(|o| {
                let other = &located[o];
                let nearest = nearest_on_bar(&s.centre, other);
                let closest = other
                    .iter()
                    .min_by(|a, b| {
                        (a.centre - s.centre)
                            .norm_squared()
                            .total_cmp(&(b.centre - s.centre).norm_squared())
                    })
                    .unwrap_or(&other[0]);
                Beside {
                    side: usize::from((nearest - s.centre).dot(&s.normal) > 0.0),
                    distance_px: (nearest - s.centre).norm(),
                    half_width_px: closest.half_width,
                    behind,
                }
            });
            (k, s, beside)
        })
        .collect()
}

/// Each bar's bounding box of its station centres (lowest and highest coordinates).
fn bounding_boxes(located: &[Vec<Station>]) -> Vec<[Vector2<f64>; 2]> {
    located
        .iter()
        .map(|stations| {
            stations.iter().fold(
                [
                    Vector2::repeat(f64::INFINITY),
                    Vector2::repeat(f64::NEG_INFINITY),
                ],
                |[low, high], s| [low.inf(&s.centre), high.sup(&s.centre)],
            )
        })
        .collect()
}

/// The first-pass stations (every 5th by place on the bar) the three scouts are fitted at:
/// those nearest a sixth, a half and five sixths of the way between the bar's first and last
/// clear ones (by place: a crossing inside the bar moves only the scout nearest it).
fn scout_places(clear: &[(usize, &Station, Option<Beside>)]) -> Vec<usize> {
    let firsts: Vec<usize> = clear.iter().map(|c| c.0).filter(|k| k % 5 == 0).collect();
    let (Some(&low), Some(&high)) = (firsts.first(), firsts.last()) else {
        return Vec::new();
    };
    let mut places: Vec<usize> = [1.0, 3.0, 5.0]
        .iter()
        .filter_map(|sixths| {
            let target = low as f64 + (high - low) as f64 * sixths / 6.0;
            firsts.iter().copied().min_by(|a, b| {
                (*a as f64 - target)
                    .abs()
                    .total_cmp(&(*b as f64 - target).abs())
            })
        })
        .collect();
    places.dedup();
    places
}

/// Most rounds of fitting a bar with its partner placed by the partner's own fits, and the
/// mean shift of its limb points below which another round is not needed, px.
const PARTNER_ROUNDS: usize = 12;
const PARTNER_SETTLED_PX: f64 = 0.005;

/// The mean distance between the limb points of two fits of a bar's stations (those of the
/// same station matched by their midpoints within a pixel); infinite with none in common.
fn mean_limb_shift(before: &[LimbPair], after: &[LimbPair]) -> f64 {
    let middle = |p: &LimbPair| (p.points[0] + p.points[1]) / 2.0;
    let shifts: Vec<f64> = after
        .iter()
        .filter_map(|a| {
            before
                .iter()
                .find(|b| (middle(a) - middle(b)).norm() < 1.0)
                .map(|b| {
                    ((a.points[0] - b.points[0]).norm() + (a.points[1] - b.points[1]).norm()) / 2.0
                })
        })
        .collect();
    if shifts.is_empty() {
        return f64::INFINITY;
    }
    shifts.iter().sum::<f64>() / shifts.len() as f64
}

/// The partner beside station `s` where the partner's fitted limb points put it: each limb a
/// straight line through its four points nearest the station (within three stations), met
/// by the station's normal. `None` where the partner has no fits near or lies across the
/// station.
fn partner_from_fits(s: &Station, fits: &[LimbPair]) -> Option<Partner> {
    let cross = |a: Vector2<f64>, b: Vector2<f64>| a.x * b.y - a.y * b.x;
    let offsets: Vec<f64> = (0..2)
        .map(|k| {
            // Distance along the bar from the station.
            let along_bar = |p: &Vector2<f64>| cross(s.normal, p - s.centre).abs();
            let mut near: Vec<Vector2<f64>> = fits.iter().map(|p| p.points[k]).collect();
            near.sort_by(|a, b| along_bar(a).total_cmp(&along_bar(b)));
            near.truncate(4);
            if near.len() < 2 || along_bar(&near[0]) > 3.0 * STATION_SPACING_PX {
                return None;
            }
            let mean = near.iter().sum::<Vector2<f64>>() / near.len() as f64;
            let scatter = near
                .iter()
                .map(|p| (p - mean) * (p - mean).transpose())
                .sum::<nalgebra::Matrix2<f64>>();
            let eigen = scatter.symmetric_eigen();
            let along = eigen
                .eigenvectors
                .column(eigen.eigenvalues.imax())
                .into_owned();
            // s.centre + t n on the line mean + u along.
            let denominator = cross(s.normal, along);
            (denominator.abs() > 0.2).then(|| cross(mean - s.centre, along) / denominator)
        })
        .collect::<Option<Vec<f64>>>()?;
    let (near, far) = if offsets[0].abs() < offsets[1].abs() {
        (offsets[0], offsets[1])
    } else {
        (offsets[1], offsets[0])
    };
    (near * far > 0.0).then(|| Partner {
        side: usize::from(near > 0.0),
        limb_px: near.abs(),
        half_width_px: (far - near).abs() / 2.0,
        behind: false,
    })
}

/// The buffers one photo's measurement works in, kept for the next photo (one per thread:
/// rayon's `map_init`): the gradients' 27 MB per 1024×768 photo, which allocated anew took
/// their pages from the system one fault at a time, 40 % of the gradients' time.
#[derive(Default)]
pub struct Workspace {
    gradients: search::Gradients,
}

/// Measures one photo (grey levels, row-major) with the calibrated camera.
pub fn measure_photo(
    pixels: &[f32],
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
    range: &SearchRange,
) -> Result<PhotoMeasurement, LimbsError> {
    measure_photo_in(&mut Workspace::default(), pixels, camera, prior, q, range)
}

/// [`measure_photo`] in the buffers of `workspace`.
pub fn measure_photo_in(
    workspace: &mut Workspace,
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
    workspace.gradients.update(pixels, w, h);
    let gradients = &workspace.gradients;
    let centre = Vector2::new(camera.cx, camera.cy);
    let mut located = search::locate(gradients, &predicted, range, centre);
    let photo = Photo {
        pixels,
        width: w,
        height: h,
        focal_px: (camera.fx * camera.fy).sqrt(),
    };
    // Of two bars one behind the other, the one in front by the prior, at the bar's middle
    // (the two are parallel; seen edge-on, their depths differ by about their spacing while
    // their order across the image turns with the slightest error of the prior). From a
    // first look's prior neither is measured: fitted alone where the search put them, seed
    // 41's front bars were measured on the strip the bar behind shows (the search had swapped
    // the two) or on half a bar (it had put both on one).
    let in_front = |b: usize| {
        let (Some(o), Some(middle)) = (
            partner_of(&predicted, b),
            predicted[b].stations.get(predicted[b].stations.len() / 2),
        ) else {
            return false;
        };
        let depth =
            |k: usize| (predicted[k].top_in_cam.coords + predicted[k].u_in_cam * middle.s).norm();
        depth(b) < depth(o)
    };
    // From a refined prior, a bar in front of the other of its leg, the two overlapping in the
    // photo over most of the bar, and that other bar, placed where predicted: the search
    // cannot tell the two apart, and the prediction has them to a fraction of a pixel. The
    // bar in front is fitted with the part of the other that shows beside it.
    let mut hides = vec![false; predicted.len()];
    if prior.refined {
        let stations: Vec<Vec<Station>> = predicted.iter().map(|p| p.stations.clone()).collect();
        let boxes = bounding_boxes(&stations);
        for b in 0..predicted.len() {
            let Some(o) = partner_of(&predicted, b) else {
                continue;
            };
            if stations[b].len() < MIN_STATIONS || !in_front(b) {
                continue;
            }
            if overlapping(&clear_stations(b, &predicted, &stations, &boxes, false)).0 {
                hides[b] = true;
                located[b] = stations[b].clone();
                located[o] = stations[o].clone();
            }
        }
    }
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
    let boxes = bounding_boxes(&located);
    let clears: Vec<_> = (0..located.len())
        .map(|b| {
            if located[b].len() < MIN_STATIONS {
                Vec::new() // reported below without a profile
            } else {
                clear_stations(b, &predicted, &located, &boxes, hides[b])
            }
        })
        .collect();
    // The median ratio of fitted to searched width over first-pass fits.
    let width_ratio = |fits: &[FirstFit]| median(fits.iter().map(|f| f.ratio).collect());
    // `partner_ratio`: fit a partner too close for half the floor beside the bar, its
    // searched width taken that many times (else such a station is crowded). Three stations
    // (`scout_places`) scout from 1 px of blur, the searched width and three light angles (the
    // angle has local minima); when all three gave a fit, the others start once,
    // from the scouts' median blur, light angle and width ratio, and again from the three
    // only where their fit ends more than 0.3 rad or 30 % of blur from that start. (Three
    // starts at every station were two thirds of the profile fits' time; from two scouts,
    // one of them a fit gone wrong, seed 31's legs/0007.png leg 3 took its blur and angle
    // and its depth RMS went 1.4 → 8.2 mm. Scouts at every 20th station were four on most
    // bars, two on short ones, which then started cold everywhere, and the median of four
    // falls between two minima when two scouts are wrong: three per bar took 14 % of the
    // profile fits' instructions, depth RMS within ±9 % on seven renders, 0 % on average.)
    let first_pass =
        |clear: &[(usize, &Station, Option<Beside>)], blur_px: f64, partner_ratio: Option<f64>| {
            let fit_at = |(k, s, beside): &(usize, &Station, Option<Beside>),
                          warm: Option<(f64, f64)>,
                          width_start: f64| {
                let how = StationFit {
                    partner: beside.map(|b| b.partner(partner_ratio.unwrap_or(1.0))),
                    fit_partner: partner_ratio.is_some(),
                    blur_px,
                    warm,
                    width_start,
                    ..StationFit::default()
                };
                limb_pair(&photo, s, &how).ok().map(|p| {
                    let ratio = (p.points[1] - p.points[0]).norm() / (2.0 * s.half_width);
                    FirstFit {
                        k: *k,
                        sigma: p.sigma,
                        theta: p.theta,
                        ratio,
                        offset_px: ((p.points[0] + p.points[1]) / 2.0 - s.centre).dot(&s.normal),
                    }
                })
            };
            let scout_at: Vec<usize> = scout_places(clear);
            let scouts: Vec<_> = clear
                .iter()
                .filter(|(k, _, _)| scout_at.contains(k))
                .filter_map(|c| fit_at(c, None, 1.0))
                .collect();
            let (warm, width_start) = if scouts.len() >= 3 {
                (
                    Some((
                        median(scouts.iter().map(|f| f.sigma).collect()),
                        median(scouts.iter().map(|f| f.theta).collect()),
                    )),
                    width_ratio(&scouts),
                )
            } else {
                (None, 1.0)
            };
            let mut fits: Vec<_> = clear
                .iter()
                .filter(|(k, _, _)| k % 5 == 0 && !scout_at.contains(k))
                .filter_map(|c| {
                    let Some((sigma, theta)) = warm else {
                        return fit_at(c, None, 1.0);
                    };
                    // A station with no fit from the warm start has none from the three
                    // either (53 of 53 on ten sample photos: occluded, at a joint).
                    let fit = fit_at(c, warm, width_start)?;
                    if (fit.theta - theta).abs() < 0.3 && (fit.sigma / sigma - 1.0).abs() < 0.3 {
                        Some(fit)
                    } else {
                        fit_at(c, None, 1.0)
                    }
                })
                .chain(scouts)
                .collect();
            fits.sort_by_key(|f| f.k);
            fits
        };
    let mut firsts: Vec<_> = clears.iter().map(|c| first_pass(c, 1.0, None)).collect();
    // A bar whose every station is close beside the other (the parallelogram seen nearly
    // edge-on) gets a second chance with the photo's blur, the median of the other bars',
    // where 1 px was taken; and a third with the partner fitted beside it where the floor
    // between them is narrower still, the partner's width scaled by the other bars' median
    // ratio.
    let blurs: Vec<f64> = firsts.iter().flatten().map(|f| f.sigma).collect();
    if blurs.len() >= 3 {
        let blur = median(blurs).min(1.0);
        let ratio = width_ratio(&firsts.concat());
        for (first, clear) in firsts.iter_mut().zip(&clears) {
            if first.len() < 3 && blur < 1.0 {
                *first = first_pass(clear, blur, None);
            }
            if first.len() < 3 {
                *first = first_pass(clear, blur, Some(ratio));
            }
        }
    }
    // Each bar's held fits: its blur and light angle from the first pass, then every clear
    // station with those held.
    let mut hows: Vec<Vec<(&Station, StationFit)>> = vec![Vec::new(); located.len()];
    let mut pairs: Vec<Vec<LimbPair>> = vec![Vec::new(); located.len()];
    let mut failed: Vec<Option<String>> = vec![None; located.len()];
    for (b, stations) in located.iter().enumerate() {
        if stations.len() < MIN_STATIONS {
            failed[b] = Some(format!(
                "outside the photo or too short in it ({} stations predicted)",
                stations.len()
            ));
            continue;
        }
        let (clear, first) = (&clears[b], &firsts[b]);
        if first.len() < 3 {
            // Where the search put the partner across the bar's limb, the two overlap in the
            // photo (one behind the other, the leg seen edge-on): say so.
            let (overlap, overlapping) = overlapping(clear);
            failed[b] = Some(if overlap {
                format!(
                    "no bar profile found: it overlaps the other bar of its leg at {overlapping} \
                     of its {} stations clear of other legs (one behind the other, the leg seen \
                     edge-on: this bar {})",
                    clear.len(),
                    if in_front(b) {
                        "in front"
                    } else {
                        "behind, one of its limbs hidden"
                    }
                )
            } else {
                format!(
                    "no bar profile found ({} of {} stations clear of other legs)",
                    clear.len(),
                    stations.len()
                )
            });
            continue;
        }
        // The bar's blur (one value) and light angle (it turns along the bar with the viewing
        // direction: a robust straight line over the stations), then every station with
        // those held.
        let sigma = median(first.iter().map(|f| f.sigma).collect());
        // A station whose blur disagrees with the bar's is no clean profile (a joint, an
        // occluder, the photo's edge): its light angle is left out too (seed 21's
        // legs/0001.png leg 3 +1 had one at σ 3.1 px among 0.72–0.78, its angle −0.13 rad
        // among 0.00 ± 0.01, at the end of the bar where it tilted the angle's line).
        let spread = median(first.iter().map(|f| (f.sigma - sigma).abs()).collect()) * 1.4826;
        let limit = (3.0 * spread).max(0.15 * sigma);
        let angles: Vec<(f64, f64)> = first
            .iter()
            .filter(|f| (f.sigma - sigma).abs() <= limit)
            .map(|f| (f.k as f64, f.theta))
            .collect();
        let theta_at = robust_line(&angles);
        // Each held fit starts where the first pass's limbs run (robust lines along the bar of
        // their centre's offset from the searched one and of their width ratio), not where the
        // search put the station: from the search's place (its limbs where the gradient peaks,
        // its offsets on a 0.25-px grid) seed 31's legs/0014.png leg 2 ended on something else,
        // both bars left out by the prior's gate; from the first pass's, they are found (limbs
        // +0.03 and −0.00 px), the sample's tilt RMS 0.075 → 0.055°, and the held fits take
        // 2.9 projections instead of 3.4.
        let along = |value: fn(&FirstFit) -> f64| {
            robust_line(
                &first
                    .iter()
                    .map(|f| (f.k as f64, value(f)))
                    .collect::<Vec<_>>(),
            )
        };
        let (centre_at, ratio_at) = (along(|f| f.offset_px), along(|f| f.ratio));
        // The held fits' windows from the first pass's width (the search places the limbs
        // where the gradient peaks, inside a shaded bar's silhouette).
        let ratio = width_ratio(first);
        // The partner's width as its own first pass found it, else as this bar's.
        let partner_ratio = partner_of(&predicted, b)
            .map(|o| &firsts[o])
            .filter(|f| f.len() >= 3)
            .map_or(ratio, |f| width_ratio(f));
        hows[b] = clear
            .iter()
            .map(|(k, s, beside)| {
                let how = StationFit {
                    shape: Some((sigma, theta_at(*k as f64))),
                    width_start: ratio,
                    start: Some((centre_at(*k as f64), ratio_at(*k as f64) * s.half_width)),
                    partner: beside.map(|b| b.partner(partner_ratio)),
                    ..StationFit::default()
                };
                (*s, how)
            })
            .collect();
        pairs[b] = hows[b]
            .iter()
            .filter_map(|(s, how)| limb_pair(&photo, s, how).ok())
            .collect();
    }
    // Where a bar's partner changes its fits (fitted beside it, or the pixels ending halfway
    // across the floor between), the partner was placed as the search found it (its limbs
    // where the gradient peaks, its width scaled by its first pass's ratio): fit again with
    // the partner's limbs where its own latest fits put them, until the limbs move less than
    // `PARTNER_SETTLED_PX` on average (the floor between the two and its grey level trade
    // against each other, so each round moves the limbs only part of the way). Also where
    // only the partner's fits show it that close: in a second look of seed 31's legs/0016.png
    // (an experiment on all photos), the search had placed leg 3's −1 bar too far from the +1
    // for it to matter, so only the +1 was fitted again, and a limb of each bar stayed 0.19 px
    // off (the first look: ≤ 0.03 px; with this, 0.03 px).
    for _ in 0..PARTNER_ROUNDS {
        let mut moved: f64 = 0.0;
        for b in 0..located.len() {
            let Some(o) = partner_of(&predicted, b) else {
                continue;
            };
            // A bar in front of the other keeps the one behind where predicted.
            if hides[b] || pairs[o].len() < 3 {
                continue;
            }
            let placed = |s: &Station, how: &StationFit| StationFit {
                partner: how
                    .partner
                    .and_then(|_| partner_from_fits(s, &pairs[o]))
                    .or(how.partner),
                ..*how
            };
            // Whether the partner matters is looked at every 5th station (it changes slowly
            // along the bar; placed at every one, the partner took 5 % of the profile fits'
            // instructions on the sample).
            let matters = pairs[b].iter().any(|p| p.with_partner)
                || hows[b]
                    .iter()
                    .step_by(5)
                    .any(|(s, how)| partner_matters(s, how) || partner_matters(s, &placed(s, how)));
            if !matters {
                continue;
            }
            let refitted: Vec<LimbPair> = hows[b]
                .iter()
                .filter_map(|(s, how)| limb_pair(&photo, s, &placed(s, how)).ok())
                .collect();
            moved = moved.max(mean_limb_shift(&pairs[b], &refitted));
            pairs[b] = refitted;
        }
        if moved < PARTNER_SETTLED_PX {
            break;
        }
    }
    // Limb lines of each bar.
    let mut lines: Vec<Option<[LimbLine; 2]>> = Vec::with_capacity(predicted.len());
    for b in 0..located.len() {
        let reason = |text: String| (predicted[b].leg, predicted[b].side, text);
        if let Some(text) = failed[b].take() {
            out.missing.push(reason(text));
            lines.push(None);
            continue;
        }
        let pairs = &pairs[b];
        if pairs.len() < MIN_STATIONS {
            out.missing.push(reason(format!(
                "only {} stations fitted (of {} clear)",
                pairs.len(),
                clears[b].len()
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

    /// A bar crossed by another leg's bar keeps the stations away from the crossing (by the
    /// polyline's distance, the bounding boxes only a shortcut), and a far bar takes none.
    #[test]
    fn stations_near_another_legs_bar_are_not_clear() {
        let bar = |leg: usize, side: Side, from: (f64, f64), to: (f64, f64)| {
            let (from, to) = (Vector2::new(from.0, from.1), Vector2::new(to.0, to.1));
            let along = (to - from).normalize();
            BarPrediction {
                leg,
                side,
                top_in_cam: nalgebra::Point3::origin(),
                u_in_cam: Vector3::z(),
                stations: (0..=40)
                    .map(|k| Station {
                        s: k as f64,
                        centre: from + (to - from) * (k as f64 / 40.0),
                        normal: Vector2::new(-along.y, along.x),
                        half_width: 5.0,
                    })
                    .collect(),
            }
        };
        let predicted = vec![
            bar(0, Side::Plus, (100.0, 100.0), (500.0, 300.0)),
            bar(0, Side::Minus, (100.0, 130.0), (500.0, 330.0)),
            // Across the first bar at (300, 200), at an angle.
            bar(1, Side::Plus, (250.0, 50.0), (350.0, 350.0)),
            // Far from both.
            bar(2, Side::Plus, (700.0, 600.0), (900.0, 700.0)),
        ];
        let located: Vec<Vec<Station>> = predicted.iter().map(|p| p.stations.clone()).collect();
        let clear = clear_stations(0, &predicted, &located, &bounding_boxes(&located), false);
        let kept: Vec<usize> = clear.iter().map(|c| c.0).collect();
        let expected: Vec<usize> = (0..=40)
            .filter(|&k| {
                let centre = located[0][k].centre;
                [2, 3]
                    .iter()
                    .all(|&o| distance_to_bar(&centre, &located[o]) > 5.0 + 5.0 + 8.0)
            })
            .collect();
        assert_eq!(kept, expected);
        // The crossing takes the stations around the middle, and only those.
        assert!(!kept.contains(&20) && kept.contains(&0) && kept.contains(&40));
        assert!(kept.len() > 30 && kept.len() < 40, "{kept:?}");
        // Each with its partner beside it, on the side it lies.
        assert!(clear.iter().all(|c| c.2.is_some_and(|b| b.side == 1)));
    }

    #[test]
    fn the_scouts_sit_by_place_and_one_crossing_moves_only_its_own() {
        let station = Station {
            s: 0.0,
            centre: Vector2::zeros(),
            normal: Vector2::x(),
            half_width: 4.0,
        };
        let all: Vec<(usize, &Station, Option<Beside>)> =
            (0..71).map(|k| (k, &station, None)).collect();
        assert_eq!(scout_places(&all), vec![10, 35, 60]);
        // A crossing at 31–39 moves the middle scout to the nearest clear first-pass station.
        let crossed: Vec<_> = all
            .iter()
            .copied()
            .filter(|(k, _, _)| !(31..=39).contains(k))
            .collect();
        assert_eq!(scout_places(&crossed), vec![10, 30, 60]);
        assert!(scout_places(&[]).is_empty());
    }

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
