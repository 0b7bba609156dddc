//! Coarse to fine search for the bars around their prediction, on the photo's gradient.
//!
//! The score of a bar placed at a set of stations is the gradient across it at its two limbs,
//! of opposite signs: `Σ (∇I(c − w n) − ∇I(c + w n))·n`, whose magnitude is large only where
//! a bar of about that width lies (a single edge scores on one side only). Search order:
//! 1. the whole photo: a shift and a rotation about the image centre of every bar together
//!    (what a camera placement error mostly does);
//! 2. each leg: rotation about the leg's centre, offset across it, the spacing of its two bars
//!    and their width, both bars together, so that one bar cannot be taken for the other (at
//!    the last step each bar's offset is its own, within a few px);
//! 3. each bar: a small rotation, offset and width of its own.
//!
//! The wide stages step over their whole range on a gradient smoothed enough for the steps
//! (σ 5 px for 6 px steps), keep the best few local maxima, and look again around each at
//! half the step on a sharper gradient; the narrow stages step coarse, then fine around the
//! best.
//!
//! Here: the photo's gradients and the bar scores on them; the stages themselves: [`locate`]
//! (`search/locate.rs`).

mod locate;

use nalgebra::{Rotation2, Vector2};

use crate::predict::{BarPrediction, Station};

pub use locate::locate;

/// A grey image as `f32`, with its smoothed gradient.
#[derive(Default)]
pub struct Gradient {
    /// The grid the gradient is stored on, every `step`-th pixel of the image: its width, in
    /// grid points.
    pub width: usize,
    /// The grid's height, in grid points.
    pub height: usize,
    step: usize,
    inv_step: f64,
    /// `(∂x, ∂y)` per grid point, interleaved: a bilinear lookup reads one neighbourhood.
    g: Vec<[f32; 2]>,
}

impl Gradient {
    /// Central differences of the image smoothed by a Gaussian of `sigma` px, kept at every
    /// `step`-th pixel in each direction (a smoothing of σ ≥ 2·step passes nothing the
    /// coarser grid would alias: the Gaussian's response at its Nyquist frequency is below
    /// 1e-3, and the lookups of a 4× smaller gradient stay in cache).
    #[cfg(test)]
    fn new(image: &[f32], width: usize, height: usize, sigma: f64, step: usize) -> Gradient {
        let mut scratch = Scratch::default();
        blur(image, width, height, sigma, &mut scratch);
        let (w, h) = every_step(&scratch.smooth, width, height, step, &mut scratch.half);
        let mut gradient = Gradient::default();
        gradient.differentiate(&scratch.half, w, h, step);
        gradient
    }

    /// The gradient of another image on the full grid, in the buffers of this one (and
    /// `scratch`'s).
    fn update(
        &mut self,
        image: &[f32],
        width: usize,
        height: usize,
        sigma: f64,
        scratch: &mut Scratch,
    ) {
        blur(image, width, height, sigma, scratch);
        self.differentiate(&scratch.smooth, width, height, 1);
    }

    /// Central differences of `smooth`, a `w`×`h` grid of every `step`-th pixel.
    fn differentiate(&mut self, smooth: &[f32], w: usize, h: usize, step: usize) {
        let g = &mut self.g;
        g.resize(w * h, [0.0; 2]);
        let scale = 0.5 / step as f32;
        // Zero on the border (the old values of the buffer are overwritten everywhere).
        for y in 0..h {
            let row = &mut g[y * w..(y + 1) * w];
            if y == 0 || y + 1 >= h || w < 3 {
                row.fill([0.0; 2]);
                continue;
            }
            row[0] = [0.0; 2];
            row[w - 1] = [0.0; 2];
            for (x, value) in row.iter_mut().enumerate().take(w - 1).skip(1) {
                let i = y * w + x;
                *value = [
                    scale * (smooth[i + 1] - smooth[i - 1]),
                    scale * (smooth[i + w] - smooth[i - w]),
                ];
            }
        }
        (self.width, self.height, self.step) = (w, h, step);
        self.inv_step = 1.0 / step as f64;
    }

    /// Gradient at `p` (image pixels; bilinear on the grid), zero outside: the tests'
    /// reference.
    #[cfg(test)]
    fn at(&self, p: Vector2<f64>) -> Vector2<f64> {
        self.at_cell(p * self.inv_step)
    }

    /// Gradient at `p` in grid cells (bilinear), zero outside. Inlined: the search calls it
    /// some 650 000 times per photo, from points it scales to the grid once (a branch on the
    /// step in here made a lookup on the coarse grid take 115 instructions, not 64).
    #[inline(always)]
    fn at_cell(&self, p: Vector2<f64>) -> Vector2<f64> {
        // Truncation is the floor here (negative coordinates are outside): `floor` itself is a
        // call into libm without SSE 4.1, too dear in this hot lookup.
        if !(p.x >= 0.0 && p.y >= 0.0 && p.x < self.width as f64 && p.y < self.height as f64) {
            return Vector2::zeros();
        }
        let (x, y) = (p.x as u32 as usize, p.y as u32 as usize);
        let (a, b) = (
            (p.x - x as u32 as f64) as f32,
            (p.y - y as u32 as f64) as f32,
        );
        let i = y * self.width + x;
        // The four neighbours within one slice (one bounds check); zero on the last row and
        // column.
        let Some(cell) = self.g.get(i..i + self.width + 2) else {
            return Vector2::zeros();
        };
        if x + 1 >= self.width {
            return Vector2::zeros();
        }
        let (g00, g10, g01, g11) = (cell[0], cell[1], cell[self.width], cell[self.width + 1]);
        let mix = |k: usize| {
            (1.0 - a) * (1.0 - b) * g00[k]
                + a * (1.0 - b) * g10[k]
                + (1.0 - a) * b * g01[k]
                + a * b * g11[k]
        };
        Vector2::new(mix(0) as f64, mix(1) as f64)
    }

