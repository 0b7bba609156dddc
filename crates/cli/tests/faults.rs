//! A run is a transaction: signals, failures, concurrent runs, unusable photos and paths, each
//! with its exit code, its message, and the previous outputs byte-identical (errors, signals)
//! or replaced whole (exit 0 / 1). The binary is run on a copy of calib-data/sample with its
//! camera given (`--camera`), without overlays, to stay quick.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failure should stop it loudly

mod common;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use common::{legcal, text};

const SAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../calib-data/sample");

/// A copy of the sample (photos linked, small files copied) and a camera.json for it.
struct Workspace {
    dir: tempfile::TempDir,
}

impl Workspace {
    fn new() -> Workspace {
        let dir = tempfile::tempdir().unwrap();
        let set = dir.path().join("set");
        std::fs::create_dir_all(set.join("legs")).unwrap();
        for file in ["i4.toml", "legs.csv", "straightness.csv"] {
            std::fs::copy(Path::new(SAMPLE).join(file), set.join(file)).unwrap();
        }
        for entry in std::fs::read_dir(Path::new(SAMPLE).join("legs")).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), set.join("legs").join(entry.file_name())).unwrap();
        }
        let truth: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(Path::new(SAMPLE).join("truth.json")).unwrap(),
        )
        .unwrap();
        let mut camera = truth["camera"].clone();
        camera["rms_px"] = 0.1.into();
        camera["std"] = serde_json::json!({"fx": 0.1, "fy": 0.1, "cx": 0.1, "cy": 0.1,
                                            "dist": [0.0, 0.0, 0.0, 0.0, 0.0]});
        std::fs::write(dir.path().join("camera.json"), camera.to_string()).unwrap();
        Workspace { dir }
    }

    fn set(&self) -> PathBuf {
        self.dir.path().join("set")
    }

    fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    /// `legcal run` arguments on the copy, into `out/`.
    fn run_args(&self) -> Vec<String> {
        [
            "run",
            self.set().to_str().unwrap(),
            "--out",
            self.out().to_str().unwrap(),
            "--camera",
            self.dir.path().join("camera.json").to_str().unwrap(),
            "--no-overlays",
            "--force",
        ]
        .map(String::from)
        .to_vec()
    }

    fn run(&self, extra: &[&str]) -> std::process::Output {
        let mut args = self.run_args();
        args.extend(extra.iter().map(|s| s.to_string()));
        legcal(&args.iter().map(String::as_str).collect::<Vec<_>>())
    }

    /// Every file below the workspace's folder (but the dataset) with its bytes.
    fn snapshot(&self) -> BTreeMap<PathBuf, Vec<u8>> {
        let mut files = BTreeMap::new();
        let mut stack = vec![self.dir.path().to_path_buf()];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path == self.set() {
                    continue;
                }
                if path.is_dir() {
                    stack.push(path);
                } else {
                    files.insert(path.clone(), std::fs::read(&path).unwrap());
                }
            }
        }
        files
    }

    /// A first run whose outputs the next ones must not damage.
    fn with_outputs() -> (Workspace, BTreeMap<PathBuf, Vec<u8>>) {
        let workspace = Workspace::new();
        let first = workspace.run(&[]);
        assert_eq!(first.status.code(), Some(0), "{}", text(&first.stderr));
        let before = workspace.snapshot();
        (workspace, before)
    }

    /// Starts `legcal run` paused after `stage` and returns once it says so.
    fn paused_at(&self, stage: &str) -> Child {
        let mut child = Command::new(env!("CARGO_BIN_EXE_legcal"))
            .args(self.run_args())
            .env("LEGCAL_TEST_PAUSE_AFTER", stage)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let mut lines = BufReader::new(stderr).lines();
        let said = format!("paused after {stage}");
        loop {
            let line = lines.next().expect("the run paused").unwrap();
            if line == said {
                break;
            }
        }
        // Keep reading its stderr so that it never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        child
    }
}

fn kill(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn a_signal_at_any_stage_leaves_the_previous_outputs_as_they_were() {
    let (workspace, before) = Workspace::with_outputs();
    for (stage, signal, code) in [
        ("camera", "-INT", 130),
        ("legs", "-TERM", 143),
        ("refinement", "-INT", 130),
        ("second look", "-TERM", 143),
    ] {
        let mut child = workspace.paused_at(stage);
        kill(&child, signal);
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(code), "{signal} after {stage}");
        assert!(
            workspace.snapshot() == before,
            "{signal} after {stage}: the outputs or their folder changed"
        );
    }
}

