//! The search's three stages, each a coarse-to-fine look over its own moves: the whole photo,
//! each leg, each bar (the order and why: the module root, [`super`]).

use nalgebra::{Rotation2, Vector2};

use crate::predict::{BarPrediction, Station};

use super::{limb_points, moved, shift_of, Gradient, Gradients, Move, SearchRange};

/// The `count` best local maxima of `scores` on a grid of `shape` (row-major, the last
/// dimension fastest), a point being a maximum when no neighbour (in every dimension,
/// diagonals included) scores more.
fn grid_maxima<const D: usize>(shape: [usize; D], scores: &[f64], count: usize) -> Vec<[usize; D]> {
    let index_of = |c: &[usize; D]| c.iter().zip(&shape).fold(0, |i, (c, n)| i * n + c);
    let coordinates = |i| grid_point(shape, i);
    debug_assert_eq!(scores.len(), shape.iter().product::<usize>());
    let mut maxima: Vec<(f64, [usize; D])> = Vec::new();
    for (i, &score) in scores.iter().enumerate() {
        let c = coordinates(i);
        let mut highest = true;
        // Every neighbour: offsets in {−1, 0, 1}^D.
        for code in 0..3usize.pow(D as u32) {
            let mut n = c;
            let mut code = code;
            let mut inside = true;
            for d in 0..D {
                let step = code % 3;
                code /= 3;
                match step {
                    0 if n[d] == 0 => inside = false,
                    0 => n[d] -= 1,
                    2 if n[d] + 1 == shape[d] => inside = false,
                    2 => n[d] += 1,
                    _ => {}
                }
            }
            if inside && n != c && scores[index_of(&n)] > score {
                highest = false;
                break;
            }
        }
        if highest {
            maxima.push((score, c));
        }
    }
    maxima.sort_by(|a, b| b.0.total_cmp(&a.0));
    maxima.into_iter().take(count).map(|m| m.1).collect()
}

/// The coordinates of the `i`-th point of a grid of `shape` (row-major, the last dimension
/// fastest).
fn grid_point<const D: usize>(shape: [usize; D], mut i: usize) -> [usize; D] {
    let mut c = [0; D];
    for d in (0..D).rev() {
        c[d] = i % shape[d];
        i /= shape[d];
    }
    c
}

/// The offset of `offsets` that `score` ranks highest (the last of equal ones), 0 for none.
fn best_offset(offsets: std::ops::RangeInclusive<i32>, score: impl Fn(i32) -> f64) -> i32 {
    offsets
        .map(|o| (score(o), o))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(0, |(_, o)| o)
}

/// Local maxima of the wide stages looked at again.
const CANDIDATES: usize = 8;

/// The best-scoring candidate so far: a later one replaces it only when it scores strictly
/// more (the first of equal ones is kept; a score that is not a number never wins).
struct Best<T> {
    score: f64,
    value: T,
}

impl<T> Best<T> {
    /// `value` until a candidate scores more than −∞.
    fn new(value: T) -> Best<T> {
        Best {
            score: f64::NEG_INFINITY,
            value,
        }
    }

    /// Takes the candidate `value()` if `score` beats the best so far.
    fn offer(&mut self, score: f64, value: impl FnOnce() -> T) {
        if score > self.score {
            *self = Best {
                score,
                value: value(),
            };
        }
    }
}

/// The bars' stations moved to where the photo shows them, in the prediction's order: the
/// whole photo's move for every bar, then each leg's, then each bar's own. The search runs on
/// the gradients' grid (the photo reduced by [`Gradients::factor`]: the stations and the
/// image centre taken there, the ranges and steps in its pixels) and its stations are given
/// back in the photo's pixels.
pub fn locate(
    gradients: &Gradients,
    predicted: &[BarPrediction],
    range: &SearchRange,
    image_centre: Vector2<f64>,
) -> Vec<Vec<Station>> {
    let on_grid: Vec<BarPrediction> = predicted
        .iter()
        .map(|b| BarPrediction {
            stations: b.stations.iter().map(|s| gradients.to_grid(s)).collect(),
            ..b.clone()
        })
        .collect();
    let centre = gradients.grid_point(image_centre);
    locate_on_grid(gradients, &on_grid, range, centre)
        .iter()
        .map(|stations| stations.iter().map(|s| gradients.from_grid(s)).collect())
        .collect()
}

