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
