//! Checkerboard photos warped exactly by a camera model.
//!
//! Each pixel is the mean of `s × s` samples on a regular sub-pixel grid (box anti-aliasing);
//! each sample's ray is the exact inverse of the camera model ([`Camera::unproject`]), cast onto
//! the board plane. Then an optional Gaussian blur (the optics' PSF), Gaussian sensor noise, and
//! rounding to 8 bits. The rays depend only on the camera, so a [`RayMap`] is computed once and
//! reused for every board pose.
//!
//! The printed board has `(cols + 1) × (rows + 1)` squares around the inner corners of
//! `docs/dataset.md`'s board frame, the square at the origin corner's lower-left dark, and a white
//! margin of one square; everything else is a uniform background. A board with a [`Print`] (a
//! ChArUco board's image, drawn by OpenCV) shows the print over its squares instead.

use std::sync::Arc;

use legcal_lens::Camera;
use nalgebra::{Isometry3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// Grey levels of the rendered scene.
const DARK: f64 = 30.0;
const LIGHT: f64 = 220.0;
const BACKGROUND: f64 = 110.0;

/// Unit rays of every sub-pixel sample of a camera (camera frame), `None` outside the model's
/// valid region.
pub struct RayMap {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Samples per pixel along each axis (`s`).
    pub samples_per_axis: u32,
    rays: Vec<Option<Vector3<f64>>>,
}

impl RayMap {
    /// Rays for `s × s` samples per pixel, centred in the pixel (pixel `(0,0)`'s centre is at
    /// `(0, 0)`).
    pub fn new(camera: &Camera, samples_per_axis: u32) -> RayMap {
        let s = samples_per_axis.max(1);
        let (w, h) = (camera.width, camera.height);
        let rays = (0..h)
            .into_par_iter()
            .flat_map_iter(|v| {
                (0..w).flat_map(move |u| {
                    (0..s * s).map(move |k| {
                        let (a, b) = (k % s, k / s);
                        let du = (a as f64 + 0.5) / s as f64 - 0.5;
                        let dv = (b as f64 + 0.5) / s as f64 - 0.5;
                        camera.unproject(Vector2::new(u as f64 + du, v as f64 + dv))
                    })
                })
            })
            .collect();
        RayMap {
            width: w,
            height: h,
            samples_per_axis: s,
            rays,
        }
    }
}

/// A checkerboard to render.
#[derive(Clone, Debug)]
pub struct Board {
    /// Inner corners along the board's x axis.
    pub cols: u32,
    /// Inner corners along its y axis.
    pub rows: u32,
    /// Side of one square (m).
    pub square: f64,
    /// What is printed over the squares instead of plain squares (a ChArUco board), if any.
    pub print: Option<Arc<Print>>,
}

impl Board {
    /// A plain checkerboard of `cols × rows` inner corners and `square` (m).
    pub fn chessboard(cols: u32, rows: u32, square: f64) -> Board {
        Board {
            cols,
            rows,
            square,
            print: None,
        }
    }

    /// What is printed at board-frame point `(x, y)` (m): `Some((dark, region))` on the
    /// `(cols + 1) × (rows + 1)` squares, `region` naming the square or print texel there;
    /// `None` outside them.
    pub fn printed_at(&self, x: f64, y: f64) -> Option<(bool, u64)> {
        // Square indices counted from the first inner corner, which sits at (−(cols−1)/2, …)·square.
        let a = x / self.square + (self.cols as f64 - 1.0) / 2.0;
        let b = y / self.square + (self.rows as f64 - 1.0) / 2.0;
        // The printed squares span a ∈ [−1, cols], b ∈ [−1, rows].
        if !(a >= -1.0 && b >= -1.0 && a <= self.cols as f64 && b <= self.rows as f64) {
            return None;
        }
        if let Some(print) = &self.print {
            let u = (a + 1.0) / (self.cols as f64 + 1.0) * print.width as f64;
            let v = (b + 1.0) / (self.rows as f64 + 1.0) * print.height as f64;
            let (i, k) = (
                (u.floor() as u32).min(print.width - 1),
                (v.floor() as u32).min(print.height - 1),
            );
            let index = k as usize * print.width as usize + i as usize;
            return Some((print.dark[index], index as u64));
        }
        let (ia, ib) = (a.floor() as i64, b.floor() as i64);
        Some((
            (ia + ib).rem_euclid(2) == 0,
            ((ia + 2) as u64) * 1024 + (ib + 2) as u64,
        ))
    }
}

/// A pattern printed over a board's squares, one shade per texel: `width × height` texels
/// covering the `(cols + 1) × (rows + 1)` squares exactly, row by row from the squares' corner
/// at the board frame's most negative x and y (an image of the board as OpenCV draws it: x to
/// the right, y down). It reads the right way round from the side the board's z axis points
/// away from (OpenCV's board frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Print {
    /// Texels along the board's x axis.
    pub width: u32,
    /// Texels along its y axis.
    pub height: u32,
    /// Whether each texel is dark, row-major; `width · height` of them.
    pub dark: Vec<bool>,
}

