//! A command's outputs as a transaction: all of them or none.
//!
//! The outputs are written into a staging folder beside their destination
//! (`.NAME.staging-PID`) and moved into place by [`Transaction::commit`]; until then the
//! previous outputs are untouched. A lock file beside the destination (`.NAME.lock`, holding
//! the pid and the start time) refuses a second command on the same destination; one left by a
//! killed command (its pid no longer runs) is taken over, and so is its staging folder, each
//! said in [`Transaction::notes`]. [`IN_PROGRESS`] names what a signal handler must remove
//! (the CLI's exits 130 or 143 after SIGINT or SIGTERM); the commit holds it while it moves
//! files, so a signal during the commit waits for it to finish.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use crate::DatasetError;

/// The result of the transaction's steps.
type Result<T> = std::result::Result<T, DatasetError>;

/// An I/O error as an output error: `what` (naming the path), then the error.
fn io(what: String) -> impl FnOnce(std::io::Error) -> DatasetError {
    move |e| DatasetError::Output(format!("{what}: {e}"))
}

/// What an interrupted process must remove (the signal handler of the command takes it): the staging folder and the lock of the
/// transaction in progress. The commit holds the mutex while it moves files.
pub static IN_PROGRESS: Mutex<Option<(PathBuf, PathBuf)>> = Mutex::new(None);

/// What is written.
enum Target {
    /// A folder that the staging folder replaces whole.
    Folder(PathBuf),
    /// Files, each moved from the staging folder to its path.
    Files(Vec<PathBuf>),
}

/// Outputs being written.
pub struct Transaction {
    target: Target,
    staging: PathBuf,
    lock: PathBuf,
    done: bool,
    /// What was found and cleaned up when it began (a stale lock, debris), as sentences.
    pub notes: Vec<String>,
}

/// `.NAME.SUFFIX` beside `path`.
fn beside(path: &Path, suffix: &str) -> Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| {
        DatasetError::Output(format!("{}: not a file or folder name", path.display()))
    })?;
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    Ok(parent.join(format!(".{}.{suffix}", name.to_string_lossy())))
}

/// Whether process `pid` still runs.
fn running(pid: u32) -> bool {
    pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists()
}

/// Takes the lock beside `destination`, or says who holds it.
fn take_lock(destination: &Path, notes: &mut Vec<String>) -> Result<PathBuf> {
    let lock = beside(destination, "lock")?;
    if let Some(parent) = lock.parent() {
        std::fs::create_dir_all(parent)
            .map_err(io(format!("cannot create {}", parent.display())))?;
    }
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let content = format!("{} {now}\n", std::process::id());
    for _ in 0..2 {
        match std::fs::File::create_new(&lock) {
            Ok(_) => {
                std::fs::write(&lock, &content)
                    .map_err(io(format!("cannot write {}", lock.display())))?;
                return Ok(lock);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let held = std::fs::read_to_string(&lock).unwrap_or_default();
                let mut words = held.split_whitespace();
                let pid = words.next().and_then(|p| p.parse::<u32>().ok());
                let since = words.next().and_then(|t| t.parse::<u64>().ok());
                match pid {
                    Some(pid) if running(pid) => return Err(DatasetError::Output(format!(
                        "{} is being written by another legcal (pid {pid}, for {} s; its lock is {}): wait for it, or choose another output",
                        destination.display(),
                        since.map_or(0, |t| now.saturating_sub(t)),
                        lock.display()
                    ))),
                    _ => {
                        notes.push(format!(
                            "{} was left by a legcal that no longer runs{}; taken over",
                            lock.display(),
                            pid.map_or(String::new(), |p| format!(" (pid {p})"))
                        ));
                        std::fs::remove_file(&lock)
                            .map_err(io(format!("cannot remove {}", lock.display())))?;
                    }
                }
            }
            Err(e) => {
                return Err(io(format!(
                    "cannot write beside {} (the lock {})",
                    destination.display(),
                    lock.display()
                ))(e))
            }
        }
    }
    Err(DatasetError::Output(format!(
        "cannot take the lock {}",
        lock.display()
    )))
}

/// Removes the staging folders and old copies beside `destination` that commands which no
/// longer run left behind, and says so. An old copy whose command died while swapping folders,
/// before the new one was in place (`destination` missing), is put back instead.
fn remove_debris(destination: &Path, notes: &mut Vec<String>) {
    let (Ok(staging), Some(parent)) = (beside(destination, "staging-"), destination.parent())
    else {
        return;
    };
    let prefix = staging
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let old = prefix.replace(".staging-", ".old-");
    let parent = if parent.as_os_str().is_empty() {
        Path::new(".")
    } else {
        parent
    };
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let pid = name
            .strip_prefix(&prefix)
            .or_else(|| name.strip_prefix(&old))
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid.filter(|&p| !running(p)) {
            let path = entry.path();
            if name.starts_with(&old) && !destination.exists() {
                if std::fs::rename(&path, destination).is_ok() {
                    notes.push(format!(
                        "{} put back from {}, where an interrupted legcal (pid {pid}) had moved it",
                        destination.display(),
                        path.display()
                    ));
                }
                continue;
            }
            let removed = std::fs::remove_dir_all(&path).or_else(|_| std::fs::remove_file(&path));
            if removed.is_ok() {
                notes.push(format!(
                    "removed {}, left by an interrupted legcal (pid {pid})",
                    path.display()
                ));
            }
        }
    }
}

impl Transaction {
    /// Outputs that replace the folder `folder` whole.
    pub fn folder(folder: &Path) -> Result<Transaction> {
        Transaction::begin(Target::Folder(folder.to_path_buf()), folder)
    }

