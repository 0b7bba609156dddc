//! `legcal run` on calib-data/sample: every refined parameter within 0.1 mm of truth (issue 6's
//! acceptance), better than the four steps, the files and the report written, and nothing
//! overwritten without --force.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

mod common;

use common::{legcal, simulate_small, text};

/// Largest |refined − truth| accepted on the sample, per parameter (m).
const REFINED_TOLERANCE_M: f64 = 1e-4;
const NAMES: [&str; 7] = ["H", "q02", "q03", "q04", "S", "D", "L"];

#[test]
fn the_sample_is_calibrated_within_a_tenth_of_a_millimetre() {
    let sample = concat!(env!("CARGO_MANIFEST_DIR"), "/../../calib-data/sample");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let out_str = out.to_str().unwrap();
    let truth_path = format!("{sample}/truth.json");
    let run = legcal(&["run", sample, "--out", out_str, "--truth", &truth_path]);
    let (stdout, stderr) = (text(&run.stdout), text(&run.stderr));
    assert_eq!(run.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("four steps") && stdout.contains("refined err"),
        "{stdout}"
    );

    let params: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("i4-params.json")).unwrap())
            .unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&truth_path).unwrap()).unwrap();
    assert_eq!(params["method"], "refined");
    let mut worst_refined = 0.0f64;
    let mut worst_four = 0.0f64;
    for name in NAMES {
        let t = truth["params"][name].as_f64().unwrap();
        let refined = params["params"][name].as_f64().unwrap() - t;
        let four = params["residuals"]["four_step"]["params"][name]
            .as_f64()
            .unwrap()
            - t;
        let std = params["std"][name].as_f64().unwrap();
        assert!(
            refined.abs() <= REFINED_TOLERANCE_M,
            "{name}: refined error {:.4} mm (four steps {:.3} mm), tolerance {} mm",
            refined * 1e3,
            four * 1e3,
            REFINED_TOLERANCE_M * 1e3
        );
        assert!(std > 0.0 && std < REFINED_TOLERANCE_M, "{name}: std {std}");
        worst_refined = worst_refined.max(refined.abs());
        worst_four = worst_four.max(four.abs());
    }
    assert!(
        worst_refined < worst_four,
        "refined worst {worst_refined} m vs four steps {worst_four} m"
    );
    for file in [
        "camera.json",
        "camera.yml",
        "camera-ros.yaml",
        "camera.cameramodel",
        "axes.json",
        "report.html",
    ] {
        assert!(out.join(file).is_file(), "{file} not written");
    }
    let report = std::fs::read_to_string(out.join("report.html")).unwrap();
    for part in [
        "Parameters",
        "Plate displacements",
        "Straightness",
        "overlays/legs_0001.jpg",
        "Identifiability of the data used",
        "The weakest combination: ",
        "q02–q04",
    ] {
        assert!(report.contains(part), "report.html lacks {part:?}");
    }
    assert!(out.join("overlays/legs_0001.jpg").is_file());
    the_reports_pictures_are_valid_svg_and_carry_the_runs_numbers(&report, &out, sample);

    // i4-params.json reads back as the pipeline's typed record.
    let record: legcal_pipeline::record::RunParamsFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("i4-params.json")).unwrap())
            .unwrap();
    let refinement = record.residuals.refinement.expect("a refinement record");
    assert_eq!(refinement.intrinsics, "prior");
    assert_eq!(refinement.unknowns[0].name, "H");

    // `legcal legs` with the run's camera writes the run's axes.json (the two commands once
    // scaled the covariances from differently treated refinements).
    let legs_axes = dir.path().join("legs-axes.json");
    let camera = out.join("camera.json");
    let legs = legcal(&[
        "legs",
        sample,
        "--camera",
        camera.to_str().unwrap(),
        "--out",
        legs_axes.to_str().unwrap(),
    ]);
    assert_eq!(legs.status.code(), Some(0), "{}", text(&legs.stderr));
    let without_tool = |path: &std::path::Path| {
        let mut value: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        value.as_object_mut().unwrap().remove("tool");
        value
    };
    assert!(
        without_tool(&legs_axes) == without_tool(&out.join("axes.json")),
        "legcal legs and legcal run wrote different axes.json from the same photos and camera"
    );

    // The run's ROS camera file (no uncertainty in it) as --camera: the intrinsics are taken as
    // exact and held, the run says so, and writes every camera file again.
    let ros_out = dir.path().join("ros-out");
    let ros = legcal(&[
        "run",
        sample,
        "--out",
        ros_out.to_str().unwrap(),
        "--camera",
        out.join("camera-ros.yaml").to_str().unwrap(),
        "--no-overlays",
    ]);
    let (stdout, stderr) = (text(&ros.stdout), text(&ros.stderr));
    assert_eq!(ros.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(stderr.contains("taken as exact"), "{stderr}");
    let record: legcal_pipeline::record::RunParamsFile =
        serde_json::from_str(&std::fs::read_to_string(ros_out.join("i4-params.json")).unwrap())
            .unwrap();
    assert_eq!(record.residuals.refinement.unwrap().intrinsics, "fixed");
    let camera: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ros_out.join("camera.json")).unwrap())
            .unwrap();
    assert!(camera.get("std").is_none(), "{camera}");
    for file in ["camera.yml", "camera-ros.yaml", "camera.cameramodel"] {
        assert!(ros_out.join(file).is_file(), "{file} not written");
    }
    let report = std::fs::read_to_string(ros_out.join("report.html")).unwrap();
    assert!(
        report.contains("taken as exact"),
        "report.html does not say so"
    );

    // Again without --force: refused before any work, naming the file.
    let again = legcal(&["run", sample, "--out", out_str]);
    let message = text(&again.stderr);
    assert_eq!(again.status.code(), Some(2), "{message}");
    assert!(
        message.contains("--force") && message.contains("exists"),
        "{message}"
    );
}

