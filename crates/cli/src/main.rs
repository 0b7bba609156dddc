//! `legcal`: calibrate the kinematics of an I4 parallel robot from photos of its legs.
//!
//! Results go to stdout (`--json` for machines), progress and warnings to stderr.
//! Exit codes: 0 ok; 1 finished but a quality gate failed; 2 error; 64 usage error (sysexits'
//! `EX_USAGE`: an unknown option, a missing argument); 130/143 interrupted (SIGINT/SIGTERM).

mod camera_cmd;
mod generate_cmd;
mod identify_cmd;
mod legs_cmd;
mod plan_cmd;
mod run_cmd;
mod signals;
mod simulate_cmd;
mod synth_cmd;
mod ui;

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
use legcal_dataset::output::Overwrite;

pub use ui::{Progress, Ui};

/// Calibrate the kinematics of an I4 parallel robot from photos of its legs.
#[derive(Parser, Debug)]
#[command(name = "legcal", version, about, after_long_help = SAMPLE_SESSION)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    ui: ui::Flags,
}

const SAMPLE_SESSION: &str = "\
Everything, on the sample and on your own dataset:

  legcal run
  legcal run DATASET --out DIR
  legcal run DATASET --out DIR --camera DIR/camera.json   (reuse a camera calibration)

Calibrating the camera once:

  legcal camera DATASET/camera --config DATASET/i4.toml --out DATASET/camera.json

A rendered dataset with known truth:

  legcal simulate --out /tmp/sample --seed 1

A session on synthetic bar axes:

  legcal synth-axes --out /tmp/i4 --seed 1
  legcal identify --axes /tmp/i4/axes.json --config /tmp/i4/i4.toml \\
                  --legs /tmp/i4/legs.csv --out /tmp/i4/result

Shell completions and the man page:

  legcal completions bash > ~/.local/share/bash-completion/completions/legcal
  legcal man | man -l -
  legcal man --out /usr/local/share/man/man1

Exit codes: 0 ok; 1 finished but a quality gate failed; 2 error; 64 usage error (an unknown
option, a missing argument); 130/143 interrupted (SIGINT/SIGTERM).";

#[derive(Subcommand, Debug)]
enum Command {
    /// Everything: camera, limb edges, the four steps, the refinement, validation and
    /// report.html (calib-data/sample when no dataset is named).
    Run(run_cmd::Args),
    /// Calibrate the camera's intrinsics from a folder of checkerboard photos (camera.json).
    Camera(camera_cmd::Args),
    /// Identify the seven I4 parameters from bar axes (axes.json) with the paper's four steps.
    Identify(identify_cmd::Args),
    /// Find the limb edges of every bar in the leg photos and write the bars' axes (axes.json).
    Legs(legs_cmd::Args),
    /// Which leg photos to take, and the accuracy they will give, before taking them (plan.csv,
    /// plan.html); --check predicts for photos already chosen.
    Plan(plan_cmd::Args),
    /// Render a synthetic dataset (leg and board photos, encoders) with known ground truth.
    Simulate(simulate_cmd::Args),
    /// Write a synthetic dataset of bar axes with known ground truth (no photos).
    SynthAxes(synth_cmd::Args),
    /// Print a shell completion script on stdout (e.g. `legcal completions bash >
    /// ~/.local/share/bash-completion/completions/legcal`).
    Completions(generate_cmd::CompletionsArgs),
    /// Print the man page legcal(1) as roff on stdout (`legcal man | man -l -`), or write a page
    /// per subcommand with --out.
    Man(generate_cmd::ManArgs),
}

/// How a command ended when it did not fail outright.
pub enum Outcome {
    Ok,
    GateFailed,
}

impl Outcome {
    /// `Ok` when no quality gate failed; else each failed gate printed to stderr, `GateFailed`.
    pub fn of_gates(failed: &[String]) -> Outcome {
        if failed.is_empty() {
            return Outcome::Ok;
        }
        for gate in failed {
            eprintln!("quality gate failed: {gate}");
        }
        Outcome::GateFailed
    }
}