#[test]
fn a_forced_run_that_fails_keeps_the_previous_outputs_and_says_why() {
    let (workspace, before) = Workspace::with_outputs();
    // A camera of another size: every photo is refused, then no bar is found.
    let camera = workspace.dir.path().join("camera.json");
    let text_before = std::fs::read_to_string(&camera).unwrap();
    std::fs::write(&camera, text_before.replace("1024", "2048")).unwrap();
    let before_camera = workspace.snapshot();
    let run = workspace.run(&[]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(message.contains("no bar was found"), "{message}");
    assert!(
        message.contains("but the camera is 2048×768"),
        "the warnings that explain the failure are printed: {message}"
    );
    assert!(workspace.snapshot() == before_camera);
    drop(before);
}

#[test]
fn a_second_run_on_the_same_output_is_refused_at_once() {
    let (workspace, before) = Workspace::with_outputs();
    let mut first = workspace.paused_at("legs");
    let second = workspace.run(&[]);
    let message = text(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{message}");
    assert!(
        message.contains(&format!("another legcal (pid {}", first.id())),
        "{message}"
    );
    kill(&first, "-TERM");
    first.wait().unwrap();
    assert!(workspace.snapshot() == before);
}

#[test]
fn a_lock_left_by_a_killed_run_is_taken_over() {
    let (workspace, before) = Workspace::with_outputs();
    let mut child = workspace.paused_at("camera");
    kill(&child, "-KILL");
    child.wait().unwrap();
    let lock = workspace.dir.path().join(".out.lock");
    assert!(lock.is_file(), "SIGKILL leaves the lock");
    let again = workspace.run(&[]);
    let message = text(&again.stderr);
    assert_eq!(again.status.code(), Some(0), "{message}");
    assert!(message.contains("no longer runs"), "{message}");
    assert!(
        message.contains("left by an interrupted legcal"),
        "{message}"
    );
    let after = workspace.snapshot();
    assert_eq!(
        after.keys().collect::<Vec<_>>(),
        before.keys().collect::<Vec<_>>(),
        "no debris"
    );
}

#[test]
fn unusable_photos_fail_a_gate_each_named_with_its_reason() {
    let (workspace, before) = Workspace::with_outputs();
    let legs = workspace.set().join("legs");
    std::fs::remove_file(legs.join("0021.png")).unwrap();
    std::fs::write(legs.join("0022.png"), b"").unwrap();
    let whole = std::fs::read(legs.join("0023.png")).unwrap();
    std::fs::write(legs.join("0023.png"), &whole[..whole.len() / 3]).unwrap();
    std::fs::write(legs.join("0024.png"), b"not an image").unwrap();
    std::fs::remove_file(legs.join("0025.png")).unwrap();
    std::fs::create_dir(legs.join("0025.png")).unwrap();
    let fifo = legs.join("0026.png");
    std::fs::remove_file(&fifo).unwrap();
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let run = workspace.run(&[]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{message}");
    for (photo, why) in [
        ("legs/0021.png", "cannot be read"),
        ("legs/0022.png", "cannot be read"),
        ("legs/0023.png", "cannot be read"),
        ("legs/0024.png", "cannot be read"),
        ("legs/0025.png", "not a regular file"),
        ("legs/0026.png", "not a regular file"),
    ] {
        assert!(
            message.contains(&format!("{photo} ({why}")),
            "{photo}: {why} not said: {message}"
        );
    }
    // Exit 1: the outputs are replaced whole, the gate in them.
    let params = std::fs::read_to_string(workspace.out().join("i4-params.json")).unwrap();
    assert!(params.contains("could not be used"));
    assert!(workspace.snapshot() != before);
    // With the flag, a warning.
    let allowed = workspace.run(&["--allow-missing-photos"]);
    assert_eq!(allowed.status.code(), Some(0), "{}", text(&allowed.stderr));
}

#[test]
fn photos_outside_the_dataset_are_refused_unless_allowed() {
    let (workspace, before) = Workspace::with_outputs();
    let csv_path = workspace.set().join("legs.csv");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    std::fs::write(
        &csv_path,
        csv.replacen("legs/0001.png", "../set/legs/0001.png", 1),
    )
    .unwrap();
    let run = workspace.run(&[]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(
        message.contains("outside the dataset folder") && message.contains("legs.csv"),
        "{message}"
    );
    assert!(workspace.snapshot() == before);
    let allowed = workspace.run(&["--allow-outside-dataset"]);
    assert_eq!(allowed.status.code(), Some(0), "{}", text(&allowed.stderr));
}

#[test]
fn an_output_folder_that_holds_other_files_or_the_dataset_is_refused() {
    let (workspace, before) = Workspace::with_outputs();
    std::fs::write(workspace.out().join("notes.txt"), b"mine").unwrap();
    let run = workspace.run(&[]);
    let message = text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{message}");
    assert!(message.contains("notes.txt"), "{message}");
    std::fs::remove_file(workspace.out().join("notes.txt")).unwrap();
    assert!(workspace.snapshot() == before);
    let set = workspace.set();
    let into_dataset = legcal(&[
        "run",
        set.to_str().unwrap(),
        "--out",
        set.to_str().unwrap(),
        "--force",
    ]);
    let message = text(&into_dataset.stderr);
    assert_eq!(into_dataset.status.code(), Some(2), "{message}");
    assert!(message.contains("is the dataset folder"), "{message}");
}

#[test]
fn outputs_are_the_same_with_one_thread_and_two() {
    let workspace = Workspace::new();
    let mut files = Vec::new();
    for threads in ["1", "2"] {
        let mut args = workspace.run_args();
        args.push("--json".into());
        let run = Command::new(env!("CARGO_BIN_EXE_legcal"))
            .args(&args)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
        let mut value: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(workspace.out().join("axes.json")).unwrap(),
        )
        .unwrap();
        value.as_object_mut().unwrap().remove("tool");
        let mut params: serde_json::Value = serde_json::from_str(&text(&run.stdout)).unwrap();
        params.as_object_mut().unwrap().remove("tool");
        params["residuals"]
            .as_object_mut()
            .unwrap()
            .remove("stages_s");
        files.push((value, params));
    }
    assert!(
        files[0] == files[1],
        "1 and 2 threads gave different outputs"
    );
}

/// Runs `script` with `sh` in a mount namespace of its own (the tests run as root, as CI
/// does); `$LEGCAL` is the binary, `$RUN` the run's arguments but `--out`.
fn in_mount_namespace(workspace: &Workspace, script: &str) -> std::process::Output {
    let mut args = workspace.run_args();
    let out = args.iter().position(|a| a == "--out").unwrap();
    args.drain(out..out + 2);
    Command::new("unshare")
        .args(["-m", "sh", "-c", script])
        .env("LEGCAL", env!("CARGO_BIN_EXE_legcal"))
        .env("RUN", args.join(" "))
        .env("W", workspace.dir.path().join("mnt"))
        .output()
        .unwrap()
}

#[test]
fn an_output_that_cannot_be_written_is_found_before_the_work() {
    let (workspace, before) = Workspace::with_outputs();
    std::fs::create_dir_all(workspace.dir.path().join("mnt")).unwrap();
    // The workspace's folder read-only (a bind mount), then a forced run into it.
    let script = r#"mount --bind "$W/.." "$W/.." && mount -o remount,ro,bind "$W/.." "$W/.." &&
        $LEGCAL $RUN --out "$W/../out"; echo "exit $?""#;
    let result = in_mount_namespace(&workspace, script);
    let (stdout, stderr) = (text(&result.stdout), text(&result.stderr));
    assert!(stdout.contains("exit 2"), "{stdout}\n{stderr}");
    assert!(stderr.contains("Read-only file system"), "{stderr}");
    assert!(
        !stderr.contains("legs:"),
        "refused before the photos were measured: {stderr}"
    );
    assert!(workspace.snapshot() == before);
}

#[test]
fn a_full_disk_is_found_before_the_work_and_leaves_the_previous_outputs() {
    let workspace = Workspace::new();
    std::fs::create_dir_all(workspace.dir.path().join("mnt")).unwrap();
    // A 3 MiB file system: one run's outputs (1.4 MB, axes.json most of it; 2.6 MB asked for)
    // fit, a second beside them does not.
    let script = r#"mount -t tmpfs -o size=3m none "$W" &&
        $LEGCAL $RUN --out "$W/out" > /dev/null 2>&1; echo "first $?";
        sums=$(cat "$W"/out/* | md5sum);
        $LEGCAL $RUN --out "$W/out"; echo "second $?";
        [ "$sums" = "$(cat "$W"/out/* | md5sum)" ] && echo same;
        ls -A "$W""#;
    let result = in_mount_namespace(&workspace, script);
    let (stdout, stderr) = (text(&result.stdout), text(&result.stderr));
    assert!(stdout.contains("first 0"), "{stdout}\n{stderr}");
    assert!(stdout.contains("second 2"), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("MB free, and the outputs need about"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("legs:"),
        "refused before the photos were measured: {stderr}"
    );
    assert!(
        stdout.contains("same"),
        "the previous outputs changed: {stdout}"
    );
    let listing: Vec<&str> = stdout
        .lines()
        .skip_while(|l| *l != "same")
        .skip(1)
        .collect();
    assert_eq!(listing, ["out"], "debris beside the output: {stdout}");
}
