//! Board photo sets rendered for the camera tests and benchmarks: chessboards in full view and
//! ChArUco boards (printed from OpenCV's own drawing of the board) partly out of view, and the
//! intrinsics errors of a calibration against the true camera.

use std::path::Path;
use std::sync::Arc;

use legcal_camera::BoardSpec;
use legcal_lens::{compare_models, Camera};
use legcal_synth::board::{render, Board, Print, RayMap, Sensor};
use nalgebra::{Isometry3, Point3, Vector2};

/// Pixels per square of the ChArUco print (a marker of 0.7 squares in a 4×4 dictionary: 7 px
/// a bit).
pub const PRINT_PX_PER_SQUARE: u32 = 60;

/// The renderer's board for `spec`: a chessboard, or a ChArUco board printed from OpenCV's
/// drawing of it.
pub fn synth_board(spec: &BoardSpec) -> Board {
    let mut board = Board::chessboard(spec.cols, spec.rows, spec.square);
    if spec.charuco.is_some() {
        let (width, height, pixels) =
            legcal_camera::charuco::board_image(spec, PRINT_PX_PER_SQUARE)
                .unwrap_or_else(|e| panic!("cannot draw the ChArUco board: {e}"));
        board.print = Some(Arc::new(Print {
            width,
            height,
            dark: pixels.iter().map(|&v| v < 128).collect(),
        }));
    }
    board
}

/// Renders `board` at each of `poses` into `folder` as `board00.png`, … (noise seeds from
/// `seed`).
pub fn render_set(
    folder: &Path,
    rays: &RayMap,
    board: &Board,
    poses: &[Isometry3<f64>],
    sensor: &Sensor,
    seed: u64,
) {
    for (k, pose) in poses.iter().enumerate() {
        let pixels = render(rays, board, pose, sensor, seed + k as u64);
        let image = image::GrayImage::from_raw(rays.width, rays.height, pixels)
            .unwrap_or_else(|| unreachable!("render gives width × height pixels"));
        image
            .save(folder.join(format!("board{k:02}.png")))
            .unwrap_or_else(|e| panic!("cannot write a board photo: {e}"));
    }
}

/// Intrinsics errors of `calibrated` against `truth`.
#[derive(Clone, Copy, Debug)]
pub struct IntrinsicsErrors {
    /// `√((Δfx² + Δfy²)/2)`, px.
    pub focal_px: f64,
    /// `|Δ(cx, cy)|`, px.
    pub principal_px: f64,
    /// RMS over a grid on the whole image of the distance between where the two models put
    /// the same ray (the true model's ray of each grid pixel), px.
    pub projection_px: f64,
    /// The same after the best rotation between the models (mrcal's difference), px.
    pub aligned_px: f64,
}

/// Errors of `calibrated` against `truth` over a 32-px grid on the whole image.
pub fn intrinsics_errors(calibrated: &Camera, truth: &Camera) -> IntrinsicsErrors {
    let grid: Vec<Vector2<f64>> = (0..=truth.height / 32)
        .flat_map(|j| {
            (0..=truth.width / 32).map(move |i| {
                Vector2::new(
                    (i as f64 * 32.0).min(truth.width as f64 - 1.0),
                    (j as f64 * 32.0).min(truth.height as f64 - 1.0),
                )
            })
        })
        .collect();
    let squares: Vec<f64> = grid
        .iter()
        .filter_map(|&q| {
            let ray = truth.unproject(q)?;
            let p = calibrated.project(&Point3::from(ray))?;
            Some((p - q).norm_squared())
        })
        .collect();
    let projection_px = (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt();
    let aligned_px = compare_models(truth, calibrated, &grid).map_or(f64::NAN, |c| c.rms_px);
    IntrinsicsErrors {
        focal_px: (((calibrated.fx - truth.fx).powi(2) + (calibrated.fy - truth.fy).powi(2)) / 2.0)
            .sqrt(),
        principal_px: Vector2::new(calibrated.cx - truth.cx, calibrated.cy - truth.cy).norm(),
        projection_px,
        aligned_px,
    }
}
