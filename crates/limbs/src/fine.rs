//! Sub-pixel limb points at each station (profile fit on the pixels themselves), and the limb
//! lines in normalized coordinates.

use legcal_lens::Camera;
use nalgebra::{Matrix3, Vector2, Vector3};

use crate::predict::{Station, STATION_SPACING_PX};
use crate::profile::{fit, OtherBar, Samples};

/// Pixels this far outside the bar on each side enter the profile of the first pass, px (the
/// blur not yet known).
const FIRST_MARGIN_PX: f64 = 6.0;

/// Width of the bins across the bar the profile's pixels are gathered in, px: the profile
/// fits' time 50–53 → 33–39 ms per photo on the sample, depth RMS 1 % above the pixels' own
/// over seven renders (−2 to +5 % each); 0.5 px bins took 23–32 ms but cost 3–12 % of depth
/// RMS (seed 31's 22 photos 1.39 → 1.57 mm).
const BIN_PX: f64 = 0.25;

/// The margin beyond the expected limbs once the bar's blur `sigma` is known: the blurred
/// edge's whole tail and half a pixel, no more (the background is taken constant on each
/// side; on a textured floor, every pixel farther out adds texture to the limbs).
fn margin_px(sigma: f64) -> f64 {
    (3.0 * sigma + 0.5).clamp(1.5, 6.0)
}

/// A grey photo as `f32` rows, and the camera's focal length (px) for the angle between the
/// viewing rays of two bars side by side.
pub struct Photo<'a> {
    /// Grey levels, row-major, `width × height`.
    pub pixels: &'a [f32],
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// The camera's focal length, px (the geometric mean of `fx` and `fy`).
    pub focal_px: f64,
}

/// The two limb points of one station, in pixels, and their standard deviations.
#[derive(Clone, Copy, Debug)]
pub struct LimbPair {
    /// The first and the second limb's point (along the station's normal), pixels
    /// (distorted).
    pub points: [Vector2<f64>; 2],
    /// Their standard deviations along the normal, px.
    pub std_px: [f64; 2],
    /// The profile's blur, px.
    pub sigma: f64,
    /// The light angle in the bar's cross-section, from the viewing direction, rad.
    pub theta: f64,
    /// RMS of the profile's residuals, grey levels.
    pub rms: f64,
    /// Fitted together with the partner beside it.
    pub with_partner: bool,
    /// Each limb's contrast: the profile's level just inside it against the background beside
    /// it, grey levels.
    pub limb_contrast: [f64; 2],
}

/// The pixels around a station: position across the bar (px from the station centre along its
/// normal) and grey level, for a piece of bar one station long, out to `margins_px` beyond
/// the first and the second limb, expected `limb_px` from the centre.
fn samples_at(photo: &Photo, s: &Station, limb_px: f64, margins_px: [f64; 2]) -> Samples {
    let along = Vector2::new(-s.normal.y, s.normal.x);
    let half_length = STATION_SPACING_PX / 2.0;
    let reach = [limb_px + margins_px[0], limb_px + margins_px[1]];
    let extent = reach[0].max(reach[1]) + half_length;
    let (x0, x1) = (
        (s.centre.x - extent).floor().max(0.0) as usize,
        ((s.centre.x + extent).ceil() as usize).min(photo.width - 1),
    );
    let (y0, y1) = (
        (s.centre.y - extent).floor().max(0.0) as usize,
        ((s.centre.y + extent).ceil() as usize).min(photo.height - 1),
    );
    let mut pixels = Vec::with_capacity((x1 + 1 - x0) * (y1 + 1 - y0));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = Vector2::new(x as f64, y as f64) - s.centre;
            let a = d.dot(&along);
            let across = d.dot(&s.normal);
            if a.abs() <= half_length && -reach[0] <= across && across <= reach[1] {
                pixels.push((across, photo.pixels[y * photo.width + x] as f64));
            }
        }
    }
    Samples::binned(&pixels, BIN_PX)
}

/// How one station is fitted.
#[derive(Clone, Copy, Debug)]
pub struct StationFit {
    /// `(σ, θ)` held, or `None` to fit them.
    pub shape: Option<(f64, f64)>,
    /// The start of the half-width, as a multiple of the searched one.
    pub width_start: f64,
    /// Where `(σ, θ)` are fitted, the one start to fit them from, or `None` for three light
    /// angles from 1 px of blur.
    pub warm: Option<(f64, f64)>,
    /// The other bar of the parallelogram where it runs beside this one (often a few px
    /// away, over the whole bar).
    pub partner: Option<Partner>,
    /// Whether a partner too close for half the floor between them is fitted beside the bar;
    /// else such a station is crowded.
    pub fit_partner: bool,
    /// The blur taken while it is not held, px: how much floor beside another bar suffices.
    pub blur_px: f64,
    /// Where the fit starts: the centre's offset along the station's normal and the
    /// half-width (px); `None` for the station's centre and `width_start`.
    pub start: Option<(f64, f64)>,
}

