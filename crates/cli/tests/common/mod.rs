//! What every command-line test needs: running the binary and reading what it printed.

// Each test file compiles this module on its own and uses part of it.
#![allow(dead_code)]

use std::process::{Command, Output};

/// Runs `legcal` with these arguments.
pub fn legcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_legcal"))
        .args(args)
        .output()
        .expect("the legcal binary runs")
}

/// Standard error as text.
pub fn stderr(out: &Output) -> String {
    text(&out.stderr)
}

/// Bytes as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Renders a small dataset into `out` (`legcal simulate`); panics with its stderr on failure.
pub fn simulate_small(out: &str, seed: u32, lock_photos: u32, free_photos: u32, board_photos: u32) {
    let made = legcal(&[
        "simulate",
        "--out",
        out,
        "--seed",
        &seed.to_string(),
        "--lock-photos",
        &lock_photos.to_string(),
        "--free-photos",
        &free_photos.to_string(),
        "--board-photos",
        &board_photos.to_string(),
    ]);
    assert!(made.status.success(), "{}", text(&made.stderr));
}
