//! The limb points of the profile fit on rendered shaded bars, against the analytic limbs:
//! the edge model, alone (true station placement, no search).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

use legcal_lens::Camera;
use legcal_limbs::fine::{limb_pair, Partner, Photo, StationFit};
use legcal_limbs::predict::stations;
use legcal_synth::scene::{render, Imaging, Lighting, Object, RayGrid, Scene, Shape, Surface};
use nalgebra::{Point3, Vector3};

/// Mean signed outward offsets of the two limbs of one bar from the truth (px) and the
/// fraction of stations fitted; with `partner`, a second, parallel bar that far away (m), the
/// stations told where it is when `told` is true (and with `fit_partner`, fitted beside it
/// where the floor between the two is too narrow for half of it to hold the edge's tail).
fn offsets_beside(
    to_light: Vector3<f64>,
    floor: f64,
    blur: f64,
    partner: Option<Vector3<f64>>,
    told: bool,
    fit_partner: bool,
) -> (f64, f64, f64) {
    let camera = Camera::new(640, 480, 780.0, 780.0, 319.5, 239.5, &[0.0; 5]).unwrap();
    let rays = RayGrid::new(&camera);
    let (top, bottom) = (Point3::new(-0.12, -0.2, 1.1), Point3::new(0.1, 0.18, 1.5));
    let r = 0.008;
    let bar = |shift: Vector3<f64>, tag| Object {
        shape: Shape::Cylinder {
            a: top + shift,
            b: bottom + shift,
            radius: r,
        },
        surface: Surface::Matte(0.78),
        tag,
    };
    let mut objects = vec![bar(Vector3::zeros(), 1)];
    if let Some(shift) = partner {
        objects.push(bar(shift, 3));
    }
    let scene = Scene {
        objects: [
            objects,
            vec![Object {
                shape: Shape::Plane {
                    cam_from_plane: nalgebra::Isometry3::translation(0.0, 0.0, 2.5),
                    half: None,
                },
                surface: Surface::Matte(floor),
                tag: 2,
            }],
        ]
        .concat(),
        lighting: Lighting {
            to_light: to_light.normalize(),
            ambient: 0.25,
            exposure: 235.0,
            sky: 15.0,
        },
    };
    let imaging = Imaging {
        edge_samples: 8,
        blur_sigma_px: blur,
        electrons_per_level: 0.0,
        read_noise: 0.0,
    };
    let pixels: Vec<f32> = render(&scene, &rays, &imaging, 1)
        .iter()
        .map(|&v| v as f32)
        .collect();
    let photo = Photo {
        pixels: &pixels,
        width: 640,
        height: 480,
        focal_px: 780.0,
    };
    let u = (bottom - top).normalize();
    let truth = stations(&camera, &top, &u, (bottom - top).norm(), r);
    let other =
        partner.map(|shift| stations(&camera, &(top + shift), &u, (bottom - top).norm(), r));
    let (mut first, mut second, mut count) = (0.0, 0.0, 0.0);
    for s in &truth {
        let mut how = StationFit {
            fit_partner,
            ..StationFit::default()
        };
        if let (Some(other), true) = (&other, told) {
            // The floor between this station and the nearest station of the other bar.
            let o = other
                .iter()
                .min_by(|a, b| {
                    (a.centre - s.centre)
                        .norm()
                        .total_cmp(&(b.centre - s.centre).norm())
                })
                .unwrap();
            let across = (o.centre - s.centre).dot(&s.normal);
            how.partner = Some(Partner {
                side: usize::from(across > 0.0),
                limb_px: across.abs() - o.half_width,
                half_width_px: o.half_width,
                behind: false,
            });
            // The photo's blur, as the other bars of a photo give it (0.7 px PSF and the pixel).
            how.blur_px = 0.75;
        }
        let Ok(pair) = limb_pair(&photo, s, &how) else {
            continue;
        };
        if count < 3.0 {
            eprintln!("partner {:?}", how.partner);
            eprintln!(
                "station hw {:.3}: sigma {:.3} theta {:.3} rms {:.3}, limbs {:+.3} {:+.3}",
                s.half_width,
                pair.sigma,
                pair.theta,
                pair.rms,
                -(pair.points[0] - (s.centre - s.normal * s.half_width)).dot(&s.normal),
                (pair.points[1] - (s.centre + s.normal * s.half_width)).dot(&s.normal)
            );
        }
        // Signed outward offsets from the true limb points c ∓ w n.
        first += -(pair.points[0] - (s.centre - s.normal * s.half_width)).dot(&s.normal);
        second += (pair.points[1] - (s.centre + s.normal * s.half_width)).dot(&s.normal);
        count += 1.0;
    }
    (first / count, second / count, count / truth.len() as f64)
}

