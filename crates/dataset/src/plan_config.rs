//! `i4.toml`'s `[plan]` section: what `legcal plan` needs beyond the rest of the file, the
//! ranges the robot may be moved through and the camera's image size and focal length
//! (`docs/dataset.md`, `docs/plan.md`). The calibration itself never reads it.

use std::collections::BTreeMap;
use std::path::Path;

use legcal_model::PARAM_NAMES;

use serde::{Deserialize, Serialize};

use crate::{read_text, DatasetError};

/// The `[plan]` section, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanConfig {
    /// `actuator_range`: the lowest and highest encoder reading of each actuator, m.
    pub actuator_range: [[f64; 2]; 4],
    /// `c_a_x`, `c_a_y`, `c_a_z`: the box the plate point `C_a` may be moved through (m, base
    /// frame; `z` negative, below the rails).
    pub c_a_x: [f64; 2],
    /// See `c_a_x`.
    pub c_a_y: [f64; 2],
    /// See `c_a_x`.
    pub c_a_z: [f64; 2],
    /// `delta`: the range of the plate parts' slide `δ`, m.
    pub delta: [f64; 2],
    /// `image_size`: width and height of the leg photos, px (used when no `camera.json` is
    /// given).
    pub image_size: Option<[u32; 2]>,
    /// `focal_px`: the nominal focal length, px (used when no `camera.json` is given).
    pub focal_px: Option<f64>,
    /// `focal_rel_std`: the relative standard deviation of the focal length that the board
    /// calibration will leave, when no `camera.json` is given (default
    /// [`DEFAULT_FOCAL_REL_STD`]).
    #[serde(default = "default_focal_rel_std")]
    pub focal_rel_std: f64,
    /// `principal_std_px`: the same for the principal point, px (default
    /// [`DEFAULT_PRINCIPAL_STD_PX`]).
    #[serde(default = "default_principal_std_px")]
    pub principal_std_px: f64,
    /// `prior_tolerance`: how far each true parameter may be from the prior, m (a table of
    /// half-widths by parameter name; a parameter not named has none). `legcal plan` then
    /// gives the predicted std's range over mechanisms within it beside the prediction at the
    /// prior. In the order of `legcal_model::PARAM_NAMES`.
    #[serde(default)]
    pub prior_tolerance: Option<[f64; 7]>,
}

/// The focal length's relative std a board calibration of 20–30 photos leaves (0.05 %,
/// `docs/dataset.md`).
pub const DEFAULT_FOCAL_REL_STD: f64 = 5e-4;
/// The principal point's std such a calibration leaves, px.
pub const DEFAULT_PRINCIPAL_STD_PX: f64 = 0.5;

fn default_focal_rel_std() -> f64 {
    DEFAULT_FOCAL_REL_STD
}

fn default_principal_std_px() -> f64 {
    DEFAULT_PRINCIPAL_STD_PX
}

/// `prior_tolerance`'s table as an array in the order of [`PARAM_NAMES`]: every name one of
/// them, every value finite and non-negative.
fn tolerance_of(table: &BTreeMap<String, f64>) -> Result<[f64; 7], String> {
    let mut tolerance = [0.0; 7];
    for (name, &value) in table {
        let Some(i) = PARAM_NAMES.iter().position(|p| p == name) else {
            return Err(format!(
                "[plan] prior_tolerance names `{name}`, which is not a parameter (they are {})",
                PARAM_NAMES.join(", ")
            ));
        };
        if !(value >= 0.0 && value.is_finite()) {
            return Err(format!(
                "[plan] prior_tolerance {name} = {value} must be a non-negative length in metres"
            ));
        }
        tolerance[i] = value;
    }
    Ok(tolerance)
}

/// What a `[plan]` section looks like, for the message when keys are missing.
pub const PLAN_EXAMPLE: &str = "\
[plan]                   # what `legcal plan` needs (m, base frame; docs/dataset.md)
actuator_range = [[-1.25, -0.05], [-1.45, -0.30], [-2.55, -1.25], [-2.75, -1.45]]  # q_j low, high
c_a_x = [-0.25, 0.25]    # the box the plate point C_a may move through
c_a_y = [0.12, 0.56]
c_a_z = [-0.95, -0.55]
delta = [-0.10, 0.10]    # the plate parts' slide
image_size = [1024, 768] # px, unless --camera camera.json
focal_px = 780           # px, unless --camera camera.json";

/// The file's `[plan]` table with every key optional, to name all missing ones at once.
#[derive(Deserialize)]
struct RawFile {
    plan: Option<RawPlan>,
}

#[derive(Deserialize)]
struct RawPlan {
    actuator_range: Option<[[f64; 2]; 4]>,
    c_a_x: Option<[f64; 2]>,
    c_a_y: Option<[f64; 2]>,
    c_a_z: Option<[f64; 2]>,
    delta: Option<[f64; 2]>,
    image_size: Option<[u32; 2]>,
    focal_px: Option<f64>,
    focal_rel_std: Option<f64>,
    principal_std_px: Option<f64>,
    prior_tolerance: Option<BTreeMap<String, f64>>,
}

