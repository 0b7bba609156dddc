//! Helpers shared by the end-to-end tests and the accuracy benchmarks.

use legcal_model::{Params, PARAM_NAMES};

/// Per-parameter `found − truth` (m), in the order of [`PARAM_NAMES`].
pub fn errors(found: &Params, truth: &Params) -> [f64; 7] {
    let (f, t) = (found.to_array(), truth.to_array());
    std::array::from_fn(|i| f[i] - t[i])
}

/// Bias, standard deviation and RMS of each parameter's error over trials (m).
#[derive(Clone, Debug)]
pub struct ErrorStats {
    pub bias: [f64; 7],
    pub std: [f64; 7],
    pub rms: [f64; 7],
}

impl ErrorStats {
    pub fn of(errors: &[[f64; 7]]) -> ErrorStats {
        let n = errors.len() as f64;
        let bias: [f64; 7] = std::array::from_fn(|i| errors.iter().map(|e| e[i]).sum::<f64>() / n);
        let std = std::array::from_fn(|i| {
            (errors.iter().map(|e| (e[i] - bias[i]).powi(2)).sum::<f64>() / (n - 1.0).max(1.0))
                .sqrt()
        });
        let rms =
            std::array::from_fn(|i| (errors.iter().map(|e| e[i] * e[i]).sum::<f64>() / n).sqrt());
        ErrorStats { bias, std, rms }
    }

    /// A table in mm, one row per parameter.
    pub fn table_mm(&self, extra: Option<(&str, &[f64; 7])>) -> String {
        let mut text = format!(
            "{:<5} {:>10} {:>10} {:>10}",
            "param", "bias mm", "std mm", "rms mm"
        );
        if let Some((name, _)) = extra {
            text.push_str(&format!(" {name:>14}"));
        }
        text.push('\n');
        for i in 0..7 {
            text.push_str(&format!(
                "{:<5} {:>10.4} {:>10.4} {:>10.4}",
                PARAM_NAMES[i],
                self.bias[i] * 1e3,
                self.std[i] * 1e3,
                self.rms[i] * 1e3
            ));
            if let Some((_, values)) = extra {
                text.push_str(&format!(" {:>14.4}", values[i] * 1e3));
            }
            text.push('\n');
        }
        text
    }
}
pub mod limbs_eval;

/// The camera of the synthetic camera tests: 1024×768, a 3.6 mm lens (fx 780, fy 782 px),
/// barrel distortion k1 = −0.30.
pub fn lens_camera() -> legcal_lens::Camera {
    legcal_lens::Camera::new(
        1024,
        768,
        780.0,
        782.0,
        515.3,
        380.2,
        &[-0.30, 0.10, 0.0005, -0.0003, -0.015],
    )
    .unwrap_or_else(|_| unreachable!("the fixture's intrinsics are valid"))
}

/// The true camera of a rendered dataset (`truth.json`'s `camera`).
pub fn truth_camera(dataset: &std::path::Path) -> Result<legcal_lens::Camera, String> {
    let truth =
        legcal_dataset::TruthFile::load(&dataset.join("truth.json")).map_err(|e| e.to_string())?;
    let c = truth.camera.ok_or("truth.json has no camera")?;
    let number = |k: &str| {
        c[k].as_f64()
            .ok_or(format!("truth.json camera.{k} is not a number"))
    };
    let dist: Vec<f64> = c["dist"]
        .as_array()
        .ok_or("truth.json camera.dist is not a list")?
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    legcal_lens::Camera::new(
        number("width")? as u32,
        number("height")? as u32,
        number("fx")?,
        number("fy")?,
        number("cx")?,
        number("cy")?,
        &dist,
    )
    .map_err(|e| e.to_string())
}