    /// The two-limb score of one station (the tests' reference).
    #[cfg(test)]
    fn station_score(&self, s: &Station) -> f64 {
        limb_points(s).iter().map(|(p, v)| self.at(*p).dot(v)).sum()
    }
}

/// A station's two limb points and the normals their gradients are scored along (signed: the
/// score is `∇I(c − w n)·n − ∇I(c + w n)·n`).
fn limb_points(s: &Station) -> [(Vector2<f64>, Vector2<f64>); 2] {
    let reach = s.normal * s.half_width;
    [(s.centre - reach, s.normal), (s.centre + reach, -s.normal)]
}

/// The buffers of [`blur`]: its pass along x and its result; a smoothed image on every
/// second pixel; and the photo reduced for the search ([`reduce`]).
#[derive(Default)]
struct Scratch {
    across: Vec<f32>,
    smooth: Vec<f32>,
    half: Vec<f32>,
    reduced: Vec<f32>,
}

/// The half-width of the bars that the search's steps, ranges and smoothings are set for, px:
/// the narrowest of the sample's (1024×768, 780 px focal length) are 4.1–4.7 px, its widest
/// 5.2 px. Photos whose bars are several times that (a higher resolution, a longer lens) are
/// searched on the photo reduced by [`reduction`], where the bars are again that wide.
pub const SEARCH_HALF_WIDTH_PX: f64 = 4.0;

/// The factor the photo is reduced by for the search ([`Gradients::update`]): the largest
/// whole number that leaves the narrowest bar (the median half-width of its predicted
/// stations) at least [`SEARCH_HALF_WIDTH_PX`] wide; 1 when no bar is predicted in the photo.
///
/// The search finds a bar to a fraction of its width (its last step is 0.25 px on bars of
/// 4–5 px half-width); the profile fits after it read the photo itself at full resolution
/// around each station. On a photo reduced `k` times, the gradients take a `k²`-th of the
/// memory and the time, and the ranges and steps in px keep their meaning (a camera-placement
/// error of a degree moves the bars by the same reduced pixels at any resolution).
pub fn reduction(predicted: &[BarPrediction]) -> usize {
    let narrowest = predicted
        .iter()
        .filter(|b| !b.stations.is_empty())
        .map(|b| {
            let mut widths: Vec<f64> = b.stations.iter().map(|s| s.half_width).collect();
            widths.sort_by(f64::total_cmp);
            widths[widths.len() / 2]
        })
        .fold(f64::INFINITY, f64::min);
    if narrowest.is_finite() {
        ((narrowest / SEARCH_HALF_WIDTH_PX).floor() as usize).max(1)
    } else {
        1
    }
}

/// The mean of every `factor`×`factor` block of a `width`×`height` image (the last
/// `width % factor` columns and `height % factor` rows left out) into `out`, and its size:
/// block `(i, j)`'s centre is the photo's point `factor·(i, j) + (factor − 1)/2`
/// ([`Gradients::grid_point`]).
fn reduce(
    image: &[f32],
    width: usize,
    height: usize,
    factor: usize,
    out: &mut Vec<f32>,
) -> (usize, usize) {
    // `factor` is at most the photo's width and height ([`Gradients::update`]): `w`, `h` ≥ 1.
    let (w, h) = (width / factor, height / factor);
    out.clear();
    out.resize(w * h, 0.0);
    let scale = 1.0 / (factor * factor) as f32;
    for (y, target) in out.chunks_exact_mut(w).enumerate() {
        for row in image.chunks_exact(width).skip(y * factor).take(factor) {
            for (t, block) in target.iter_mut().zip(row.chunks_exact(factor)) {
                *t += block.iter().sum::<f32>();
            }
        }
        target.iter_mut().for_each(|t| *t *= scale);
    }
    (w, h)
}

/// `buffer` at `n` values, its allocation and old values kept: every caller overwrites them all
/// (zeroing the gradients' buffers first was a tenth of their time).
fn sized(buffer: &mut Vec<f32>, n: usize) -> &mut [f32] {
    buffer.resize(n, 0.0);
    buffer
}

/// Every `step`-th pixel of every `step`-th row of a `width`×`height` image, into `out`; the
/// size of that grid.
fn every_step(
    image: &[f32],
    width: usize,
    height: usize,
    step: usize,
    out: &mut Vec<f32>,
) -> (usize, usize) {
    out.clear();
    // Row by row: fewer instructions a pixel than one flattened iterator over all rows.
    for row in image.chunks_exact(width).step_by(step) {
        out.extend(row.iter().step_by(step));
    }
    (width.div_ceil(step), height.div_ceil(step))
}