impl PlanConfig {
    /// Reads `[plan]` from `i4.toml`. A missing section or key is [`DatasetError::Invalid`]
    /// naming every key to add, with an example; a range whose low end is not below its high
    /// end, or a non-finite value, names the key.
    pub fn load(path: &Path) -> Result<PlanConfig, DatasetError> {
        let text = read_text(path)?;
        let invalid = |message: String| DatasetError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let raw: RawFile = toml::from_str(&text).map_err(|e| DatasetError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let Some(raw) = raw.plan else {
            return Err(invalid(format!(
                "no [plan] section: `legcal plan` needs the actuator ranges and the workspace; add, with your robot's values:\n{PLAN_EXAMPLE}"
            )));
        };
        let mut missing = Vec::new();
        for (name, present) in [
            ("actuator_range", raw.actuator_range.is_some()),
            ("c_a_x", raw.c_a_x.is_some()),
            ("c_a_y", raw.c_a_y.is_some()),
            ("c_a_z", raw.c_a_z.is_some()),
            ("delta", raw.delta.is_some()),
        ] {
            if !present {
                missing.push(name);
            }
        }
        let (Some(actuator_range), Some(c_a_x), Some(c_a_y), Some(c_a_z), Some(delta)) = (
            raw.actuator_range,
            raw.c_a_x,
            raw.c_a_y,
            raw.c_a_z,
            raw.delta,
        ) else {
            return Err(invalid(format!(
                "[plan] lacks {}; add, with your robot's values:\n{PLAN_EXAMPLE}",
                missing.join(", ")
            )));
        };
        let prior_tolerance = match raw.prior_tolerance {
            None => None,
            Some(table) => Some(tolerance_of(&table).map_err(invalid)?),
        };
        let config = PlanConfig {
            actuator_range,
            c_a_x,
            c_a_y,
            c_a_z,
            delta,
            image_size: raw.image_size,
            focal_px: raw.focal_px,
            focal_rel_std: raw.focal_rel_std.unwrap_or(DEFAULT_FOCAL_REL_STD),
            principal_std_px: raw.principal_std_px.unwrap_or(DEFAULT_PRINCIPAL_STD_PX),
            prior_tolerance,
        };
        config.validate().map_err(invalid)?;
        Ok(config)
    }

    /// `true` when [`PlanConfig::prior_tolerance`] gives some parameter a non-zero tolerance.
    pub fn has_tolerance(&self) -> bool {
        self.prior_tolerance
            .is_some_and(|t| t.iter().any(|&v| v > 0.0))
    }

    fn validate(&self) -> Result<(), String> {
        let range = |name: String, [low, high]: [f64; 2]| -> Result<(), String> {
            if low.is_finite() && high.is_finite() && low < high {
                Ok(())
            } else {
                Err(format!(
                    "[plan] {name} = [{low}, {high}] must be a range [low, high] in metres with low < high"
                ))
            }
        };
        for (j, r) in self.actuator_range.iter().enumerate() {
            range(format!("actuator_range[{j}] (actuator {})", j + 1), *r)?;
        }
        range("c_a_x".into(), self.c_a_x)?;
        range("c_a_y".into(), self.c_a_y)?;
        range("c_a_z".into(), self.c_a_z)?;
        range("delta".into(), self.delta)?;
        if !(self.c_a_z[1] < 0.0) {
            return Err(format!(
                "[plan] c_a_z = {:?}: the plate is below the rails (z < 0)",
                self.c_a_z
            ));
        }
        if let Some(f) = self.focal_px {
            if !(f > 0.0 && f.is_finite()) {
                return Err(format!(
                    "[plan] focal_px = {f} must be a positive number of pixels"
                ));
            }
        }
        if let Some([w, h]) = self.image_size {
            if w < 16 || h < 16 {
                return Err(format!("[plan] image_size = [{w}, {h}] px is too small"));
            }
        }
        for (name, v) in [
            ("focal_rel_std", self.focal_rel_std),
            ("principal_std_px", self.principal_std_px),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("[plan] {name} = {v} must be a non-negative number"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<PlanConfig, DatasetError> {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("i4.toml");
        std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
        PlanConfig::load(&path)
    }

    #[test]
    fn a_missing_section_or_key_is_named_with_an_example() {
        let error = load("[prior]\nH = 0.5\n").unwrap_err().to_string();
        assert!(
            error.contains("no [plan] section") && error.contains("actuator_range"),
            "{error}"
        );
        let error = load("[plan]\nc_a_x = [-0.2, 0.2]\n")
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("lacks actuator_range, c_a_y, c_a_z, delta"),
            "{error}"
        );
    }

    #[test]
    fn the_example_reads_and_an_empty_range_is_refused() {
        let config = load(PLAN_EXAMPLE).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(config.focal_px, Some(780.0));
        assert_eq!(config.focal_rel_std, DEFAULT_FOCAL_REL_STD);
        let text = PLAN_EXAMPLE.replace("c_a_y = [0.12, 0.56]", "c_a_y = [0.56, 0.12]");
        let error = load(&text).unwrap_err().to_string();
        assert!(error.contains("c_a_y"), "{error}");
    }

    #[test]
    fn the_prior_tolerance_is_read_by_name_and_checked() {
        let config = load(PLAN_EXAMPLE).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(config.prior_tolerance, None);
        assert!(!config.has_tolerance());
        let text = format!("{PLAN_EXAMPLE}\nprior_tolerance = {{ L = 0.03, H = 0.005 }}\n");
        let config = load(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            config.prior_tolerance,
            Some([0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.03])
        );
        assert!(config.has_tolerance());
        let text = format!("{PLAN_EXAMPLE}\nprior_tolerance = {{ Q04 = 0.1 }}\n");
        let error = load(&text).unwrap_err().to_string();
        assert!(error.contains("`Q04`") && error.contains("q04"), "{error}");
        let text = format!("{PLAN_EXAMPLE}\nprior_tolerance = {{ S = -0.01 }}\n");
        let error = load(&text).unwrap_err().to_string();
        assert!(error.contains("prior_tolerance S = -0.01"), "{error}");
    }
}
