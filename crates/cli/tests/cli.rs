//! The `legcal` binary end to end: exit codes, files written, messages a user can act on.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and benchmark code: a failure should stop it loudly

mod common;

use std::process::Output;

use common::{legcal, text};

use std::path::Path;

use legcal_dataset::{ParamsFile, TruthFile};

fn synth(dir: &Path, noise: &str) {
    let out = legcal(&[
        "synth-axes",
        "--out",
        dir.to_str().unwrap(),
        "--seed",
        "3",
        "--noise",
        noise,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

fn identify(dir: &Path, extra: &[&str]) -> Output {
    let axes = dir.join("axes.json");
    let config = dir.join("i4.toml");
    let legs = dir.join("legs.csv");
    let out = dir.join("result");
    let mut args = vec![
        "identify",
        "--axes",
        axes.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--legs",
        legs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    legcal(&args)
}

/// Worst parameter error through the files on noise-free axes (m).
const NOISE_FREE_TOLERANCE_M: f64 = 1e-9;

#[test]
fn synth_then_identify_recovers_the_truth_through_the_files() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "none");
    let out = identify(dir.path(), &[]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("identified"),
        "{}",
        text(&out.stdout)
    );
    let written = std::fs::read_to_string(dir.path().join("result/i4-params.json")).unwrap();
    let params: ParamsFile = serde_json::from_str(&written).unwrap();
    let truth = TruthFile::load(&dir.path().join("truth.json")).unwrap();
    let (found, truth) = (params.params.to_array(), truth.params.to_array());
    for i in 0..7 {
        assert!(
            (found[i] - truth[i]).abs() <= NOISE_FREE_TOLERANCE_M,
            "{i}: {} vs {}",
            found[i],
            truth[i]
        );
    }
    assert!(params.tool.command_line.contains("identify"));
    assert_eq!(params.method, "four_step");
}

#[test]
fn noisy_axes_get_standard_deviations_and_json_output() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "cylinder");
    let out = identify(dir.path(), &["--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let params: ParamsFile = serde_json::from_str(&text(&out.stdout)).unwrap();
    let std = params.std.expect("covariances propagate");
    assert!(std.l > 1e-6 && std.l < 1e-3, "std of L {} m", std.l);
}

#[test]
fn an_existing_result_is_not_overwritten_without_force() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "none");
    assert_eq!(identify(dir.path(), &[]).status.code(), Some(0));
    let again = identify(dir.path(), &[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(
        text(&again.stderr).contains("--force"),
        "{}",
        text(&again.stderr)
    );
    assert_eq!(identify(dir.path(), &["--force"]).status.code(), Some(0));
    // synth-axes refuses too.
    let out = legcal(&["synth-axes", "--out", dir.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("i4.toml exists"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_missing_input_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "none");
    std::fs::remove_file(dir.path().join("axes.json")).unwrap();
    let out = identify(dir.path(), &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("axes.json"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_lock_set_that_is_not_locked_names_the_photo() {
    // legs.csv says lock2 for legs/0006.png..0010.png; move q2 of one photo by 1 mm.
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "none");
    let path = dir.path().join("legs.csv");
    let csv = std::fs::read_to_string(&path).unwrap();
    let edited: Vec<String> = csv
        .lines()
        .map(|line| {
            if line.starts_with("legs/0008.png") {
                let mut fields: Vec<String> = line.split(',').map(str::to_string).collect();
                let q2: f64 = fields[2].parse().unwrap();
                fields[2] = format!("{:?}", q2 + 1e-3);
                fields.join(",")
            } else {
                line.to_string()
            }
        })
        .collect();
    std::fs::write(&path, edited.join("\n")).unwrap();
    let out = identify(dir.path(), &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("legs/0008.png") && stderr.contains("lock2"),
        "{stderr}"
    );
}

#[test]
fn an_os_error_is_printed_once() {
    let sample = concat!(env!("CARGO_MANIFEST_DIR"), "/../../calib-data/sample");
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing-camera.json");
    let out = dir.path().join("axes.json");
    let run = legcal(&[
        "legs",
        sample,
        "--camera",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(message.contains("missing-camera.json"), "{message}");
    assert_eq!(message.matches("(os error 2)").count(), 1, "{message}");
}
