//! Files the user names on the command line (`--out`, `--chrome`).

use crate::cli::failure::Failure;

/// Writes a file the user named with `flag` (`--out`, `--chrome`) through a temporary file and a
/// rename, and says so on stderr; `fallback` names it when the path has no file name. A path
/// whose directory does not exist is bad input, refused before anything is written.
pub(super) fn write_user_file(flag: &str, path: &std::path::Path, fallback: &str, bytes: &[u8]) -> Result<(), Failure> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        return Err(Failure::Input(anyhow::anyhow!(
            "invalid {flag} {}: {} is not a directory, expected a file in an existing directory",
            path.display(),
            parent.display()
        )));
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| fallback.into());
    crate::rundir::write_atomic(parent, &name, bytes)
        .map_err(|e| Failure::Run(anyhow::Error::new(e).context(format!("cannot write {}", path.display()))))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
