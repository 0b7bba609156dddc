//! Board corners in each photo.
//!
//! On a photo of at least [`HALF_SIZE_FIRST_PX`] px on its short side, the board is first
//! searched on the photo shrunk to half size: `findChessboardCornersSB`, then the classic
//! `findChessboardCorners` (adaptive threshold, normalised image). Where neither finds it: the
//! exhaustive `findChessboardCornersSB` at full size, then the classic detector at full size on
//! the photo slightly blurred (noise makes its search slow). On a smaller photo: the classic
//! detector at full size, then the exhaustive `findChessboardCornersSB`. A search
//! in a part of a photo ([`detect_in_region`]) that is not `exhaustive` uses the classic
//! detector alone (at half size first on a large part, then at full size).
//!
//! Every detector's corners are refined at full size by `cornerSubPix` with a window sized to
//! the photo's own corner spacing: the half-size is `clamp(round(WINDOW_FRACTION · s), 2, 15)`
//! px with `s` the smallest distance between neighbouring corners, so that the window never
//! reaches a neighbouring corner (a rotated board brings one within `s/√2` in the window's
//! square norm). A fixed 11×11 half-window spoils close-spaced views.
//!
//! Truncated JPEGs (no end-of-image marker) are refused before decoding: OpenCV decodes them
//! into a partly grey image with only a warning.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector2};
use opencv::core::{Mat, MatTraitConst, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::{calib3d, imgcodecs, imgproc};
use rayon::prelude::*;

/// [`Detection::detector`] of the classic detector (at half or full size) and `cornerSubPix`.
pub const CLASSIC_DETECTOR: &str = "findChessboardCorners+cornerSubPix";
/// [`Detection::detector`] of the classic detector on the photo [`smoothed`] and `cornerSubPix`
/// on the photo itself.
pub const CLASSIC_SMOOTHED_DETECTOR: &str = "findChessboardCorners(smoothed)+cornerSubPix";
/// [`Detection::detector`] of `findChessboardCornersSB` at half size and `cornerSubPix` at full
/// size.
pub const SB_AT_HALF_SIZE_DETECTOR: &str = "findChessboardCornersSB(half size)+cornerSubPix";
/// [`Detection::detector`] of `findChessboardCornersSB` (exhaustive) at full size and
/// `cornerSubPix`.
pub const SB_DETECTOR: &str = "findChessboardCornersSB+cornerSubPix";

/// Sub-pixel half-window as a fraction of the smallest corner spacing.
pub const WINDOW_FRACTION: f64 = 0.35;
const MIN_WINDOW_HALF_PX: i32 = 2;
const MAX_WINDOW_HALF_PX: i32 = 15;

/// A board: inner corners per row (`cols`) and per column (`rows`), square size (m), and for a
/// ChArUco board its markers. A ChArUco board of `squares_x × squares_y` squares has
/// `(squares_x − 1) × (squares_y − 1)` inner corners, the chessboard corners OpenCV numbers row
/// by row as it numbers a chessboard's, so both kinds share [`BoardSpec::object_points`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardSpec {
    /// Inner corners along a row (the number of columns of the corner grid).
    pub cols: u32,
    /// Inner corners along a column (the number of rows of the corner grid).
    pub rows: u32,
    /// Side of one square, m.
    pub square: f64,
    /// The markers of a ChArUco board, `None` for a chessboard.
    pub charuco: Option<Charuco>,
}

/// The markers of a ChArUco board (OpenCV 4.6's `CharucoBoard` layout: the top-left square
/// black, a marker in every white square, markers numbered row by row from 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Charuco {
    /// Side of one marker, m.
    pub marker: f64,
    /// OpenCV's predefined dictionary (`cv::aruco::PREDEFINED_DICTIONARY_NAME`, 0 = `DICT_4X4_50`).
    pub dictionary: i32,
}

impl BoardSpec {
    /// A chessboard of `cols × rows` inner corners and `square` (m).
    pub fn chessboard(cols: u32, rows: u32, square: f64) -> BoardSpec {
        BoardSpec {
            cols,
            rows,
            square,
            charuco: None,
        }
    }

