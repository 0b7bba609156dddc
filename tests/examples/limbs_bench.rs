//! Time of the limb stage on a dataset against the time to decode its photos (the floor).
//!
//! `cargo run --release -p legcal-tests --example limbs_bench -- DATASET CAMERA.json [--one-core N]`
//!
//! With `--one-core N`, only the one-core part, on N photos (every 4th): short enough for
//! `valgrind --tool=callgrind`, whose instruction counts repeat where the timings vary by
//! ±15 % from run to run.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::path::PathBuf;
use std::time::Instant;

use legcal_dataset::{legs_csv, CameraFile, I4Config};
use legcal_limbs::{measure_photo_in, Prior, SearchRange, Workspace};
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
    .intrinsics()
    .unwrap()
    .camera;
    let one_core_only: Option<usize> = match std::env::args().nth(3).as_deref() {
        Some("--one-core") => Some(
            std::env::args()
                .nth(4)
                .and_then(|n| n.parse().ok())
                .expect("--one-core N: a number of photos"),
        ),
        Some(other) => panic!("unknown option {other}: --one-core N"),
        None => None,
    };
    let config = I4Config::load(&dataset.join("i4.toml")).unwrap();
    let rows = legs_csv::load(&dataset.join("legs.csv")).unwrap();
    let prior = Prior {
        params: config.prior,
        legs: config.legs.geometry(),
        cam_from_base: config.camera_prior.unwrap().cam_from_base().unwrap(),
        refined: false,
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
    let sample: Vec<usize> = (0..rows.len())
        .step_by(4)
        .take(one_core_only.unwrap_or(usize::MAX))
        .collect();
    let started = Instant::now();
    let bars: usize = if one_core_only.is_some() {
        0
    } else {
        rows.par_iter()
            .zip(&photos)
            .map_init(Workspace::default, |workspace, (r, p)| {
                measure_photo_in(workspace, p, &camera, &prior, &r.q, &SearchRange::default())
                    .map(|m| m.bars.len())
                    .unwrap_or(0)
            })
            .sum()
    };
    let measure = started.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    // The parts, one photo after another on one core: the gradients, the search, the rest
    // (edge profiles, limb lines, axes).
    let (mut gradients, mut search, mut whole) = (0.0, 0.0, 0.0);
    let (mut pyramid, mut workspace) = (
        legcal_limbs::search::Gradients::default(),
        Workspace::default(),
    );
    for &i in &sample {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let Ok(predicted) = legcal_limbs::predict::predict(&camera, &prior, &rows[i].q) else {
            continue;
        };
        let started = Instant::now();
        let factor = legcal_limbs::search::reduction(&predicted);
        pyramid.update(&photos[i], w, h, factor);
        gradients += started.elapsed().as_secs_f64();
        let started = Instant::now();
        let centre = nalgebra::Vector2::new(camera.cx, camera.cy);
        let _ = legcal_limbs::search::locate(&pyramid, &predicted, &SearchRange::default(), centre);
        search += started.elapsed().as_secs_f64();
        let started = Instant::now();
        let _ = measure_photo_in(
            &mut workspace,
            &photos[i],
            &camera,
            &prior,
            &rows[i].q,
            &SearchRange::default(),
        );
        whole += started.elapsed().as_secs_f64();
    }
    let per = |t: f64| t / sample.len() as f64 * 1e3;
    println!(
        "one core, {} photos: {:.0} ms per photo: gradients {:.0} ms, search {:.0} ms, edges and axes {:.0} ms",
        sample.len(),
        per(whole),
        per(gradients),
        per(search),
        per(whole - gradients - search)
    );
    if one_core_only.is_some() {
        return;
    }
    println!(
        "{} photos, {bars} bars, {threads} threads: decode {decode:.2} s, limb stage {measure:.2} s ({:.0} ms per photo per core), ratio {:.0}",
        rows.len(),
        measure * threads as f64 / rows.len() as f64 * 1e3,
        measure / decode
    );
}
