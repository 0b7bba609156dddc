//! Measuring the limb stage against a rendered dataset's truth (`truth.json`,
//! `truth-limbs.json`): found bars, associations, limb-line offsets, axis errors by kind, and
//! the honesty of the axes' covariances.

use std::path::Path;

use legcal_dataset::{legs_csv, BarObservation};
use legcal_lens::Camera;
use legcal_limbs::{PhotoMeasurement, SearchRange, Workspace};
use legcal_model::Bar;
use legcal_pipeline::{look, Inputs};
use legcal_synth::i4_scene::{BarTruth, LimbsFile};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

/// The figures of one evaluation.
#[derive(Clone, Debug, Default)]
pub struct LimbReport {
    pub photos: usize,
    /// Bars visible over ≥ 30 % of their length in the truth (the mean over their two limbs).
    pub visible: usize,
    pub found_visible: usize,
    /// Of those, the bars with each limb visible over ≥ 30 % of the length (one of a
    /// parallelogram's bars hidden behind the other shows one limb only).
    pub both_limbs_visible: usize,
    pub found_both_limbs_visible: usize,
    /// The visible bars not found: photo, bar.
    pub missed: Vec<(String, Bar)>,
    /// Why the limb stage reported each bar it did not find (`evaluate` only): photo, bar,
    /// reason.
    pub reasons: Vec<(String, Bar, String)>,
    /// Found bars whose measured axis is nearer another bar's true axis than its own.
    pub wrong_associations: usize,
    /// Signed offsets (px) of the fitted limb lines from the analytic ones at the visible
    /// parts' points, positive inwards (the true limb lies that far outside the fitted one).
    pub limb_offsets_px: Vec<f64>,
    /// Per bar with both limbs fitted: the width bias, the mean of its two limbs' mean offsets
    /// (px, positive: each limb seen that far inside, the bar that much too narrow on each
    /// side); and the centre-line bias, half their difference (px, truth's limb order: its
    /// RMS is what counts, the sign follows the limbs' order).
    pub width_bias_px: Vec<f64>,
    pub centre_bias_px: Vec<f64>,
    /// Errors of the axes, per bar: position across the viewing ray (m), direction within the
    /// image (rad), depth (m), tilt towards the camera (rad).
    pub lateral_m: Vec<f64>,
    pub direction_rad: Vec<f64>,
    pub depth_m: Vec<f64>,
    pub tilt_rad: Vec<f64>,
    /// Position errors across the viewing ray and in depth (m) at the true axis point below the
    /// middle of the bar's visible part, where the photo measures it (the errors above are at
    /// the axis point nearest the camera, often 0.3–1.2 m beyond the visible part, where the
    /// direction's error times that lever adds to them).
    pub lateral_seen_m: Vec<f64>,
    pub depth_seen_m: Vec<f64>,
    /// Mahalanobis distances² of (u, point) errors under the reported covariance (rank 4).
    pub mahalanobis2: Vec<f64>,
    /// Each error kind over its reported standard deviation (lateral, direction, depth, tilt).
    pub z: [Vec<f64>; 4],
    pub seconds_per_photo: f64,
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

impl LimbReport {
    pub fn summary(&self) -> String {
        let within3 = self.mahalanobis2.iter().filter(|m| **m <= 13.28).count();
        format!(
            "{} photos; found {} of {} visible bars ({:.1} %), {} wrong associations\n\
             with both limbs visible: found {} of {} ({:.1} %)\n\
             limb offsets: mean {:+.4} px, RMS {:.4} px over {} points\n\
             per bar: width bias mean {:+.4} px (RMS {:.4}), centre-line bias RMS {:.4} px over {} bars\n\
             axes: lateral RMS {:.4} mm, direction in image RMS {:.4}°, depth RMS {:.3} mm (mean {:+.3}), tilt RMS {:.4}°\n\
             at the middle of the visible part: lateral RMS {:.4} mm, depth RMS {:.3} mm\n\
             covariance: {:.1} % of axes within the 99.7 % (3σ) region (χ², 4 dof); mean χ² {:.2} (4 if honest)\n\
             error / reported σ, RMS: lateral {:.2}, direction {:.2}, depth {:.2}, tilt {:.2}\n\
             {:.3} s per photo",
            self.photos,
            self.found_visible,
            self.visible,
            100.0 * self.found_visible as f64 / self.visible.max(1) as f64,
            self.wrong_associations,
            self.found_both_limbs_visible,
            self.both_limbs_visible,
            100.0 * self.found_both_limbs_visible as f64 / self.both_limbs_visible.max(1) as f64,
            mean(&self.limb_offsets_px),
            rms(&self.limb_offsets_px),
            self.limb_offsets_px.len(),
            mean(&self.width_bias_px),
            rms(&self.width_bias_px),
            rms(&self.centre_bias_px),
            self.width_bias_px.len(),
            rms(&self.lateral_m) * 1e3,
            rms(&self.direction_rad).to_degrees(),
            rms(&self.depth_m) * 1e3,
            mean(&self.depth_m) * 1e3,
            rms(&self.tilt_rad).to_degrees(),
            rms(&self.lateral_seen_m) * 1e3,
            rms(&self.depth_seen_m) * 1e3,
            100.0 * within3 as f64 / self.mahalanobis2.len().max(1) as f64,
            mean(&self.mahalanobis2),
            rms(&self.z[0]),
            rms(&self.z[1]),
            rms(&self.z[2]),
            rms(&self.z[3]),
            self.seconds_per_photo,
        )
    }