/// The outermost `<svg>…</svg>` elements of a page (an SVG may nest another).
fn svgs(page: &str) -> Vec<&str> {
    let mut found = Vec::new();
    let (mut depth, mut start) = (0usize, 0usize);
    let mut at = 0;
    while let Some(next) = page[at..].find('<') {
        let i = at + next;
        if page[i..].starts_with("<svg") {
            if depth == 0 {
                start = i;
            }
            depth += 1;
        } else if page[i..].starts_with("</svg>") {
            depth = depth.checked_sub(1).expect("an </svg> without its start");
            if depth == 0 {
                found.push(&page[start..i + 6]);
            }
        }
        at = i + 1;
    }
    assert_eq!(depth, 0, "an <svg> without its end");
    found
}

/// The texts of the elements of class `class` in `svg`.
fn texts_of(svg: &roxmltree::Document, class: &str) -> Vec<String> {
    svg.descendants()
        .filter(|n| n.attribute("class") == Some(class))
        .filter_map(|n| n.text())
        .map(str::to_string)
        .collect()
}

/// Every SVG of the report parses as XML; the board views' RMS shown are camera.json's, the
/// uncertainty map's range is the one the camera stage computes again from the sample's boards,
/// the cross-validation's figures are camera.json's, and each worst-bar crop is written and its
/// figure is its photo's worst limb residual in i4-params.json.
fn the_reports_pictures_are_valid_svg_and_carry_the_runs_numbers(
    report: &str,
    out: &std::path::Path,
    sample: &str,
) {
    let pictures = svgs(report);
    assert!(
        pictures.len() >= 6,
        "{} SVGs in report.html",
        pictures.len()
    );
    let parsed: Vec<roxmltree::Document> = pictures
        .iter()
        .map(|svg| roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("{e}: {svg:.200}")))
        .collect();
    let all =
        |class: &str| -> Vec<String> { parsed.iter().flat_map(|d| texts_of(d, class)).collect() };

    let camera: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("camera.json")).unwrap()).unwrap();
    let views_rms: Vec<String> = camera["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["used"].as_bool().unwrap())
        .map(|v| format!("{:.3}", v["rms_px"].as_f64().unwrap()))
        .collect();
    assert_eq!(
        all("view-rms"),
        views_rms,
        "per-view RMS against camera.json"
    );

    // The camera stage once more on the sample's boards: the maps are the run's.
    let inputs = legcal_pipeline::Inputs::load(std::path::Path::new(sample)).unwrap();
    let board = legcal_pipeline::camera::calibration_board(&inputs).unwrap();
    let stage = legcal_pipeline::camera::calibrate(
        &std::path::Path::new(sample).join("camera"),
        &board,
        false,
        &legcal_pipeline::Silent,
    )
    .unwrap();
    let section = legcal_pipeline::camera_section::section(&stage);
    let (lo, hi) = section.uncertainty.as_ref().unwrap().range().unwrap();
    let (cv_lo, cv_hi) = section
        .cross_validation
        .as_ref()
        .unwrap()
        .map
        .range()
        .unwrap();
    assert_eq!(
        all("legend-min"),
        [format!("{lo:.3}"), format!("{cv_lo:.3}")],
        "the maps' smallest values"
    );
    assert_eq!(
        all("legend-max"),
        [format!("{hi:.3}"), format!("{cv_hi:.3}")],
        "the maps' largest values"
    );
    let uncertainty = &camera["projection_uncertainty"];
    let cv = &camera["cross_validation"];
    for figure in [
        format!(
            "At the image centre {:.3} px",
            uncertainty["centre_px"].as_f64().unwrap()
        ),
        format!("differ by {:.3} px RMS", cv["rms_px"].as_f64().unwrap()),
        format!("({:.3} px)", cv["predicted_rms_px"].as_f64().unwrap()),
    ] {
        assert!(report.contains(&figure), "report.html lacks {figure:?}");
    }
    let scatter_rms = all("scatter-rms");
    assert_eq!(
        scatter_rms,
        [format!("{:.3}", camera["rms_px"].as_f64().unwrap())],
        "the corner residuals' RMS against camera.json's"
    );

    // The worst-bar crops: one per photo, written, linked, each figure its photo's worst.
    let params: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("i4-params.json")).unwrap())
            .unwrap();
    let photos = params["residuals"]["refinement"]["photos"]
        .as_array()
        .unwrap();
    for photo in photos {
        let image = photo["image"].as_str().unwrap();
        let crop = format!(
            "overlays/worst-bar/{}",
            image.replace('_', "__").replace('/', "_")
        );
        assert!(out.join(&crop).is_file(), "{crop} not written");
        assert!(
            report.contains(&format!("src=\"{crop}\"")),
            "{crop} not shown"
        );
    }
    let shown: Vec<&str> = report
        .split("class=\"worst-residual\">")
        .skip(1)
        .map(|rest| {
            rest.split('<')
                .next()
                .unwrap()
                .trim_start_matches(['+', '-'])
        })
        .collect();
    let worst: Vec<String> = photos
        .iter()
        .map(|p| format!("{:.3}", p["worst_px"].as_f64().unwrap()))
        .collect();
    assert_eq!(
        shown, worst,
        "the crops' figures against i4-params.json's worst_px"
    );
}