#[test]
fn limb_points_of_a_shaded_bar_sit_on_its_limbs() {
    for (light, floor, blur) in [
        (Vector3::new(0.0, 0.0, -1.0), 0.25, 0.7),
        (Vector3::new(0.4, -0.3, -1.0), 0.25, 0.7),
        (Vector3::new(-0.5, 0.2, -1.0), 0.85, 1.0),
    ] {
        let (a, b, used) = offsets_beside(light, floor, blur, None, false, false);
        eprintln!("light {light:?} floor {floor} blur {blur}: offsets {a:+.4} {b:+.4} px, {:.0} % stations", used * 100.0);
        assert!(used > 0.8);
        assert!(a.abs() < 0.05 && b.abs() < 0.05, "limb offsets {a} {b}");
    }
}

/// Beside the other bar of a parallelogram a few px away (the floor between them 4.8-6.3 px
/// wide), a station told the room on that side keeps its pixels off the other bar.
#[test]
fn limb_points_beside_a_close_parallel_bar_sit_on_its_limbs() {
    let light = Vector3::new(0.4, -0.3, -1.0);
    let partner = Some(Vector3::new(0.023, -0.01, 0.0));
    let (a, b, used) = offsets_beside(light, 0.85, 0.7, partner, true, false);
    eprintln!(
        "told the room: offsets {a:+.4} {b:+.4} px, {:.0} % stations",
        used * 100.0
    );
    assert!(used > 0.8, "{used}");
    assert!(a.abs() < 0.05 && b.abs() < 0.05, "limb offsets {a} {b}");
    // Not told, the pixels reach onto the other bar.
    let (a, b, used) = offsets_beside(light, 0.85, 0.7, partner, false, false);
    eprintln!(
        "not told: offsets {a:+.4} {b:+.4} px, {:.0} % stations",
        used * 100.0
    );
    assert!(used < 0.5 || a.abs().max(b.abs()) > 0.1, "{a} {b} {used}");
}

/// Closer still (the floor between the two 1.6-2.0 px wide, too narrow for half of it to hold
/// a blurred edge's tail), a station fitted together with the other bar, told where it is,
/// keeps its limbs; not fitted with it, the station is crowded.
#[test]
fn limb_points_beside_a_bar_two_px_away_sit_on_their_limbs() {
    let partner = Some(Vector3::new(0.0174, -0.0076, 0.0));
    for (light, floor) in [
        (Vector3::new(0.4, -0.3, -1.0), 0.85),
        (Vector3::new(-0.5, 0.2, -1.0), 0.85),
        (Vector3::new(0.0, 0.0, -1.0), 0.25),
    ] {
        let (a, b, used) = offsets_beside(light, floor, 0.7, partner, true, true);
        eprintln!(
            "fitted with the partner: offsets {a:+.4} {b:+.4} px, {:.0} % stations",
            used * 100.0
        );
        assert!(used > 0.8, "{used}");
        assert!(a.abs() < 0.05 && b.abs() < 0.05, "limb offsets {a} {b}");
        let (_, _, used) = offsets_beside(light, floor, 0.7, partner, true, false);
        assert!(used < 0.1, "{used}");
    }
}