    pub fn found_fraction(&self) -> f64 {
        self.found_visible as f64 / self.visible.max(1) as f64
    }

    /// The share found of the bars with each limb visible.
    pub fn found_both_limbs_fraction(&self) -> f64 {
        self.found_both_limbs_visible as f64 / self.both_limbs_visible.max(1) as f64
    }

    pub fn limb_mean_px(&self) -> f64 {
        mean(&self.limb_offsets_px)
    }

    pub fn limb_rms_px(&self) -> f64 {
        rms(&self.limb_offsets_px)
    }

    pub fn lateral_rms_m(&self) -> f64 {
        rms(&self.lateral_m)
    }

    pub fn direction_rms_rad(&self) -> f64 {
        rms(&self.direction_rad)
    }

    pub fn within_3_sigma(&self) -> f64 {
        self.mahalanobis2.iter().filter(|m| **m <= 13.28).count() as f64
            / self.mahalanobis2.len().max(1) as f64
    }
}

/// Signed offset (px) of the fitted limb plane from the truth limb's visible points: positive
/// where the truth lies outside the fitted silhouette (the fitted limb inside the true one).
fn limb_offsets(
    camera: &Camera,
    fitted_normal: &Vector3<f64>,
    truth: &legcal_synth::i4_scene::LimbTruth,
) -> Vec<f64> {
    let start = Vector3::from(truth.start);
    let end = Vector3::from(truth.end);
    let f = (camera.fx * camera.fy).sqrt();
    let mut out = Vec::new();
    for [a, b] in &truth.visible {
        for k in 0..=10 {
            let t = a + (b - a) * k as f64 / 10.0;
            let p = start + (end - start) * t;
            let xy = Vector2::new(p.x / p.z, p.y / p.z);
            // The normal points towards the bar, so a negative distance is outside the fitted
            // silhouette: the true limb lies outside ⇒ the fitted bar is too narrow ⇒
            // positive offset (checked on a drawing of the Mitsuba dark-plastic set's
            // legs/0001.png, leg 4: fitted limbs inside the true ones, offsets +0.8 to +2.4 px).
            out.push(-line_distance_px(fitted_normal, &xy, f));
        }
    }
    out
}

/// Splits an axis error into its kinds, in the frame of the true axis.
/// Signed distance (px, at focal length `f`) of the undistorted normalized point `xy` from
/// the limb line `n·(x, y, 1) = 0`, positive on the side `n` points to.
fn line_distance_px(n: &Vector3<f64>, xy: &Vector2<f64>, f: f64) -> f64 {
    n.dot(&Vector3::new(xy.x, xy.y, 1.0)) / n.x.hypot(n.y) * f
}

/// How far a measured bar's limb lines lie from a true bar's, px: over both ends of the
/// measured stretch of each limb, the distance to the nearer of the true bar's two limb lines,
/// averaged.
fn limb_distance_px(
    camera: &Camera,
    limbs: &[legcal_dataset::LimbObservation; 2],
    truth: &BarTruth,
) -> f64 {
    let f = (camera.fx * camera.fy).sqrt();
    let distances: Vec<f64> = limbs
        .iter()
        .flat_map(|l| l.ends.iter())
        .map(|e| {
            truth
                .limbs
                .iter()
                .map(|t| line_distance_px(&Vector3::from(t.normal), e, f).abs())
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    mean(&distances)
}

fn axis_errors(truth: &BarTruth, u: &Vector3<f64>, point: &Vector3<f64>) -> (f64, f64, f64, f64) {
    let tu = Vector3::from(truth.u);
    let tp = Vector3::from(truth.point);
    let (e_lat, e_dep) = viewing_frame(&tu, &tp);
    let (lateral, depth) = position_errors(&tu, &tp, u, point);
    let du = u - tu;
    (lateral, du.dot(&e_lat), depth, du.dot(&e_dep))
}

/// Across the true axis and the viewing ray to its point `at`, and along that ray.
fn viewing_frame(tu: &Vector3<f64>, at: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let e_dep = at.normalize();
    (tu.cross(&e_dep).normalize(), e_dep)
}

/// The measured axis' position error at the true axis point `at` (its point nearest `at`
/// along the measured direction), across the viewing ray and along it, m.
fn position_errors(
    tu: &Vector3<f64>,
    at: &Vector3<f64>,
    u: &Vector3<f64>,
    point: &Vector3<f64>,
) -> (f64, f64) {
    let (e_lat, e_dep) = viewing_frame(tu, at);
    let dp = point - at;
    let dp = dp - u * dp.dot(u);
    (dp.dot(&e_lat), dp.dot(&e_dep))
}

/// The visible share of a limb's length.
fn visible_length(limb: &legcal_synth::i4_scene::LimbTruth) -> f64 {
    limb.visible.iter().map(|[a, b]| b - a).sum()
}

/// Position errors across the viewing ray and in depth (m) at the true axis point below the
/// middle of the visible part of the bar's more visible limb.
fn errors_where_seen(truth: &BarTruth, u: &Vector3<f64>, point: &Vector3<f64>) -> (f64, f64) {
    let tu = Vector3::from(truth.u);
    let tp = Vector3::from(truth.point);
    let limb = if visible_length(&truth.limbs[0]) >= visible_length(&truth.limbs[1]) {
        &truth.limbs[0]
    } else {
        &truth.limbs[1]
    };
    let (lo, hi) = limb
        .visible
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), [a, b]| {
            (lo.min(*a), hi.max(*b))
        });
    if !lo.is_finite() {
        return (0.0, 0.0);
    }
    let (start, end) = (Vector3::from(limb.start), Vector3::from(limb.end));
    let middle = start + (end - start) * ((lo + hi) / 2.0);
    position_errors(&tu, &(tp + tu * (middle - tp).dot(&tu)), u, point)
}

/// Runs the limb stage on every photo of a rendered dataset with the given camera (the true
/// one isolates this stage) and compares with the truth.
pub fn evaluate(
    dataset: &Path,
    camera: &Camera,
    range: &SearchRange,
) -> Result<LimbReport, String> {
    let inputs = Inputs::load(dataset).map_err(|e| e.to_string())?;
    let prior = look::prior_of(&inputs).map_err(|e| e.to_string())?;
    let rows = &inputs.rows;
    let started = std::time::Instant::now();
    let results: Vec<(String, Result<PhotoMeasurement, String>)> = rows
        .par_iter()
        .map_init(Workspace::default, |workspace, row| {
            let path = dataset.join(&row.image);
            let measured = look::measure_photo(workspace, &path, camera, &prior, &row.q, range)
                .and_then(|(grey, measured)| {
                    if std::env::var("LEGCAL_DEBUG").is_ok() {
                        for (bar, why) in &measured.missing {
                            eprintln!("{}: {bar} missing: {why}", row.image);
                        }
                    }
                    if let Ok(dir) = std::env::var("LEGCAL_OVERLAYS") {
                        let name = row.image.replace('/', "_");
                        let overlay = legcal_limbs::overlay::draw(
                            grey.as_raw(),
                            grey.width(),
                            grey.height(),
                            &measured,
                        );
                        overlay
                            .save(Path::new(&dir).join(name))
                            .map_err(|e| format!("overlay: {e}"))?;
                    }
                    Ok(measured)
                });
            (row.image.clone(), measured)
        })
        .collect();
    let elapsed = started.elapsed().as_secs_f64();
    let mut measured = Vec::with_capacity(results.len());
    let mut reasons = Vec::new();
    for (image, result) in results {
        let result = result.map_err(|e| format!("{image}: {e}"))?;
        let bars = result.bars.iter().map(|b| b.observation()).collect();
        for (bar, why) in &result.missing {
            reasons.push((image.clone(), *bar, why.clone()));
        }
        measured.push((image, bars));
    }
    let mut report = compare(dataset, camera, &measured)?;
    report.reasons = reasons;
    report.photos = rows.len();
    report.seconds_per_photo =
        elapsed * rayon::current_num_threads() as f64 / rows.len().max(1) as f64;
    Ok(report)
}

/// The bars of an `axes.json` (as `legcal legs` or `legcal run` wrote them) against the truth.
pub fn evaluate_axes(
    dataset: &Path,
    camera: &Camera,
    photos: &[legcal_dataset::Photo],
) -> Result<LimbReport, String> {
    let rows = legs_csv::load(&dataset.join("legs.csv")).map_err(|e| e.to_string())?;
    let measured: Vec<(String, Vec<BarObservation>)> = rows
        .iter()
        .map(|row| {
            let bars = photos
                .iter()
                .find(|p| p.image == row.image)
                .map(|p| p.bars.clone())
                .unwrap_or_default();
            (row.image.clone(), bars)
        })
        .collect();
    let mut report = compare(dataset, camera, &measured)?;
    report.photos = rows.len();
    Ok(report)
}

/// The measured bars of each photo against `truth-limbs.json`; bars without a covariance
/// count with an infinite one.
fn compare(
    dataset: &Path,
    camera: &Camera,
    results: &[(String, Vec<BarObservation>)],
) -> Result<LimbReport, String> {
    let limbs: LimbsFile = serde_json::from_str(
        &std::fs::read_to_string(dataset.join("truth-limbs.json")).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let mut report = LimbReport::default();
    for (image, bars) in results {
        let truth_photo = limbs
            .photos
            .iter()
            .find(|p| &p.image == image)
            .ok_or(format!("{image}: not in truth-limbs.json"))?;
        for bar_truth in &truth_photo.bars {
            let visible = bar_truth.visible_fraction >= 0.3;
            let found = bars.iter().find(|b| b.bar == bar_truth.bar);
            let both = bar_truth.limbs.iter().all(|l| visible_length(l) >= 0.3);
            if visible && both {
                report.both_limbs_visible += 1;
                report.found_both_limbs_visible += usize::from(found.is_some());
            }
            if visible {
                report.visible += 1;
                if found.is_some() {
                    report.found_visible += 1;
                } else {
                    report.missed.push((image.clone(), bar_truth.bar));
                }
                if found.is_none() && std::env::var("LEGCAL_DEBUG").is_ok() {
                    eprintln!(
                        "{image}: {} not found, visible {:.2}",
                        bar_truth.bar, bar_truth.visible_fraction
                    );
                }
            }
            let Some(bar) = found else { continue };
            let (u, point) = (bar.axis_in_cam.dir, bar.axis_in_cam.point.coords);
            // Association: the measured bar must lie nearer its own true bar than any other,
            // compared where the image pins them down: its limb lines against the true ones
            // (a bar measured over a short stretch can have its axis tilted degrees in depth,
            // its limbs still on the right bar); without limb lines, the direction of X0 from
            // the centre (the depth is the weak direction).
            let ray = |p: &Vector3<f64>| p / p.z;
            let distance = |o: &BarTruth| match &bar.limbs {
                Some(limbs) => limb_distance_px(camera, limbs, o),
                None => (ray(&point) - ray(&Vector3::from(o.point))).norm(),
            };
            let own = distance(bar_truth);
            let nearest_other = truth_photo
                .bars
                .iter()
                .filter(|o| o.bar != bar_truth.bar)
                .map(distance)
                .fold(f64::INFINITY, f64::min);
            if nearest_other < own {
                if std::env::var("LEGCAL_DEBUG").is_ok() {
                    eprintln!("{image}: {} nearer another bar", bar_truth.bar);
                }
                report.wrong_associations += 1;
                continue;
            }
            // The fitted limbs in the truth's order: match by normal.
            let mut limb_means = Vec::new();
            for limb_truth in &bar_truth.limbs {
                let tn = Vector3::from(limb_truth.normal);
                let fitted = bar
                    .limbs
                    .iter()
                    .flatten()
                    .map(|l| &l.normal)
                    .max_by(|a, b| a.dot(&tn).total_cmp(&b.dot(&tn)));
                if let Some(fitted) = fitted {
                    let offsets = limb_offsets(camera, fitted, limb_truth);
                    if std::env::var("LEGCAL_DEBUG").is_ok() {
                        eprintln!(
                            "{image} {} limb: mean offset {:+.3} px ({} pts), visible {:.2}",
                            bar_truth.bar,
                            mean(&offsets),
                            offsets.len(),
                            bar_truth.visible_fraction
                        );
                    }
                    if !offsets.is_empty() {
                        limb_means.push(mean(&offsets));
                    }
                    report.limb_offsets_px.extend(offsets);
                }
            }
            if let [a, b] = limb_means[..] {
                if std::env::var("LEGCAL_ROWS").is_ok() {
                    // One line per bar for studies (`ROW image bar limb0 limb1`, px, truth's limb order).
                    println!("ROW {image} {} {a:.4} {b:.4}", bar_truth.bar);
                }
                report.width_bias_px.push((a + b) / 2.0);
                report.centre_bias_px.push((a - b) / 2.0);
            }
            let (lateral, direction, depth, tilt) = axis_errors(bar_truth, &u, &point);
            if std::env::var("LEGCAL_DEBUG").is_ok() && lateral.abs() > 0.1e-3 {
                eprintln!(
                    "{image}: {} lateral error {:.3} mm, visible {:.2}",
                    bar_truth.bar,
                    lateral * 1e3,
                    bar_truth.visible_fraction
                );
            }
            report.lateral_m.push(lateral);
            report.direction_rad.push(direction);
            report.depth_m.push(depth);
            report.tilt_rad.push(tilt);
            let (lateral_seen, depth_seen) = errors_where_seen(bar_truth, &u, &point);
            report.lateral_seen_m.push(lateral_seen);
            report.depth_seen_m.push(depth_seen);
            // χ² of the four error kinds under the reported covariance projected on them.
            let (e_lat, e_dep) =
                viewing_frame(&Vector3::from(bar_truth.u), &Vector3::from(bar_truth.point));
            let mut j = nalgebra::Matrix4x6::zeros();
            for k in 0..3 {
                j[(0, 3 + k)] = e_lat[k];
                j[(1, k)] = e_lat[k];
                j[(2, 3 + k)] = e_dep[k];
                j[(3, k)] = e_dep[k];
            }
            let covariance = bar
                .cov
                .unwrap_or_else(|| nalgebra::Matrix6::identity() * 1e30);
            let cov4 = j * covariance * j.transpose();
            let e = nalgebra::Vector4::new(lateral, direction, depth, tilt);
            let m2 = cov4
                .try_inverse()
                .map(|inv| (e.transpose() * inv * e)[(0, 0)])
                .unwrap_or(f64::INFINITY);
            if std::env::var("LEGCAL_DEBUG").is_ok() && m2 > 13.28 {
                let sd = |k: usize| cov4[(k, k)].max(0.0).sqrt();
                eprintln!(
                    "{image}: {} outside 3σ (χ² {m2:.1}): lateral {:+.1}σ, direction {:+.1}σ, depth {:+.1}σ, tilt {:+.1}σ",
                    bar_truth.bar,
                    lateral / sd(0),
                    direction / sd(1),
                    depth / sd(2),
                    tilt / sd(3)
                );
            }
            report.mahalanobis2.push(m2);
            for k in 0..4 {
                report.z[k].push(e[k] / cov4[(k, k)].max(0.0).sqrt());
            }
        }
    }
    Ok(report)
}
