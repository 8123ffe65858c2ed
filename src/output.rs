//! Output files that survive a kill.
//!
//! Every file the CLI writes goes first to a temporary name in the same folder (the final name's
//! stem with `.partial-<pid>` before the extension, hidden by a leading dot) and is renamed over
//! the final name only once complete and synced. Rename within one folder is atomic on POSIX
//! filesystems, so a reader (or the next run) finds either the earlier file or the whole new
//! one, never a cut one; a process killed mid-write leaves at most a `.…partial-<pid>…` file.
//! The extension stays last because some encoders (PNG, AVI) choose the format by it.
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The temporary name `path` is written under before it is renamed into place.
pub fn temp_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map_or_else(|| "output".into(), |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.partial-{}.{}", std::process::id(), ext.to_string_lossy()),
        None => format!(".{stem}.partial-{}", std::process::id()),
    };
    path.with_file_name(name)
}

/// Rename the finished `temp` over `path` (after syncing it), then sync the folder.
fn commit(temp: &Path, path: &Path) -> Result<()> {
    File::open(temp)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing {} (for {})", temp.display(), path.display()))?;
    std::fs::rename(temp, path)
        .with_context(|| format!("renaming {} to {}", temp.display(), path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // Durability of the rename itself; some filesystems refuse to sync a folder: not an error.
        let _ = File::open(dir).and_then(|d| d.sync_all());
    }
    Ok(())
}

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_with(path, |temp| {
        std::fs::write(temp, bytes).with_context(|| format!("writing {}", path.display()))
    })
}

/// Run `write` on the temporary name of `path` (for encoders that take a path), then rename the
/// result into place. On an error the temporary file is removed and `path` is left as it was.
pub fn write_with<T>(path: &Path, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let temp = temp_path(path);
    let result = write(&temp)
        .with_context(|| format!("cannot write {}", path.display()))
        .and_then(|value| commit(&temp, path).map(|()| value));
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result
}

/// Rename the temporary file of `path` (written by a streaming encoder opened on
/// [`temp_path`], such as a video writer, now closed) into place.
pub fn finish_temp(path: &Path) -> Result<()> {
    commit(&temp_path(path), path)
}

/// A buffered file written under its temporary name; [`commit`](Self::commit) renames it into
/// place. Dropped without a commit (an error on the way), the temporary file is removed.
pub struct AtomicFile {
    out: Option<BufWriter<File>>,
    temp: PathBuf,
    path: PathBuf,
}

impl AtomicFile {
    /// Start writing `path` (its folder must exist).
    pub fn create(path: &Path) -> Result<Self> {
        let temp = temp_path(path);
        let file = File::create(&temp).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self { out: Some(BufWriter::new(file)), temp, path: path.to_path_buf() })
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flush everything written and rename the file into place.
    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("committed once");
        out.into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("writing {}", self.path.display()))?;
        commit(&self.temp, &self.path)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.as_mut().map_or(Ok(0), |o| o.write(buf))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.as_mut().map_or(Ok(()), |o| o.flush())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ehc-output-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_final_name_holds_the_old_file_until_the_new_one_is_complete() {
        let d = dir("atomic");
        let path = d.join("report.json");
        std::fs::write(&path, "old").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"new, longer").unwrap();
        f.flush().unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old", "not renamed before commit");
        assert!(temp_path(&path).exists());
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new, longer");
        assert!(!temp_path(&path).exists());
    }

    #[test]
    fn an_abandoned_or_failed_write_leaves_the_old_file_and_no_temporary() {
        let d = dir("abandon");
        let path = d.join("map.png");
        std::fs::write(&path, "old").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"half").unwrap();
        drop(f);
        let err: Result<()> = write_with(&path, |temp| {
            std::fs::write(temp, "cut")?;
            anyhow::bail!("disk full")
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "temporaries removed");
    }

    #[test]
    fn temporary_names_keep_the_extension_and_the_folder() {
        let t = temp_path(Path::new("out/run/map.png"));
        assert_eq!(t.parent(), Some(Path::new("out/run")));
        assert_eq!(t.extension().unwrap(), "png");
        assert!(t.file_name().unwrap().to_string_lossy().starts_with(".map.partial-"));
        write_atomic(&dir("plain").join("a.txt"), b"x").unwrap();
    }
}
