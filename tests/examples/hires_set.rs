//! A high-resolution twin of a rendered dataset: its first N leg photos upscaled (bicubic,
//! Catmull-Rom) by a factor, with every pixel figure of the camera and the truth scaled to
//! match, for timing the limb stage on large photos (`benches/hires.sh`).
//!
//! `cargo run --release -p legcal-tests --example hires_set -- DATASET CAMERA.json OUT WIDTH N`
//!
//! Writes `OUT/` with `i4.toml`, `legs.csv` (the first N rows), `legs/` (the photos at WIDTH
//! px wide, the height in proportion), `truth.json` and `truth-limbs.json` (the camera and the
//! limbs' pixel ends scaled), `straightness.csv` when present, and `OUT/camera.json` (CAMERA
//! scaled). No board photos: the camera is given (`legcal legs --camera`, `legcal run
//! --camera`).
//!
//! A pixel's centre is at its integer coordinate (the renderer's convention) and an upscaling
//! by `s` maps the pixel edges, not the centres, onto each other: `x' = s (x + 0.5) − 0.5`,
//! so `cx`, `cy` and every pixel position move that way and focal lengths and pixel
//! distances scale by `s`. Distortion acts on normalized coordinates: unchanged.

#![allow(clippy::unwrap_used, clippy::expect_used)] // benchmark tooling: a failure should stop it loudly

use std::path::{Path, PathBuf};

use image::imageops::FilterType;
use rayon::prelude::*;
use serde_json::Value;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dataset, camera, out, width, count] = args.as_slice() else {
        panic!("usage: hires_set DATASET CAMERA.json OUT WIDTH N");
    };
    let (dataset, out) = (PathBuf::from(dataset), PathBuf::from(out));
    let width: u32 = width.parse().expect("WIDTH: a number of pixels");
    let count: usize = count.parse().expect("N: a number of photos");
    std::fs::create_dir_all(out.join("legs")).unwrap();

    let mut camera_json: Value =
        serde_json::from_str(&std::fs::read_to_string(camera).unwrap()).unwrap();
    let source_width = camera_json["width"].as_f64().unwrap();
    let source_height = camera_json["height"].as_f64().unwrap();
    let s = width as f64 / source_width;
    let height = (source_height * s).round() as u32;
    scale_camera(&mut camera_json, s, width, height);
    std::fs::write(
        out.join("camera.json"),
        serde_json::to_string_pretty(&camera_json).unwrap(),
    )
    .unwrap();

    let csv = std::fs::read_to_string(dataset.join("legs.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let rows: Vec<&str> = lines.filter(|l| !l.trim().is_empty()).take(count).collect();
    let mut kept = format!("{header}\n");
    for row in &rows {
        kept.push_str(row);
        kept.push('\n');
    }
    std::fs::write(out.join("legs.csv"), kept).unwrap();
    let images: Vec<String> = rows
        .iter()
        .map(|r| r.split(',').next().unwrap().to_string())
        .collect();
    images.par_iter().for_each(|image| {
        let grey = image::open(dataset.join(image)).unwrap().to_luma8();
        assert_eq!(
            (grey.width() as f64, grey.height() as f64),
            (source_width, source_height),
            "{image}: not the camera's size"
        );
        let large = image::imageops::resize(&grey, width, height, FilterType::CatmullRom);
        large.save(out.join(image)).unwrap();
    });

    // i4.toml: the plan's image size and focal length scaled (the rest is metric).
    let config = std::fs::read_to_string(dataset.join("i4.toml")).unwrap();
    let config: String = config
        .lines()
        .map(|line| {
            if line.starts_with("image_size") {
                format!("image_size = [{width}, {height}]")
            } else if let Some(f) = line.strip_prefix("focal_px = ") {
                format!("focal_px = {}", f.trim().parse::<f64>().unwrap() * s)
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(out.join("i4.toml"), config + "\n").unwrap();

    copy_if_present(&dataset, &out, "straightness.csv");
    if let Ok(text) = std::fs::read_to_string(dataset.join("truth.json")) {
        let mut truth: Value = serde_json::from_str(&text).unwrap();
        scale_camera(&mut truth["camera"], s, width, height);
        std::fs::write(
            out.join("truth.json"),
            serde_json::to_string(&truth).unwrap(),
        )
        .unwrap();
    }
    if let Ok(text) = std::fs::read_to_string(dataset.join("truth-limbs.json")) {
        let mut limbs: Value = serde_json::from_str(&text).unwrap();
        let photos = limbs["photos"].as_array_mut().unwrap();
        photos.retain(|p| images.iter().any(|i| p["image"] == i.as_str()));
        for bar in photos
            .iter_mut()
            .flat_map(|p| p["bars"].as_array_mut().unwrap())
        {
            for limb in bar["limbs"].as_array_mut().unwrap() {
                for point in limb["visible_px"]
                    .as_array_mut()
                    .unwrap()
                    .iter_mut()
                    .flat_map(|part| part.as_array_mut().unwrap())
                {
                    for c in point.as_array_mut().unwrap() {
                        *c = (s * (c.as_f64().unwrap() + 0.5) - 0.5).into();
                    }
                }
            }
        }
        std::fs::write(
            out.join("truth-limbs.json"),
            serde_json::to_string(&limbs).unwrap(),
        )
        .unwrap();
    }
    println!(
        "{}: {} photos at {width}×{height} (×{s})",
        out.display(),
        images.len()
    );
}

/// A camera's intrinsics (camera.json or truth.json's `camera`) for photos upscaled by `s`:
/// focal lengths, their std and every `…_px` figure times `s`, the principal point moved as
/// a pixel position, the covariance's focal and principal-point rows and columns times `s`.
fn scale_camera(camera: &mut Value, s: f64, width: u32, height: u32) {
    camera["width"] = width.into();
    camera["height"] = height.into();
    for k in ["fx", "fy"] {
        camera[k] = (camera[k].as_f64().unwrap() * s).into();
    }
    for k in ["cx", "cy"] {
        camera[k] = (s * (camera[k].as_f64().unwrap() + 0.5) - 0.5).into();
    }
    if let Some(std) = camera.get_mut("std") {
        for k in ["fx", "fy", "cx", "cy"] {
            std[k] = (std[k].as_f64().unwrap() * s).into();
        }
    }
    if let Some(Value::Array(rows)) = camera.get_mut("covariance") {
        for (i, row) in rows.iter_mut().enumerate() {
            for (j, v) in row.as_array_mut().unwrap().iter_mut().enumerate() {
                let factor = if i < 4 { s } else { 1.0 } * if j < 4 { s } else { 1.0 };
                *v = (v.as_f64().unwrap() * factor).into();
            }
        }
    }
    scale_px(camera, s);
}

/// Every number under a key ending in `_px`, anywhere in `value`, times `s`.
fn scale_px(value: &mut Value, s: f64) {
    match value {
        Value::Object(map) => {
            for (k, v) in map.iter_mut() {
                if k.ends_with("_px") {
                    if let Some(x) = v.as_f64() {
                        *v = (x * s).into();
                    }
                } else {
                    scale_px(v, s);
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(|v| scale_px(v, s)),
        _ => {}
    }
}

fn copy_if_present(from: &Path, to: &Path, name: &str) {
    if from.join(name).exists() {
        std::fs::copy(from.join(name), to.join(name)).unwrap();
    }
}
