//! Which photos serve which step, and every check of the input before any estimate.
//!
//! Step 1 uses the locked groups: photos of set `lockj` whose `q_j` agree within
//! [`LOCK_TOLERANCE_M`]; a set may hold several groups (the actuator locked at several
//! positions), each of at least two photos with both bars of leg j seen, or, when the legs'
//! geometry is known ([`plan_with_legs`]), with one of them seen (the joint is then that bar's
//! sphere centre moved by the bar spacing). Steps 3 and 4 use every photo (`docs/dataset.md`,
//! `legs.csv`: which photos serve which step).

use legcal_dataset::{Photo, PoseSet, Warning};
use legcal_model::{LegGeometry, Side};
use serde::{Deserialize, Serialize};

use crate::IdentifyError;

/// Two encoder readings of a locked actuator within this distance count as the same lock
/// position (m). The encoders resolve 1 µm; 10 µm leaves room for a controller's jitter.
pub const LOCK_TOLERANCE_M: f64 = 1e-5;

/// Photos of one actuator held at one position.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LockGroup {
    /// 0-based actuator index.
    pub actuator: usize,
    /// Mean encoder reading of the locked actuator (m).
    pub q_locked: f64,
    /// Indices into the photos.
    pub photos: Vec<usize>,
}

/// The groups for step 1 ([`plan()`] returns the warnings raised while forming them beside it).
#[derive(Clone, Debug)]
pub struct Plan {
    /// Every actuator's locked groups, actuator 1 first.
    pub groups: Vec<LockGroup>,
    /// The legs' geometry, when known: lets step 1 place a joint from one bar of its leg.
    pub legs: Option<LegGeometry>,
}

fn leg_seen(photo: &Photo, leg: usize) -> bool {
    Side::BOTH
        .iter()
        .any(|&side| photo.bar(leg, side).is_some())
}

/// What the pose-set checks need of a photo: its name, encoder readings and set.
#[derive(Clone, Copy, Debug)]
pub struct Reading<'a> {
    /// The photo's file name.
    pub image: &'a str,
    /// Encoder readings `q1…q4` (m).
    pub q: &'a [f64; 4],
    /// Its pose set (`lockj` or free).
    pub set: PoseSet,
}

/// The locked groups of every actuator from the encoder readings and sets alone: the checks of
/// `legs.csv` that need no photo measured (a set missing, of one photo, or not locked).
pub fn lock_groups(readings: &[Reading]) -> Result<(Vec<LockGroup>, Vec<Warning>), IdentifyError> {
    let mut groups = Vec::new();
    let mut warnings = Vec::new();
    for actuator in 0..4 {
        let (set_groups, warning) = actuator_groups(actuator, readings)?;
        groups.extend(set_groups);
        warnings.extend(warning);
    }
    Ok((groups, warnings))
}

/// The locked groups of one actuator (0-based), and a warning when its set holds several lock
/// positions.
fn actuator_groups(
    actuator: usize,
    photos: &[Reading],
) -> Result<(Vec<LockGroup>, Option<Warning>), IdentifyError> {
    let set = PoseSet::Lock(actuator);
    let mut members: Vec<usize> = (0..photos.len())
        .filter(|&i| photos[i].set == set)
        .collect();
    if members.is_empty() {
        return Err(IdentifyError::NoLockSet {
            actuator: actuator + 1,
        });
    }
    members.sort_by(|&a, &b| photos[a].q[actuator].total_cmp(&photos[b].q[actuator]));
    // Split the sorted readings wherever two neighbours differ by more than the tolerance.
    let mut set_groups: Vec<Vec<usize>> = Vec::new();
    for &i in &members {
        match set_groups.last_mut() {
            Some(group)
                if (photos[i].q[actuator] - photos[group[0]].q[actuator]).abs()
                    <= LOCK_TOLERANCE_M =>
            {
                group.push(i)
            }
            _ => set_groups.push(vec![i]),
        }
    }
    let q = |i: usize| photos[i].q[actuator];
    if members.len() == 1 {
        return Err(IdentifyError::LockSetTooSmall {
            actuator: actuator + 1,
            image: photos[members[0]].image.to_string(),
        });
    }
    if let Some(alone) = set_groups.iter().find(|g| g.len() == 1) {
        let low = q(members[0]);
        let high = q(members[members.len() - 1]);
        return Err(IdentifyError::LockNotHeld {
            actuator: actuator + 1,
            image: photos[alone[0]].image.to_string(),
            q: q(alone[0]),
            low,
            high,
            positions: set_groups.len(),
        });
    }
    let warning = (set_groups.len() > 1).then(|| {
        Warning::general(format!(
            "set lock{} holds actuator {} at {} positions ({}); each is used as its own locked group",
            actuator + 1,
            actuator + 1,
            set_groups.len(),
            set_groups
                .iter()
                .map(|g| format!("q{} = {:.6} m × {}", actuator + 1, q(g[0]), g.len()))
                .collect::<Vec<_>>()
                .join(", ")
        ))
    });
    let groups = set_groups
        .into_iter()
        .map(|group| LockGroup {
            actuator,
            q_locked: group.iter().map(|&i| q(i)).sum::<f64>() / group.len() as f64,
            photos: group,
        })
        .collect();
    Ok((groups, warning))
}