/// The image smoothed by a Gaussian of `sigma` px, into `scratch.smooth`.
fn blur(image: &[f32], width: usize, height: usize, sigma: f64, scratch: &mut Scratch) {
    let radius = (3.0 * sigma).ceil() as usize;
    let kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let d = i as f64 - radius as f64;
            (-(d * d) / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let total: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / total).collect();
    // Separable passes, borders clamped. The kernel is symmetric: each pixel sums its centre
    // tap, then each pair of taps at ±d (added before the multiplication: half the
    // multiplications). Along x, row by row: the interior a tap pair at a time over all its
    // columns (the same per-pixel order, in a loop the compiler vectorizes); the columns within
    // the radius of the ends with the clamp.
    let end = width.saturating_sub(radius);
    let interior = radius.min(end)..end;
    let centre = kernel[radius];
    let across = sized(&mut scratch.across, width * height);
    for (row, out) in image
        .chunks_exact(width)
        .zip(across.chunks_exact_mut(width))
    {
        if !interior.is_empty() {
            let target = &mut out[interior.clone()];
            for (value, v) in target.iter_mut().zip(&row[interior.clone()]) {
                *value = centre * v;
            }
            for (d, weight) in kernel.iter().enumerate().skip(radius + 1) {
                let d = d - radius;
                let below = &row[interior.start - d..interior.end - d];
                let above = &row[interior.start + d..interior.end + d];
                for ((value, a), b) in target.iter_mut().zip(below).zip(above) {
                    *value += weight * (a + b);
                }
            }
        }
        for x in (0..interior.start).chain(interior.end..width) {
            let clamped = |x: i64| x.clamp(0, width as i64 - 1) as usize;
            let mut sum = centre * row[x];
            for d in 1..=radius as i64 {
                let (a, b) = (row[clamped(x as i64 - d)], row[clamped(x as i64 + d)]);
                sum += kernel[radius + d as usize] * (a + b);
            }
            out[x] = sum;
        }
    }
    // Along y: whole rows at a time (the same per-pixel order, over contiguous memory).
    let out = sized(&mut scratch.smooth, width * height);
    let line = |y: i64| {
        let y = y.clamp(0, height as i64 - 1) as usize;
        &across[y * width..(y + 1) * width]
    };
    for (y, target) in out.chunks_exact_mut(width).enumerate() {
        for (t, v) in target.iter_mut().zip(line(y as i64)) {
            *t = centre * v;
        }
        for (d, weight) in kernel.iter().enumerate().skip(radius + 1) {
            let d = (d - radius) as i64;
            let (below, above) = (line(y as i64 - d), line(y as i64 + d));
            for ((t, a), b) in target.iter_mut().zip(below).zip(above) {
                *t += weight * (a + b);
            }
        }
    }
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
    /// |Σ station scores| of a bar's stations moved by `m`, every `step`-th station: the score
    /// the search's shortcuts ([`Gradient::offset_scores`], the shifted scores) are tested
    /// against.
    #[cfg(test)]
    fn moved_score(&self, stations: &[Station], m: &Move, step: usize) -> f64 {
        let rotation = Rotation2::new(m.angle);
        stations
            .iter()
            .step_by(step.max(1))
            .map(|s| self.station_score(&m.apply(s, &rotation)))
            .sum::<f64>()
            .abs()
    }

    /// The bar score (|Σ station scores|) of the stations moved by `m` and then by each of
    /// `offsets` along `direction`, at every `step`-th station: each station moved once for
    /// all the offsets.
    fn offset_scores(
        &self,
        stations: &[Station],
        m: &Move,
        step: usize,
        direction: Vector2<f64>,
        offsets: &[f64],
    ) -> Vec<f64> {
        let mut sums = vec![0.0; offsets.len()];
        let rotation = Rotation2::new(m.angle);
        // In grid cells (the step a power of two: the same values as the points' own).
        let (scale, direction) = (self.inv_step, direction * self.inv_step);
        for s in stations.iter().step_by(step.max(1)) {
            for (p, v) in limb_points(&m.apply(s, &rotation)) {
                let p = p * scale;
                for (sum, o) in sums.iter_mut().zip(offsets) {
                    *sum += self.at_cell(p + direction * *o).dot(&v);
                }
            }
        }
        sums.iter().map(|s| s.abs()).collect()
    }
}

/// A gradient split by the phase of its grid points modulo `cells` in each direction, each
/// phase's `∂x` and `∂y` stored apart with `y` fastest: the whole-photo stage reads a point's
/// shifts by whole multiples of `cells` as contiguous runs (a loop the compiler vectorizes)
/// instead of one bilinear lookup each (that lookup was a tenth of the limb stage's time).
#[derive(Default)]
pub struct Phases {
    cells: usize,
    width: usize,
    height: usize,
    /// Per phase `(x mod cells, y mod cells)`, `x`-phase major: its column count (`y` values)
    /// and where it starts in `dx` and `dy`.
    columns: Vec<usize>,
    starts: Vec<usize>,
    dx: Vec<f32>,
    dy: Vec<f32>,
}

impl Phases {
    /// `gradient`'s grid split by phases modulo `cells`, in the buffers of these.
    fn update(&mut self, gradient: &Gradient, cells: usize) {
        let (w, h) = (gradient.width, gradient.height);
        (self.cells, self.width, self.height) = (cells, w, h);
        self.columns.clear();
        self.starts.clear();
        self.dx.clear();
        self.dy.clear();
        for rx in 0..cells {
            for ry in 0..cells {
                self.starts.push(self.dx.len());
                self.columns.push(h.saturating_sub(ry).div_ceil(cells));
                for x in (rx..w).step_by(cells) {
                    for y in (ry..h).step_by(cells) {
                        let g = gradient.g[y * w + x];
                        self.dx.push(g[0]);
                        self.dy.push(g[1]);
                    }
                }
            }
        }
    }

    /// The run of `len` values from grid point `(x, y)` on in steps of `cells` along `y`:
    /// `(∂x, ∂y)` slices.
    fn run(&self, x: usize, y: usize, len: usize) -> (&[f32], &[f32]) {
        let c = self.cells;
        let phase = (x % c) * c + y % c;
        let at = self.starts[phase] + (x / c) * self.columns[phase] + y / c;
        (&self.dx[at..at + len], &self.dy[at..at + len])
    }

