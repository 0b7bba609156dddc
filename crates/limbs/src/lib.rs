//! Limb edges of every bar in a leg photo, and the bars' axes in the camera frame.
//!
//! Per photo ([`measure_photo`]): predict each bar from the prior ([`predict`]), find the bars
//! on the photo's gradient, coarse to fine ([`search`]), fit the intensity profile across each
//! bar at every station for sub-pixel limb points ([`profile`], [`fine`]), fit each limb's
//! plane through the optical centre in undistorted coordinates, and turn each parallelogram's
//! limb planes into its bars' axes ([`axis`]). The per-photo stages are the private `measure`
//! module, one file each. The method: `docs/math/limbs.md`.
#![warn(missing_docs)]

pub mod axis;
pub mod fine;
mod measure;
pub mod overlay;
pub mod predict;
pub mod profile;
mod robust;
pub mod search;

use legcal_lens::Camera;
use legcal_model::{Bar, Joints, Side};
use nalgebra::{Matrix6, Vector3};

use crate::fine::LimbLine;
pub use crate::predict::{BarPrediction, Prior, Station};
pub use crate::search::SearchRange;

/// Why a photo cannot be measured at all (a bar that is not found is reported in
/// [`PhotoMeasurement::missing`], not as an error).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LimbsError {
    /// The photo's pixel count is not the camera's image size.
    #[error(
        "the photo has {pixels} pixels, the camera {width}×{height}; was it taken by this camera?"
    )]
    PhotoSize {
        /// Pixels in the photo given.
        pixels: usize,
        /// The camera's image width, px.
        width: u32,
        /// The camera's image height, px.
        height: u32,
    },
    /// The prior's direct kinematics has no plate pose for the photo's encoders (the
    /// kinematics' message).
    #[error("the prior kinematics cannot place the plate for these encoders: {0}")]
    PriorUnreachable(String),
}

/// Fewest fitted stations for a bar to count as found.
pub const MIN_STATIONS: usize = 12;
/// Farthest a measured axis may pass from the prior's prediction at the bar's middle, m (the
/// paper's a priori values are up to 83 mm off; depth errors of a bar are ~10 mm).
pub const PRIOR_DISTANCE_M: f64 = 0.2;
/// Largest angle between a measured axis and the prior's, degrees.
pub const PRIOR_ANGLE_DEG: f64 = 12.0;

/// One bar as measured: its axis in the camera frame.
#[derive(Clone, Debug)]
pub struct BarMeasurement {
    /// 0-based leg.
    pub leg: usize,
    /// Which bar of the leg's parallelogram.
    pub side: Side,
    /// The axis's unit direction, camera frame, oriented as the prior's (base → plate).
    pub u: Vector3<f64>,
    /// The axis's point nearest the optical centre, camera frame, m.
    pub point: Vector3<f64>,
    /// Covariance of `(u, point)` (`u` first; unitless and m).
    pub covariance: Matrix6<f64>,
    /// The two limb lines (normals oriented towards the bar).
    pub limbs: [LimbLine; 2],
    /// RMS of the edge points' distances to their limb lines, px.
    pub edge_rms_px: f64,
    /// Edge points both limb lines used.
    pub n_points: usize,
}

impl BarMeasurement {
    /// The bar as `axes.json` holds it: axis, covariance, edge figures and both limb lines.
    pub fn observation(&self) -> legcal_dataset::BarObservation {
        legcal_dataset::BarObservation {
            bar: Bar::new(self.leg, self.side),
            axis_in_cam: legcal_model::Line3 {
                point: nalgebra::Point3::from(self.point),
                dir: self.u,
            },
            cov: Some(self.covariance),
            edge_rms_px: Some(self.edge_rms_px),
            n_points: Some(self.n_points as u64),
            limbs: Some(self.limbs.clone().map(|l| legcal_dataset::LimbObservation {
                normal: l.normal,
                cov: l.covariance,
                ends: l.ends,
                n_points: l.points_used as u64,
                rms_px: l.rms_px,
            })),
        }
    }
}

/// What one photo gave.
#[derive(Clone, Debug, Default)]
pub struct PhotoMeasurement {
    /// The bars measured, leg by leg (the `Plus` bar first).
    pub bars: Vec<BarMeasurement>,
    /// The predicted stations of every bar (for overlays).
    pub predicted: Vec<BarPrediction>,
    /// Where the search placed them (pixels), in the prediction's order; in a second look,
    /// both bars of an edge-on leg where predicted.
    pub located: Vec<Vec<Station>>,
    /// Bars not found: 0-based leg, side and the reason.
    pub missing: Vec<(Bar, String)>,
}

/// The buffers one photo's measurement works in, kept for the next photo (one per thread:
/// rayon's `map_init`): the gradients' 27 MB per 1024×768 grid (a larger photo is reduced to
/// about that for the search: `search::reduction`), which allocated anew take
/// their pages from the system one fault at a time.
#[derive(Default)]
pub struct Workspace {
    gradients: search::Gradients,
}

/// Measures one photo (grey levels, row-major) with the calibrated camera.
pub fn measure_photo(
    pixels: &[f32],
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
    range: &SearchRange,
) -> Result<PhotoMeasurement, LimbsError> {
    measure_photo_in(&mut Workspace::default(), pixels, camera, prior, q, range)
}

/// [`measure_photo`] in the buffers of `workspace` (the stages: the `measure` module).
pub fn measure_photo_in(
    workspace: &mut Workspace,
    pixels: &[f32],
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
    range: &SearchRange,
) -> Result<PhotoMeasurement, LimbsError> {
    measure::measure(workspace, pixels, camera, prior, q, range)
}
