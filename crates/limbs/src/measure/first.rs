//! The first profile pass over each bar: blur and light angle free, at every 5th station (at
//! every station for a bar that every 5th leaves with fewer than three fits).

use crate::fine::{limb_pair, Photo, StationFit};
use crate::robust::median;

use super::clear::ClearStation;

/// A first-pass profile fit at a bar's station.
#[derive(Clone, Copy, Debug)]
pub(super) struct FirstFit {
    /// The station's index on its bar.
    pub(super) k: usize,
    /// The fitted blur, px.
    pub(super) sigma: f64,
    /// The fitted light angle, rad.
    pub(super) theta: f64,
    /// The fitted width over the searched one.
    pub(super) ratio: f64,
    /// The fitted centre's offset from the searched one along the station's normal, px.
    pub(super) offset_px: f64,
}

/// The median ratio of fitted to searched width over first-pass fits.
pub(super) fn width_ratio(fits: &[FirstFit]) -> f64 {
    median(fits.iter().map(|f| f.ratio).collect())
}

/// The first-pass stations (every `stride`-th by place on the bar) the three scouts are fitted at:
/// those nearest a sixth, a half and five sixths of the way between the bar's first and last
/// clear ones (by place: a crossing inside the bar moves only the scout nearest it).
fn scout_places(clear: &[ClearStation], stride: usize) -> Vec<usize> {
    let firsts: Vec<usize> = clear
        .iter()
        .map(|c| c.k)
        .filter(|k| k % stride == 0)
        .collect();
    let (Some(&low), Some(&high)) = (firsts.first(), firsts.last()) else {
        return Vec::new();
    };
    let mut places: Vec<usize> = [1.0, 3.0, 5.0]
        .iter()
        .filter_map(|sixths| {
            let target = low as f64 + (high - low) as f64 * sixths / 6.0;
            firsts.iter().copied().min_by(|a, b| {
                (*a as f64 - target)
                    .abs()
                    .total_cmp(&(*b as f64 - target).abs())
            })
        })
        .collect();
    places.dedup();
    places
}

/// What a first pass holds for all of a bar's stations: the blur taken for the floor beside
/// the partner (px), and `partner_ratio`: fit a partner too close for half the floor beside
/// the bar, its searched width taken that many times (else such a station is crowded).
#[derive(Clone, Copy, Debug)]
struct Pass {
    blur_px: f64,
    partner_ratio: Option<f64>,
    /// The stations fitted: every `stride`-th by place.
    stride: usize,
}

/// Where a first-pass fit starts: `warm`, the blur (px) and light angle (rad) to fit from, or
/// `None` for the three light angles from 1 px of blur; and the half-width as a multiple of
/// the searched one.
#[derive(Clone, Copy, Debug)]
struct Start {
    warm: Option<(f64, f64)>,
    width_start: f64,
}

/// The cold start: three light angles from 1 px of blur, at the searched width.
const COLD: Start = Start {
    warm: None,
    width_start: 1.0,
};

/// One first-pass fit at clear station `c`; `None` where the station gives no limb pair.
fn fit_at(photo: &Photo, c: &ClearStation, pass: Pass, start: Start) -> Option<FirstFit> {
    let s = c.station;
    let how = StationFit {
        partner: c
            .beside
            .map(|b| b.partner(pass.partner_ratio.unwrap_or(1.0))),
        fit_partner: pass.partner_ratio.is_some(),
        blur_px: pass.blur_px,
        warm: start.warm,
        width_start: start.width_start,
        ..StationFit::default()
    };
    limb_pair(photo, s, &how).ok().map(|p| {
        let ratio = (p.points[1] - p.points[0]).norm() / (2.0 * s.half_width);
        FirstFit {
            k: c.k,
            sigma: p.sigma,
            theta: p.theta,
            ratio,
            offset_px: ((p.points[0] + p.points[1]) / 2.0 - s.centre).dot(&s.normal),
        }
    })
}

/// The scouts' stations and fits: at each of [`scout_places`], cold; in a dense pass (every
/// station), where a place gives no fit, the stations nearest it are tried in turn, up to
/// [`SCOUT_TRIES`] in all.
fn scouts_of(photo: &Photo, clear: &[ClearStation], pass: Pass) -> (Vec<usize>, Vec<FirstFit>) {
    let places = scout_places(clear, pass.stride);
    let tries = if pass.stride == 1 { SCOUT_TRIES } else { 1 };
    let mut at = Vec::new();
    let mut fits = Vec::new();
    for place in places {
        let mut nearest: Vec<&ClearStation> = clear
            .iter()
            .filter(|c| c.k % pass.stride == 0 && !at.contains(&c.k))
            .collect();
        nearest.sort_by_key(|c| (c.k.abs_diff(place), c.k));
        for c in nearest.into_iter().take(tries) {
            at.push(c.k);
            if let Some(fit) = fit_at(photo, c, pass, COLD) {
                fits.push(fit);
                break;
            }
        }
    }
    (at, fits)
}

