//! ChArUco boards: the chessboard corners found from the ArUco markers around them, so that a
//! board partly out of view, or partly hidden, still gives the corners it shows.
//!
//! OpenCV 4.6's aruco module (Debian's `libopencv-contrib-dev`): `detectMarkers`, then
//! `interpolateCornersCharuco` without a camera model (each corner from the homography of the
//! markers beside it; a corner needs both of its neighbouring markers, `minMarkers = 2`), then
//! `cornerSubPix` again with a criterion of 1e-4 px (OpenCV's own refinement stops at 0.1 px)
//! and a window that stays inside the white margin between the corner and the markers: the
//! half-size is `floor(f · s − 0.5)` px, clamped to 2–15, with `f = (square − marker) / (2 ·
//! square)` the margin as a fraction of a square and `s` the smallest spacing of the corners
//! found (a window reaching a marker's edge pulls the corner towards it; half a pixel to spare
//! for the blur).
//!
//! The board's layout is 4.6's: the top-left square black, markers numbered row by row from 0
//! in the white squares, corner `i` at `((i mod (squares_x − 1)) + 1, (i div (squares_x − 1)) +
//! 1) · square` from the top-left corner of the squares: the chessboard corners of
//! [`BoardSpec::object_points`] in the same order, about the board's centre.
//!
//! A detection is kept when it has at least [`MIN_CORNERS`] corners on two rows and two
//! columns of the grid at least (corners on one line do not fix a view's pose).

use std::path::Path;

use nalgebra::Vector2;
use opencv::aruco::{self, CharucoBoard, CharucoBoardTrait};
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual, Point2f, Ptr, Size, Vector};

use crate::detect::{
    refine_corners, smallest_spacing, BoardSpec, Charuco, Detection, DetectionOutcome,
};

/// Fewest corners a ChArUco detection is kept with.
pub const MIN_CORNERS: usize = 8;
const MIN_WINDOW_HALF_PX: i32 = 2;
const MAX_WINDOW_HALF_PX: i32 = 15;

/// OpenCV's board for `board` (its squares are one more than its inner corners each way).
pub(crate) fn opencv_board(
    board: &BoardSpec,
    charuco: &Charuco,
) -> Result<Ptr<CharucoBoard>, String> {
    let dictionary =
        aruco::get_predefined_dictionary_i32(charuco.dictionary).map_err(|e| e.message)?;
    CharucoBoard::create(
        board.cols as i32 + 1,
        board.rows as i32 + 1,
        board.square as f32,
        charuco.marker as f32,
        &dictionary,
    )
    .map_err(|e| e.message)
}

/// The board's image as OpenCV 4.6 draws it (`CharucoBoard::draw`, no margin, one bit of marker
/// border), `px_per_square` pixels a square: `(width, height, grey levels row by row)`, width
/// `(cols + 1) · px_per_square`. What a renderer prints on the board, so that its layout is
/// exactly the detector's.
pub fn board_image(
    board: &BoardSpec,
    px_per_square: u32,
) -> Result<(u32, u32, Vec<u8>), crate::CameraError> {
    let Some(charuco) = &board.charuco else {
        return Err(crate::CameraError::Unusable(
            "a chessboard has no ChArUco image".to_string(),
        ));
    };
    let opencv = |message: String| crate::CameraError::OpenCv {
        what: "CharucoBoard::draw",
        message,
    };
    let mut created = opencv_board(board, charuco).map_err(opencv)?;
    let (width, height) = (
        (board.cols + 1) * px_per_square,
        (board.rows + 1) * px_per_square,
    );
    let mut image = Mat::default();
    created
        .draw(Size::new(width as i32, height as i32), &mut image, 0, 1)
        .map_err(|e| opencv(e.message))?;
    let bytes = image.data_bytes().map_err(|e| opencv(e.message))?.to_vec();
    if bytes.len() != (width * height) as usize {
        return Err(opencv(format!(
            "drew {} bytes for a {width}×{height} image",
            bytes.len()
        )));
    }
    Ok((width, height, bytes))
}

