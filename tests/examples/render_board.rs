//! Writes one synthetic checkerboard photo to look at: `cargo run -p legcal-tests --example render_board -- OUT.png`

#![allow(clippy::expect_used)] // a throwaway viewer: a failure should stop it loudly
use legcal_synth::board::{board_poses, render, Board, RayMap, Sensor};
fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "board.png".to_string());
    let camera = legcal_tests::lens_camera();
    let board = Board::chessboard(9, 6, 0.03);
    let poses = board_poses(&camera, &board, 30, (0.45, 0.9), 35.0, 7).expect("poses");
    let rays = RayMap::new(&camera, 3);
    let pixels = render(
        &rays,
        &board,
        &poses[0],
        &Sensor {
            blur_sigma_px: 0.7,
            noise_sigma: 2.0,
        },
        1,
    );
    image::GrayImage::from_raw(1024, 768, pixels)
        .expect("size")
        .save(&out)
        .expect("write");
}
