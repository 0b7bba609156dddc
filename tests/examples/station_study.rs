//! Study: legcal's station fit (`limb_pair`, the Lambert profile) at stations placed on the
//! true limbs of a rendered set, dumped by `benches/study/edge_study.py` (DUMP=stations.json).
//!
//!     cargo run --release -p legcal-tests --example station_study -- SET stations.json
//!
//! Prints the limbs' mean error and the per-bar centre error RMS; SHIFT (px) and RATIO start
//! the fit off the truth; ROWS=1 prints each station on stderr: image, bar, the two limbs'
//! outward errors (px), the normal, θ, σ, the true width and the two limbs' contrasts.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use legcal_limbs::fine::{limb_pair, Photo, StationFit};
use legcal_limbs::Station;
use nalgebra::Vector2;
use std::collections::HashMap;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let set = &args[0];
    let stations: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&args[1]).unwrap()).unwrap();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (shift, ratio) = (env("SHIFT", 0.0), env("RATIO", 1.0));
    let mut images: HashMap<String, (Vec<f32>, usize, usize)> = HashMap::new();
    let mut out = Vec::new();
    let mut per_bar: HashMap<(String, i64), Vec<f64>> = HashMap::new();
    for st in stations.as_array().unwrap() {
        let image = st["image"].as_str().unwrap().to_string();
        let (pixels, w, h) = images.entry(image.clone()).or_insert_with(|| {
            let g = image::open(format!("{set}/{image}")).unwrap().to_luma8();
            let (w, h) = (g.width() as usize, g.height() as usize);
            (g.into_raw().into_iter().map(f32::from).collect(), w, h)
        });
        let p1 = Vector2::new(st["p1"][0].as_f64().unwrap(), st["p1"][1].as_f64().unwrap());
        let n = Vector2::new(
            st["normal"][0].as_f64().unwrap(),
            st["normal"][1].as_f64().unwrap(),
        );
        let d = st["d"].as_f64().unwrap();
        let photo = Photo {
            pixels,
            width: *w,
            height: *h,
            focal_px: 780.0,
        };
        let station = Station {
            s: 0.0,
            centre: p1 + n * (d / 2.0),
            normal: n,
            half_width: d / 2.0,
        };
        let how = StationFit {
            start: Some((shift, ratio * d / 2.0)),
            ..StationFit::default()
        };
        if let Ok(pair) = limb_pair(&photo, &station, &how) {
            let a = (pair.points[0] - p1).dot(&n);
            let b = (pair.points[1] - p1).dot(&n) - d;
            let (e1, e2) = (-a, b);
            out.push((e1, e2));
            per_bar
                .entry((image.clone(), st["bar"].as_i64().unwrap()))
                .or_default()
                .push((e2 - e1) / 2.0);
            if std::env::var("ROWS").is_ok() {
                eprintln!(
                    "{image} {} {:.4} {:.4} {:.4} {:.4} {:.3} {:.3} {:.3} {:.1} {:.1}",
                    st["bar"].as_i64().unwrap(),
                    e1,
                    e2,
                    n.x,
                    n.y,
                    pair.theta,
                    pair.sigma,
                    d,
                    pair.limb_contrast[0],
                    pair.limb_contrast[1]
                );
            }
        }
    }
    let n = out.len() as f64;
    let mean = out.iter().map(|o| o.0 + o.1).sum::<f64>() / (2.0 * n);
    let bar_means: Vec<f64> = per_bar
        .values()
        .map(|v| v.iter().sum::<f64>() / v.len() as f64)
        .collect();
    let bar_rms = (bar_means.iter().map(|m| m * m).sum::<f64>() / bar_means.len() as f64).sqrt();
    println!(
        "{} fitted; limb outward mean {mean:+.3} px; per-bar centre RMS {bar_rms:.3} over {} bars",
        out.len(),
        bar_means.len()
    );
}
