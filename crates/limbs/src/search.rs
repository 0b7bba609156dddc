//! Coarse to fine search for the bars around their prediction, on the photo's gradient.
//!
//! The score of a bar placed at a set of stations is the gradient across it at its two limbs,
//! of opposite signs: `Σ (∇I(c − w n) − ∇I(c + w n))·n`, whose magnitude is large only where
//! a bar of about that width lies (a single edge scores on one side only). Search order:
//! 1. the whole photo: a shift and a rotation about the image centre of every bar together
//!    (what a camera placement error mostly does);
//! 2. each leg: rotation about the leg's centre, offset across it, the spacing of its two bars
//!    and their width, both bars together, so that one bar cannot be taken for the other;
//! 3. each bar: a small rotation, offset and width of its own.

use nalgebra::{Rotation2, Vector2};

use crate::predict::{BarPrediction, Station};

/// A grey image as `f32`, with its smoothed gradient.
pub struct Gradient {
    pub width: usize,
    pub height: usize,
    /// `(∂x, ∂y)` per pixel, interleaved: a bilinear lookup reads one neighbourhood.
    g: Vec<[f32; 2]>,
}

impl Gradient {
    /// Central differences of the image smoothed by a Gaussian of `sigma` px.
    pub fn new(image: &[f32], width: usize, height: usize, sigma: f64) -> Gradient {
        let smooth = blur(image, width, height, sigma);
        let mut g = vec![[0.0; 2]; width * height];
        for y in 1..height.saturating_sub(1) {
            for x in 1..width - 1 {
                let i = y * width + x;
                g[i] = [
                    0.5 * (smooth[i + 1] - smooth[i - 1]),
                    0.5 * (smooth[i + width] - smooth[i - width]),
                ];
            }
        }
        Gradient { width, height, g }
    }

    /// Gradient at `p` (bilinear), zero outside.
    fn at(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x.floor(), p.y.floor());
        if x < 0.0 || y < 0.0 || x + 1.0 >= self.width as f64 || y + 1.0 >= self.height as f64 {
            return Vector2::zeros();
        }
        let (a, b) = ((p.x - x) as f32, (p.y - y) as f32);
        let i = y as usize * self.width + x as usize;
        let (g00, g10, g01, g11) = (
            self.g[i],
            self.g[i + 1],
            self.g[i + self.width],
            self.g[i + self.width + 1],
        );
        let mix = |k: usize| {
            (1.0 - a) * (1.0 - b) * g00[k]
                + a * (1.0 - b) * g10[k]
                + (1.0 - a) * b * g01[k]
                + a * b * g11[k]
        };
        Vector2::new(mix(0) as f64, mix(1) as f64)
    }

    /// The two-limb score of one station.
    fn station_score(&self, s: &Station) -> f64 {
        let n = s.normal;
        self.at(s.centre - n * s.half_width).dot(&n) - self.at(s.centre + n * s.half_width).dot(&n)
    }
}

fn blur(image: &[f32], width: usize, height: usize, sigma: f64) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil() as usize;
    let kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let d = i as f64 - radius as f64;
            (-(d * d) / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let total: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / total).collect();
    // Separable passes, borders clamped; every pixel sums its taps in kernel order.
    // Along x, row by row: the interior without the clamp.
    let mut across = vec![0.0; width * height];
    for (row, out) in image
        .chunks_exact(width)
        .zip(across.chunks_exact_mut(width))
    {
        for (x, value) in out.iter_mut().enumerate() {
            let mut sum = 0.0;
            if x >= radius && x + radius < width {
                for (w, v) in kernel.iter().zip(&row[x - radius..=x + radius]) {
                    sum += w * v;
                }
            } else {
                for (k, w) in kernel.iter().enumerate() {
                    let i = (x + k).saturating_sub(radius).min(width - 1);
                    sum += w * row[i];
                }
            }
            *value = sum;
        }
    }
    // Along y: whole rows at a time (the same per-pixel order, over contiguous memory).
    let mut out = vec![0.0; width * height];
    for (y, target) in out.chunks_exact_mut(width).enumerate() {
        for (k, w) in kernel.iter().enumerate() {
            let source = (y + k).saturating_sub(radius).min(height - 1);
            let row = &across[source * width..(source + 1) * width];
            for (t, v) in target.iter_mut().zip(row) {
                *t += w * v;
            }
        }
    }
    out
}

