//! Render time of one 1024×768 leg photo and one board photo of the paper-like preset.
//!
//! `cargo run --release -p legcal-tests --example render_bench -- [REPEATS]`

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark code: a failure should stop it loudly

use std::time::Instant;

use legcal_model::inverse;
use legcal_synth::i4_scene::i4_scene;
use legcal_synth::scene::{render, RayGrid};
use legcal_synth::simulate::{board_scene, Preset};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn main() {
    let repeats: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5);
    let preset = Preset::paper_like();
    let s = &preset.scenario;
    let started = Instant::now();
    let rays = RayGrid::new(&preset.camera);
    let ray_time = started.elapsed().as_secs_f64();
    let q = inverse(&s.truth, &s.nominal_pose).unwrap();
    let cam_from_base = s.cam_from_base().unwrap();
    let scene = i4_scene(
        &s.truth,
        &s.legs,
        &q,
        &s.nominal_pose,
        &cam_from_base,
        &preset.style,
        1,
    );
    let board = board_scene(
        &preset.board,
        &Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.45),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.3, 0.2, 0.1),
        ),
        preset.style.background,
        1,
    );
    for (name, scene) in [("leg photo", &scene), ("board photo", &board)] {
        let started = Instant::now();
        for k in 0..repeats {
            std::hint::black_box(render(scene, &rays, &preset.imaging, k as u64));
        }
        let each = started.elapsed().as_secs_f64() / repeats as f64;
        println!(
            "{name}: {:.3} s per 1024×768 photo on {} threads",
            each,
            rayon::current_num_threads()
        );
    }
    println!("ray grid (once per camera): {ray_time:.3} s");
}
