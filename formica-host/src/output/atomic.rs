//! Whole-or-nothing output files: every checkpoint, blob, JSON, CSV, SVG and report the
//! commands write goes to a temporary file in the target's directory and is renamed over the
//! target only once it is complete, so a command that fails leaves no partial file (and an
//! older file at the path stays as it was). A rename within one directory is atomic on POSIX
//! file systems.

use std::io;
use std::path::{Path, PathBuf};

/// The temporary sibling of `path`: `.NAME.tmp-PID` in the same directory.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file and a rename.
///
/// # Errors
/// The I/O error of creating, writing or renaming (the temporary file is removed).
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    with_temp(path, |tmp| std::fs::write(tmp, bytes.as_ref()), |e| e)
}

/// A file being written: its temporary path ([`Pending::path`]) becomes the target on
/// [`Pending::commit`]; dropped without a commit (an early `?`), it removes the temporary
/// file. For writers that want a path (plotters' SVG backend): take an owned copy of the
/// path for the writer, finish (`present`) it, then commit.
#[derive(Debug)]
pub struct Pending {
    tmp: PathBuf,
    target: PathBuf,
    done: bool,
}

impl Pending {
    /// A pending file for `target`.
    pub fn new(target: &Path) -> Self {
        Self {
            tmp: temp_path(target),
            target: target.to_path_buf(),
            done: false,
        }
    }

    /// Where to write meanwhile.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Renames the finished temporary file to the target.
    ///
    /// # Errors
    /// The rename's I/O error (the temporary file is then removed).
    pub fn commit(mut self) -> io::Result<()> {
        std::fs::rename(&self.tmp, &self.target)?;
        self.done = true;
        Ok(())
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Runs `produce` on a temporary path beside `path` and renames the result to `path`; on any
/// error the temporary file is removed and nothing appears at `path`. `io_error` turns the
/// rename's error into `E`.
///
/// # Errors
/// `produce`'s error, or the rename's.
pub fn with_temp<T, E>(
    path: &Path,
    produce: impl FnOnce(&Path) -> Result<T, E>,
    io_error: impl FnOnce(io::Error) -> E,
) -> Result<T, E> {
    let tmp = temp_path(path);
    let out = produce(&tmp).and_then(|v| std::fs::rename(&tmp, path).map(|()| v).map_err(io_error));
    if out.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_files_and_leaves_nothing_on_failure() {
        let dir = std::env::temp_dir().join(format!("formica-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write(&p, b"{}\n").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}\n");
        assert!(!temp_path(&p).exists());
        // a producer that fails after writing part of its output
        let q = dir.join("b.svg");
        let r: Result<(), io::Error> = with_temp(
            &q,
            |tmp| {
                std::fs::write(tmp, b"<svg")?;
                Err(io::Error::other("drawing failed"))
            },
            |e| e,
        );
        assert!(r.is_err());
        assert!(!q.exists() && !temp_path(&q).exists());
        // a pending file dropped before its commit leaves nothing
        let r = dir.join("c.svg");
        {
            let p = Pending::new(&r);
            std::fs::write(p.path(), b"<svg").unwrap();
        }
        assert!(!r.exists() && !temp_path(&r).exists());
        let p = Pending::new(&r);
        std::fs::write(p.path(), b"<svg/>").unwrap();
        p.commit().unwrap();
        assert_eq!(std::fs::read(&r).unwrap(), b"<svg/>");
        // an unwritable directory: an error, no file
        let bad = dir.join("no-such-dir").join("c.bin");
        assert!(write(&bad, b"x").is_err());
        assert!(!bad.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