    /// The whole-photo score (see [`ShiftedPoint`]) on the grid these phases split, for
    /// shifts by multiples of their `cells`: each point's shifts along `y` read as contiguous
    /// runs.
    fn shifted_scores(
        &self,
        bars: &[Vec<(Vector2<f64>, Vector2<f64>)>],
        n: usize,
        step: usize,
    ) -> Vec<f64> {
        let side = 2 * n + 1;
        let mut run = vec![0.0f32; side];
        let grid = (self.width, self.height, step, self.cells);
        shifted_sums(bars, n, grid, |point, bar| {
            let ShiftedPoint { x0, y0, wx, wy, .. } = *point;
            let (ks, len) = (point.ks.clone(), point.ks.len());
            for i in point.is.clone() {
                let x = (x0 + (i * self.cells) as i64) as usize;
                let y = (y0 + (ks.start * self.cells) as i64) as usize;
                let [(x00, y00), (x01, y01), (x10, y10), (x11, y11)] =
                    [(0, 0), (0, 1), (1, 0), (1, 1)].map(|(dx, dy)| self.run(x + dx, y + dy, len));
                // All of one length: the loop without bounds checks, vectorized.
                let out = &mut run[..len];
                let [x00, y00, x01, y01, x10, y10, x11, y11] =
                    [x00, y00, x01, y01, x10, y10, x11, y11].map(|r| &r[..len]);
                for (j, o) in out.iter_mut().enumerate() {
                    *o = wx[0] * x00[j]
                        + wy[0] * y00[j]
                        + wx[1] * x01[j]
                        + wy[1] * y01[j]
                        + wx[2] * x10[j]
                        + wy[2] * y10[j]
                        + wx[3] * x11[j]
                        + wy[3] * y11[j];
                }
                for (t, o) in bar[i * side + ks.start..].iter_mut().zip(out.iter()) {
                    *t += *o as f64;
                }
            }
        })
    }
}

impl Gradient {
    /// The whole-photo score (see [`ShiftedPoint`]) for shifts by multiples of `cells` of
    /// this gradient's grid cells, read from the grid directly: for a few shifts (the
    /// whole-photo stage's last step), where splitting the grid by phases would cost more
    /// than it saves.
    fn shifted_scores(
        &self,
        bars: &[Vec<(Vector2<f64>, Vector2<f64>)>],
        n: usize,
        cells: usize,
    ) -> Vec<f64> {
        let side = 2 * n + 1;
        let w = self.width;
        let grid = (self.width, self.height, self.step, cells);
        shifted_sums(bars, n, grid, |point, bar| {
            let ShiftedPoint { x0, y0, wx, wy, .. } = *point;
            for i in point.is.clone() {
                for k in point.ks.clone() {
                    let x = (x0 + (i * cells) as i64) as usize;
                    let y = (y0 + (k * cells) as i64) as usize;
                    let at = y * w + x;
                    let cell = [
                        self.g[at],
                        self.g[at + 1],
                        self.g[at + w],
                        self.g[at + w + 1],
                    ];
                    // `wx`, `wy` are in the order (0, 0), (0, 1), (1, 0), (1, 1) in (x, y).
                    let [g00, g10, g01, g11] = cell;
                    bar[i * side + k] += (wx[0] * g00[0]
                        + wy[0] * g00[1]
                        + wx[1] * g01[0]
                        + wy[1] * g01[1]
                        + wx[2] * g10[0]
                        + wy[2] * g10[1]
                        + wx[3] * g11[0]
                        + wy[3] * g11[1]) as f64;
                }
            }
        })
    }
}

/// The shift `(i − n, k − n)` (in shifts) of the shifted scores' `index` (`i·(2n + 1) + k`).
fn shift_of(index: usize, n: usize) -> Vector2<f64> {
    let side = 2 * n + 1;
    Vector2::new((index / side) as f64, (index % side) as f64) - Vector2::repeat(n as f64)
}

/// One limb point of the whole-photo score `Σ_bars |Σ_limb points g(p + d)·v|`, taken for
/// every shift `d = (i − n, k − n)·cells` grid cells with `i, k` in `0..=2n` (index
/// `i·(2n + 1) + k`, `k` fastest): every shift reads the grid at the same fractions, so the
/// bilinear weights are computed once per point. Its base cell (the grid point below and left
/// of `p` at the first shift), the four neighbours' weights times the normal's components (in
/// the order `(0, 0), (0, 1), (1, 0), (1, 1)` in `(x, y)`), and the shifts `i` and `k` whose
/// cells lie inside the grid (a cell outside, or on the last row or column, adds nothing).
struct ShiftedPoint {
    x0: i64,
    y0: i64,
    wx: [f32; 4],
    wy: [f32; 4],
    is: std::ops::Range<usize>,
    ks: std::ops::Range<usize>,
}