    /// Whether the board looks the same after half a turn about its normal, so that a detector
    /// may list its corners in either order: a chessboard whose square counts have one parity
    /// (`cols`, `rows` both odd or both even). A ChArUco board's markers tell its corners apart.
    pub fn half_turn_symmetric(&self) -> bool {
        self.charuco.is_none() && self.cols % 2 == self.rows % 2
    }

    /// Corner positions in the board frame, in OpenCV's detection order (row by row): corner
    /// (i, j) at `((i − (cols−1)/2)·square, (j − (rows−1)/2)·square, 0)` (`docs/dataset.md`).
    pub fn object_points(&self) -> Vec<Point3<f64>> {
        let (c0, r0) = (
            (self.cols as f64 - 1.0) / 2.0,
            (self.rows as f64 - 1.0) / 2.0,
        );
        (0..self.rows)
            .flat_map(|j| {
                (0..self.cols).map(move |i| {
                    Point3::new(
                        (i as f64 - c0) * self.square,
                        (j as f64 - r0) * self.square,
                        0.0,
                    )
                })
            })
            .collect()
    }

    /// Number of inner corners, `cols · rows`.
    pub fn corner_count(&self) -> usize {
        (self.cols * self.rows) as usize
    }
}

/// The corners found in one photo.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The photo.
    pub image: PathBuf,
    /// Its `(width, height)`, px.
    pub size: (u32, u32),
    /// Pixel coordinates (origin at the centre of the top-left pixel), detection order.
    pub corners: Vec<Vector2<f64>>,
    /// Which corner of the board each of `corners` is: its index in
    /// [`BoardSpec::object_points`] (`0..n` in order for a chessboard, the corners seen of a
    /// ChArUco board otherwise).
    pub ids: Vec<usize>,
    /// Smallest distance between neighbouring corners, px.
    pub spacing_px: f64,
    /// Half-size of the sub-pixel window used, px.
    pub window_half_px: i32,
    /// Which detector found them: [`CLASSIC_DETECTOR`], [`SB_AT_HALF_SIZE_DETECTOR`],
    /// [`SB_DETECTOR`] or `aruco::interpolateCornersCharuco+cornerSubPix`.
    pub detector: &'static str,
}

impl Detection {
    /// The board-frame positions of the corners found, in the order of `corners`.
    pub fn object_points(&self, board: &BoardSpec) -> Vec<Point3<f64>> {
        let all = board.object_points();
        self.ids
            .iter()
            .filter_map(|&id| all.get(id).copied())
            .collect()
    }
}

/// What became of one photo.
#[derive(Clone, Debug, PartialEq)]
pub enum DetectionOutcome {
    /// Every corner of a chessboard was found, or enough corners of a ChArUco board
    /// ([`crate::charuco::MIN_CORNERS`]).
    Found(Detection),
    /// The photo was read but the board was not found.
    NotFound {
        /// The photo.
        image: PathBuf,
        /// Its `(width, height)`, px.
        size: (u32, u32),
    },
    /// The photo could not be read or decoded (a truncated JPEG included).
    Unreadable {
        /// The photo.
        image: PathBuf,
        /// Why.
        reason: String,
    },
}

impl DetectionOutcome {
    /// The photo this outcome is about.
    pub fn image(&self) -> &Path {
        match self {
            DetectionOutcome::Found(d) => &d.image,
            DetectionOutcome::NotFound { image, .. }
            | DetectionOutcome::Unreadable { image, .. } => image,
        }
    }
}

/// Whether a JPEG file ends with its end-of-image marker (allowing a little trailing padding).
fn jpeg_is_complete(path: &Path) -> Result<bool, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return Err("not a JPEG file (no start-of-image marker)".to_string());
    }
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    Ok(tail.windows(2).any(|w| w == [0xFF, 0xD9]))
}

fn is_jpeg(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg"))
}

/// Reads a photo as 8-bit grey; a truncated JPEG or an image OpenCV cannot decode is an error
/// (the reason).
pub fn read_grey(path: &Path) -> Result<Mat, String> {
    if is_jpeg(path) && !jpeg_is_complete(path)? {
        return Err("truncated JPEG (no end-of-image marker)".to_string());
    }
    let image = imgcodecs::imread(path, imgcodecs::IMREAD_GRAYSCALE).map_err(|e| e.message)?;
    if image.empty() {
        return Err("not an image OpenCV can decode".to_string());
    }
    Ok(image)
}