/// [`locate`] on the gradients' grid: `predicted` and `image_centre` in its pixels.
fn locate_on_grid(
    gradients: &Gradients,
    predicted: &[BarPrediction],
    range: &SearchRange,
    image_centre: Vector2<f64>,
) -> Vec<Vec<Station>> {
    let bars: Vec<&[Station]> = predicted.iter().map(|b| b.stations.as_slice()).collect();
    let global = whole_photo(gradients, &bars, range, image_centre);
    let mut placed: Vec<Vec<Station>> = bars.iter().map(|s| moved(s, &global)).collect();
    for leg in 0..4 {
        let Some(frame) = LegFrame::of(predicted, &placed, leg) else {
            continue;
        };
        let stations = leg_stage(gradients, &placed, &frame, range);
        for (&b, stations) in frame.members.iter().zip(stations) {
            placed[b] = stations;
        }
    }
    for stations in placed.iter_mut() {
        if stations.is_empty() {
            continue;
        }
        let frame = BarFrame::of(stations);
        let start = bar_coarse(&gradients.fine, stations, &frame);
        *stations = moved(
            stations,
            &bar_fine(&gradients.fine, stations, &frame, start),
        );
    }
    placed
}

// 1. The whole photo.

/// Every bar's limb points and signed normals at every `step`-th station, moved by `m`: what
/// the shifted scores take.
fn limbs_moved(
    bars: &[&[Station]],
    m: &Move,
    step: usize,
) -> Vec<Vec<(Vector2<f64>, Vector2<f64>)>> {
    let rotation = Rotation2::new(m.angle);
    bars.iter()
        .map(|stations| {
            stations
                .iter()
                .step_by(step)
                .flat_map(|s| limb_points(&m.apply(s, &rotation)))
                .collect()
        })
        .collect()
}

/// The whole photo's grid over its range: rotations about the image centre `pivot` at 1°
/// (`±n_rot`) and shifts at 6 px (`±n_shift` in each direction).
struct WholeGrid {
    pivot: Vector2<f64>,
    n_shift: usize,
    n_rot: usize,
}

impl WholeGrid {
    fn new(range: &SearchRange, pivot: Vector2<f64>) -> WholeGrid {
        WholeGrid {
            pivot,
            n_shift: (range.shift_px / 6.0).round().max(0.0) as usize,
            n_rot: range.rotation_deg.round().max(0.0) as usize,
        }
    }

    /// `[rotations, shifts along x, shifts along y]`.
    fn shape(&self) -> [usize; 3] {
        [
            2 * self.n_rot + 1,
            2 * self.n_shift + 1,
            2 * self.n_shift + 1,
        ]
    }

    /// The rotation (degrees) and shift (px) of a grid point.
    fn at(&self, [r, i, k]: [usize; 3]) -> (f64, Vector2<f64>) {
        let (n_rot, n_shift) = (self.n_rot as f64, self.n_shift as f64);
        (
            r as f64 - n_rot,
            Vector2::new(i as f64 - n_shift, k as f64 - n_shift) * 6.0,
        )
    }

    /// Every bar rotated by `angle_deg` about the pivot, then shifted by `shift` px.
    fn whole(&self, angle_deg: f64, shift: Vector2<f64>) -> Move {
        Move {
            pivot: self.pivot,
            angle: angle_deg.to_radians(),
            shift,
            ..Move::identity()
        }
    }
}

/// The whole photo's move of every bar: 6 px and 1° over the range on the coarse gradient,
/// every 12th station; 3 px and 0.5° around the best maxima on the broad one, every 6th; 1 px
/// and 0.25° around the best on the fine one, every 6th (stage 2 places each leg again).
fn whole_photo(
    gradients: &Gradients,
    bars: &[&[Station]],
    range: &SearchRange,
    image_centre: Vector2<f64>,
) -> Move {
    let grid = WholeGrid::new(range, image_centre);
    let scores = whole_coarse(gradients, bars, &grid);
    let coarse_best = whole_broad(&gradients.broad, bars, &grid, &scores);
    whole_fine(&gradients.fine, bars, coarse_best)
}