#[test]
fn a_dataset_without_legs_csv_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    std::fs::create_dir_all(&set).unwrap();
    let sample = concat!(env!("CARGO_MANIFEST_DIR"), "/../../calib-data/sample");
    std::fs::copy(format!("{sample}/i4.toml"), set.join("i4.toml")).unwrap();
    let out = dir.path().join("out");
    let run = legcal(&["run", set.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(message.contains("legs.csv"), "{message}");
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn too_few_poses_are_named_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("set");
    let set_str = set.to_str().unwrap();
    simulate_small(set_str, 7, 2, 0, 6);
    // One lock1 photo only: step 1 cannot find joint centre 1.
    let csv = std::fs::read_to_string(set.join("legs.csv")).unwrap();
    let mut lock1 = 0;
    let kept: Vec<&str> = csv
        .lines()
        .filter(|line| {
            if line.ends_with(",lock1") {
                lock1 += 1;
                lock1 == 1
            } else {
                true
            }
        })
        .collect();
    std::fs::write(set.join("legs.csv"), kept.join("\n") + "\n").unwrap();
    let out = dir.path().join("out");
    let run = legcal(&[
        "run",
        set_str,
        "--out",
        out.to_str().unwrap(),
        "--no-overlays",
    ]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(
        message.contains("lock1") && message.contains("at least 2"),
        "{message}"
    );
    assert!(!out.exists(), "nothing is written");
}