impl Default for StationFit {
    fn default() -> StationFit {
        StationFit {
            shape: None,
            width_start: 1.0,
            warm: None,
            partner: None,
            fit_partner: true,
            blur_px: 1.0,
            start: None,
        }
    }
}

/// The other bar beside a station: on which side (0 beyond the first limb, 1 beyond the
/// second), how far its near limb is from the station's centre along the normal, and its
/// half-width, px; and whether it lies behind the bar (where the two overlap in the photo,
/// the bar hides part of it), placed where predicted.
#[derive(Clone, Copy, Debug)]
pub struct Partner {
    /// 0: beyond the station's first limb; 1: beyond its second.
    pub side: usize,
    /// Distance of the partner's near limb from the station's centre along its normal, px.
    pub limb_px: f64,
    /// The partner's half-width, px.
    pub half_width_px: f64,
    /// The partner lies behind the bar, placed where predicted.
    pub behind: bool,
}

/// Narrowest floor between a bar and its partner with which the two are fitted together, px:
/// below it the two limbs blur into one step.
pub const MIN_FLOOR_PX: f64 = 0.5;

/// Why a station gives no limb points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StationReject {
    /// The station's pixels would reach beyond the photo's border.
    NearImageBorder,
    /// Another bar too close beside it.
    Crowded,
    /// None of the profile fit's starts gave a fit.
    NoFit,
    /// The fitted width is outside 0.75–1.6 of the searched one.
    WrongWidth,
    /// The fitted centre is more than 3 px from the searched one.
    Moved,
    /// The bar, or one of its limbs, has too little contrast against the background.
    LowContrast,
    /// The residual exceeds a quarter of the bar's contrast.
    PoorFit,
}

/// Where a station's pixels reach: the limbs expected `limb` px from its centre, the margin
/// beyond them, and the shortest half of the floor towards a partner with which the pixels
/// end halfway across it (px).
struct Reach {
    limb: f64,
    margin: f64,
    shortest: f64,
}

impl Reach {
    fn of(s: &Station, how: &StationFit) -> Reach {
        // At least 2.5 σ + 0.5 px of the floor's half in the first pass (the blur not known:
        // `blur_px` taken), 2 σ once the blur is known. From a warm start, the margin of a blur
        // 30 % above the start's (the most its fit may end at and keep it).
        let (margin, shortest) = match how.shape {
            Some((sigma, _)) => (margin_px(sigma), 2.0 * sigma),
            None => (
                how.warm
                    .map_or(FIRST_MARGIN_PX, |(sigma, _)| margin_px(1.3 * sigma)),
                2.5 * how.blur_px + 0.5,
            ),
        };
        Reach {
            // The limbs expected at `width_start` times the searched half-width (the search's
            // limbs sit inside a shaded bar's).
            limb: s.half_width * how.width_start,
            margin,
            shortest,
        }
    }
}

/// Whether the partner `how` places beside station `s` changes its fit: the floor between the
/// two too narrow for the whole margin (the pixels end halfway across it, or reach into the
/// partner, fitted beside the bar), or none.
pub fn partner_matters(s: &Station, how: &StationFit) -> bool {
    let Reach { limb, margin, .. } = Reach::of(s, how);
    how.partner
        .is_some_and(|p| (p.limb_px - limb) / 2.0 < margin)
}