/// Begins writing `outputs` as a transaction; its notes (a stale lock taken over, debris
/// removed) on stderr, unless `--quiet`.
pub fn transaction(
    ui: &Ui,
    outputs: Result<legcal_dataset::transaction::Transaction, legcal_dataset::DatasetError>,
) -> anyhow::Result<legcal_dataset::transaction::Transaction> {
    let transaction = outputs?;
    for note in &transaction.notes {
        ui.info(format_args!("note: {note}"));
    }
    Ok(transaction)
}

/// `--force` as the file writers' policy.
pub fn overwrite_of(force: bool) -> Overwrite {
    if force {
        Overwrite::Allow
    } else {
        Overwrite::Refuse
    }
}

/// The error and its causes, "a: b: c", leaving out a cause whose text the message already
/// holds (the errors that quote their source would otherwise print it twice).
fn message_of(error: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

/// Exit code of a usage error: sysexits' `EX_USAGE`, apart from 2 (an error while running).
const EXIT_USAGE: u8 = 64;

/// The parsed command line; on a usage error, clap's message and exit 64 (clap's own exit code
/// for it is 2, which here means an error while running); `--help` and `--version` print and
/// exit 0.
fn parse_or_exit() -> Cli {
    match Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) => {
            // Help and version go to stdout; an error (an unknown option, a missing argument or
            // subcommand, help shown for lack of one) to stderr.
            let code = if error.use_stderr() { EXIT_USAGE } else { 0 };
            let _ = error.print();
            std::process::exit(i32::from(code));
        }
    }
}

/// OpenBLAS, which Debian's OpenCV reaches through LAPACK (the SVDs of `calibrateCamera`),
/// reads its thread count when it is loaded, before `main`: where `OPENBLAS_NUM_THREADS` is not
/// set, the program starts itself again with it at 1. OpenBLAS's workers wait for work by
/// spinning on `sched_yield`; beside four busy processes on 2 cores they took `legcal camera`
/// on the sample from 4 s to 110 s of wall time at 3–5 s of CPU (10 s with one thread). legcal
/// runs its photos in parallel itself. Where the program cannot start itself again, it goes on
/// as it is.
fn one_blas_thread() {
    use std::os::unix::process::CommandExt;
    const VAR: &str = "OPENBLAS_NUM_THREADS";
    if std::env::var_os(VAR).is_some() {
        return;
    }
    let Ok(exe) = std::env::current_exe() else {
        return;
    };
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_else(|| exe.clone().into_os_string());
    // `exec` returns only when it fails.
    let _ = std::process::Command::new(&exe)
        .arg0(arg0)
        .args(args)
        .env(VAR, "1")
        .exec();
}

fn main() -> ExitCode {
    one_blas_thread();
    let cli = parse_or_exit();
    signals::exit_cleanly_on_signals();
    let ui = Ui::of(&cli.ui);
    let result = match cli.command {
        Command::Run(args) => run_cmd::run(&args, &ui),
        Command::Camera(args) => camera_cmd::run_command(&args, &ui),
        Command::Identify(args) => identify_cmd::run(&args, &ui),
        Command::Legs(args) => legs_cmd::run(&args, &ui),
        Command::Plan(args) => plan_cmd::run(&args, &ui),
        Command::Simulate(args) => simulate_cmd::run(&args, &ui),
        Command::SynthAxes(args) => synth_cmd::run(&args, &ui),
        Command::Completions(args) => generate_cmd::completions(&args, Cli::command()),
        Command::Man(args) => generate_cmd::man(&args, Cli::command(), &ui),
    };
    match result {
        Ok(Outcome::Ok) => ExitCode::SUCCESS,
        Ok(Outcome::GateFailed) => ExitCode::from(1),
        Err(error) => {
            eprintln!("error: {}", message_of(&error));
            ExitCode::from(2)
        }
    }
}
