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
pub mod boards;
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

/// How [`with_limb_lines`] turns true bar axes into measured limb lines.
#[derive(Clone, Copy, Debug)]
pub struct LimbSynthesis {
    /// Focal length that turns normalized units into px.
    pub focal_px: f64,
    /// The radius the limbs are drawn with (the refinement's prior radius may differ).
    pub radius_m: f64,
    /// Every limb seen this far outside the true one (px).
    pub edge_bias_px: f64,
    /// Each bar's limbs pushed outwards by an offset of its own (px): a systematic error of
    /// the apparent widths that differs from bar to bar, as shading, the backdrop and the
    /// bar's material make it: `side_offset_px` on the side +1 bars and `−side_offset_px` on
    /// the side −1 bars, plus `bar_offset_px` times a uniform draw in ±1 (from `rng`, before
    /// the bar's noise, only when positive).
    pub bar_offset_px: f64,
    /// See `bar_offset_px` (px).
    pub side_offset_px: f64,
    /// Each bar's centre line moved across the bar by a uniform draw in ±this (px, from `rng`,
    /// only when positive): both limbs the same way, as a shading the edge model does not know
    /// shifts them.
    pub centre_shift_px: f64,
    /// `f_true = f·(1 + κ)`: the measured normalized coordinates are those of a camera whose
    /// focal length is `1 + κ` times too small.
    pub focal_scale: f64,
    /// Principal point error (px).
    pub principal_shift_px: [f64; 2],
    /// Edge-point noise (px) and points per limb: the covariance given to each limb line.
    pub noise_px: f64,
    /// Whether the noise is drawn (else the lines are exact, with that covariance).
    pub draw_noise: bool,
    pub points: u64,
    /// Half-length of the measured stretch along the bar, m, about the axis point nearest the
    /// optical centre.
    pub half_length_m: f64,
}

/// The photos with each bar's two limb lines added (`limbs`), from the bars' axes in the camera
/// frame (taken as true), as the limb stage would measure them under `synthesis`, with a
/// covariance consistent with the noise drawn. Bars whose limbs cannot be formed are dropped.
pub fn with_limb_lines(
    photos: &[legcal_dataset::Photo],
    synthesis: &LimbSynthesis,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Vec<legcal_dataset::Photo> {
    use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
    use rand::Rng;
    let f = synthesis.focal_px;
    let (kappa, dx, dy) = (
        synthesis.focal_scale,
        synthesis.principal_shift_px[0] / f,
        synthesis.principal_shift_px[1] / f,
    );
    let sigma2 = synthesis.noise_px.powi(2);
    let n = synthesis.points as f64;
    let end_covariance = Matrix2::new(4.0, -2.0, -2.0, 4.0) * (sigma2 / n);
    let noise_factor = end_covariance.cholesky().map(|c| c.l());
    photos
        .iter()
        .map(|photo| {
            let mut photo = photo.clone();
            photo.bars.retain_mut(|bar| {
                let axis = bar.axis_in_cam;
                let Some(normals) =
                    legcal_model::limb_plane_normals(&axis.point, &axis.dir, synthesis.radius_m)
                else {
                    return false;
                };
                let x0 = axis.nearest_to_origin();
                let bar_offset_px = synthesis.side_offset_px * bar.bar.side.sign()
                    + if synthesis.bar_offset_px > 0.0 {
                        rng.gen_range(-synthesis.bar_offset_px..=synthesis.bar_offset_px)
                    } else {
                        0.0
                    };
                let centre_px = if synthesis.centre_shift_px > 0.0 {
                    rng.gen_range(-synthesis.centre_shift_px..=synthesis.centre_shift_px)
                } else {
                    0.0
                };
                let limbs = [0, 1].map(|k| {
                    let normal = normals[k];
                    // Outwards on one limb is inwards on the other: the centre moves.
                    let centre_px = if k == 0 { centre_px } else { -centre_px };
                    // The limb line in the measured coordinates, pushed outwards by the bias.
                    let mut m = Vector3::new(
                        normal.x,
                        normal.y,
                        normal.z * (1.0 + kappa) - normal.x * dx - normal.y * dy,
                    );
                    m /= (m.x * m.x + m.y * m.y).sqrt();
                    m.z += (synthesis.edge_bias_px + bar_offset_px + centre_px) / f;
                    // Ends: the axis stretch's end points seen in the measured coordinates,
                    // projected on the line.
                    let ends = [-1.0, 1.0].map(|s| {
                        let p = x0 + axis.dir * (s * synthesis.half_length_m);
                        let t = Vector2::new(p.x / p.z, p.y / p.z) * (1.0 + kappa)
                            + Vector2::new(dx, dy);
                        let g = m.x * t.x + m.y * t.y + m.z;
                        t - Vector2::new(m.x, m.y) * g
                    });
                    // Noise: the two end distances, then the line through the moved ends.
                    let line_through = |d: [f64; 2]| -> Vector3<f64> {
                        let moved = [0, 1].map(|k| {
                            let e = ends[k] + Vector2::new(m.x, m.y) * (d[k] / f);
                            Vector3::new(e.x, e.y, 1.0)
                        });
                        let mut l = moved[0].cross(&moved[1]).normalize();
                        if l.dot(&m) < 0.0 {
                            l = -l;
                        }
                        l
                    };
                    let draw = match noise_factor {
                        Some(l) if synthesis.draw_noise => {
                            let z = Vector2::new(
                                rng.sample::<f64, _>(rand_distr::StandardNormal),
                                rng.sample::<f64, _>(rand_distr::StandardNormal),
                            );
                            let d = l * z;
                            [d.x, d.y]
                        }
                        _ => [0.0, 0.0],
                    };
                    let measured = line_through(draw);
                    // Covariance of the normal: first order in the two end distances.
                    let h = 1e-4;
                    let columns = [0, 1].map(|k| {
                        let mut plus = draw;
                        plus[k] += h;
                        let mut minus = draw;
                        minus[k] -= h;
                        (line_through(plus) - line_through(minus)) / (2.0 * h)
                    });
                    let j = nalgebra::Matrix3x2::from_columns(&columns);
                    let cov: Matrix3<f64> = j * end_covariance * j.transpose();
                    let scale = (measured.x.powi(2) + measured.y.powi(2)).sqrt();
                    let on_line = ends.map(|e| {
                        let g = (measured.x * e.x + measured.y * e.y + measured.z) / scale;
                        e - Vector2::new(measured.x, measured.y) * (g / scale)
                    });
                    legcal_dataset::LimbObservation {
                        normal: measured,
                        cov,
                        ends: on_line,
                        n_points: synthesis.points,
                        rms_px: synthesis.noise_px,
                    }
                });
                bar.limbs = Some(limbs);
                true
            });
            photo
        })
        .collect()
}