/// Fits one station as `how` says: limbs, blur and light angle, or the limbs only with
/// `(σ, θ)` held; from the searched centre and `how.width_start` times the searched
/// half-width; on the pixels out to the margin beyond each limb. Towards a partner, the pixels
/// end at half the floor between the two while that half is wide enough for the blurred edge
/// to fade; where it is not, they reach the margin into the partner, fitted beside the bar.
pub fn limb_pair(photo: &Photo, s: &Station, how: &StationFit) -> Result<LimbPair, StationReject> {
    let StationFit {
        shape,
        warm,
        partner,
        fit_partner,
        start,
        ..
    } = *how;
    let Reach {
        limb,
        margin,
        shortest,
    } = Reach::of(s, how);
    let mut margins = [margin; 2];
    let mut other = None;
    if let Some(p) = partner {
        let floor = p.limb_px - limb;
        let sign = if p.side == 0 { -1.0 } else { 1.0 };
        let centre = sign * (p.limb_px + p.half_width_px);
        if p.behind && floor < MIN_FLOOR_PX {
            // The two overlap (or all but): the pixels out to the margin beyond the far limb of
            // the bar behind, the part of it that shows fitted as the bar's occluded neighbour.
            let far = p.limb_px + 2.0 * p.half_width_px;
            margins[p.side] = (far - limb).max(0.0) + margin;
            other = Some(OtherBar {
                centre,
                half_width: p.half_width_px,
                ray_turn: centre / photo.focal_px,
                behind: true,
            });
        } else if floor / 2.0 >= shortest.min(margin) {
            margins[p.side] = margin.min(floor / 2.0);
        } else if fit_partner && floor >= MIN_FLOOR_PX {
            margins[p.side] = floor + margin.min(p.half_width_px);
            other = Some(OtherBar {
                centre,
                half_width: p.half_width_px,
                ray_turn: centre / photo.focal_px,
                behind: false,
            });
        } else {
            return Err(StationReject::Crowded);
        }
    }
    let reach = limb + margin + STATION_SPACING_PX;
    if s.centre.x < reach
        || s.centre.y < reach
        || s.centre.x > photo.width as f64 - 1.0 - reach
        || s.centre.y > photo.height as f64 - 1.0 - reach
    {
        return Err(StationReject::NearImageBorder);
    }
    let samples = samples_at(photo, s, limb, margins).beside(other);
    // Without a shape, fit the blur and the light angle too, from the warm start or else three
    // light angles (the angle has local minima), keeping the best; with one, hold it and fit
    // the limbs only;
    // but beside a partner, fit them from it: the bar's were found beside the partner as the
    // search placed it, and would shift the limb between the two.
    let starts: &[(f64, f64)] = match (&shape, &warm) {
        (Some(held), _) | (None, Some(held)) => std::slice::from_ref(held),
        (None, None) => &[(1.0, -0.5), (1.0, 0.0), (1.0, 0.5)],
    };
    let fit_shape = shape.is_none() || samples.other.is_some();
    let (c0, w0) = start.unwrap_or((0.0, limb));
    let f = starts
        .iter()
        .filter_map(|(sigma, theta)| fit(&samples, c0, w0, *sigma, *theta, fit_shape))
        .min_by(|a, b| a.rms.total_cmp(&b.rms))
        .ok_or(StationReject::NoFit)?;
    // The search places the limbs where the gradient peaks, inside the silhouette of a
    // shaded bar: the fitted width may be well above the searched one, not far below it.
    let ratio = f.half_width / s.half_width;
    if !(0.75..=1.6).contains(&ratio) {
        return Err(StationReject::WrongWidth);
    }
    if f.centre.abs() > 3.0 {
        return Err(StationReject::Moved);
    }
    if f.contrast < 8.0 {
        return Err(StationReject::LowContrast);
    }
    if f.limb_contrast.iter().any(|c| *c < (4.0 * f.rms).max(6.0)) {
        return Err(StationReject::LowContrast);
    }
    if f.rms > 0.25 * f.contrast {
        return Err(StationReject::PoorFit);
    }
    let first = s.centre + s.normal * (f.centre - f.half_width);
    let second = s.centre + s.normal * (f.centre + f.half_width);
    Ok(LimbPair {
        points: [first, second],
        std_px: f.limb_std,
        sigma: f.sigma,
        theta: f.theta,
        rms: f.rms,
        with_partner: samples.other.is_some(),
        limb_contrast: f.limb_contrast,
    })
}

/// A limb line: the unit normal of its interpretation plane (camera frame) and its covariance
/// (3×3, rank 2), from undistorted edge points.
#[derive(Clone, Debug)]
pub struct LimbLine {
    /// Unit normal of the limb's plane through the optical centre, camera frame.
    pub normal: Vector3<f64>,
    /// The normal's covariance (3×3, rank 2: in the plane's tangent space).
    pub covariance: Matrix3<f64>,
    /// RMS distance of the used points from the line, px.
    pub rms_px: f64,
    /// Edge points the line used (after rejection).
    pub points_used: usize,
    /// The first and last used edge points projected on the line (undistorted normalized
    /// coordinates): the stretch of the limb that was measured.
    pub ends: [Vector2<f64>; 2],
    /// The edge points used (pixels, distorted) for overlays.
    pub points_px: Vec<Vector2<f64>>,
}