/// The whole grid's scores, each rotation's shifts at once: whole grid cells of the coarse
/// gradient.
fn whole_coarse(gradients: &Gradients, bars: &[&[Station]], grid: &WholeGrid) -> Vec<f64> {
    let shape = grid.shape();
    let mut scores = Vec::with_capacity(shape.iter().product());
    for r in 0..shape[0] {
        let limbs = limbs_moved(
            bars,
            &grid.whole(r as f64 - grid.n_rot as f64, Vector2::zeros()),
            12,
        );
        scores.extend(gradients.coarse_phases.shifted_scores(
            &limbs,
            grid.n_shift,
            gradients.coarse.step,
        ));
    }
    scores
}

/// The best move around the grid's best maxima, each rotation's 3-px shifts at once (3 cells
/// of the broad gradient).
fn whole_broad(broad: &Gradient, bars: &[&[Station]], grid: &WholeGrid, scores: &[f64]) -> Move {
    let mut best = Best::new(Move::identity());
    for c in grid_maxima(grid.shape(), scores, CANDIDATES) {
        let (angle, shift) = grid.at(c);
        for dr in [-0.5, 0.0, 0.5] {
            let m = grid.whole(angle + dr, shift);
            let scores = broad.shifted_scores(&limbs_moved(bars, &m, 6), 1, 3);
            for (index, &score) in scores.iter().enumerate() {
                best.offer(score, || {
                    let moved = shift + shift_of(index, 1) * 3.0;
                    grid.whole(angle + dr, moved)
                });
            }
        }
    }
    best.value
}

/// The best move around `coarse_best`, each rotation's 1-px shifts at once: whole cells of the
/// fine gradient.
fn whole_fine(fine: &Gradient, bars: &[&[Station]], coarse_best: Move) -> Move {
    let mut best = Best::new(coarse_best);
    for r in -4..=4 {
        let turned = Move {
            angle: coarse_best.angle + (r as f64 * 0.25).to_radians(),
            ..coarse_best
        };
        let scores = fine.shifted_scores(&limbs_moved(bars, &turned, 6), 3, 1);
        for (index, &score) in scores.iter().enumerate() {
            best.offer(score, || {
                let shift = coarse_best.shift + shift_of(index, 3);
                Move { shift, ..turned }
            });
        }
    }
    best.value
}

// 2. Each leg, both bars together.

/// A move of one leg's two bars: rotation about the leg's centre, offset across the leg,
/// scaling of the bars' spacing and of their widths.
#[derive(Clone, Copy, Debug)]
struct LegMove {
    angle_deg: f64,
    offset: f64,
    spacing: f64,
    width: f64,
}

impl LegMove {
    fn identity() -> LegMove {
        LegMove {
            angle_deg: 0.0,
            offset: 0.0,
            spacing: 1.0,
            width: 1.0,
        }
    }

    fn apply(&self, pivot: Vector2<f64>, normal: Vector2<f64>) -> Move {
        Move {
            pivot,
            angle: self.angle_deg.to_radians(),
            shift: normal * self.offset,
            spacing: self.spacing,
            spacing_dir: normal,
            width: self.width,
        }
    }
}

/// The bars' spacing factors of the leg stage's grid.
const SPACINGS: [f64; 3] = [0.85, 1.0, 1.15];
/// The bars' width factors of the leg stage's look around its grid's maxima.
const LEG_WIDTHS: [f64; 3] = [0.8, 1.0, 1.25];

/// One leg's placed bars: their indices in the prediction, and the leg's centre (the mean of
/// their station centres, px) and unit normal across it (of the sum of their normals).
struct LegFrame {
    members: Vec<usize>,
    pivot: Vector2<f64>,
    normal: Vector2<f64>,
}

impl LegFrame {
    /// Leg `leg`'s frame; `None` where none of its bars is in the photo or their normals
    /// cancel.
    fn of(predicted: &[BarPrediction], placed: &[Vec<Station>], leg: usize) -> Option<LegFrame> {
        let members: Vec<usize> = (0..predicted.len())
            .filter(|&b| predicted[b].leg == leg && !placed[b].is_empty())
            .collect();
        if members.is_empty() {
            return None;
        }
        let all: Vec<&Station> = members.iter().flat_map(|&b| placed[b].iter()).collect();
        let pivot = all.iter().map(|s| s.centre).sum::<Vector2<f64>>() / all.len() as f64;
        let mean_normal = all.iter().map(|s| s.normal).sum::<Vector2<f64>>();
        if mean_normal.norm() < 1e-9 {
            return None;
        }
        Some(LegFrame {
            members,
            pivot,
            normal: mean_normal.normalize(),
        })
    }
}