/// Smallest distance between corners found that are neighbours on the board's grid, px
/// (`f64::MAX` when no two are).
pub(crate) fn smallest_spacing(corners: &[Vector2<f64>], ids: &[usize], board: &BoardSpec) -> f64 {
    let cols = board.cols as usize;
    let mut at = vec![None; board.corner_count()];
    for (corner, &id) in corners.iter().zip(ids) {
        if let Some(slot) = at.get_mut(id) {
            *slot = Some(*corner);
        }
    }
    let mut smallest = f64::MAX;
    for (id, here) in at.iter().enumerate() {
        let Some(here) = here else { continue };
        let right = (id % cols + 1 < cols).then(|| at[id + 1]).flatten();
        let below = at.get(id + cols).copied().flatten();
        for neighbour in [right, below].into_iter().flatten() {
            smallest = smallest.min((neighbour - here).norm());
        }
    }
    smallest
}

/// The corners of `board` in the photo at `path`, by the first detector of [`detect_in_grey`]'s
/// order that finds the whole board (module documentation).
pub fn detect_one(path: &Path, board: &BoardSpec) -> DetectionOutcome {
    match detect_inner(path, board) {
        Ok(outcome) => outcome,
        Err(reason) => DetectionOutcome::Unreadable {
            image: path.to_path_buf(),
            reason,
        },
    }
}

fn detect_inner(path: &Path, board: &BoardSpec) -> Result<DetectionOutcome, String> {
    let grey = read_grey(path)?;
    detect_in_grey(path, &grey, board, true)
}

/// A part of a photo, px: columns `x0..x1`, rows `y0..y1` (clamped to the photo when used).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// First column.
    pub x0: i32,
    /// First row.
    pub y0: i32,
    /// One past the last column.
    pub x1: i32,
    /// One past the last row.
    pub y1: i32,
}

/// The corners of `board` within `region` of the photo at `path` (the corners in the whole
/// photo's pixel coordinates): the classic detector, and if `exhaustive`
/// `findChessboardCornersSB` too (in the order of [`detect_in_grey`]). A region that leaves less
/// than one pixel of the photo finds nothing.
pub fn detect_in_region(
    path: &Path,
    board: &BoardSpec,
    region: Region,
    exhaustive: bool,
) -> DetectionOutcome {
    let outcome = read_grey(path).and_then(|grey| {
        let size = (grey.cols() as u32, grey.rows() as u32);
        let (x0, y0) = (
            region.x0.clamp(0, grey.cols()),
            region.y0.clamp(0, grey.rows()),
        );
        let (x1, y1) = (
            region.x1.clamp(x0, grey.cols()),
            region.y1.clamp(y0, grey.rows()),
        );
        if x1 - x0 < 1 || y1 - y0 < 1 {
            return Ok(DetectionOutcome::NotFound {
                image: path.to_path_buf(),
                size,
            });
        }
        let rect = opencv::core::Rect::new(x0, y0, x1 - x0, y1 - y0);
        let crop = Mat::roi(&grey, rect)
            .and_then(|r| r.try_clone())
            .map_err(|e| e.message)?;
        Ok(match detect_in_grey(path, &crop, board, exhaustive)? {
            DetectionOutcome::Found(mut d) => {
                let shift = Vector2::new(x0 as f64, y0 as f64);
                d.corners.iter_mut().for_each(|c| *c += shift);
                d.size = size;
                DetectionOutcome::Found(d)
            }
            _ => DetectionOutcome::NotFound {
                image: path.to_path_buf(),
                size,
            },
        })
    });
    outcome.unwrap_or_else(|reason| DetectionOutcome::Unreadable {
        image: path.to_path_buf(),
        reason,
    })
}

/// Photos (or parts) at least this many pixels on their short side are first searched at half
/// size ([`half_size`]).
pub const HALF_SIZE_FIRST_PX: i32 = 700;

