//! Study: which part of the measured limb lines' error moves the refined parameters.
//!
//!     cargo run --release -p legcal-tests --example limb_components -- DATASET AXES.json CAMERA.json
//!
//! `AXES.json` measured with the true camera `CAMERA.json` (e.g. `legcal run … --camera`), the
//! dataset with `truth.json` and `truth-limbs.json`. Each measured limb's end points are moved
//! so that their distances from the true limb line (px, inwards) keep only one part of the
//! measured error, and the refinement (intrinsics held, widths free) runs from the truth:
//! `true` (no error), `measured` (all of it), `width` (both limbs' mean, as a line along the
//! bar), `centre` (half the limbs' difference at the bar's middle, a shift across), `direction`
//! (the difference's slope along the bar, a turn), `centre-photo` (the centre's shift less its
//! bar's mean over the photos: what a centre shift per bar of the mechanism leaves).

#![allow(clippy::unwrap_used, clippy::expect_used)] // study code: a failure should stop it loudly

use std::collections::BTreeMap;
use std::path::PathBuf;

use legcal_dataset::{legs_csv, AxesFile, CameraFile, I4Config, TruthFile};
use legcal_model::PARAM_NAMES;
use legcal_refine::{refine, Intrinsics, Options, Start};
use legcal_tests::errors;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};

/// One limb's error as a line along the bar: `δ(s) = a + b·s` (px inwards, `s` px along the
/// bar from its middle), with what is needed to move its end points.
struct LimbError {
    /// The true limb's unit normal in the image plane (inwards) and offset: the distance of
    /// `x` is `f·(n·x + c)`.
    n: Vector2<f64>,
    c: f64,
    a: f64,
    b: f64,
    /// Each end's `s`.
    s: [f64; 2],
}

