//! Writing results: never overwrite silently.

use std::path::{Path, PathBuf};

use crate::DatasetError;

/// Whether an existing file may be replaced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overwrite {
    /// An existing file is an error ([`DatasetError::WouldOverwrite`]): the default.
    Refuse,
    /// An existing file is replaced (`--force`).
    Allow,
}

/// The file name of `path` with `extension` (such as `.json`, any case) taken off its end, and
/// only that: a dot inside the name is not an extension (`cam-blur1.3` stays whole, where
/// `Path::file_stem` would give `cam-blur1`); `None` for a path without a file name. The name
/// of a file written beside another under the same stem.
pub fn name_without_extension(path: &Path, extension: &str) -> Option<String> {
    let name = path.file_name()?.to_string_lossy().into_owned();
    Some(match name.len().checked_sub(extension.len()) {
        Some(cut) if name.is_char_boundary(cut) && name[cut..].eq_ignore_ascii_case(extension) => {
            name[..cut].to_string()
        }
        _ => name,
    })
}

/// Fails with [`DatasetError::WouldOverwrite`] when `path` exists and overwriting is refused.
/// Call it for every output before the long work starts.
pub fn check_writable(path: &Path, overwrite: Overwrite) -> Result<(), DatasetError> {
    if overwrite == Overwrite::Refuse && path.exists() {
        return Err(DatasetError::WouldOverwrite {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// Writes `contents` to `path` (creating its folder), through a temporary file (`path` with
/// `.partial` appended) renamed into place so that a crash never leaves half a file.
pub fn write_file(path: &Path, contents: &str, overwrite: Overwrite) -> Result<(), DatasetError> {
    check_writable(path, overwrite)?;
    let write_error = |source| DatasetError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(write_error)?;
    }
    let mut temporary: PathBuf = path.to_path_buf();
    temporary.as_mut_os_string().push(".partial");
    std::fs::write(&temporary, contents).map_err(write_error)?;
    std::fs::rename(&temporary, path).map_err(write_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_to_overwrite_without_permission() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out/i4-params.json");
        write_file(&path, "1", Overwrite::Refuse).unwrap();
        let error = write_file(&path, "2", Overwrite::Refuse).unwrap_err();
        assert!(error.to_string().contains("--force"), "{error}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "1");
        write_file(&path, "3", Overwrite::Allow).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "3");
    }
}