/// A rigid motion of the image plane (rotation about `pivot`, then a shift) with an offset
/// along a direction and scalings of the spacing and the widths.
#[derive(Clone, Copy, Debug)]
struct Move {
    pivot: Vector2<f64>,
    angle: f64,
    shift: Vector2<f64>,
    /// Scaling of each station's distance from the pivot along `spacing_dir`.
    spacing: f64,
    spacing_dir: Vector2<f64>,
    width: f64,
}

impl Move {
    fn identity() -> Move {
        Move {
            pivot: Vector2::zeros(),
            angle: 0.0,
            shift: Vector2::zeros(),
            spacing: 1.0,
            spacing_dir: Vector2::x(),
            width: 1.0,
        }
    }

    /// The station moved; `rotation` is the move's (`Rotation2::new(angle)`, computed once by
    /// the caller).
    fn apply(&self, s: &Station, rotation: &Rotation2<f64>) -> Station {
        let mut relative = s.centre - self.pivot;
        let along = relative.dot(&self.spacing_dir);
        relative += self.spacing_dir * (along * (self.spacing - 1.0));
        Station {
            s: s.s,
            centre: self.pivot + rotation * relative + self.shift,
            normal: rotation * s.normal,
            half_width: s.half_width * self.width,
        }
    }
}

fn moved(stations: &[Station], m: &Move) -> Vec<Station> {
    let rotation = Rotation2::new(m.angle);
    stations.iter().map(|s| m.apply(s, &rotation)).collect()
}

impl Gradient {
    /// |Σ station scores| of a bar's stations moved by `m`, every `step`-th station; only the
    /// stations scored are moved (the search evaluates tens of thousands of moves per photo).
    fn moved_score(&self, stations: &[Station], m: &Move, step: usize) -> f64 {
        let rotation = Rotation2::new(m.angle);
        stations
            .iter()
            .step_by(step.max(1))
            .map(|s| self.station_score(&m.apply(s, &rotation)))
            .sum::<f64>()
            .abs()
    }
}

/// Search ranges of the coarse stages.
#[derive(Clone, Copy, Debug)]
pub struct SearchRange {
    /// Largest whole-photo shift, px.
    pub shift_px: f64,
    /// Largest whole-photo rotation, degrees.
    pub rotation_deg: f64,
    /// Largest offset of a leg after the whole-photo stage, px.
    pub leg_offset_px: f64,
    /// Largest rotation of a leg, degrees.
    pub leg_rotation_deg: f64,
}

impl Default for SearchRange {
    fn default() -> Self {
        SearchRange {
            shift_px: 90.0,
            rotation_deg: 6.0,
            leg_offset_px: 80.0,
            leg_rotation_deg: 12.0,
        }
    }
}