fn main() {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let (dataset, axes_path, camera_path) = (&args[0], &args[1], &args[2]);
    let config = I4Config::load(&dataset.join("i4.toml")).unwrap();
    let truth = TruthFile::load(&dataset.join("truth.json")).unwrap();
    let rows = legs_csv::load(&dataset.join("legs.csv")).unwrap();
    let (photos, _) = AxesFile::load(axes_path)
        .unwrap()
        .check(axes_path, Some(&rows))
        .unwrap();
    let camera = CameraFile::load(camera_path).unwrap();
    let f = camera.intrinsics().unwrap().camera.focal_px();
    let limbs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dataset.join("truth-limbs.json")).unwrap())
            .unwrap();
    let mut true_normals: BTreeMap<(String, usize, i64), Vec<Vector3<f64>>> = BTreeMap::new();
    for p in limbs["photos"].as_array().unwrap() {
        for bar in p["bars"].as_array().unwrap() {
            let key = (
                p["image"].as_str().unwrap().to_string(),
                bar["leg"].as_u64().unwrap() as usize - 1,
                bar["side"].as_i64().unwrap(),
            );
            let normals = bar["limbs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|l| {
                    let v: Vec<f64> = l["normal"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap())
                        .collect();
                    Vector3::new(v[0], v[1], v[2])
                })
                .collect();
            true_normals.insert(key, normals);
        }
    }
    // Each measured bar's limbs' errors, by (photo, bar), the limbs in the truth's order.
    let mut errors_of: BTreeMap<(usize, usize), [Option<LimbError>; 2]> = BTreeMap::new();
    for (p, photo) in photos.iter().enumerate() {
        for (b, bar) in photo.bars.iter().enumerate() {
            let Some(measured) = &bar.limbs else { continue };
            let key = (photo.image.clone(), bar.bar.leg, bar.bar.side.sign() as i64);
            let Some(normals) = true_normals.get(&key) else {
                continue;
            };
            // The bar's direction and middle from its measured end points.
            let ends: Vec<Vector2<f64>> = measured.iter().flat_map(|l| l.ends).collect();
            let middle = ends.iter().sum::<Vector2<f64>>() / ends.len() as f64;
            let mut pair: [Option<LimbError>; 2] = [None, None];
            for limb in measured {
                let (j, m) = normals
                    .iter()
                    .enumerate()
                    .map(|(j, n)| {
                        let n = if n.dot(&limb.normal) < 0.0 { -n } else { *n };
                        (j, n)
                    })
                    .max_by(|a, b| a.1.dot(&limb.normal).total_cmp(&b.1.dot(&limb.normal)))
                    .unwrap();
                let scale = (m.x * m.x + m.y * m.y).sqrt();
                let n = Vector2::new(m.x, m.y) / scale;
                let c = m.z / scale;
                let along = Vector2::new(-n.y, n.x);
                let s = limb.ends.map(|e| f * (e - middle).dot(&along));
                let d = limb.ends.map(|e| f * (n.dot(&e) + c));
                if (s[1] - s[0]).abs() < 1.0 {
                    continue; // a limb measured over less than a pixel: no direction
                }
                let slope = (d[1] - d[0]) / (s[1] - s[0]);
                let err = LimbError {
                    n,
                    c,
                    a: d[0] - slope * s[0],
                    b: slope,
                    s,
                };
                pair[j] = Some(err);
            }
            // Put limb 1's `s` along limb 0's direction.
            if let [Some(l0), Some(l1)] = &mut pair {
                if l0.n.dot(&l1.n) < 0.0 {
                    l1.s = l1.s.map(|s| -s);
                    l1.b = -l1.b;
                }
            }
            errors_of.insert((p, b), pair);
        }
    }
    // Each bar of the mechanism's mean centre shift over the photos.
    let mut centre_sum: BTreeMap<(usize, i64), (f64, f64)> = BTreeMap::new();
    for (&(p, b), pair) in &errors_of {
        if let [Some(l0), Some(l1)] = pair {
            let bar = &photos[p].bars[b].bar;
            let e = centre_sum
                .entry((bar.leg, bar.side.sign() as i64))
                .or_default();
            e.0 += (l0.a - l1.a) / 2.0;
            e.1 += 1.0;
        }
    }
    for ((leg, side), (sum, n)) in &centre_sum {
        println!(
            "leg {} side {:+}: mean centre shift {:+.3} px over {n} photos",
            leg + 1,
            side,
            sum / n
        );
    }
    let start = Start {
        params: truth.params,
        cam_from_base: legcal_dataset::truth::isometry_of(&truth.cam_from_base).unwrap(),
    };
    println!(
        "part               {}",
        PARAM_NAMES.map(|n| format!("{n:>8}")).join("")
    );
    // The centre's shift (at the bar's middle) and turn (px per px along), RMS over the bars.
    let (mut shift2, mut turn2, mut count) = (0.0, 0.0, 0.0);
    for [l0, l1] in errors_of.values() {
        if let (Some(l0), Some(l1)) = (l0, l1) {
            shift2 += ((l0.a - l1.a) / 2.0).powi(2);
            turn2 += ((l0.b - l1.b) / 2.0).powi(2);
            count += 1.0;
        }
    }
    let (shift_rms, turn_rms) = ((shift2 / count).sqrt(), (turn2 / count).sqrt());
    println!(
        "centre shift RMS {shift_rms:.3} px, turn RMS {:.4} px per 100 px, over {count} bars",
        turn_rms * 100.0
    );
    // (label, kind, divisor, seed of the draws).
    let mut parts: Vec<(String, &str, f64, u64)> = [
        "true",
        "measured",
        "width",
        "centre",
        "direction",
        "centre-photo",
    ]
    .map(|kind| (kind.to_string(), kind, 1.0, 0))
    .into();
    for k in [3.0, 10.0, 30.0] {
        parts.push((format!("centre+dir/{k}"), "centre+dir", k, 0));
    }
    for seed in 1..=4 {
        for k in [1.0, 3.0, 10.0] {
            let label = if k == 1.0 {
                "random".to_string()
            } else {
                format!("random/{k}")
            };
            parts.push((format!("{label} seed {seed}"), "random", k, seed));
        }
    }
    for (part, kind, divisor, seed) in parts {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut moved = photos.clone();
        for (&(p, b), pair) in &errors_of {
            let draw: [f64; 2] = [
                rng.sample::<f64, _>(rand_distr::StandardNormal) * shift_rms,
                rng.sample::<f64, _>(rand_distr::StandardNormal) * turn_rms,
            ];
            let bar = &photos[p].bars[b].bar;
            let mean = centre_sum
                .get(&(bar.leg, bar.side.sign() as i64))
                .map_or(0.0, |(s, n)| s / n);
            let both = matches!(pair, [Some(_), Some(_)]);
            let (anti_a, anti_b, sym_a, sym_b) = match pair {
                [Some(l0), Some(l1)] => (
                    (l0.a - l1.a) / 2.0,
                    (l0.b - l1.b) / 2.0,
                    (l0.a + l1.a) / 2.0,
                    (l0.b + l1.b) / 2.0,
                ),
                _ => (0.0, 0.0, 0.0, 0.0),
            };
            let limbs = moved[p].bars[b].limbs.as_mut().unwrap();
            for limb in limbs.iter_mut() {
                // Which of the pair this measured limb is: the one whose line it lies on.
                let Some((j, err)) = pair.iter().enumerate().find_map(|(j, e)| {
                    e.as_ref()
                        .filter(|e| {
                            Vector2::new(limb.normal.x, limb.normal.y)
                                .normalize()
                                .dot(&e.n)
                                > 0.9
                        })
                        .map(|e| (j, e))
                }) else {
                    continue;
                };
                let sign = if j == 0 { 1.0 } else { -1.0 };
                for (k, e) in limb.ends.iter_mut().enumerate() {
                    let s = err.s[k];
                    let now = f * (err.n.dot(e) + err.c);
                    let wanted = match kind {
                        "true" => 0.0,
                        "measured" => now,
                        _ if !both => 0.0,
                        "width" => sym_a + sym_b * s,
                        "centre" => sign * anti_a,
                        "direction" => sign * anti_b * s,
                        "centre-photo" => sign * (anti_a - mean),
                        "centre+dir" => sign * (anti_a + anti_b * s) / divisor,
                        "random" => sign * (draw[0] + draw[1] * s) / divisor,
                        _ => unreachable!(),
                    };
                    *e += err.n * ((wanted - now) / f);
                }
                let dir = limb.ends[1] - limb.ends[0];
                let n = Vector2::new(-dir.y, dir.x).normalize();
                let c = -n.dot(&limb.ends[0]);
                // A unit normal, as axes.json's (its covariance is kept as measured).
                let mut normal = Vector3::new(n.x, n.y, c).normalize();
                if normal.dot(&limb.normal) < 0.0 {
                    normal = -normal;
                }
                limb.normal = normal;
            }
        }
        let options = Options::new(config.legs.geometry(), f, Intrinsics::Fixed);
        let line = match refine(&moved, &start, &options) {
            Ok(refined) => errors(&refined.params, &truth.params)
                .map(|e| format!("{:>8.3}", e * 1e3))
                .join(""),
            Err(e) => format!("failed: {e}"),
        };
        println!("{part:<18} {line}");
    }
}