/// Stations tried per scout in a dense first pass.
const SCOUT_TRIES: usize = 8;

/// One bar's first pass over its clear stations, in station order. Three scouts
/// ([`scout_places`]) start cold (the light angle has local minima); when all three gave a
/// fit, the other stations start once from the scouts' median blur, light angle and width
/// ratio, and again cold only where their fit ends more than 0.3 rad or 30 % of blur from
/// that start. Three scouts, not two or four: with two, one wrong fit gives the whole bar a
/// wrong start; the median of four falls between two minima when two scouts are wrong.
fn first_pass(photo: &Photo, clear: &[ClearStation], pass: Pass) -> Vec<FirstFit> {
    let (scout_at, scouts) = scouts_of(photo, clear, pass);
    let start = if scouts.len() >= 3 {
        Start {
            warm: Some((
                median(scouts.iter().map(|f| f.sigma).collect()),
                median(scouts.iter().map(|f| f.theta).collect()),
            )),
            width_start: width_ratio(&scouts),
        }
    } else {
        COLD
    };
    let mut fits: Vec<_> = clear
        .iter()
        .filter(|c| c.k % pass.stride == 0 && !scout_at.contains(&c.k))
        .filter_map(|c| {
            let Some((sigma, theta)) = start.warm else {
                return fit_at(photo, c, pass, COLD);
            };
            // A station with no fit from the warm start has none from the three either
            // (occluded, at a joint): no cold retry.
            let fit = fit_at(photo, c, pass, start)?;
            if (fit.theta - theta).abs() < 0.3 && (fit.sigma / sigma - 1.0).abs() < 0.3 {
                Some(fit)
            } else {
                fit_at(photo, c, pass, COLD)
            }
        })
        .chain(scouts)
        .collect();
    fits.sort_by_key(|f| f.k);
    fits
}

/// Every bar's first pass (by its stations' place on the bar, so that one station more or
/// less in the clear changes no other), from 1 px of blur. A bar whose every station is
/// close beside the other (the parallelogram seen nearly edge-on) gets a second chance with
/// the photo's blur, the median of the other bars', where 1 px was taken; and a third with
/// the partner fitted beside it where the floor between them is narrower still, the
/// partner's width scaled by the other bars' median ratio. A bar with fewer than three fits
/// after those is fitted again at every station (a dense pass): on a textured or noisy floor
/// most single stations give no fit, and every 5th station leaves too few (on the Mitsuba
/// set blur2-noise3-clutter, 30 % of the bars were found with every 5th, 66 % with the dense
/// pass; `docs/benchmarks.md`).
pub(super) fn first_passes(photo: &Photo, clears: &[Vec<ClearStation>]) -> Vec<Vec<FirstFit>> {
    let alone = |blur_px: f64| Pass {
        blur_px,
        partner_ratio: None,
        stride: FIRST_STRIDE,
    };
    let mut firsts: Vec<_> = clears
        .iter()
        .map(|c| first_pass(photo, c, alone(1.0)))
        .collect();
    let blurs: Vec<f64> = firsts.iter().flatten().map(|f| f.sigma).collect();
    let photo_blur = (blurs.len() >= 3).then(|| median(blurs).min(1.0));
    if let Some(blur) = photo_blur {
        let ratio = width_ratio(&firsts.concat());
        for (first, clear) in firsts.iter_mut().zip(clears) {
            if first.len() < 3 && blur < 1.0 {
                *first = first_pass(photo, clear, alone(blur));
            }
            if first.len() < 3 {
                let beside = Pass {
                    blur_px: blur,
                    partner_ratio: Some(ratio),
                    stride: FIRST_STRIDE,
                };
                *first = first_pass(photo, clear, beside);
            }
        }
    }
    let dense = Pass {
        stride: 1,
        ..alone(photo_blur.unwrap_or(1.0))
    };
    for (first, clear) in firsts.iter_mut().zip(clears) {
        if first.len() < 3 {
            *first = first_pass(photo, clear, dense);
        }
    }
    firsts
}

/// The first pass fits every this many stations by place.
const FIRST_STRIDE: usize = 5;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predict::Station;
    use nalgebra::Vector2;

    #[test]
    fn the_scouts_sit_by_place_and_one_crossing_moves_only_its_own() {
        let station = Station {
            s: 0.0,
            centre: Vector2::zeros(),
            normal: Vector2::x(),
            half_width: 4.0,
        };
        let all: Vec<ClearStation> = (0..71)
            .map(|k| ClearStation {
                k,
                station: &station,
                beside: None,
            })
            .collect();
        assert_eq!(scout_places(&all, 5), vec![10, 35, 60]);
        // A crossing at 31–39 moves the middle scout to the nearest clear first-pass station.
        let crossed: Vec<_> = all
            .iter()
            .copied()
            .filter(|c| !(31..=39).contains(&c.k))
            .collect();
        assert_eq!(scout_places(&crossed, 5), vec![10, 30, 60]);
        assert!(scout_places(&[], 5).is_empty());
    }
}