/// `grey` shrunk to half size (pixel areas averaged), or `None` where it is smaller than
/// [`HALF_SIZE_FIRST_PX`] on its short side. Both detectors' searches cost more the larger and
/// noisier the image: on noisy physically based renders of 1024×768 the classic detector took
/// 1.2–1.5 s a board, at half size 0.1 s (as ROS's `camera_calibration` shrinks large images
/// before the search); corners found at half size are refined at full size.
fn half_size(grey: &Mat) -> Result<Option<Mat>, String> {
    if grey.cols().min(grey.rows()) < HALF_SIZE_FIRST_PX {
        return Ok(None);
    }
    let mut half = Mat::default();
    imgproc::resize(
        grey,
        &mut half,
        Size::new(0, 0),
        0.5,
        0.5,
        imgproc::INTER_AREA,
    )
    .map_err(|e| e.message)?;
    Ok(Some(half))
}

/// The blur (px, a Gaussian's σ) of the photo the classic detector searches at full size in
/// the camera stage ([`detect_in_grey`]).
pub const CLASSIC_FULL_SIZE_BLUR_PX: f64 = 1.0;

/// `grey` blurred by [`CLASSIC_FULL_SIZE_BLUR_PX`]: the classic detector's search for quads
/// costs most on pixel noise, which thresholding breaks into many small contours (a blurred,
/// noisy Mitsuba board at 1024×768 where it finds none: 63 s, 7.7 s smoothed; one where it
/// finds the board: 8 s, 0.8 s smoothed, both under load 4). Its corners are refined on the
/// photo itself.
fn smoothed(grey: &Mat) -> Result<Mat, String> {
    let mut out = Mat::default();
    imgproc::gaussian_blur(
        grey,
        &mut out,
        Size::new(0, 0),
        CLASSIC_FULL_SIZE_BLUR_PX,
        CLASSIC_FULL_SIZE_BLUR_PX,
        opencv::core::BORDER_REPLICATE,
    )
    .map_err(|e| e.message)?;
    Ok(out)
}

/// Corners found on the [`half_size`] image in the full-size image's pixel coordinates: half-size
/// pixel i covers full-size pixels 2i and 2i + 1, so its centre is at 2i + 0.5.
fn from_half_size(corners: &Vector<Point2f>) -> Vector<Point2f> {
    corners
        .iter()
        .map(|p| Point2f::new(2.0 * p.x + 0.5, 2.0 * p.y + 0.5))
        .collect()
}

/// `findChessboardCornersSB`'s flags for the search at half size, tried in turn: exhaustive
/// first, then on the normalised image (each finds boards the other misses: the exhaustive
/// search missed 2 of the 13 boards of each Mitsuba set of `docs/benchmarks.md` and 1 of
/// `calib-data/sample`'s 26, the normalised one found each of those). Without `CALIB_CB_ACCURACY`: `cornerSubPix` refines
/// the corners at full size.
const SB_AT_HALF_SIZE_FLAGS: [i32; 2] = [
    calib3d::CALIB_CB_EXHAUSTIVE,
    calib3d::CALIB_CB_NORMALIZE_IMAGE,
];

/// `findChessboardCornersSB` on the [`half_size`] image with [`SB_AT_HALF_SIZE_FLAGS`]: the
/// corners where it finds the whole board, else `None`. Its cost hardly depends on the image's
/// blur and noise: 0.04–0.1 s a board (up to 0.4 s where both flags fail) on the Mitsuba renders with
/// a 2 px blur and three times the noise, where the classic detector took 0.04–2 s at half size
/// and 2–53 s at full size.
fn sb_at_half_size(half: &Mat, pattern: Size) -> Result<Option<Vector<Point2f>>, String> {
    for flags in SB_AT_HALF_SIZE_FLAGS {
        let mut corners: Vector<Point2f> = Vector::new();
        let found = calib3d::find_chessboard_corners_sb(half, pattern, &mut corners, flags)
            .map_err(|e| e.message)?;
        if found {
            return Ok(Some(corners));
        }
    }
    Ok(None)
}

/// OpenCV's classic detector (adaptive threshold, normalised image) on `image`: the corners
/// where it finds the whole board, else `None`.
fn classic(image: &Mat, pattern: Size) -> Result<Option<Vector<Point2f>>, String> {
    let mut corners: Vector<Point2f> = Vector::new();
    let found = calib3d::find_chessboard_corners(
        image,
        pattern,
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
    )
    .map_err(|e| e.message)?;
    Ok(found.then_some(corners))
}

