//! Output paths: overlap checks that see through `..` and symlinks.

use std::path::{Path, PathBuf};

/// The path with its directory resolved (`..`, symlinks); the file itself
/// need not exist. `None` when the directory does not exist.
pub fn resolved(p: &Path) -> Option<PathBuf> {
    let name = p.file_name()?;
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(dir.canonicalize().ok()?.join(name))
}

/// Absolute path with `.` and `..` removed lexically (for paths whose
/// directories do not exist yet).
pub fn lexical(p: &Path) -> PathBuf {
    use std::path::Component;
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// Two paths naming the same file.
pub fn same_path(a: &Path, b: &Path) -> bool {
    match (resolved(a), resolved(b)) {
        (Some(a), Some(b)) => a == b,
        _ => lexical(a) == lexical(b),
    }
}
