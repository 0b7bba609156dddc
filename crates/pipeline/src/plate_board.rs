//! The plate board in the leg photos, looked for where the refined model puts it.
//!
//! The board is fixed to plate part a somewhere on it (`i4.toml` does not say where). Each
//! photo's plate place `C_a` comes from the refined model at its encoders; a first pass looks
//! for the board with OpenCV's classic detector only, in the square of the photo that a
//! sphere of radius `S + ` the board's half diagonal about `C_a` covers (a fraction of the
//! photo). The boards found there give the board's place on part a (`part_a_from_board`, the
//! median of their translations). A second pass predicts every photo's corners from it and
//! looks again, with the exhaustive detector too, in a box about the predicted corners, where
//! the first pass found nothing.
//!
//! A chessboard that looks the same after a half turn (its square counts of equal parity) may
//! be found with its corners in either order; each detection takes the order nearer to the
//! predicted corners (a half turn of the board frame about its normal is the reversed corner
//! list), so every photo names the same corner as the origin. A ChArUco board's markers name
//! its corners: it is found in part where a leg hides the rest, and never turned.
//!
//! When the first pass finds the board nowhere (a board mounted far from `C_a`, or a model
//! far off), every photo is searched whole, as the detector alone would.

use std::path::Path;

use legcal_camera::{
    board_pose, detect_in_region, detect_one, BoardSpec, Detection, DetectionOutcome, Region,
};
use legcal_dataset::Photo;
use legcal_lens::Camera;
use legcal_model::{direct, Params};
use legcal_report::validate::PlateBoardSighting;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rayon::prelude::*;

use crate::Observer;

/// Margin of the first pass's square about the projected sphere (a fraction of its radius):
/// the lens' distortion and the model's error.
const COARSE_MARGIN: f64 = 0.25;
/// Margin of the second pass's box about the predicted corners, in board squares: the classic
/// detector wants a light border about the board and whole squares at its edge.
const FINE_MARGIN_SQUARES: f64 = 3.0;
/// Photos (spread over the set) of the first pass: the board's place on part a is their
/// detections' median; the others are searched in the second pass's box only (the first pass's
/// square is 4–5 times the box on a side, and its search time grows with its area).
const LEARNING_PHOTOS: usize = 4;

/// Part a's frame (base axes, origin `C_a`) in the camera frame for each photo, by the model;
/// `None` where the model cannot place the plate.
fn part_a_poses(
    photos: &[Photo],
    params: &Params,
    cam_from_base: &Isometry3<f64>,
) -> Vec<Option<Isometry3<f64>>> {
    photos
        .iter()
        .map(|photo| {
            let pose = direct(params, &photo.q).ok()?;
            Some(cam_from_base * Translation3::from(pose.c_a_in_base.coords))
        })
        .collect()
}

/// The square of the photo that a sphere of `radius_m` about `centre_in_cam` covers, with
/// [`COARSE_MARGIN`].
fn coarse_region(camera: &Camera, centre_in_cam: &Point3<f64>, radius_m: f64) -> Option<Region> {
    let centre = camera.project(centre_in_cam)?;
    let depth = (centre_in_cam.z - radius_m).max(0.05 * centre_in_cam.z);
    let half = camera.focal_px() * radius_m / depth * (1.0 + COARSE_MARGIN);
    Some(region_around(&[centre], half))
}

/// The box about `points` grown by `margin_px` on every side.
fn region_around(points: &[Vector2<f64>], margin_px: f64) -> Region {
    let (mut lo, mut hi) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let clamp = |v: f64| v.clamp(-1e6, 1e6) as i32;
    Region {
        x0: clamp((lo.x - margin_px).floor()),
        y0: clamp((lo.y - margin_px).floor()),
        x1: clamp((hi.x + margin_px).ceil()) + 1,
        y1: clamp((hi.y + margin_px).ceil()) + 1,
    }
}

/// The detection with its corners in the other order (the board frame turned by half a turn
/// about its normal).
fn reversed(detection: &Detection) -> Detection {
    let mut other = detection.clone();
    other.corners.reverse();
    other
}