/// `cornerSubPix` on `corners` in a window of `half` px each side (100 iterations or 1e-4 px),
/// the refinement of both the chessboard and the ChArUco corners.
pub(crate) fn refine_corners(
    grey: &Mat,
    corners: &mut Vector<Point2f>,
    half: i32,
) -> Result<(), String> {
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        1e-4,
    )
    .map_err(|e| e.message)?;
    imgproc::corner_sub_pix(
        grey,
        corners,
        Size::new(half, half),
        Size::new(-1, -1),
        criteria,
    )
    .map_err(|e| e.message)
}

/// The board's corners in `grey` (a photo or part of one, `path` names it), the first of these
/// that finds the whole board:
///
/// 1. on a photo of at least [`HALF_SIZE_FIRST_PX`], at half size: `findChessboardCornersSB`
///    if `exhaustive` ([`sb_at_half_size`]), then the classic detector;
/// 2. if `exhaustive`, on a photo searched at half size: the exhaustive
///    `findChessboardCornersSB` at full size, then the classic detector at full size on the
///    photo [`smoothed`]; on a smaller one: the classic detector, then the exhaustive search;
/// 3. else the classic detector at full size.
///
/// Every detector's corners are refined with `cornerSubPix` at full size. Where the half-size
/// search failed, the exhaustive search comes before the classic detector: on a noisy photo the classic
/// detector's search takes a minute where it fails (63 s for a blurred, noisy Mitsuba board at
/// 1024×768, under load 4, where the exhaustive search found it in 1.1 s). The exhaustive
/// search's own sub-pixel corners (`CALIB_CB_ACCURACY`) were worse than `cornerSubPix`'s on a
/// blurred JPEG board (0.69 px RMS, worst 2.39 px, against 0.41 px from the classic detector's
/// corners refined), so its corners are refined the same way.
fn detect_in_grey(
    path: &Path,
    grey: &Mat,
    board: &BoardSpec,
    exhaustive: bool,
) -> Result<DetectionOutcome, String> {
    if let Some(charuco) = &board.charuco {
        return crate::charuco::detect(path, grey, board, charuco);
    }
    let pattern = Size::new(board.cols as i32, board.rows as i32);
    let complete = |c: &Vector<Point2f>| c.len() == board.corner_count();
    let mut seeded: Option<(Vector<Point2f>, &'static str)> = None;
    let half = half_size(grey)?;
    if let Some(half) = &half {
        if exhaustive {
            seeded = sb_at_half_size(half, pattern)?
                .map(|c| (from_half_size(&c), SB_AT_HALF_SIZE_DETECTOR));
        }
        if seeded.is_none() {
            seeded = classic(half, pattern)?.map(|c| (from_half_size(&c), CLASSIC_DETECTOR));
        }
    }
    if seeded.as_ref().is_some_and(|(c, _)| complete(c)) {
        return refined(path, grey, board, seeded);
    }
    // A photo too small for the half-size search: the classic detector is cheap there (0.01 s
    // a 640×480 photo, where the exhaustive search takes 0.17 s and misses 3 of OpenCV's 13
    // real photos).
    if !exhaustive || half.is_none() {
        let classic = classic(grey, pattern)?.map(|c| (c, CLASSIC_DETECTOR));
        if !exhaustive || classic.as_ref().is_some_and(|(c, _)| complete(c)) {
            return refined(path, grey, board, classic);
        }
    }
    let mut sb_corners: Vector<Point2f> = Vector::new();
    let found = calib3d::find_chessboard_corners_sb(
        grey,
        pattern,
        &mut sb_corners,
        calib3d::CALIB_CB_EXHAUSTIVE,
    )
    .map_err(|e| e.message)?;
    if found && complete(&sb_corners) {
        return refined(path, grey, board, Some((sb_corners, SB_DETECTOR)));
    }
    if half.is_none() {
        return refined(path, grey, board, None);
    }
    refined(
        path,
        grey,
        board,
        classic(&smoothed(grey)?, pattern)?.map(|c| (c, CLASSIC_SMOOTHED_DETECTOR)),
    )
}

/// Corners as `f64` vectors.
fn to_vectors(corners: &Vector<Point2f>) -> Vec<Vector2<f64>> {
    corners
        .iter()
        .map(|p| Vector2::new(p.x as f64, p.y as f64))
        .collect()
}

/// The detection of `seeded` corners (every corner of the board, else not found) refined with
/// `cornerSubPix` on `grey` in a window sized to their spacing.
fn refined(
    path: &Path,
    grey: &Mat,
    board: &BoardSpec,
    seeded: Option<(Vector<Point2f>, &'static str)>,
) -> Result<DetectionOutcome, String> {
    let size = (grey.cols() as u32, grey.rows() as u32);
    let Some((mut corners, detector)) = seeded.filter(|(c, _)| c.len() == board.corner_count())
    else {
        return Ok(DetectionOutcome::NotFound {
            image: path.to_path_buf(),
            size,
        });
    };
    let all_ids: Vec<usize> = (0..board.corner_count()).collect();
    let spacing_px = smallest_spacing(&to_vectors(&corners), &all_ids, board);
    let half = ((WINDOW_FRACTION * spacing_px).round() as i32)
        .clamp(MIN_WINDOW_HALF_PX, MAX_WINDOW_HALF_PX);
    refine_corners(grey, &mut corners, half)?;
    Ok(DetectionOutcome::Found(Detection {
        image: path.to_path_buf(),
        size,
        corners: to_vectors(&corners),
        ids: all_ids,
        spacing_px,
        window_half_px: half,
        detector,
    }))
}

/// Detects the board in every photo, in parallel; `progress` is called once per photo done.
pub fn detect_all(
    paths: &[PathBuf],
    board: &BoardSpec,
    progress: &(dyn Fn() + Sync),
) -> Vec<DetectionOutcome> {
    paths
        .par_iter()
        .map(|path| {
            let outcome = detect_one(path, board);
            progress();
            outcome
        })
        .collect()
}

/// Board sizes near `board` (swapped, one corner more or less each way) that are found in the
/// photo: a hint for a chessboard size that matches nowhere (none for a ChArUco board, whose
/// corners are found in part).
pub fn suggest_board_sizes(path: &Path, board: &BoardSpec) -> Vec<(u32, u32)> {
    if board.charuco.is_some() {
        return Vec::new();
    }
    let Ok(grey) = read_grey(path) else {
        return Vec::new();
    };
    // Searched as the camera stage searches: at half size where the photo is large, and
    // smoothed; on the photo itself the classic detector took about 40 s a size on a noisy
    // 1024×768 render with no board of these sizes (269 s before the error for one photo).
    let Ok(grey) = half_size(&grey)
        .map(|half| half.unwrap_or(grey))
        .and_then(|g| smoothed(&g))
    else {
        return Vec::new();
    };
    let mut candidates = vec![(board.rows, board.cols)];
    for (dc, dr) in [(-1i32, 0i32), (1, 0), (0, -1), (0, 1), (-1, -1), (1, 1)] {
        let c = board.cols as i32 + dc;
        let r = board.rows as i32 + dr;
        if c >= 2 && r >= 2 {
            candidates.push((c as u32, r as u32));
        }
    }
    candidates
        .into_iter()
        .filter(|&(c, r)| {
            let mut corners: Vector<Point2f> = Vector::new();
            calib3d::find_chessboard_corners(
                &grey,
                Size::new(c as i32, r as i32),
                &mut corners,
                calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE,
            )
            .unwrap_or(false)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A board size one corner off each way (10 × 7 for the sample's 9 × 6) is not found, and
    /// the hint names the board the photo shows.
    #[test]
    fn a_board_one_corner_off_is_not_found_and_the_hint_names_the_right_one() {
        let photo =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../calib-data/sample/camera/0001.png");
        let wrong = BoardSpec::chessboard(10, 7, 0.03);
        assert!(matches!(
            detect_one(&photo, &wrong),
            DetectionOutcome::NotFound { .. }
        ));
        assert!(suggest_board_sizes(&photo, &wrong).contains(&(9, 6)));
    }
}