/// Fits the plane through the optical centre and the edge points (weighted, with 3-σ
/// rejection). `None` with fewer than 8 points.
///
/// No point's σ is taken below half the median of the limb's (nor below 0.01 px): one limb's
/// stations see the same bar and floor, so a station claiming much less is a fit that went
/// wrong (seed 31's legs/0016.png: one at 0.010 px among 0.05–0.4, 0.5 px off its limb, which
/// weighted 100 times the others tilted the line 0.27 px off all of them).
pub fn fit_limb_line(camera: &Camera, points: &[(Vector2<f64>, f64)]) -> Option<LimbLine> {
    let f = (camera.fx * camera.fy).sqrt();
    let floor =
        (0.5 * crate::robust::median(points.iter().map(|(_, std)| *std).collect())).max(0.01);
    let rays: Vec<(Vector3<f64>, f64, Vector2<f64>)> = points
        .iter()
        .filter_map(|(p, std)| {
            let xy = camera.undistort_normalized(*p)?;
            Some((Vector3::new(xy.x, xy.y, 1.0), std.max(floor), *p))
        })
        .collect();
    let mut used: Vec<bool> = vec![true; rays.len()];
    let mut normal = Vector3::zeros();
    for _ in 0..4 {
        let mut m = Matrix3::zeros();
        let mut count = 0;
        for ((r, std, _), keep) in rays.iter().zip(&used) {
            if *keep {
                // Weight: 1/σ² with σ in normalized units (px / f).
                let w = (f / std).powi(2);
                m += r * r.transpose() * w;
                count += 1;
            }
        }
        if count < 8 {
            return None;
        }
        let eigen = m.symmetric_eigen();
        let k = eigen.eigenvalues.imin();
        normal = eigen.eigenvectors.column(k).into_owned();
        // Distances in px; reject beyond 3 robust σ (at least 0.3 px).
        let scale = (normal.x.powi(2) + normal.y.powi(2)).sqrt();
        let residuals: Vec<f64> = rays
            .iter()
            .map(|(r, _, _)| normal.dot(r) / scale * f)
            .collect();
        let mut absolute: Vec<f64> = residuals
            .iter()
            .zip(&used)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r.abs())
            .collect();
        absolute.sort_by(f64::total_cmp);
        let mad = absolute[absolute.len() / 2] * 1.4826;
        let limit = (3.0 * mad).max(0.3);
        let next: Vec<bool> = residuals.iter().map(|r| r.abs() <= limit).collect();
        if next == used {
            break;
        }
        used = next;
    }
    let scale = (normal.x.powi(2) + normal.y.powi(2)).sqrt();
    let mut m = Matrix3::zeros();
    let mut chi2 = 0.0;
    let mut sum2 = 0.0;
    let mut count = 0usize;
    let mut points_px = Vec::new();
    for ((r, std, p), keep) in rays.iter().zip(&used) {
        if *keep {
            let w = (f / std).powi(2);
            m += r * r.transpose() * w;
            let d = normal.dot(r) / scale;
            chi2 += d * d * w;
            sum2 += (d * f).powi(2);
            count += 1;
            points_px.push(*p);
        }
    }
    if count < 8 {
        return None;
    }
    // Neighbouring stations' errors are alike (the background's texture and the bar's shading
    // vary slowly along it): the variance of a mean of correlated residuals is that of
    // independent ones times 1 + 2 Σ ρ_k (ρ_k the lag-k autocorrelation in station order,
    // summed while positive, up to lag 12).
    let used_residuals: Vec<f64> = rays
        .iter()
        .zip(&used)
        .filter(|(_, k)| **k)
        .map(|((r, std, _), _)| normal.dot(r) / scale * f / std)
        .collect();
    let lag0: f64 = used_residuals.iter().map(|r| r * r).sum();
    let mut correlation_factor = 1.0;
    if lag0 > 0.0 {
        for lag in 1..=12.min(used_residuals.len() / 4) {
            let rho = used_residuals
                .iter()
                .zip(&used_residuals[lag..])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                / lag0;
            if rho <= 0.0 {
                break;
            }
            correlation_factor += 2.0 * rho;
        }
    }
    // The residual in normalized units is n·r / scale: the information about n is
    // Σ w r rᵀ / scale², restricted to the plane ⊥ n; scaled by the reduced χ².
    let reduced = (chi2 / (count as f64 - 2.0).max(1.0)).max(1e-12) * correlation_factor;
    let projector = Matrix3::identity() - normal * normal.transpose();
    let info = projector * (m / (scale * scale)) * projector;
    let eigen = info.symmetric_eigen();
    let mut covariance = Matrix3::zeros();
    for k in 0..3 {
        let value = eigen.eigenvalues[k];
        let v = eigen.eigenvectors.column(k);
        // The direction along n carries no information (the normal is unit): leave it out.
        if value > 1e-9 * eigen.eigenvalues.max() && v.dot(&normal).abs() < 0.5 {
            covariance += v * v.transpose() * (reduced / value);
        }
    }
    // The measured stretch: the extreme used points along the line, projected on it.
    let along = Vector2::new(-normal.y, normal.x) / scale;
    let foot = -Vector2::new(normal.x, normal.y) * (normal.z / (scale * scale));
    let (low, high) = rays
        .iter()
        .zip(&used)
        .filter(|(_, k)| **k)
        .map(|((r, _, _), _)| along.dot(&Vector2::new(r.x, r.y)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        });
    Some(LimbLine {
        normal,
        covariance,
        rms_px: (sum2 / count as f64).sqrt(),
        points_used: count,
        ends: [foot + along * low, foot + along * high],
        points_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partner_matters_where_the_floor_is_narrower_than_two_margins() {
        let s = Station {
            s: 0.5,
            centre: Vector2::new(400.0, 300.0),
            normal: Vector2::new(0.0, 1.0),
            half_width: 5.0,
        };
        // Held at 0.75 px of blur: the margin 2.75 px beyond each limb, which lie 5 px out.
        let held = |limb_px: f64| StationFit {
            shape: Some((0.75, 0.0)),
            partner: Some(Partner {
                side: 1,
                limb_px,
                half_width_px: 5.0,
                behind: false,
            }),
            ..StationFit::default()
        };
        assert!(!partner_matters(&s, &StationFit::default()));
        // Floors of 7 and 5.6 px: the whole margin fits in half of either.
        assert!(!partner_matters(&s, &held(12.0)));
        assert!(!partner_matters(&s, &held(10.6)));
        // 5.4 px (the pixels end halfway), 1.5 px (the partner fitted beside), overlapping.
        for limb_px in [10.4, 6.5, 3.0] {
            assert!(
                partner_matters(&s, &held(limb_px)),
                "partner at {limb_px} px"
            );
        }
    }

    /// Points on the line `y = 300 + 0.25 (x − 100)` every 5 px, with `std_px`, and a
    /// deterministic ripple of 0.02 px.
    fn limb(std_px: f64) -> Vec<(Vector2<f64>, f64)> {
        (0..60)
            .map(|k| {
                let x = 100.0 + 5.0 * k as f64;
                let y = 300.0 + 0.25 * (x - 100.0) + 0.02 * (k as f64 * 1.3).sin();
                (Vector2::new(x, y), std_px)
            })
            .collect()
    }

    /// Distance (px) of the pixel `p` from the fitted line.
    fn distance_px(camera: &Camera, line: &LimbLine, p: Vector2<f64>) -> f64 {
        let xy = camera.undistort_normalized(p).unwrap();
        let n = line.normal;
        n.dot(&Vector3::new(xy.x, xy.y, 1.0)) / n.x.hypot(n.y) * camera.fx
    }

    #[test]
    fn one_overconfident_station_off_the_limb_does_not_tilt_the_line() {
        let camera = Camera::new(1024, 768, 800.0, 800.0, 512.0, 384.0, &[0.0; 5]).unwrap();
        let mut points = limb(0.05);
        // Seed 31's legs/0016.png: a station over a dark patch at the bar's end claimed
        // 0.010 px and sat 0.5 px off its limb (its neighbours 0.1–0.5 px); the line through
        // it missed the rest by 0.27 px (median) and kept them all.
        let end = points.len() - 1;
        points[end - 4].0.y -= 0.5;
        points[end - 4].1 = 0.01;
        let line = fit_limb_line(&camera, &points).unwrap();
        let worst = limb(0.05)
            .iter()
            .take(end - 6)
            .map(|(p, _)| distance_px(&camera, &line, *p).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.03,
            "the good points are up to {worst:.3} px off the line"
        );
        assert_eq!(
            line.points_used,
            points.len() - 1,
            "the station off the limb is left out"
        );
    }
}
