//! The paper's validation (its section 5): the plate board's displacements between photos
//! against each model's, across the line of sight too, and the straightness of a commanded
//! line; for the prior, the four steps, the refined model and the truth when given.

use legcal_camera::{board_pose, detect_one, BoardSpec, DetectionOutcome};
use legcal_dataset::Photo;
use legcal_lens::Camera;
use legcal_model::Params;
use legcal_report::validate::{
    displacement_gaps, lateral_gaps, straightness, DisplacementTable, LateralTable,
    PlateBoardSighting, Straightness,
};
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

use crate::look::Identified;
use crate::{camera, Inputs, Observer, Stages, Truth};

/// The validation's figures.
#[derive(Clone, Debug, Default)]
pub struct Validation {
    /// The models compared: name, parameters, camera pose (`a priori`, `four steps`,
    /// `refined`, and `truth` when given).
    pub models: Vec<(String, Params, Isometry3<f64>)>,
    /// Where the plate board was found.
    pub sightings: Vec<PlateBoardSighting>,
    /// The displacement gaps, when two sightings or more.
    pub displacements: Option<DisplacementTable>,
    /// The gaps across the line of sight.
    pub lateral: Option<LateralTable>,
    /// The straightness of `straightness.csv`'s line for each model.
    pub straightness: Vec<Option<Straightness>>,
}

/// Validates the prior, the four steps, the refined model (and the truth) on the plate board
/// photos and `straightness.csv`.
pub fn validate(
    inputs: &Inputs,
    camera: &Camera,
    photos: &[Photo],
    identified: &Identified,
    truth: Option<&Truth>,
    stages: &mut Stages,
    observer: &dyn Observer,
) -> Validation {
    let config = &inputs.config;
    let (four, refined) = (&identified.four, &identified.refined);
    let prior_cam_from_base = config
        .camera_prior
        .as_ref()
        .and_then(|c| c.cam_from_base())
        .unwrap_or(four.cam_from_base);
    let mut posed: Vec<(&str, Params, Isometry3<f64>)> = vec![
        ("a priori", config.prior, prior_cam_from_base),
        ("four steps", four.params, four.cam_from_base),
        ("refined", refined.params, refined.cam_from_base),
    ];
    if let Some(Truth {
        params,
        cam_from_base: Some(pose),
    }) = truth
    {
        posed.push(("truth", *params, *pose));
    }
    let models: Vec<(&str, Params)> = posed.iter().map(|(n, p, _)| (*n, *p)).collect();
    let sightings = match &config.plate_board {
        Some(b) => stages.time_infallible(observer, "plate board", || {
            plate_board_sightings(inputs, photos, &camera::board_spec(b), camera, observer)
        }),
        None => Vec::new(),
    };
    Validation {
        displacements: displacement_gaps(&sightings, &models),
        lateral: lateral_gaps(&sightings, &posed),
        straightness: inputs
            .straightness
            .as_deref()
            .map(|rows| straightness(rows, &models))
            .unwrap_or_default(),
        models: posed
            .iter()
            .map(|(n, p, pose)| (n.to_string(), *p, *pose))
            .collect(),
        sightings,
    }
}

/// The plate board's origin in each photo where it is found (in parallel).
fn plate_board_sightings(
    inputs: &Inputs,
    photos: &[Photo],
    board: &BoardSpec,
    camera: &Camera,
    observer: &dyn Observer,
) -> Vec<PlateBoardSighting> {
    observer.begin("plate board", photos.len());
    let sightings: Vec<Option<PlateBoardSighting>> = photos
        .par_iter()
        .map(|photo| {
            let found = match detect_one(&inputs.dataset.join(&photo.image), board) {
                DetectionOutcome::Found(d) => {
                    board_pose(&d, board, camera)
                        .ok()
                        .map(|pose| PlateBoardSighting {
                            image: photo.image.clone(),
                            q: photo.q,
                            origin_in_cam: pose.cam_from_board * Point3::origin(),
                            rms_px: pose.rms_px,
                            origin_covariance: pose.origin_covariance,
                        })
                }
                _ => None,
            };
            observer.step();
            found
        })
        .collect();
    observer.end();
    sightings.into_iter().flatten().collect()
}
