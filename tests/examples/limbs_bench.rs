//! Time of the limb stage on a dataset against the time to decode its photos (the floor).
//!
//! `cargo run --release -p legcal-tests --example limbs_bench -- DATASET CAMERA.json`

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::path::PathBuf;
use std::time::Instant;

use legcal_dataset::{legs_csv, CameraFile, I4Config};
use legcal_limbs::{measure_photo, Prior, SearchRange};
use rayon::prelude::*;

fn main() {
    let dataset = PathBuf::from(
        std::env::args()
            .nth(1)
            .expect("usage: limbs_bench DATASET CAMERA.json"),
    );
    let camera = CameraFile::load(&PathBuf::from(
        std::env::args().nth(2).expect("CAMERA.json"),
    ))
    .unwrap()
    .camera()
    .unwrap();
    let config = I4Config::load(&dataset.join("i4.toml")).unwrap();
    let rows = legs_csv::load(&dataset.join("legs.csv")).unwrap();
    let prior = Prior {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base: config.camera_prior.unwrap().cam_from_base().unwrap(),
    };
    let started = Instant::now();
    let photos: Vec<Vec<f32>> = rows
        .par_iter()
        .map(|r| {
            let grey = image::open(dataset.join(&r.image)).unwrap().to_luma8();
            grey.as_raw().iter().map(|&v| v as f32).collect()
        })
        .collect();
    let decode = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let bars: usize = rows
        .par_iter()
        .zip(&photos)
        .map(|(r, p)| {
            measure_photo(p, &camera, &prior, &r.q, &SearchRange::default())
                .map(|m| m.bars.len())
                .unwrap_or(0)
        })
        .sum();
    let measure = started.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    println!(
        "{} photos, {bars} bars, {threads} threads: decode {decode:.2} s, limb stage {measure:.2} s ({:.0} ms per photo per core), ratio {:.0}",
        rows.len(),
        measure * threads as f64 / rows.len() as f64 * 1e3,
        measure / decode
    );
}