/// The leg stage's grid over its range: rotations about the leg's centre at 1° (`±n_rot`),
/// offsets across it at 6 px (`±n_off`) and the bars' [`SPACINGS`]. It leaves the width at
/// the prediction's: a width 20 % off moves the limbs by ~1 px, which the coarse gradient
/// (σ 5 px) does not tell apart.
struct LegGrid {
    n_off: usize,
    n_rot: usize,
}

impl LegGrid {
    fn new(range: &SearchRange) -> LegGrid {
        LegGrid {
            n_off: (range.leg_offset_px / 6.0).round().max(0.0) as usize,
            n_rot: range.leg_rotation_deg.round().max(0.0) as usize,
        }
    }

    /// `[rotations, offsets, spacings]`.
    fn shape(&self) -> [usize; 3] {
        [2 * self.n_rot + 1, 2 * self.n_off + 1, SPACINGS.len()]
    }

    /// The leg's move at a grid point.
    fn at(&self, c: [usize; 3]) -> LegMove {
        LegMove {
            angle_deg: c[0] as f64 - self.n_rot as f64,
            offset: (c[1] as f64 - self.n_off as f64) * 6.0,
            spacing: SPACINGS[c[2]],
            width: 1.0,
        }
    }
}

/// Each leg's bars placed together (so that one cannot be taken for the other), their
/// stations in the order of `frame.members`: 6 px and 1° over the range on the coarse
/// gradient, every 12th station, as the whole photo's (the bars' width not varied); 3 px and
/// 0.5° around the best maxima on the broad one, the width too, every 6th; then, on the fine
/// gradient, the leg's rotation and width with each bar's own offset, every 4th
/// ([`leg_fine`]).
fn leg_stage(
    gradients: &Gradients,
    placed: &[Vec<Station>],
    frame: &LegFrame,
    range: &SearchRange,
) -> Vec<Vec<Station>> {
    let grid = LegGrid::new(range);
    let scores = leg_coarse(&gradients.coarse, placed, frame, &grid);
    let best = leg_broad(&gradients.broad, placed, frame, &grid, &scores);
    leg_fine(&gradients.fine, placed, frame, best)
}

/// The leg grid's scores, a rotation and spacing at a time, each bar's stations moved once
/// for all the offsets.
fn leg_coarse(
    coarse: &Gradient,
    placed: &[Vec<Station>],
    frame: &LegFrame,
    grid: &LegGrid,
) -> Vec<f64> {
    let shape = grid.shape();
    let offsets: Vec<f64> = (0..shape[1]).map(|i| grid.at([0, i, 0]).offset).collect();
    let mut scores = vec![0.0; shape.iter().product()];
    for r in 0..shape[0] {
        for f in 0..shape[2] {
            let m = LegMove {
                offset: 0.0,
                ..grid.at([r, 0, f])
            }
            .apply(frame.pivot, frame.normal);
            for &b in &frame.members {
                let at = coarse.offset_scores(&placed[b], &m, 12, frame.normal, &offsets);
                for (i, score) in at.iter().enumerate() {
                    scores[(r * shape[1] + i) * shape[2] + f] += score;
                }
            }
        }
    }
    scores
}

/// The leg's scores on the broad gradient at rotation `angle_deg` and offset `offset` (px)
/// plus each of `d_offs`, for every spacing and width: `[spacing][width][offset]`.
fn leg_broad_scores(
    broad: &Gradient,
    placed: &[Vec<Station>],
    frame: &LegFrame,
    (angle_deg, offset): (f64, f64),
    d_offs: &[f64; 3],
) -> [[[f64; 3]; 3]; 3] {
    let mut at_offsets = [[[0.0; 3]; 3]; 3];
    for (i, &spacing) in SPACINGS.iter().enumerate() {
        for (j, &width) in LEG_WIDTHS.iter().enumerate() {
            let p = LegMove {
                angle_deg,
                offset,
                spacing,
                width,
            };
            let m = p.apply(frame.pivot, frame.normal);
            for &b in &frame.members {
                let scores = broad.offset_scores(&placed[b], &m, 6, frame.normal, d_offs);
                for (total, score) in at_offsets[i][j].iter_mut().zip(scores) {
                    *total += score;
                }
            }
        }
    }
    at_offsets
}