    /// Outputs that are the files `files` (the first one names the lock and the staging
    /// folder).
    pub fn files(files: &[PathBuf]) -> Result<Transaction> {
        let first = files
            .first()
            .ok_or_else(|| DatasetError::Output("no output file".to_string()))?
            .clone();
        Transaction::begin(Target::Files(files.to_vec()), &first)
    }

    fn begin(target: Target, destination: &Path) -> Result<Transaction> {
        let mut notes = Vec::new();
        let lock = take_lock(destination, &mut notes)?;
        remove_debris(destination, &mut notes);
        let staging = beside(destination, &format!("staging-{}", std::process::id()))?;
        let result = std::fs::create_dir_all(&staging)
            .map_err(io(format!("cannot write beside {}", destination.display())));
        if let Err(e) = result {
            let _ = std::fs::remove_file(&lock);
            return Err(e);
        }
        if let Ok(mut slot) = IN_PROGRESS.lock() {
            *slot = Some((staging.clone(), lock.clone()));
        }
        Ok(Transaction {
            target,
            staging,
            lock,
            done: false,
            notes,
        })
    }

    /// The folder to write into: the staged copy of the output folder, or the folder in which
    /// [`Transaction::staged`] puts each file.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Fails when the staging folder's file system has less than `bytes` free (checked before
    /// the work starts; the commit moves files within that file system).
    pub fn ensure_space(&self, bytes: u64) -> Result<()> {
        let Ok(stats) = rustix::fs::statvfs(&self.staging) else {
            return Ok(());
        };
        let free = stats.f_bavail.saturating_mul(stats.f_frsize);
        if free < bytes {
            return Err(DatasetError::Output(format!(
                "{}: {:.1} MB free, and the outputs need about {:.1} MB: free some space or choose another output",
                self.staging.parent().unwrap_or(&self.staging).display(),
                free as f64 / 1e6,
                bytes as f64 / 1e6
            )));
        }
        Ok(())
    }

    /// Where the output file `path` is staged.
    pub fn staged(&self, path: &Path) -> PathBuf {
        match path.file_name() {
            Some(name) => self.staging.join(name),
            None => self.staging.join("output"),
        }
    }

    /// Moves the outputs into place. For a folder: the old one aside, the new one in, the old
    /// one removed; for files: each moved over its old version (a staged folder among them
    /// replaces its folder whole).
    pub fn commit(mut self) -> Result<()> {
        let guard = IN_PROGRESS.lock();
        let moved = match &self.target {
            Target::Folder(folder) => self.replace_folder(&self.staging, folder),
            Target::Files(files) => files.iter().try_for_each(|file| {
                let staged = self.staged(file);
                if !staged.exists() {
                    return Ok(());
                }
                if staged.is_dir() {
                    return self.replace_folder(&staged, file);
                }
                if let Some(parent) = file.parent().filter(|p| !p.as_os_str().is_empty()) {
                    std::fs::create_dir_all(parent)
                        .map_err(io(format!("cannot create {}", parent.display())))?;
                }
                std::fs::rename(&staged, file)
                    .map_err(io(format!("cannot move {} into place", file.display())))
            }),
        };
        if moved.is_ok() {
            let _ = std::fs::remove_dir_all(&self.staging);
            let _ = std::fs::remove_file(&self.lock);
            self.done = true;
            if let Ok(mut slot) = guard {
                *slot = None;
            }
        }
        moved
    }

    /// `folder` replaced whole by `source`: the old one aside, the new one in, the old removed.
    fn replace_folder(&self, source: &Path, folder: &Path) -> Result<()> {
        let old = beside(folder, &format!("old-{}", std::process::id()))?;
        let had_old = folder.exists();
        if had_old {
            std::fs::rename(folder, &old)
                .map_err(io(format!("cannot move {} aside", folder.display())))?;
        }
        if let Err(e) = std::fs::rename(source, folder) {
            if had_old {
                let _ = std::fs::rename(&old, folder);
            }
            return Err(io(format!("cannot move the new {} in", folder.display()))(
                e,
            ));
        }
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
        }
        Ok(())
    }
}

impl Drop for Transaction {
    /// Without a commit, nothing is left: the staging folder and the lock are removed.
    fn drop(&mut self) {
        if !self.done {
            let guard = IN_PROGRESS.lock();
            let _ = std::fs::remove_dir_all(&self.staging);
            let _ = std::fs::remove_file(&self.lock);
            if let Ok(mut slot) = guard {
                *slot = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pid that no process has (above Linux's default pid_max of 4194304).
    const DEAD_PID: u32 = 4_194_999;

    #[test]
    fn a_folder_moved_aside_by_a_command_that_died_mid_swap_is_put_back() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let aside = dir.path().join(format!(".out.old-{DEAD_PID}"));
        std::fs::create_dir_all(&aside).unwrap();
        std::fs::write(aside.join("i4-params.json"), "earlier").unwrap();
        let transaction = Transaction::folder(&out).unwrap();
        assert!(
            transaction.notes.iter().any(|n| n.contains("put back")),
            "{:?}",
            transaction.notes
        );
        drop(transaction);
        assert_eq!(
            std::fs::read_to_string(out.join("i4-params.json")).unwrap(),
            "earlier"
        );
        assert!(!aside.exists());
    }

    #[test]
    fn a_commit_replaces_the_folder_and_leaves_nothing_beside_it() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join("a"), "old").unwrap();
        let transaction = Transaction::folder(&out).unwrap();
        std::fs::write(transaction.dir().join("b"), "new").unwrap();
        transaction.commit().unwrap();
        assert!(!out.join("a").exists());
        assert_eq!(std::fs::read_to_string(out.join("b")).unwrap(), "new");
        let beside: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(beside.len(), 1, "{beside:?}");
    }
}
