//! Signals: a command interrupted by SIGINT or SIGTERM removes its transaction in progress
//! (`legcal_dataset::transaction`) and exits 130 or 143.

use legcal_dataset::transaction::IN_PROGRESS;

/// On SIGINT or SIGTERM: the transaction in progress removed, exit code 128 + the signal
/// (130, 143), as other Unix tools.
pub fn exit_cleanly_on_signals() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            let name = if signal == SIGINT {
                "SIGINT"
            } else {
                "SIGTERM"
            };
            // Waits for a commit in progress; then nothing is half-written.
            let guard = IN_PROGRESS.lock();
            let cleaned = match guard {
                Ok(mut slot) => slot.take().map(|(staging, lock)| {
                    let _ = std::fs::remove_dir_all(staging);
                    let _ = std::fs::remove_file(lock);
                }),
                Err(_) => None,
            };
            let what = if cleaned.is_some() {
                "; nothing was written, earlier outputs are as they were"
            } else {
                ""
            };
            eprintln!("interrupted by {name}{what}");
            std::process::exit(128 + signal);
        }
    });
}