/// The bars' stations moved to where the photo shows them, in the prediction's order.
pub fn locate(
    gradient: &Gradient,
    broad: &Gradient,
    predicted: &[BarPrediction],
    range: &SearchRange,
    image_centre: Vector2<f64>,
) -> Vec<Vec<Station>> {
    let bars: Vec<&[Station]> = predicted.iter().map(|b| b.stations.as_slice()).collect();
    // 1. The whole photo.
    let total = |g: &Gradient, m: &Move, step: usize| -> f64 {
        bars.iter().map(|s| g.moved_score(s, m, step)).sum()
    };
    let mut best = (f64::NEG_INFINITY, Move::identity());
    let shift_step = 3.0;
    let n_shift = (range.shift_px / shift_step).round() as i64;
    let n_rot = range.rotation_deg.round() as i64;
    for r in -n_rot..=n_rot {
        for i in -n_shift..=n_shift {
            for k in -n_shift..=n_shift {
                let m = Move {
                    pivot: image_centre,
                    angle: (r as f64).to_radians(),
                    shift: Vector2::new(i as f64, k as f64) * shift_step,
                    ..Move::identity()
                };
                let score = total(broad, &m, 6);
                if score > best.0 {
                    best = (score, m);
                }
            }
        }
    }
    // Polish the whole-photo move at 1 px and 0.25°.
    let coarse = best.1;
    for r in -4..=4 {
        for i in -3..=3 {
            for k in -3..=3 {
                let m = Move {
                    angle: coarse.angle + (r as f64 * 0.25).to_radians(),
                    shift: coarse.shift + Vector2::new(i as f64, k as f64),
                    ..coarse
                };
                let score = total(gradient, &m, 3);
                if score > best.0 {
                    best = (score, m);
                }
            }
        }
    }
    let global = best.1;
    let mut placed: Vec<Vec<Station>> = bars.iter().map(|s| moved(s, &global)).collect();

    // 2. Each leg, both bars together: coarse steps on the broad gradient over the whole
    //    range, then fine steps around the best.
    for leg in 0..4 {
        let members: Vec<usize> = (0..predicted.len())
            .filter(|&b| predicted[b].leg == leg && !placed[b].is_empty())
            .collect();
        if members.is_empty() {
            continue;
        }
        let all: Vec<&Station> = members.iter().flat_map(|&b| placed[b].iter()).collect();
        let pivot = all.iter().map(|s| s.centre).sum::<Vector2<f64>>() / all.len() as f64;
        let mean_normal = all.iter().map(|s| s.normal).sum::<Vector2<f64>>();
        if mean_normal.norm() < 1e-9 {
            continue;
        }
        let normal = mean_normal.normalize();
        let leg_score = |g: &Gradient, m: &Move, step: usize| -> f64 {
            members
                .iter()
                .map(|&b| g.moved_score(&placed[b], m, step))
                .sum()
        };
        let make = |angle_deg: f64, offset: f64, spacing: f64, width: f64| Move {
            pivot,
            angle: angle_deg.to_radians(),
            shift: normal * offset,
            spacing,
            spacing_dir: normal,
            width,
        };
        let mut best = (f64::NEG_INFINITY, (0.0, 0.0, 1.0, 1.0));
        let n_off = (range.leg_offset_px / 3.0).round() as i64;
        let n_rot = range.leg_rotation_deg.round() as i64;
        for r in -n_rot..=n_rot {
            for o in -n_off..=n_off {
                for spacing in [0.85, 1.0, 1.15] {
                    for width in [0.8, 1.0, 1.25] {
                        let p = (r as f64, o as f64 * 3.0, spacing, width);
                        let score = leg_score(broad, &make(p.0, p.1, p.2, p.3), 3);
                        if score > best.0 {
                            best = (score, p);
                        }
                    }
                }
            }
        }
        let (r0, o0, _, _) = best.1;
        let mut fine_best = (f64::NEG_INFINITY, Move::identity());
        for r in -4..=4 {
            for o in -4..=4 {
                for spacing in [0.8, 0.88, 0.94, 1.0, 1.06, 1.13, 1.25] {
                    for width in [0.7, 0.8, 0.9, 1.0, 1.1, 1.22, 1.35] {
                        let m = make(r0 + r as f64 * 0.25, o0 + o as f64, spacing, width);
                        let score = leg_score(gradient, &m, 2);
                        if score > fine_best.0 {
                            fine_best = (score, m);
                        }
                    }
                }
            }
        }
        for &b in &members {
            placed[b] = moved(&placed[b], &fine_best.1);
        }
    }

    // 3. Each bar on its own.
    for stations in placed.iter_mut() {
        if stations.is_empty() {
            continue;
        }
        let pivot = stations.iter().map(|s| s.centre).sum::<Vector2<f64>>() / stations.len() as f64;
        let normal = stations
            .iter()
            .map(|s| s.normal)
            .sum::<Vector2<f64>>()
            .normalize();
        let mut best = (f64::NEG_INFINITY, Move::identity());
        for r in -10..=10 {
            for o in -12..=12 {
                for width in [0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15] {
                    let m = Move {
                        pivot,
                        angle: (r as f64 * 0.1).to_radians(),
                        shift: normal * (o as f64 * 0.25),
                        width,
                        ..Move::identity()
                    };
                    let score = gradient.moved_score(stations, &m, 1);
                    if score > best.0 {
                        best = (score, m);
                    }
                }
            }
        }
        *stations = moved(stations, &best.1);
    }
    placed
}
