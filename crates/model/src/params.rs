//! The seven kinematic parameters of the I4 (paper section 2.3).

use serde::{Deserialize, Serialize};

/// Names of the seven parameters, in the order of [`Params::to_array`].
pub const PARAM_NAMES: [&str; 7] = ["H", "q02", "q03", "q04", "S", "D", "L"];

/// The seven parameters `(H, q02, q03, q04, S, D, L)`, all in metres.
///
/// - `h`: half the distance between the two rails (rail 2 sits at `y = 2H`).
/// - `q02, q03, q04`: encoder offsets, `A_j·x_B = q_j + q0_j` (`q01 = 0` by the choice of `O`).
/// - `s`: half the distance between `B1` and `B2` (and between `B3` and `B4`).
/// - `d`: half the offset along `y_B` between the two plate parts.
/// - `l`: length of the equivalent single rods `A_j B_j`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// `H`: half the distance between the two rails (m).
    #[serde(rename = "H")]
    pub h: f64,
    /// Encoder offset of actuator 2 (m).
    pub q02: f64,
    /// Encoder offset of actuator 3 (m).
    pub q03: f64,
    /// Encoder offset of actuator 4 (m).
    pub q04: f64,
    /// `S`: half the distance between `B1` and `B2` (m).
    #[serde(rename = "S")]
    pub s: f64,
    /// `D`: half the offset along `y_B` between the two plate parts (m).
    #[serde(rename = "D")]
    pub d: f64,
    /// `L`: length of the equivalent single rods (m).
    #[serde(rename = "L")]
    pub l: f64,
}

/// A parameter set that no mechanism can have.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter is NaN or infinite.
    #[error("parameter {name} = {value} is not a finite number")]
    NotFinite {
        /// The parameter's name ([`PARAM_NAMES`]).
        name: &'static str,
        /// Its value (m).
        value: f64,
    },
    /// A length that must be positive is not.
    #[error("parameter {name} = {value} m must be positive")]
    NotPositive {
        /// The parameter's name ([`PARAM_NAMES`]).
        name: &'static str,
        /// Its value (m).
        value: f64,
    },
    /// `H = D`: the direct kinematics is singular.
    #[error("H = D = {value} m: the two plate parts would lie on the rails' mid-plane, the direct kinematics is singular")]
    EqualHD {
        /// The common value (m).
        value: f64,
    },
}

impl Params {
    /// The paper's a priori values (Table 2), the design values of its I4.
    pub const PAPER_A_PRIORI: Params = Params {
        h: 0.5000,
        q02: 1.5705,
        q03: 1.2190,
        q04: 2.8700,
        s: 0.1536,
        d: 0.1536,
        l: 1.0010,
    };

    /// The paper's identified values (Table 2).
    pub const PAPER_IDENTIFIED: Params = Params {
        h: 0.4985,
        q02: 1.5675,
        q03: 1.2190,
        q04: 2.7867,
        s: 0.1598,
        d: 0.1602,
        l: 1.0213,
    };

    /// `(H, q02, q03, q04, S, D, L)`, the order of [`PARAM_NAMES`].
    pub fn to_array(&self) -> [f64; 7] {
        [self.h, self.q02, self.q03, self.q04, self.s, self.d, self.l]
    }

    /// Inverse of [`Params::to_array`].
    pub fn from_array(values: [f64; 7]) -> Params {
        let [h, q02, q03, q04, s, d, l] = values;
        Params {
            h,
            q02,
            q03,
            q04,
            s,
            d,
            l,
        }
    }

    /// Encoder offsets `q0_j` of the four actuators (`q01 = 0`).
    pub fn encoder_offsets(&self) -> [f64; 4] {
        [0.0, self.q02, self.q03, self.q04]
    }

    /// `y` coordinate of each actuator's rail in the base frame.
    pub fn rail_y(&self) -> [f64; 4] {
        [0.0, 0.0, 2.0 * self.h, 2.0 * self.h]
    }

    /// Checks that the values can describe a mechanism: finite, `H, S, L > 0`, `H ≠ D`.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, value) in PARAM_NAMES.iter().zip(self.to_array()) {
            if !value.is_finite() {
                return Err(ParamError::NotFinite { name, value });
            }
        }
        for (name, value) in [("H", self.h), ("S", self.s), ("L", self.l)] {
            if value <= 0.0 {
                return Err(ParamError::NotPositive { name, value });
            }
        }
        if (self.h - self.d).abs() < 1e-9 {
            return Err(ParamError::EqualHD { value: self.h });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_uses_the_dataset_keys() {
        let json = serde_json::to_string(&Params::PAPER_IDENTIFIED).unwrap();
        for name in PARAM_NAMES {
            assert!(
                json.contains(&format!("\"{name}\"")),
                "{name} missing in {json}"
            );
        }
    }

    #[test]
    fn array_round_trip() {
        let p = Params::PAPER_IDENTIFIED;
        assert_eq!(Params::from_array(p.to_array()), p);
    }

    #[test]
    fn validate_rejects_non_finite_and_equal_h_d() {
        let mut p = Params::PAPER_A_PRIORI;
        p.l = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(ParamError::NotFinite { name: "L", .. })
        ));
        let mut p = Params::PAPER_A_PRIORI;
        p.d = p.h;
        assert!(matches!(p.validate(), Err(ParamError::EqualHD { .. })));
        assert!(Params::PAPER_IDENTIFIED.validate().is_ok());
    }
}