/// The ChArUco corners of `board` in `grey` (a photo or part of one, `path` names it), as the
/// module documentation says.
pub(crate) fn detect(
    path: &Path,
    grey: &Mat,
    board: &BoardSpec,
    charuco: &Charuco,
) -> Result<DetectionOutcome, String> {
    let size = (grey.cols() as u32, grey.rows() as u32);
    let not_found = || {
        Ok(DetectionOutcome::NotFound {
            image: path.to_path_buf(),
            size,
        })
    };
    let created = opencv_board(board, charuco)?;
    let dictionary =
        aruco::get_predefined_dictionary_i32(charuco.dictionary).map_err(|e| e.message)?;
    let mut marker_corners: Vector<Vector<Point2f>> = Vector::new();
    let mut marker_ids: Vector<i32> = Vector::new();
    aruco::detect_markers_def(grey, &dictionary, &mut marker_corners, &mut marker_ids)
        .map_err(|e| e.message)?;
    if marker_ids.len() < 2 {
        return not_found();
    }
    let mut corners: Vector<Point2f> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    aruco::interpolate_corners_charuco(
        &marker_corners,
        &marker_ids,
        grey,
        &created,
        &mut corners,
        &mut ids,
        &opencv::core::no_array(),
        &opencv::core::no_array(),
        2,
    )
    .map_err(|e| e.message)?;
    let count = board.corner_count();
    let found: Vec<(usize, Vector2<f64>)> = ids
        .iter()
        .zip(corners.iter())
        .filter_map(|(id, p)| {
            let id = usize::try_from(id).ok().filter(|&i| i < count)?;
            Some((id, Vector2::new(p.x as f64, p.y as f64)))
        })
        .collect();
    if !spans_a_plane(&found, board) {
        return not_found();
    }
    let ids: Vec<usize> = found.iter().map(|(id, _)| *id).collect();
    let points: Vec<Vector2<f64>> = found.iter().map(|(_, p)| *p).collect();
    let spacing_px = smallest_spacing(&points, &ids, board);
    let margin = (board.square - charuco.marker) / (2.0 * board.square);
    let half = ((margin * spacing_px.min(1e4) - 0.5).floor() as i32)
        .clamp(MIN_WINDOW_HALF_PX, MAX_WINDOW_HALF_PX);
    // cornerSubPix needs its window inside the image: corners nearer the border are dropped.
    let reach = (half + 1) as f64;
    let (w, h) = (size.0 as f64, size.1 as f64);
    let (ids, points): (Vec<usize>, Vec<Vector2<f64>>) = ids
        .into_iter()
        .zip(points)
        .filter(|(_, p)| {
            p.x >= reach && p.y >= reach && p.x <= w - 1.0 - reach && p.y <= h - 1.0 - reach
        })
        .unzip();
    let kept: Vec<(usize, Vector2<f64>)> =
        ids.iter().copied().zip(points.iter().copied()).collect();
    if !spans_a_plane(&kept, board) {
        return not_found();
    }
    let mut refined: Vector<Point2f> = points
        .iter()
        .map(|p| Point2f::new(p.x as f32, p.y as f32))
        .collect();
    refine_corners(grey, &mut refined, half)?;
    Ok(DetectionOutcome::Found(Detection {
        image: path.to_path_buf(),
        size,
        corners: refined
            .iter()
            .map(|p| Vector2::new(p.x as f64, p.y as f64))
            .collect(),
        ids,
        spacing_px,
        window_half_px: half,
        detector: "aruco::interpolateCornersCharuco+cornerSubPix",
    }))
}

