//! Stage 4: checks of identified parameters against measurements they were not fitted to, and
//! the report a person reads.
//!
//! - [`validate`]: the paper's Table 3 (end-effector displacements between poses, measured by
//!   a board on the plate, against the direct model) and Table 4 (the straightness, through
//!   the direct model, of a line the plate followed).
//! - [`html`]: `report.html`, one self-contained page with inline SVG plots.
//! - [`camera`](mod@camera): the report's camera section as pictures (per-view RMS, corner
//!   residuals, projection uncertainty and coverage, cross-validation).

#![warn(missing_docs)]

pub mod camera;
pub mod html;
pub mod validate;