/// The best leg move around the grid's best maxima: the three offsets of each rotation,
/// spacing and width at once.
fn leg_broad(
    broad: &Gradient,
    placed: &[Vec<Station>],
    frame: &LegFrame,
    grid: &LegGrid,
    scores: &[f64],
) -> LegMove {
    let d_offs = [-3.0, 0.0, 3.0];
    let mut best = Best::new(LegMove::identity());
    for c in grid_maxima(grid.shape(), scores, CANDIDATES) {
        let start = grid.at(c);
        for dr in [-0.5, 0.0, 0.5] {
            let at_offsets = leg_broad_scores(
                broad,
                placed,
                frame,
                (start.angle_deg + dr, start.offset),
                &d_offs,
            );
            for (k, &d_off) in d_offs.iter().enumerate() {
                for (i, &spacing) in SPACINGS.iter().enumerate() {
                    for (j, &width) in LEG_WIDTHS.iter().enumerate() {
                        best.offer(at_offsets[i][j][k], || LegMove {
                            angle_deg: start.angle_deg + dr,
                            offset: start.offset + d_off,
                            spacing,
                            width,
                        });
                    }
                }
            }
        }
    }
    best.value
}

/// The leg's last step, on the fine gradient, from its best move `best` at the searched
/// width: the leg's rotation (±1° at 0.25°) and width (0.7–1.35), each bar with its own
/// offset across the leg (±8 px at 1 px: the leg's offset and the bars' spacing in one). The
/// bars' scores add, so each bar's best offset is found alone. The members' stations so
/// placed (none where no move scored).
fn leg_fine(
    fine: &Gradient,
    placed: &[Vec<Station>],
    frame: &LegFrame,
    best: LegMove,
) -> Vec<Vec<Station>> {
    let medium = LegMove { width: 1.0, ..best }.apply(frame.pivot, frame.normal);
    let started: Vec<Vec<Station>> = frame
        .members
        .iter()
        .map(|&b| moved(&placed[b], &medium))
        .collect();
    let mut best = Best::new(Vec::new());
    for r in -4..=4 {
        leg_fine_rotation(fine, &started, frame, r, &mut best);
    }
    started
        .iter()
        .zip(&best.value)
        .map(|(stations, m)| moved(stations, m))
        .collect()
}

/// [`leg_fine`] at rotation `r` quarter degrees: each bar's best offset at the searched width
/// first, then the other widths only within 2 px of it (the same placements as the full grid
/// in far fewer scores); each width's bars' moves offered to `best` by their total score.
fn leg_fine_rotation(
    fine: &Gradient,
    started: &[Vec<Station>],
    frame: &LegFrame,
    r: i32,
    best: &mut Best<Vec<Move>>,
) {
    let (pivot, normal) = (frame.pivot, frame.normal);
    let turned = |width: f64| Move {
        pivot,
        angle: (r as f64 * 0.25).to_radians(),
        width,
        ..Move::identity()
    };
    // A bar's scores at whole-pixel offsets across the leg, its stations moved once.
    let scores = |stations: &[Station], width: f64, offsets: &[i32]| {
        let px: Vec<f64> = offsets.iter().map(|&o| o as f64).collect();
        fine.offset_scores(stations, &turned(width), 4, normal, &px)
    };
    let all: Vec<i32> = (-8..=8).collect();
    let centre_offsets: Vec<i32> = started
        .iter()
        .map(|stations| {
            let at = scores(stations, 1.0, &all);
            best_offset(-8..=8, |o| at[(o + 8) as usize])
        })
        .collect();
    for width in [0.7, 0.8, 0.9, 1.0, 1.1, 1.22, 1.35] {
        let mut total = 0.0;
        let mut moves = Vec::with_capacity(started.len());
        for (stations, &o0) in started.iter().zip(&centre_offsets) {
            let near: Vec<i32> = ((o0 - 2).max(-8)..=(o0 + 2).min(8)).collect();
            let mut bar_best = Best::new(Move::identity());
            for (&o, score) in near.iter().zip(scores(stations, width, &near)) {
                bar_best.offer(score, || {
                    let shift = normal * o as f64;
                    Move {
                        shift,
                        ..turned(width)
                    }
                });
            }
            total += bar_best.score;
            moves.push(bar_best.value);
        }
        best.offer(total, || moves);
    }
}

