//! The limb stage on a rendered dataset against its truth.
//!
//! `cargo run --release -p legcal-tests --example limbs_eval -- DATASET [CAMERA.json]`
//! (without CAMERA.json, the true intrinsics of `truth.json`: this stage alone).

#![allow(clippy::unwrap_used, clippy::expect_used)] // evaluation code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::{CameraFile, TruthFile};
use legcal_lens::Camera;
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
        None => {
            let truth = TruthFile::load(&dataset.join("truth.json")).unwrap();
            let c = truth.camera.expect("truth.json has the camera");
            let get = |k: &str| c[k].as_f64().unwrap();
            let dist: Vec<f64> = c["dist"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            Camera::new(
                get("width") as u32,
                get("height") as u32,
                get("fx"),
                get("fy"),
                get("cx"),
                get("cy"),
                &dist,
            )
            .unwrap()
        }
    };
    let report =
        legcal_tests::limbs_eval::evaluate(&dataset, &camera, &SearchRange::default()).unwrap();
    println!("{}", report.summary());
}
