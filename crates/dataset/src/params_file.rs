//! `i4-params.json`: the identified parameters, their standard deviations, the prior, the
//! camera pose in the base frame, and the residual summary.

use legcal_model::Params;
use serde::{Deserialize, Serialize};

/// Which tool, version and command line wrote a result file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ToolStamp {
    /// The program (`legcal` for this one).
    pub name: String,
    /// Its version.
    pub version: String,
    /// The command line that made the file, arguments with blanks quoted.
    pub command_line: String,
}

impl ToolStamp {
    /// The stamp of this process: `legcal`, the crate version, and the arguments it was run with
    /// (the program path shown as `legcal`, so the line reads the same however it was started).
    pub fn of_this_process() -> ToolStamp {
        ToolStamp {
            name: "legcal".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            command_line: std::iter::once("legcal".to_string())
                .chain(std::env::args().skip(1))
                .map(|a| {
                    if a.contains(char::is_whitespace) {
                        format!("'{a}'")
                    } else {
                        a
                    }
                })
                .collect::<Vec<_>>()
                .join(" "),
        }
    }
}

/// The content of `i4-params.json`; `R` is the type of its `residuals` (the pipeline's typed
/// record; any JSON by default, for a reader that needs only the parameters).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ParamsFile<R = serde_json::Value> {
    /// The identified parameters `H, q02, q03, q04, S, D, L` (m).
    pub params: Params,
    /// Standard deviations (m); `null` when the inputs carried no covariance to propagate.
    pub std: Option<Params>,
    /// `i4.toml`'s `[prior]` (m).
    pub prior: Params,
    /// The identified camera pose, 4×4 row-major: base frame → camera frame
    /// (`p_in_cam = cam_from_base · p_in_base`, m).
    pub cam_from_base: [[f64; 4]; 4],
    /// Which estimate `params` is: `four_step` (`legcal identify`) or `refined` (`legcal run`).
    pub method: String,
    /// Per-step residuals and solver reports, validation, warnings and failed gates.
    pub residuals: R,
    /// Which program, version and command line wrote the file.
    pub tool: ToolStamp,
}

impl<R: Serialize> ParamsFile<R> {
    /// The file's JSON text, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}