/// The grey level of the board plane at board-frame point `(x, y)`.
fn board_shade(board: &Board, x: f64, y: f64) -> f64 {
    let a = x / board.square + (board.cols as f64 - 1.0) / 2.0;
    let b = y / board.square + (board.rows as f64 - 1.0) / 2.0;
    // One square of white margin about the printed squares.
    if a < -2.0 || b < -2.0 || a > board.cols as f64 + 1.0 || b > board.rows as f64 + 1.0 {
        return BACKGROUND;
    }
    match board.printed_at(x, y) {
        Some((true, _)) => DARK,
        _ => LIGHT,
    }
}

/// Image formation after the geometry.
#[derive(Clone, Copy, Debug)]
pub struct Sensor {
    /// Standard deviation of the Gaussian PSF, px (0: none).
    pub blur_sigma_px: f64,
    /// Standard deviation of the additive noise, grey levels (0: none).
    pub noise_sigma: f64,
}

/// Renders the board seen at `cam_from_board`; 8-bit grey, row-major.
pub fn render(
    rays: &RayMap,
    board: &Board,
    cam_from_board: &Isometry3<f64>,
    sensor: &Sensor,
    seed: u64,
) -> Vec<u8> {
    let board_from_cam = cam_from_board.inverse();
    let normal_in_cam = cam_from_board.rotation * Vector3::z();
    let origin_in_cam = cam_from_board.translation.vector;
    let along_normal = normal_in_cam.dot(&origin_in_cam);
    let per_pixel = (rays.samples_per_axis * rays.samples_per_axis) as usize;
    let (w, h) = (rays.width as usize, rays.height as usize);
    let mut image: Vec<f64> = (0..w * h)
        .into_par_iter()
        .map(|pixel| {
            let samples = &rays.rays[pixel * per_pixel..(pixel + 1) * per_pixel];
            samples
                .iter()
                .map(|ray| match ray {
                    Some(ray) => {
                        let denominator = normal_in_cam.dot(ray);
                        let s = along_normal / denominator;
                        if !(s > 0.0) || !s.is_finite() {
                            return BACKGROUND;
                        }
                        let p = board_from_cam * nalgebra::Point3::from(s * ray);
                        board_shade(board, p.x, p.y)
                    }
                    None => 0.0,
                })
                .sum::<f64>()
                / per_pixel as f64
        })
        .collect();
    if sensor.blur_sigma_px > 0.0 {
        image = gaussian_blur(&image, w, h, sensor.blur_sigma_px);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sensor.noise_sigma.max(0.0)).ok();
    image
        .iter()
        .map(|&value| {
            let n = match (&noise, sensor.noise_sigma > 0.0) {
                (Some(normal), true) => normal.sample(&mut rng),
                _ => 0.0,
            };
            (value + n).round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// Separable Gaussian blur with clamped borders.
pub fn gaussian_blur(image: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / total).collect();
    let pass = |source: &[f64], horizontal: bool| -> Vec<f64> {
        (0..w * h)
            .into_par_iter()
            .map(|index| {
                let (x, y) = ((index % w) as i64, (index / w) as i64);
                kernel
                    .iter()
                    .enumerate()
                    .map(|(k, weight)| {
                        let offset = k as i64 - radius;
                        let (sx, sy) = if horizontal {
                            ((x + offset).clamp(0, w as i64 - 1), y)
                        } else {
                            (x, (y + offset).clamp(0, h as i64 - 1))
                        };
                        weight * source[sy as usize * w + sx as usize]
                    })
                    .sum()
            })
            .collect()
    };
    let horizontal = pass(image, true);
    pass(&horizontal, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fronto_parallel_board_is_centred_where_the_model_says() {
        let camera = Camera::new(320, 240, 300.0, 300.0, 159.5, 119.5, &[0.0; 5]).unwrap();
        let rays = RayMap::new(&camera, 2);
        let board = Board::chessboard(4, 3, 0.05);
        let pose = Isometry3::translation(0.0, 0.0, 1.0);
        let image = render(
            &rays,
            &board,
            &pose,
            &Sensor {
                blur_sigma_px: 0.0,
                noise_sigma: 0.0,
            },
            1,
        );
        // The board's centre corner (between 4×3 inner corners there is none at the centre; the
        // centre is mid-square) sits at the principal point; the square there is light or dark,
        // and the background surrounds the board.
        assert_eq!(image[0], BACKGROUND as u8);
        let centre = image[120 * 320 + 160] as f64;
        assert!(centre == DARK || centre == LIGHT, "{centre}");
    }
}

/// Why board poses cannot be generated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("found only {found} of {wanted} board poses that show the board as asked (all of it inside the image, or the fraction asked of a board partly out of view); use a smaller board or a wider lens")]
pub struct BoardPoseError {
    /// Poses found.
    pub found: usize,
    /// Poses wanted.
    pub wanted: usize,
}

/// `count` board poses spread over the image: the board centres aim at a grid of image cells
/// (moving towards the image centre until the board fits),
/// at distances in `distance_m`, tilted up to `max_tilt_deg` about its x and y axes and turned
/// up to ±20° in its plane; every pose keeps the printed board (with its margin) inside the
/// image, 4 px from the border.
pub fn board_poses(
    camera: &Camera,
    board: &Board,
    count: usize,
    distance_m: (f64, f64),
    max_tilt_deg: f64,
    seed: u64,
) -> Result<Vec<Isometry3<f64>>, BoardPoseError> {
    use nalgebra::{Point3, Translation3, UnitQuaternion};
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let half_w = (board.cols as f64 + 3.0) / 2.0 * board.square;
    let half_h = (board.rows as f64 + 3.0) / 2.0 * board.square;
    let outline = [
        (-half_w, -half_h),
        (half_w, -half_h),
        (-half_w, half_h),
        (half_w, half_h),
    ];
    let side = (count as f64).sqrt().ceil() as usize;
    let mut poses = Vec::with_capacity(count);
    for k in 0..count {
        let (gx, gy) = ((k % side) as f64, (k / side) as f64);
        let mut placed = false;
        for attempt in 0..400 {
            let shrink = 1.0 - attempt as f64 / 400.0;
            // Aim at this pose's cell of the image, drifting towards the centre while the board
            // does not fit.
            let cell = Vector2::new(
                (gx + rng.gen_range(0.2..0.8)) / side as f64 * camera.width as f64,
                (gy + rng.gen_range(0.2..0.8)) / side as f64 * camera.height as f64,
            );
            let centre = Vector2::new(camera.width as f64 / 2.0, camera.height as f64 / 2.0);
            let target = cell + (centre - cell) * (1.0 - shrink);
            let Some(ray) = camera.unproject(target) else {
                continue;
            };
            let distance = rng.gen_range(distance_m.0..=distance_m.1);
            let tilt = max_tilt_deg.to_radians() * shrink;
            let rotation = UnitQuaternion::from_euler_angles(
                std::f64::consts::PI + rng.gen_range(-tilt..=tilt),
                rng.gen_range(-tilt..=tilt),
                rng.gen_range(-20f64..=20.0).to_radians(),
            );
            let pose = Isometry3::from_parts(Translation3::from(ray * distance), rotation);
            let inside = outline.iter().all(|&(x, y)| {
                camera
                    .project(&(pose * Point3::new(x, y, 0.0)))
                    .is_some_and(|p| {
                        p.x > 4.0
                            && p.y > 4.0
                            && p.x < camera.width as f64 - 5.0
                            && p.y < camera.height as f64 - 5.0
                    })
            });
            if inside {
                poses.push(pose);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(BoardPoseError {
                found: poses.len(),
                wanted: count,
            });
        }
    }
    Ok(poses)
}

/// `count` board poses that each leave part of the board out of view (a ChArUco board's
/// photos): the board's centre aims at a point near the image border (around the border in
/// turn: left, top, right, bottom, corners), at distances in `distance_m`, tilted up to
/// `max_tilt_deg` about its x and y axes and turned up to ±20° in its plane; a pose is kept when
/// the fraction of the board's inner corners that project inside the image (4 px from the
/// border) is within `visible`.
pub fn partial_board_poses(
    camera: &Camera,
    board: &Board,
    count: usize,
    distance_m: (f64, f64),
    max_tilt_deg: f64,
    visible: (f64, f64),
    seed: u64,
) -> Result<Vec<Isometry3<f64>>, BoardPoseError> {
    use nalgebra::{Point3, Translation3, UnitQuaternion};
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (camera.width as f64, camera.height as f64);
    // Aim points on the border, in turn: the four edges' midpoints, then the four corners.
    let aims = [
        (0.0, 0.5),
        (0.5, 0.0),
        (1.0, 0.5),
        (0.5, 1.0),
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (0.0, 1.0),
    ];
    let (c0, r0) = (
        (board.cols as f64 - 1.0) / 2.0,
        (board.rows as f64 - 1.0) / 2.0,
    );
    let corners: Vec<Point3<f64>> = (0..board.rows)
        .flat_map(|j| {
            (0..board.cols).map(move |i| {
                Point3::new(
                    (i as f64 - c0) * board.square,
                    (j as f64 - r0) * board.square,
                    0.0,
                )
            })
        })
        .collect();
    let mut poses = Vec::with_capacity(count);
    for k in 0..count {
        let (ax, ay) = aims[k % aims.len()];
        let mut placed = false;
        for _ in 0..2000 {
            // Along the border a little either way, and a little inside or outside it.
            let along = rng.gen_range(-0.3..0.3);
            let inward = rng.gen_range(-0.05..0.1);
            let (mut fx, mut fy) = (ax, ay);
            if ay == 0.5 {
                fy += along;
                fx += if ax == 0.0 { inward } else { -inward };
            } else if ax == 0.5 {
                fx += along;
                fy += if ay == 0.0 { inward } else { -inward };
            } else {
                fx += if ax == 0.0 { inward } else { -inward };
                fy += if ay == 0.0 { inward } else { -inward };
            }
            let target = Vector2::new(fx * (w - 1.0), fy * (h - 1.0));
            let Some(ray) = camera.unproject(target) else {
                continue;
            };
            let distance = rng.gen_range(distance_m.0..=distance_m.1);
            let tilt = max_tilt_deg.to_radians();
            // The printed side faces the camera (its z axis points away): a print is not seen
            // mirrored.
            let rotation = UnitQuaternion::from_euler_angles(
                rng.gen_range(-tilt..=tilt),
                rng.gen_range(-tilt..=tilt),
                rng.gen_range(-20f64..=20.0).to_radians(),
            );
            let pose = Isometry3::from_parts(Translation3::from(ray * distance), rotation);
            let inside = corners
                .iter()
                .filter(|x| {
                    camera
                        .project(&(pose * *x))
                        .is_some_and(|p| p.x > 4.0 && p.y > 4.0 && p.x < w - 5.0 && p.y < h - 5.0)
                })
                .count();
            let fraction = inside as f64 / corners.len() as f64;
            // Corners behind the camera or beyond the lens model must not count as hidden.
            let in_front = corners.iter().all(|x| (pose * x).z > 0.05);
            if in_front && fraction >= visible.0 && fraction <= visible.1 {
                poses.push(pose);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(BoardPoseError {
                found: poses.len(),
                wanted: count,
            });
        }
    }
    Ok(poses)
}
