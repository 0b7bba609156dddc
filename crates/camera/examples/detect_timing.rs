//! Where the camera stage's detection time goes: each photo's detector and seconds, one
//! photo at a time (no parallelism, so the seconds are the photo's own).
//!
//! `cargo run --release -p legcal-camera --example detect_timing -- FOLDER COLS ROWS`
//! (`COLS × ROWS` inner corners).

use std::path::PathBuf;
use std::time::Instant;

use legcal_camera::{detect_one, list_images, BoardSpec, DetectionOutcome};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, folder, cols, rows] = args.as_slice() else {
        return Err("usage: detect_timing FOLDER COLS ROWS".into());
    };
    // The square's size does not change the corners found.
    let board = BoardSpec::chessboard(cols.parse()?, rows.parse()?, 1.0);
    let (images, _) = list_images(&PathBuf::from(folder))?;
    let mut total = 0.0;
    for image in &images {
        let start = Instant::now();
        let outcome = detect_one(image, &board);
        let seconds = start.elapsed().as_secs_f64();
        total += seconds;
        let what = match &outcome {
            DetectionOutcome::Found(d) => d.detector.to_string(),
            DetectionOutcome::NotFound { .. } => "not found".to_string(),
            DetectionOutcome::Unreadable { reason, .. } => format!("unreadable: {reason}"),
        };
        println!("{}\t{seconds:.3} s\t{what}", image.display());
    }
    println!("{} photos\t{total:.3} s", images.len());
    Ok(())
}