// 3. Each bar on its own.

/// A bar's own frame: its centre (the mean of its station centres, px) and unit normal (of
/// the sum of its stations' normals).
struct BarFrame {
    pivot: Vector2<f64>,
    normal: Vector2<f64>,
}

impl BarFrame {
    fn of(stations: &[Station]) -> BarFrame {
        let pivot = stations.iter().map(|s| s.centre).sum::<Vector2<f64>>() / stations.len() as f64;
        let normal = stations
            .iter()
            .map(|s| s.normal)
            .sum::<Vector2<f64>>()
            .normalize();
        BarFrame { pivot, normal }
    }

    /// The bar rotated by `angle_deg` about its centre, offset by `offset` px along its normal
    /// and its width scaled by `width`.
    fn at(&self, angle_deg: f64, offset: f64, width: f64) -> Move {
        Move {
            pivot: self.pivot,
            angle: angle_deg.to_radians(),
            shift: self.normal * offset,
            width,
            ..Move::identity()
        }
    }
}

/// A bar's own move in its [`BarFrame`]: rotation (degrees), offset (px), width factor.
#[derive(Clone, Copy, Debug)]
struct BarMove {
    angle_deg: f64,
    offset: f64,
    width: f64,
}

/// A bar's coarse step on the fine gradient: ±1° at 0.25°, ±3 px at 0.75 px and the width
/// ±15 % at 5 % on every 4th station (the offsets at the searched width first, the other
/// widths within one offset step of the best), its stations moved once for all the offsets.
fn bar_coarse(fine: &Gradient, stations: &[Station], frame: &BarFrame) -> BarMove {
    let scores = |angle_deg: f64, width: f64, step: usize, offsets: &[f64]| {
        fine.offset_scores(
            stations,
            &frame.at(angle_deg, 0.0, width),
            step,
            frame.normal,
            offsets,
        )
    };
    let mut best = Best::new(BarMove {
        angle_deg: 0.0,
        offset: 0.0,
        width: 1.0,
    });
    for r in -4..=4 {
        let angle = r as f64 * 0.25;
        let all: Vec<f64> = (-4..=4).map(|o| o as f64 * 0.75).collect();
        let at = scores(angle, 1.0, 4, &all);
        let o0 = best_offset(-4..=4, |o| at[(o + 4) as usize]);
        let near: Vec<f64> = ((o0 - 1).max(-4)..=(o0 + 1).min(4))
            .map(|o| o as f64 * 0.75)
            .collect();
        let widths: Vec<f64> = (-3..=3).map(|w| 1.0 + w as f64 * 0.05).collect();
        let by_width: Vec<Vec<f64>> = widths.iter().map(|&w| scores(angle, w, 4, &near)).collect();
        for (j, &offset) in near.iter().enumerate() {
            for (&width, at) in widths.iter().zip(&by_width) {
                best.offer(at[j], || BarMove {
                    angle_deg: angle,
                    offset,
                    width,
                });
            }
        }
    }
    best.value
}

/// A bar's fine step around its coarse step's `start`: 0.1° and 0.25 px (and the width at 5 %)
/// on every station.
fn bar_fine(fine: &Gradient, stations: &[Station], frame: &BarFrame, start: BarMove) -> Move {
    let BarMove {
        angle_deg: r0,
        offset: o0,
        width: w0,
    } = start;
    let mut best = Best::new(Move::identity());
    let steps: Vec<f64> = (-2..=2).map(|o| o as f64 * 0.25).collect();
    for r in -2..=2 {
        let angle = r0 + r as f64 * 0.1;
        let widths: Vec<f64> = (-1..=1).map(|w| w0 + w as f64 * 0.05).collect();
        let by_width: Vec<Vec<f64>> = widths
            .iter()
            .map(|&w| {
                let m = frame.at(angle, o0, w);
                fine.offset_scores(stations, &m, 1, frame.normal, &steps)
            })
            .collect();
        for (j, &step) in steps.iter().enumerate() {
            for (&width, at) in widths.iter().zip(&by_width) {
                best.offer(at[j], || frame.at(angle, o0 + step, width));
            }
        }
    }
    best.value
}