/// Whether the corners are enough ([`MIN_CORNERS`]) and not all on one row or column.
fn spans_a_plane(found: &[(usize, Vector2<f64>)], board: &BoardSpec) -> bool {
    let cols = board.cols as usize;
    let first = found.first().map(|(id, _)| *id);
    let (Some(first), true) = (first, found.len() >= MIN_CORNERS) else {
        return false;
    };
    let two_rows = found.iter().any(|(id, _)| id / cols != first / cols);
    let two_columns = found.iter().any(|(id, _)| id % cols != first % cols);
    two_rows && two_columns
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::aruco::CharucoBoardTraitConst;

    fn board() -> BoardSpec {
        BoardSpec {
            cols: 11,
            rows: 8,
            square: 0.03,
            charuco: Some(Charuco {
                marker: 0.021,
                dictionary: 1,
            }),
        }
    }

    #[test]
    fn i4_toml_dictionaries_are_opencvs_by_number_and_size() {
        use legcal_dataset::config::ArucoDictionary;
        use opencv::aruco::DictionaryTraitConst;
        for dictionary in ArucoDictionary::ALL {
            let opencv = aruco::get_predefined_dictionary_i32(dictionary.opencv_id()).unwrap();
            assert_eq!(
                opencv.bytes_list().rows() as u32,
                dictionary.markers(),
                "{dictionary:?}"
            );
        }
        let named = [
            (ArucoDictionary::DICT_4X4_50, aruco::DICT_4X4_50),
            (ArucoDictionary::DICT_5X5_100, aruco::DICT_5X5_100),
            (ArucoDictionary::DICT_7X7_1000, aruco::DICT_7X7_1000),
            (
                ArucoDictionary::DICT_ARUCO_ORIGINAL,
                aruco::DICT_ARUCO_ORIGINAL,
            ),
            (
                ArucoDictionary::DICT_APRILTAG_16h5,
                aruco::DICT_APRILTAG_16h5,
            ),
            (
                ArucoDictionary::DICT_APRILTAG_36h11,
                aruco::DICT_APRILTAG_36h11,
            ),
        ];
        for (ours, theirs) in named {
            assert_eq!(ours.opencv_id(), theirs, "{ours:?}");
        }
    }

    #[test]
    fn the_corners_are_opencvs_chessboard_corners_about_the_board_centre() {
        let spec = board();
        let created = opencv_board(&spec, &spec.charuco.unwrap()).unwrap();
        let theirs = created.chessboard_corners();
        let ours = spec.object_points();
        assert_eq!(theirs.len(), ours.len());
        let centre = (
            (spec.cols + 1) as f64 * spec.square / 2.0,
            (spec.rows + 1) as f64 * spec.square / 2.0,
        );
        for (p, q) in theirs.iter().zip(&ours) {
            assert!(
                (p.x as f64 - centre.0 - q.x).abs() < 1e-6
                    && (p.y as f64 - centre.1 - q.y).abs() < 1e-6,
                "{p:?} vs {q:?}"
            );
        }
    }

    #[test]
    fn the_drawn_board_has_its_top_left_square_black_and_a_marker_beside_it() {
        for rows in [8, 7] {
            let spec = BoardSpec { rows, ..board() };
            let (width, height, pixels) = board_image(&spec, 40).unwrap();
            assert_eq!((width, height), (12 * 40, (rows + 1) * 40));
            // The middle of the top-left square, and the white margin of the square beside it.
            assert_eq!(pixels[20 * width as usize + 20], 0, "rows {rows}");
            assert_eq!(pixels[2 * width as usize + 42], 255, "rows {rows}");
            // The bottom-left square: black when the number of squares down is odd.
            let bottom = pixels[(height as usize - 20) * width as usize + 20];
            assert_eq!(bottom == 0, (rows + 1) % 2 == 1, "rows {rows}");
        }
    }

    #[test]
    fn the_drawn_board_is_found_whole_and_a_half_of_it_in_part() {
        let spec = board();
        let (width, height, pixels) = board_image(&spec, 40).unwrap();
        // A white margin about the board, as on paper.
        let margin = 40usize;
        let (w, h) = (width as usize + 2 * margin, height as usize + 2 * margin);
        let mut page = vec![255u8; w * h];
        for y in 0..height as usize {
            let row = &pixels[y * width as usize..(y + 1) * width as usize];
            page[(y + margin) * w + margin..(y + margin) * w + margin + width as usize]
                .copy_from_slice(row);
        }
        let whole = Mat::new_rows_cols_with_data(h as i32, w as i32, &page)
            .unwrap()
            .try_clone()
            .unwrap();
        let DetectionOutcome::Found(d) =
            detect(Path::new("page"), &whole, &spec, &spec.charuco.unwrap()).unwrap()
        else {
            panic!("the whole board is not found");
        };
        assert_eq!(d.ids.len(), spec.corner_count());
        // Corner i at the page's ((i mod 11) + 1, (i div 11) + 1) squares from the board's
        // top-left, pixel centres at integer positions: the edge between pixels 39 and 40 is 39.5.
        for (&id, c) in d.ids.iter().zip(&d.corners) {
            let expected = Vector2::new(
                margin as f64 + ((id % 11) + 1) as f64 * 40.0 - 0.5,
                margin as f64 + ((id / 11) + 1) as f64 * 40.0 - 0.5,
            );
            assert!(
                (c - expected).norm() < 0.05,
                "corner {id}: {c:?} vs {expected:?}"
            );
        }
        // The left half of the page only.
        let half = Mat::roi(
            &whole,
            opencv::core::Rect::new(0, 0, w as i32 / 2, h as i32),
        )
        .unwrap()
        .try_clone()
        .unwrap();
        let DetectionOutcome::Found(d) =
            detect(Path::new("page"), &half, &spec, &spec.charuco.unwrap()).unwrap()
        else {
            panic!("half the board is not found");
        };
        assert!(d.ids.iter().all(|id| id % 11 < 6), "{:?}", d.ids);
        assert!(d.ids.len() >= 4 * 8, "{} corners", d.ids.len());
    }
}
