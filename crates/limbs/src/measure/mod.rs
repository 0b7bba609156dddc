//! The per-photo pipeline of [`crate::measure_photo`], stage by stage: predict each bar and
//! find it on the photo's gradient; place the two bars of an edge-on leg where predicted in a
//! second look ([`edge_on`]); each bar's stations clear of the other legs ([`clear`]); the
//! first profile pass, blur and light angle free ([`first`]); the held fits, every clear
//! station with the bar's blur and light angle held ([`held`]); the partner rounds, bars fitted
//! again beside their partners' latest fits ([`partner`]); the limb lines ([`lines`]); and
//! the axes, parallelogram by parallelogram ([`axes`]).

mod axes;
mod clear;
mod edge_on;
mod first;
mod held;
mod lines;
mod partner;

use legcal_lens::Camera;
use legcal_model::Joints;
use nalgebra::Vector2;

use crate::fine::Photo;
use crate::predict::{self, Prior};
use crate::search::{self, SearchRange};
use crate::{LimbsError, PhotoMeasurement, Workspace};

/// [`crate::measure_photo_in`]: one photo (grey levels, row-major) measured with the
/// calibrated camera in the buffers of `workspace`.
pub(crate) fn measure(
    workspace: &mut Workspace,
    pixels: &[f32],
    camera: &Camera,
    prior: &Prior,
    q: &Joints,
    range: &SearchRange,
) -> Result<PhotoMeasurement, LimbsError> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if pixels.len() != w * h {
        return Err(LimbsError::PhotoSize {
            pixels: pixels.len(),
            width: camera.width,
            height: camera.height,
        });
    }
    let predicted = predict::predict(camera, prior, q)?;
    // The search on the photo reduced until its bars are as wide as it is set for; the
    // profile fits on the photo itself.
    workspace
        .gradients
        .update(pixels, w, h, search::reduction(&predicted));
    let centre = Vector2::new(camera.cx, camera.cy);
    let mut located = search::locate(&workspace.gradients, &predicted, range, centre);
    let photo = Photo {
        pixels,
        width: w,
        height: h,
        focal_px: (camera.fx * camera.fy).sqrt(),
    };
    let hides = if prior.refined {
        edge_on::place_hidden_pairs(&predicted, &mut located)
    } else {
        vec![false; predicted.len()]
    };
    let mut out = PhotoMeasurement {
        predicted: predicted.clone(),
        located: located.clone(),
        ..PhotoMeasurement::default()
    };
    let clears = clear::clear_stations_of_all(&predicted, &located, &hides);
    let firsts = first::first_passes(&photo, &clears);
    let mut held = held::held_fits(&photo, &predicted, &located, &clears, &firsts);
    partner::partner_rounds(&photo, &predicted, &hides, &mut held);
    let clear_counts: Vec<usize> = clears.iter().map(Vec::len).collect();
    let lines = lines::limb_lines(
        camera,
        &predicted,
        held,
        &clear_counts,
        workspace.gradients.factor(),
        &mut out.missing,
    );
    axes::axes(&predicted, &lines, prior, &mut out);
    Ok(out)
}