/// `part_a_from_board` of one detection, `None` where the board's pose cannot be solved.
fn placement(
    detection: &Detection,
    board: &BoardSpec,
    camera: &Camera,
    cam_from_part_a: &Isometry3<f64>,
) -> Option<Isometry3<f64>> {
    let pose = board_pose(detection, board, camera).ok()?;
    Some(cam_from_part_a.inverse() * pose.cam_from_board)
}

/// The board's place on part a from the first pass's detections: the first one's rotation,
/// each other's turned by half a turn where it is nearer that way, and the median translation.
fn learn_placement(
    found: &[(&Detection, &Isometry3<f64>)],
    board: &BoardSpec,
    camera: &Camera,
) -> Option<Isometry3<f64>> {
    let mut placements = Vec::new();
    let mut reference: Option<UnitQuaternion<f64>> = None;
    for (detection, cam_from_part_a) in found {
        let Some(mut p) = placement(detection, board, camera, cam_from_part_a) else {
            continue;
        };
        if let Some(r) = reference {
            if board.charuco.is_none() && r.angle_to(&p.rotation) > std::f64::consts::FRAC_PI_2 {
                match placement(&reversed(detection), board, camera, cam_from_part_a) {
                    Some(turned) => p = turned,
                    None => continue,
                }
            }
        } else {
            reference = Some(p.rotation);
        }
        placements.push(p);
    }
    let rotation = reference?;
    let median = |k: usize| {
        let mut v: Vec<f64> = placements.iter().map(|p| p.translation.vector[k]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Some(Isometry3::from_parts(
        Translation3::from(Vector3::new(median(0), median(1), median(2))),
        rotation,
    ))
}

/// The board's corners predicted in the photo, `None` where one is behind the camera.
fn predicted_corners(
    board: &BoardSpec,
    camera: &Camera,
    cam_from_board: &Isometry3<f64>,
) -> Option<Vec<Vector2<f64>>> {
    board
        .object_points()
        .iter()
        .map(|p| camera.project(&(cam_from_board * p)))
        .collect()
}

/// RMS distance between two corner lists of the same length, px.
fn rms_between(a: &[Vector2<f64>], b: &[Vector2<f64>]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(p, q)| (p - q).norm_squared()).sum();
    (sum / a.len().max(1) as f64).sqrt()
}

/// The detection in the corner order nearer to `predicted` (a ChArUco detection as it is).
fn in_predicted_order(
    detection: Detection,
    predicted: &[Vector2<f64>],
    board: &BoardSpec,
) -> Detection {
    if board.charuco.is_some() {
        return detection;
    }
    let other = reversed(&detection);
    if rms_between(&other.corners, predicted) < rms_between(&detection.corners, predicted) {
        other
    } else {
        detection
    }
}

/// What a photo's search gave.
fn found(outcome: DetectionOutcome) -> Option<Detection> {
    match outcome {
        DetectionOutcome::Found(d) => Some(d),
        _ => None,
    }
}

/// The plate board's detections in every photo where it is found (the order of `photos`),
/// searched where the model (`params`, `cam_from_base`) puts the plate.
pub(crate) fn detections(
    dataset: &Path,
    photos: &[Photo],
    board: &BoardSpec,
    camera: &Camera,
    (params, cam_from_base): (&Params, &Isometry3<f64>),
    observer: &dyn Observer,
) -> Vec<Option<Detection>> {
    let part_a = part_a_poses(photos, params, cam_from_base);
    let half_diagonal = 0.5
        * board.square
        * ((board.cols as f64 + 1.0).powi(2) + (board.rows as f64 + 1.0).powi(2)).sqrt();
    let radius = params.s + half_diagonal;
    observer.begin("plate board", photos.len());
    let coarse = |i: usize| -> Option<Detection> {
        let region = part_a[i].and_then(|p| coarse_region(camera, &(p * Point3::origin()), radius));
        let outcome = region.and_then(|r| {
            found(detect_in_region(
                &dataset.join(&photos[i].image),
                board,
                r,
                false,
            ))
        });
        observer.step();
        outcome
    };
    // The first pass in a few photos spread over the set; in the rest too only where those
    // give no placement.
    let mut first: Vec<Option<Detection>> = vec![None; photos.len()];
    let mut searched = vec![false; photos.len()];
    let learners: Vec<usize> = (0..LEARNING_PHOTOS.min(photos.len()))
        .map(|k| k * photos.len() / LEARNING_PHOTOS.min(photos.len()))
        .collect();
    let mut part_a_from_board = None;
    for round in [learners, (0..photos.len()).collect()] {
        let round: Vec<usize> = round.into_iter().filter(|&i| !searched[i]).collect();
        let found_now: Vec<(usize, Option<Detection>)> =
            round.par_iter().map(|&i| (i, coarse(i))).collect();
        for (i, d) in found_now {
            searched[i] = true;
            first[i] = d;
        }
        let seen: Vec<(&Detection, &Isometry3<f64>)> = first
            .iter()
            .zip(&part_a)
            .filter_map(|(d, p)| Some((d.as_ref()?, p.as_ref()?)))
            .collect();
        part_a_from_board = learn_placement(&seen, board, camera);
        if part_a_from_board.is_some() {
            break;
        }
    }
    let Some(part_a_from_board) = part_a_from_board else {
        observer.end();
        // Nowhere near the plate: the whole photos, as the detector alone.
        return photos
            .par_iter()
            .map(|photo| found(detect_one(&dataset.join(&photo.image), board)))
            .collect();
    };
    let result = photos
        .par_iter()
        .zip(first)
        .zip(&part_a)
        .zip(&searched)
        .map(|(((photo, first), pose), searched)| {
            let Some(predicted) =
                pose.and_then(|p| predicted_corners(board, camera, &(p * part_a_from_board)))
            else {
                return first;
            };
            let detection = first.or_else(|| {
                let margin = FINE_MARGIN_SQUARES * spacing_px(&predicted, board);
                let region = region_around(&predicted, margin);
                found(detect_in_region(
                    &dataset.join(&photo.image),
                    board,
                    region,
                    true,
                ))
            });
            if !searched {
                observer.step();
            }
            Some(in_predicted_order(detection?, &predicted, board))
        })
        .collect();
    observer.end();
    result
}

/// The predicted corners' largest spacing along a row, px (a board square's size).
fn spacing_px(predicted: &[Vector2<f64>], board: &BoardSpec) -> f64 {
    let cols = board.cols as usize;
    predicted
        .chunks(cols.max(1))
        .flat_map(|row| row.windows(2).map(|w| (w[1] - w[0]).norm()))
        .fold(0.0, f64::max)
}

/// The sightings (the board origin's place and covariance) of the detections.
pub(crate) fn sightings(
    photos: &[Photo],
    detections: Vec<Option<Detection>>,
    board: &BoardSpec,
    camera: &Camera,
) -> Vec<PlateBoardSighting> {
    photos
        .iter()
        .zip(detections)
        .filter_map(|(photo, d)| {
            let pose = board_pose(&d?, board, camera).ok()?;
            Some(PlateBoardSighting {
                image: photo.image.clone(),
                q: photo.q,
                origin_in_cam: pose.cam_from_board * Point3::origin(),
                rms_px: pose.rms_px,
                origin_covariance: pose.origin_covariance,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A 7 × 5 inner-corner board (8 × 6 squares: the same after a half turn) on part a, seen
    /// in eight photos of a plate that moves; the detector gave every other photo's corners in
    /// the reversed order.
    #[test]
    fn a_board_that_looks_the_same_after_a_half_turn_gets_one_corner_order_in_every_photo() {
        let camera = Camera::new(1024, 768, 780.0, 780.0, 511.5, 383.5, &[0.0; 5]).unwrap();
        let board = BoardSpec::chessboard(7, 5, 0.02);
        let part_a_from_board = Isometry3::translation(0.0, 0.03, -0.013);
        let cam_from_base =
            Isometry3::new(Vector3::new(0.0, 0.0, 1.5), Vector3::new(0.3, 0.0, 0.0));
        let detections: Vec<(Detection, Isometry3<f64>, Vec<Vector2<f64>>)> = (0..8)
            .map(|k| {
                let c_a = Vector3::new(0.05 * k as f64 - 0.2, 0.02 * k as f64, 0.1);
                let cam_from_part_a = cam_from_base * Translation3::from(c_a);
                let truth =
                    predicted_corners(&board, &camera, &(cam_from_part_a * part_a_from_board))
                        .unwrap();
                let mut corners = truth.clone();
                if k % 2 == 1 {
                    corners.reverse();
                }
                let detection = Detection {
                    image: PathBuf::from(format!("legs/{k:04}.png")),
                    size: (1024, 768),
                    corners,
                    ids: (0..35).collect(),
                    spacing_px: 10.0,
                    window_half_px: 3,
                    detector: "test",
                };
                (detection, cam_from_part_a, truth)
            })
            .collect();
        let seen: Vec<(&Detection, &Isometry3<f64>)> =
            detections.iter().map(|(d, p, _)| (d, p)).collect();
        let learned = learn_placement(&seen, &board, &camera).unwrap();
        assert!((learned.translation.vector - part_a_from_board.translation.vector).norm() < 1e-6);
        let orders: Vec<bool> = detections
            .iter()
            .map(|(d, cam_from_part_a, truth)| {
                let predicted =
                    predicted_corners(&board, &camera, &(cam_from_part_a * learned)).unwrap();
                let ordered = in_predicted_order(d.clone(), &predicted, &board);
                rms_between(&ordered.corners, truth) < 1e-6
            })
            .collect();
        // The first photo's order (the true one here) everywhere.
        assert!(orders.iter().all(|&o| o), "{orders:?}");
    }

    /// A ChArUco board on part a seen in part in every photo (a different half each time, as a
    /// leg would hide it): its place on part a is learnt from the partial detections, and no
    /// detection is turned, whatever its rotation from the first.
    #[test]
    fn a_charuco_board_seen_in_part_is_placed_and_never_turned() {
        let camera = Camera::new(1024, 768, 780.0, 780.0, 511.5, 383.5, &[0.0; 5]).unwrap();
        let board = BoardSpec {
            charuco: Some(legcal_camera::Charuco {
                marker: 0.014,
                dictionary: 0,
            }),
            ..BoardSpec::chessboard(7, 5, 0.02)
        };
        let part_a_from_board = Isometry3::translation(0.0, 0.03, -0.013);
        let cam_from_base =
            Isometry3::new(Vector3::new(0.0, 0.0, 1.5), Vector3::new(0.3, 0.0, 0.0));
        let detections: Vec<(Detection, Isometry3<f64>, Vec<Vector2<f64>>)> = (0..8)
            .map(|k| {
                let c_a = Vector3::new(0.05 * k as f64 - 0.2, 0.02 * k as f64, 0.1);
                let cam_from_part_a = cam_from_base * Translation3::from(c_a);
                let truth =
                    predicted_corners(&board, &camera, &(cam_from_part_a * part_a_from_board))
                        .unwrap();
                // Every other photo the left columns, else the right ones.
                let ids: Vec<usize> = (0..35)
                    .filter(|id| if k % 2 == 0 { id % 7 < 4 } else { id % 7 >= 3 })
                    .collect();
                let detection = Detection {
                    image: PathBuf::from(format!("legs/{k:04}.png")),
                    size: (1024, 768),
                    corners: ids.iter().map(|&id| truth[id]).collect(),
                    ids,
                    spacing_px: 10.0,
                    window_half_px: 3,
                    detector: "test",
                };
                (detection, cam_from_part_a, truth)
            })
            .collect();
        let seen: Vec<(&Detection, &Isometry3<f64>)> =
            detections.iter().map(|(d, p, _)| (d, p)).collect();
        let learned = learn_placement(&seen, &board, &camera).unwrap();
        assert!(
            (learned.translation.vector - part_a_from_board.translation.vector).norm() < 1e-6,
            "{learned:?}"
        );
        for (d, cam_from_part_a, _) in &detections {
            let predicted =
                predicted_corners(&board, &camera, &(cam_from_part_a * learned)).unwrap();
            assert_eq!(&in_predicted_order(d.clone(), &predicted, &board), d);
        }
    }
}
