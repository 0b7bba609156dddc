//! The limb stage on a rendered dataset against its truth.
//!
//! `cargo run --release -p legcal-tests --example limbs_eval -- DATASET [CAMERA.json] [--axes AXES.json]`
//! (without CAMERA.json, the true intrinsics of `truth.json`: this stage alone). With
//! `--axes`, the bars of that `axes.json` (e.g. written by `legcal legs`, with its second look)
//! are evaluated instead of measuring the photos here.

#![allow(clippy::unwrap_used, clippy::expect_used)] // evaluation code: a failure should stop it loudly

use std::path::PathBuf;

use legcal_dataset::{legs_csv, AxesFile, CameraFile};
use legcal_limbs::SearchRange;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let axes = args.iter().position(|a| a == "--axes").map(|k| {
        let path = PathBuf::from(args.get(k + 1).expect("--axes needs a file"));
        args.drain(k..=k + 1);
        path
    });
    let dataset = PathBuf::from(
        args.first()
            .expect("usage: limbs_eval DATASET [CAMERA.json] [--axes AXES.json]"),
    );
    let camera = match args.get(1) {
        Some(path) => {
            CameraFile::load(&PathBuf::from(path))
                .unwrap()
                .intrinsics()
                .unwrap()
                .camera
        }
        None => legcal_tests::truth_camera(&dataset).unwrap(),
    };
    let report = match axes {
        Some(path) => {
            let rows = legs_csv::load(&dataset.join("legs.csv")).unwrap();
            let (photos, _) = AxesFile::load(&path)
                .unwrap()
                .check(&path, Some(&rows))
                .unwrap();
            legcal_tests::limbs_eval::evaluate_axes(&dataset, &camera, &photos).unwrap()
        }
        None => {
            legcal_tests::limbs_eval::evaluate(&dataset, &camera, &SearchRange::default()).unwrap()
        }
    };
    println!("{}", report.summary());
}