/// The whole-photo scores of `bars` (each bar's limb points `p` in image px and signed normals
/// `v`) for the `(2n + 1)²` shifts on a grid `(width, height, step px, cells per shift)`:
/// `add(point, bar)` adds one point's terms to its bar's sums for the shifts it reaches.
fn shifted_sums(
    bars: &[Vec<(Vector2<f64>, Vector2<f64>)>],
    n: usize,
    (width, height, step, cells): (usize, usize, usize, usize),
    mut add: impl FnMut(&ShiftedPoint, &mut [f64]),
) -> Vec<f64> {
    let side = 2 * n + 1;
    let cells = cells as i64;
    let mut total = vec![0.0; side * side];
    let mut bar = vec![0.0f64; side * side];
    // The shifts whose base cell `z0 + i·cells` lies in `0..=len − 2`.
    let valid = |z0: i64, len: i64| -> std::ops::Range<usize> {
        let first = if z0 >= 0 {
            0
        } else {
            (-z0 + cells - 1) / cells
        };
        let last = if z0 > len - 2 {
            -1
        } else {
            (len - 2 - z0) / cells
        };
        let end = (last + 1).clamp(0, side as i64);
        first.min(end) as usize..end as usize
    };
    for points in bars {
        bar.iter_mut().for_each(|v| *v = 0.0);
        for (p, v) in points {
            let q = p / step as f64 - Vector2::repeat((n as i64 * cells) as f64);
            let (x0, y0) = (q.x.floor(), q.y.floor());
            let (a, b) = ((q.x - x0) as f32, (q.y - y0) as f32);
            let (x0, y0) = (x0 as i64, y0 as i64);
            let (is, ks) = (valid(x0, width as i64), valid(y0, height as i64));
            if is.is_empty() || ks.is_empty() {
                continue;
            }
            let (vx, vy) = (v.x as f32, v.y as f32);
            let weights = [(1.0 - a) * (1.0 - b), (1.0 - a) * b, a * (1.0 - b), a * b];
            let point = ShiftedPoint {
                x0,
                y0,
                wx: weights.map(|w| w * vx),
                wy: weights.map(|w| w * vy),
                is,
                ks,
            };
            add(&point, &mut bar);
        }
        for (t, b) in total.iter_mut().zip(&bar) {
            *t += b.abs();
        }
    }
    total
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

/// The photo's gradients at the three smoothings the search reads, on the photo reduced by
/// [`Gradients::factor`] (the search works on that grid: [`Gradients::to_grid`]).
#[derive(Default)]
pub struct Gradients {
    /// σ 1 px: the last steps.
    pub fine: Gradient,
    /// σ 2.5 px: around the candidates of the wide stages, at 3 px steps.
    pub broad: Gradient,
    /// σ 5 px, on every second pixel: the wide stages' whole ranges, at 6 px steps.
    pub coarse: Gradient,
    /// The coarse one split by phases of its 6-px shifts (3 of its cells).
    coarse_phases: Phases,
    scratch: Scratch,
    /// The photo's pixels per grid point in each direction (0 before the first update).
    factor: usize,
}

impl Gradients {
    /// The gradients of a grey photo (row-major, `width × height` px) at full resolution.
    pub fn new(image: &[f32], width: usize, height: usize) -> Gradients {
        let mut gradients = Gradients::default();
        gradients.update(image, width, height, 1);
        gradients
    }

    /// The photo's pixels per grid point of the gradients, in each direction.
    pub fn factor(&self) -> usize {
        self.factor.max(1)
    }

    /// A point of the photo (px) on the gradients' grid: block `i`'s centre, the photo's
    /// `factor·i + (factor − 1)/2`, at `i`.
    pub fn grid_point(&self, p: Vector2<f64>) -> Vector2<f64> {
        let k = self.factor() as f64;
        (p - Vector2::repeat((k - 1.0) / 2.0)) / k
    }

    /// A point of the gradients' grid on the photo (px): [`Gradients::grid_point`]'s inverse.
    pub fn photo_point(&self, p: Vector2<f64>) -> Vector2<f64> {
        let k = self.factor() as f64;
        p * k + Vector2::repeat((k - 1.0) / 2.0)
    }

    /// A station of the photo on the gradients' grid: its centre at [`Gradients::grid_point`],
    /// its half-width in the grid's pixels.
    pub fn to_grid(&self, s: &Station) -> Station {
        Station {
            centre: self.grid_point(s.centre),
            half_width: s.half_width / self.factor() as f64,
            ..*s
        }
    }

    /// A station on the gradients' grid back on the photo: [`Gradients::to_grid`]'s inverse.
    pub fn from_grid(&self, s: &Station) -> Station {
        Station {
            centre: self.photo_point(s.centre),
            half_width: s.half_width * self.factor() as f64,
            ..*s
        }
    }

    /// The gradients of another photo, reduced by `factor` ([`reduction`]; 1: at full
    /// resolution), in the buffers of these: some 27 MB per 1024×768 grid that a new
    /// allocation would take from the system page by page again (its page faults were 40 % of
    /// the gradients' time).
    ///
    /// The coarse one from the broad one's smoothed image on every second pixel (σ 2.5 px
    /// passes 5e-4 of its Nyquist frequency), smoothed again by σ 2.17 of those pixels: σ 5 px
    /// in all, for a fifth of the taps of smoothing the photo by 5 px directly. All three
    /// smoothings are in the reduced photo's pixels.
    pub fn update(&mut self, image: &[f32], width: usize, height: usize, factor: usize) {
        // Never so far that the grid would be empty.
        let factor = factor.clamp(1, width.min(height).max(1));
        let mut reduced = std::mem::take(&mut self.scratch.reduced);
        let (image, width, height) = if factor == 1 {
            (image, width, height)
        } else {
            let (w, h) = reduce(image, width, height, factor, &mut reduced);
            (&reduced[..], w, h)
        };
        let scratch = &mut self.scratch;
        self.fine.update(image, width, height, 1.0, scratch);
        self.broad.update(image, width, height, 2.5, scratch);
        let mut half = std::mem::take(&mut scratch.half);
        let (w, h) = every_step(&scratch.smooth, width, height, 2, &mut half);
        let extra = (5.0f64.powi(2) - 2.5f64.powi(2)).sqrt() / 2.0;
        blur(&half, w, h, extra, scratch);
        scratch.half = half;
        self.coarse.differentiate(&scratch.smooth, w, h, 2);
        self.coarse_phases.update(&self.coarse, 3);
        self.scratch.reduced = reduced;
        self.factor = factor;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two sums of the same terms in other orders, relative to the largest: the scores' f32
    /// lookups round to ~1e-7 of the terms, whatever a sum that cancels near zero comes to.
    const REORDERED_SUMS: f64 = 1e-6;
    /// The same f64 arithmetic on both sides, relative to the value.
    const SAME_SUMS: f64 = 1e-9;

    /// A `width`×`height` image of 150 grey levels plus `detail(x, y, index)`.
    fn test_image(
        width: usize,
        height: usize,
        detail: impl Fn(f32, f32, usize) -> f32,
    ) -> Vec<f32> {
        (0..width * height)
            .map(|i| 150.0 + detail((i % width) as f32, (i / width) as f32, i))
            .collect()
    }

    /// −80 grey levels within `half_width` of `centre` along a coordinate `d`, else 0.
    fn dark_bar(centre: f32, d: f32, half_width: f32) -> f32 {
        if (d - centre).abs() < half_width {
            -80.0
        } else {
            0.0
        }
    }

    /// Gradients updated in the buffers of another photo's, of another size, are a new
    /// photo's.
    #[test]
    fn reused_buffers_hold_the_new_photo_only() {
        let image = |width: usize, height: usize, seed: usize| -> Vec<f32> {
            (0..width * height)
                .map(|i| ((i * 7919 + seed) % 251) as f32)
                .collect()
        };
        let mut reused = Gradients::new(&image(61, 47, 1), 61, 47);
        for (width, height) in [(40, 33), (61, 47)] {
            let photo = image(width, height, 2);
            reused.update(&photo, width, height, 1);
            let fresh = Gradients::new(&photo, width, height);
            for (a, b) in [
                (&reused.fine, &fresh.fine),
                (&reused.broad, &fresh.broad),
                (&reused.coarse, &fresh.coarse),
            ] {
                assert_eq!((a.width, a.height, a.step), (b.width, b.height, b.step));
                assert!(a.g == b.g, "{width}×{height}: the gradients differ");
            }
            let (a, b) = (&reused.coarse_phases, &fresh.coarse_phases);
            assert!(
                (&a.dx, &a.dy, &a.starts) == (&b.dx, &b.dy, &b.starts),
                "{width}×{height}: the phases differ"
            );
        }
    }

    /// A bar of leg 0 with `half_widths` px at its stations (the other fields are not read).
    fn bar_of_widths(side: legcal_model::Side, half_widths: &[f64]) -> BarPrediction {
        BarPrediction {
            leg: 0,
            side,
            top_in_cam: nalgebra::Point3::origin(),
            u_in_cam: nalgebra::Vector3::z(),
            stations: half_widths
                .iter()
                .enumerate()
                .map(|(k, &half_width)| Station {
                    s: k as f64,
                    centre: Vector2::new(100.0, 10.0 * k as f64),
                    normal: Vector2::x(),
                    half_width,
                })
                .collect(),
        }
    }

    /// The reduction leaves the narrowest bar (by its median station) at least
    /// `SEARCH_HALF_WIDTH_PX` wide, and the sample's bars (4.1–5.2 px) at full resolution.
    #[test]
    fn the_reduction_keeps_the_narrowest_bar_as_wide_as_the_search_is_set_for() {
        use legcal_model::Side::{Minus, Plus};
        let cases: [(&[&[f64]], usize); 6] = [
            (&[&[4.1, 4.6, 5.2], &[4.7, 5.0]], 1),
            (&[&[7.9, 7.9, 7.9]], 1),
            (&[&[16.0, 16.5, 19.0], &[21.0, 22.0]], 4),
            // The narrowest bar decides, not the widest.
            (&[&[9.0, 9.0], &[30.0, 31.0]], 2),
            // A bar's median, not its narrowest end.
            (&[&[1.0, 20.0, 20.5]], 5),
            (&[&[]], 1),
        ];
        for (bars, expected) in cases {
            let predicted: Vec<BarPrediction> = bars
                .iter()
                .zip([Plus, Minus])
                .map(|(widths, side)| bar_of_widths(side, widths))
                .collect();
            assert_eq!(reduction(&predicted), expected, "{bars:?}");
        }
    }

    /// Block means and the grid's coordinates: a block's centre is its grid point, and the
    /// grids' sizes are the photo's over the factor.
    #[test]
    fn the_reduced_grid_is_the_photos_blocks() {
        let (width, height, factor) = (23, 14, 4);
        let image: Vec<f32> = (0..width * height)
            .map(|i| ((i * 7919) % 251) as f32)
            .collect();
        let mut gradients = Gradients::default();
        gradients.update(&image, width, height, factor);
        assert_eq!(gradients.factor(), factor);
        assert_eq!(
            (gradients.fine.width, gradients.fine.height),
            (width / factor, height / factor)
        );
        assert_eq!((gradients.coarse.width, gradients.coarse.height), (3, 2));
        let mut reduced = Vec::new();
        reduce(&image, width, height, factor, &mut reduced);
        for (i, value) in reduced.iter().enumerate() {
            let (bx, by) = (i % (width / factor), i / (width / factor));
            let mut sum = 0.0;
            for y in by * factor..(by + 1) * factor {
                for x in bx * factor..(bx + 1) * factor {
                    sum += image[y * width + x];
                }
            }
            assert!((value - sum / 16.0).abs() < 1e-4, "block {bx}, {by}");
        }
        // Block (2, 1) covers pixels 8–11 and 4–7: its centre (9.5, 5.5) is its grid point.
        let centre = Vector2::new(9.5, 5.5);
        assert!((gradients.grid_point(centre) - Vector2::new(2.0, 1.0)).norm() < 1e-12);
        let s = Station {
            s: 0.3,
            centre: Vector2::new(17.25, -3.5),
            normal: Vector2::y(),
            half_width: 6.0,
        };
        let back = gradients.from_grid(&gradients.to_grid(&s));
        assert!((back.centre - s.centre).norm() < 1e-12 && (back.half_width - 6.0).abs() < 1e-12);
        assert!((gradients.to_grid(&s).half_width - 1.5).abs() < 1e-12);
    }

    /// A leg's two wide bars (18 px half-width) predicted 10 px off and 10 % narrow, found by
    /// the search on the photo reduced four times as at full resolution: each station within
    /// one px of the true centre line either way, one step of the reduced search's last stage
    /// (0.25 of its pixels); the widths within one of its width steps (5 %) of each other.
    #[test]
    fn the_reduced_search_finds_wide_bars_as_the_full_one() {
        use legcal_model::Side::{Minus, Plus};
        let (width, height) = (640, 480);
        let slope: f64 = 0.2;
        let (x0s, half_width): ([f64; 2], f64) = ([250.0, 330.0], 18.0);
        let image = test_image(width, height, |x, y, i| {
            let d = x - slope as f32 * y;
            dark_bar(x0s[0] as f32, d, half_width as f32)
                + dark_bar(x0s[1] as f32, d, half_width as f32)
                + 6.0 * (0.05 * x + 0.03 * y).sin()
                + ((i * 7919) % 13) as f32
                - 6.0
        });
        let normal = Vector2::new(1.0, -slope).normalize();
        let predicted: Vec<BarPrediction> = [Plus, Minus]
            .into_iter()
            .zip(x0s)
            .map(|(side, x0)| {
                let mut bar = bar_of_widths(side, &[]);
                bar.stations = (0..80)
                    .map(|k| {
                        let y = 40.0 + 5.0 * k as f64;
                        Station {
                            s: k as f64,
                            centre: Vector2::new(x0 + 10.0 + slope * y, y),
                            normal,
                            half_width: 0.9 * half_width,
                        }
                    })
                    .collect();
                bar
            })
            .collect();
        assert_eq!(reduction(&predicted), 4);
        let centre = Vector2::new(width as f64 / 2.0, height as f64 / 2.0);
        let located_with = |factor: usize| {
            let mut gradients = Gradients::default();
            gradients.update(&image, width, height, factor);
            locate(&gradients, &predicted, &SearchRange::default(), centre)
        };
        let (reduced, full) = (located_with(4), located_with(1));
        for (b, x0) in x0s.iter().enumerate() {
            assert_eq!(reduced[b].len(), 80);
            for (r, f) in reduced[b].iter().zip(&full[b]) {
                // Across the true centre line `x − slope·y = x0`, px.
                let off = |s: &Station| (s.centre.x - slope * s.centre.y - x0) * normal.x;
                assert!(
                    off(r).abs() <= 1.0 && off(f).abs() <= 1.0,
                    "bar {b} at y {:.0}: {:.2} px reduced, {:.2} px full",
                    r.centre.y,
                    off(r),
                    off(f)
                );
                assert!(
                    (r.half_width / f.half_width - 1.0).abs() <= 0.05,
                    "bar {b}: half-widths {:.2} and {:.2} px",
                    r.half_width,
                    f.half_width
                );
            }
        }
    }

    /// The coarse gradient (smoothed twice, on every second pixel between) against the photo
    /// smoothed by σ 5 px at once, away from the borders.
    #[test]
    fn the_coarse_gradient_is_the_five_pixel_one() {
        let (width, height) = (120, 90);
        // Two bars, a ripple and pixel noise.
        let image = test_image(width, height, |x, y, i| {
            dark_bar(50.0, x + 0.3 * y, 4.0)
                + dark_bar(70.0, y - 0.2 * x, 4.0)
                + 10.0 * (0.4 * x).sin()
                + ((i * 7919) % 29) as f32
        });
        let coarse = Gradients::new(&image, width, height).coarse;
        let direct = Gradient::new(&image, width, height, 5.0, 2);
        let largest = direct
            .g
            .iter()
            .flatten()
            .fold(0.0f32, |m, v| m.max(v.abs()));
        let mut worst = 0.0f32;
        for y in 10..direct.height - 10 {
            for x in 10..direct.width - 10 {
                let (a, b) = (
                    coarse.g[y * direct.width + x],
                    direct.g[y * direct.width + x],
                );
                worst = worst.max((a[0] - b[0]).abs()).max((a[1] - b[1]).abs());
            }
        }
        assert!(
            worst < 0.005 * largest,
            "{worst} against a largest {largest}"
        );
    }

    /// The separable blur against the direct double sum with clamped borders, on images wider
    /// and narrower than the kernel, on the full grid and on every second pixel.
    #[test]
    fn the_blur_is_the_clamped_gaussian_on_its_grid() {
        for (width, height, sigma, step) in [
            (37, 23, 1.0, 1),
            (37, 23, 2.5, 2),
            (41, 30, 5.0, 2),
            (9, 7, 5.0, 1),
            (9, 7, 2.5, 2),
        ] {
            let image: Vec<f32> = (0..width * height)
                .map(|i| ((i * 7919) % 251) as f32 + (i % width) as f32)
                .collect();
            let mut scratch = Scratch::default();
            blur(&image, width, height, sigma, &mut scratch);
            let mut got = Vec::new();
            let (w, h) = every_step(&scratch.smooth, width, height, step, &mut got);
            assert_eq!((w, h), (width.div_ceil(step), height.div_ceil(step)));
            let radius = (3.0 * sigma).ceil() as i64;
            let weight = |d: i64| (-((d * d) as f64) / (2.0 * sigma * sigma)).exp();
            let total: f64 = (-radius..=radius).map(weight).sum();
            for row in 0..h {
                for column in 0..w {
                    let (x, y) = ((column * step) as i64, (row * step) as i64);
                    let mut expected = 0.0;
                    for dy in -radius..=radius {
                        for dx in -radius..=radius {
                            let xx = (x + dx).clamp(0, width as i64 - 1) as usize;
                            let yy = (y + dy).clamp(0, height as i64 - 1) as usize;
                            expected += weight(dx) * weight(dy) / (total * total)
                                * image[yy * width + xx] as f64;
                        }
                    }
                    let value = got[row * w + column] as f64;
                    assert!(
                        (value - expected).abs() < 1e-4 * (1.0 + expected.abs()),
                        "{width}×{height} σ {sigma} step {step} at ({column}, {row}): {value} vs {expected}"
                    );
                }
            }
        }
    }

    /// A leg's coarse grid, its stations moved once for all offsets, gives the scores of the
    /// moves it stands for.
    #[test]
    fn offset_scores_are_the_moved_scores() {
        let (width, height) = (160, 120);
        let image = test_image(width, height, |x, y, _| {
            dark_bar(70.0, x + 0.3 * y, 4.0) + 8.0 * (0.2 * y).cos()
        });
        let gradient = Gradient::new(&image, width, height, 5.0, 2);
        let stations: Vec<Station> = (0..30)
            .map(|k| {
                let y = 5.0 + 4.0 * k as f64;
                Station {
                    s: k as f64,
                    centre: Vector2::new(66.0 - 0.3 * y, y),
                    normal: Vector2::new(1.0, 0.3).normalize(),
                    half_width: 4.4,
                }
            })
            .collect();
        let direction = Vector2::new(1.0, 0.25).normalize();
        // Offsets that take the bar out of the image on both sides.
        let offsets: Vec<f64> = (-14..=14).map(|i| i as f64 * 6.0).collect();
        let m = Move {
            pivot: Vector2::new(60.0, 55.0),
            angle: 0.07,
            spacing: 1.15,
            spacing_dir: direction,
            ..Move::identity()
        };
        let scores = gradient.offset_scores(&stations, &m, 3, direction, &offsets);
        assert!(scores.iter().any(|s| *s > 50.0), "{scores:?}");
        for (score, o) in scores.iter().zip(&offsets) {
            let shifted = Move {
                shift: direction * *o,
                ..m
            };
            let expected = gradient.moved_score(&stations, &shifted, 3);
            assert!(
                (score - expected).abs() <= SAME_SUMS * (1.0 + expected),
                "offset {o}: {score} vs {expected}"
            );
        }
    }

    /// The whole-photo stage's shortcut gives the scores of the moves it stands for.
    #[test]
    fn shifted_scores_are_the_moved_scores() {
        let (width, height) = (160, 120);
        // Two dark bars and a ripple.
        let image = test_image(width, height, |x, y, _| {
            dark_bar(60.0, x + 0.2 * y, 5.0)
                + dark_bar(110.0, x - 0.1 * y, 5.0)
                + 10.0 * (0.3 * x).sin()
        });
        let gradient = Gradient::new(&image, width, height, 5.0, 2);
        let bar = |x0: f64, slope: f64| -> Vec<Station> {
            (0..8)
                .map(|k| {
                    let y = 20.0 + 10.0 * k as f64;
                    let normal = Vector2::new(1.0, slope).normalize();
                    Station {
                        s: k as f64,
                        centre: Vector2::new(x0 - slope * y, y),
                        normal,
                        half_width: 5.3,
                    }
                })
                .collect()
        };
        let bars = [bar(58.0, 0.2), bar(113.0, -0.1)];
        let limbs: Vec<Vec<(Vector2<f64>, Vector2<f64>)>> = bars
            .iter()
            .map(|stations| stations.iter().flat_map(limb_points).collect())
            .collect();
        // Shifts up to ±72 px: out of the image on every side.
        let n = 12;
        let mut phases = Phases::default();
        phases.update(&gradient, 3);
        let scores = phases.shifted_scores(&limbs, n, 2);
        // Read directly from the grid, the same.
        let direct = gradient.shifted_scores(&limbs, n, 3);
        assert!(scores
            .iter()
            .zip(&direct)
            .all(|(a, b)| (a - b).abs() <= SAME_SUMS * (1.0 + a.abs())));
        // And on a full grid, shifts of one pixel (the whole-photo stage's last step).
        let fine = Gradient::new(&image, width, height, 1.0, 1);
        let ones = fine.shifted_scores(&limbs, 3, 1);
        let largest = ones.iter().copied().fold(0.0, f64::max);
        for (index, got) in ones.iter().enumerate() {
            let m = Move {
                shift: Vector2::new((index / 7) as f64 - 3.0, (index % 7) as f64 - 3.0),
                ..Move::identity()
            };
            let expected: f64 = bars.iter().map(|b| fine.moved_score(b, &m, 1)).sum();
            assert!(
                (got - expected).abs() <= REORDERED_SUMS * largest,
                "{index}: {got} vs {expected}"
            );
        }
        // Something to compare: the bars score, and differently under different shifts.
        let highest = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lowest = scores.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            highest > 100.0 && highest > 3.0 * lowest,
            "{lowest}..{highest}"
        );
        for i in 0..=2 * n {
            for k in 0..=2 * n {
                let m = Move {
                    shift: Vector2::new(i as f64 - n as f64, k as f64 - n as f64) * 6.0,
                    ..Move::identity()
                };
                let expected: f64 = bars.iter().map(|b| gradient.moved_score(b, &m, 1)).sum();
                let got = scores[i * (2 * n + 1) + k];
                assert!(
                    (got - expected).abs() <= REORDERED_SUMS * highest,
                    "shift {i}, {k}: {got} vs {expected}"
                );
            }
        }
    }
}
