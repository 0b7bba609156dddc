//! The I4 parallel robot as the calibration sees it.
//!
//! Four linear actuators on two parallel rails, four legs (articulated parallelograms, modelled
//! as kinematically equivalent single rods of length `L`), and a two-part travelling plate whose
//! parts only translate. Seven parameters `(H, q02, q03, q04, S, D, L)` define the geometry
//! (paper, Renaud et al. 2004, section 2.3).
//!
//! - [`Params`]: the seven parameters.
//! - [`kinematics`]: closed-form direct and inverse kinematics in the base frame, with typed
//!   errors for unreachable and singular configurations.
//! - [`legs`]: the two observed bars of each parallelogram, their axes, and the invariants.
//! - [`frames`]: rigid transforms and the camera placement helper.
//!
//! Base frame (paper section 2.3, `docs/conventions.md`): origin `O = A1` at `q1 = 0`, `x_B`
//! along the rails, `z_B` normal to the rail plane pointing away from the plate (the plate is at
//! `z < 0`), `y_B = z_B × x_B`; rail 1 (actuators 1, 2) at `y = 0`, rail 2 (3, 4) at `y = 2H`.
//! Arrays of four hold legs 1..4 at indices 0..3.

#![warn(missing_docs)]

pub mod frames;
pub mod kinematics;
pub mod legs;
mod params;

pub use frames::{cam_from_base_look_at, Line3};
pub use kinematics::{direct, inverse, Joints, KinematicsError, Pose};
pub use legs::{bar_axis, leg_directions, limb_plane_normals, Bar, LegGeometry, Side};
pub use params::{ParamError, Params, PARAM_NAMES};
