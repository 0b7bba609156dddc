//! The limb stage on a rendered dataset against its truth.
//!
//! `cargo run --release -p legcal-tests --example limbs_eval -- DATASET [CAMERA.json]`
//! (without CAMERA.json, the true intrinsics of `truth.json`: this stage alone).

#![allow(clippy::unwrap_used, clippy::expect_used)] // evaluation code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::CameraFile;
use legcal_limbs::SearchRange;

fn main() {
    let dataset = PathBuf::from(
        std::env::args()
            .nth(1)
            .expect("usage: limbs_eval DATASET [CAMERA.json]"),
    );
    let camera = match std::env::args().nth(2) {
        Some(path) => CameraFile::load(&PathBuf::from(path))
            .unwrap()
            .camera()
            .unwrap(),
        None => legcal_tests::truth_camera(&dataset).unwrap(),
    };
    let report =
        legcal_tests::limbs_eval::evaluate(&dataset, &camera, &SearchRange::default()).unwrap();
    println!("{}", report.summary());
}