/// Forms the locked groups and checks that every step has what it needs; every locked group
/// needs both bars of its leg (the legs' geometry unknown).
pub fn plan(photos: &[Photo]) -> Result<(Plan, Vec<Warning>), IdentifyError> {
    plan_with_legs(photos, None)
}

/// As [`plan()`]; with the legs' geometry, a locked group with one bar of its leg seen in two
/// photos or more is used (with a warning) instead of refused.
pub fn plan_with_legs(
    photos: &[Photo],
    legs: Option<&LegGeometry>,
) -> Result<(Plan, Vec<Warning>), IdentifyError> {
    let mut warnings = Vec::new();
    for photo in photos {
        let missing: Vec<String> = (0..4)
            .flat_map(|leg| Side::BOTH.map(|side| (leg, side)))
            .filter(|&(leg, side)| photo.bar(leg, side).is_none())
            .map(|(leg, side)| format!("leg {} side {:+}", leg + 1, side.sign()))
            .collect();
        if !missing.is_empty() {
            warnings.push(Warning::photo(
                &photo.image,
                format!(
                    "{} of 8 bars missing ({}); the photo is used for what its other bars allow",
                    missing.len(),
                    missing.join(", ")
                ),
            ));
        }
    }

    let readings: Vec<Reading> = photos
        .iter()
        .map(|p| Reading {
            image: &p.image,
            q: &p.q,
            set: p.set,
        })
        .collect();
    let mut groups = Vec::new();
    for actuator in 0..4 {
        let (set_groups, warning) = actuator_groups(actuator, &readings)?;
        warnings.extend(warning);
        for group in set_groups {
            let seen_by = |side: Side| seen_in_group(photos, &group, actuator, side);
            for (side, other) in [(Side::Plus, Side::Minus), (Side::Minus, Side::Plus)] {
                if seen_by(side) >= 2 {
                    continue;
                }
                if legs.is_some() && seen_by(other) >= 2 {
                    warnings.push(Warning::general(format!(
                        "actuator {} locked at q{} = {:.6} m: leg {}'s side {:+} bar is seen in {} of the group's photos; its joint is placed from the side {:+} bar and the bar spacing of i4.toml",
                        actuator + 1,
                        actuator + 1,
                        group.q_locked,
                        actuator + 1,
                        side.sign(),
                        seen_by(side),
                        other.sign()
                    )));
                    continue;
                }
                return Err(IdentifyError::TooFewBarsInGroup {
                    actuator: actuator + 1,
                    q_locked: group.q_locked,
                    side,
                    seen: seen_by(side),
                    other_seen: seen_by(other),
                    images: group
                        .photos
                        .iter()
                        .map(|&i| photos[i].image.clone())
                        .collect(),
                });
            }
            groups.push(group);
        }
    }

    let pair_poses = |first: usize, second: usize| {
        photos
            .iter()
            .filter(|p| leg_seen(p, first) && leg_seen(p, second))
            .count()
    };
    let (pair_a, pair_b) = (pair_poses(0, 1), pair_poses(2, 3));
    if pair_a.max(pair_b) < 2 {
        return Err(IdentifyError::TooFewPosesForLength { pair_a, pair_b });
    }
    Ok((
        Plan {
            groups,
            legs: legs.cloned(),
        },
        warnings,
    ))
}

/// In how many of `group`'s photos leg `leg`'s (0-based) bar on `side` is seen.
pub(crate) fn seen_in_group(photos: &[Photo], group: &LockGroup, leg: usize, side: Side) -> usize {
    group
        .photos
        .iter()
        .filter(|&&i| photos[i].bar(leg, side).is_some())
        .count()
}
