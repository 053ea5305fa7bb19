//! Nothing lost by a slip of the hand. A run or study folder has one writer: an OS file
//! lock (`writer.lock`, naming its process), which the OS releases when the process dies,
//! so a killed run leaves no stale lock. A user's existing run, demo or export is never
//! replaced without `--force`, and a replaced run folder is moved aside, not deleted.
//! Files are written under `<name>.partial`, locked, and renamed into place when
//! complete, so a crash never leaves a half file under the final name.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The lock file of a run or study folder.
pub const LOCK_FILE: &str = "writer.lock";

/// An exclusive lock on a folder, held until dropped or the process ends.
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
}

impl FolderLock {
    /// Creates `dir` if needed and takes its lock, or says which process holds it.
    /// `what` names the writer in the lock file ("agvuav train").
    pub fn acquire(dir: &Path, what: &str) -> Result<FolderLock, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        if !lock_exclusive(&file).map_err(|e| format!("cannot lock {}: {e}", path.display()))? {
            let holder = writer_of(dir).unwrap_or_else(|| "another process".into());
            return Err(format!(
                "{} is in use: {holder} is writing to it; wait for it to end (or stop it), \
                 or choose another folder",
                dir.display()
            ));
        }
        let stamp = crate::demo::utc_now_iso8601();
        let text = format!("pid {} ({what}, since {stamp})\n", std::process::id());
        file.set_len(0)
            .and_then(|()| file.write_all(text.as_bytes()))
            .and_then(|()| file.flush())
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        Ok(FolderLock { _file: file })
    }
}

/// Takes an exclusive lock on `file` without waiting long: `Ok(false)` when another
/// handle holds it. Retries briefly, since a reader's shared lock lasts microseconds.
fn lock_exclusive(file: &File) -> std::io::Result<bool> {
    for attempt in 0..5 {
        match file.try_lock() {
            Ok(()) => return Ok(true),
            Err(TryLockError::WouldBlock) if attempt < 4 => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(TryLockError::WouldBlock) => return Ok(false),
            Err(TryLockError::Error(e)) => return Err(e),
        }
    }
    Ok(false)
}

/// Whether some handle holds an exclusive lock on the file at `path` (a writer is at
/// work); false when the file is missing or unlocked.
pub fn is_locked(path: &Path) -> bool {
    let Ok(file) = File::open(path) else {
        return false;
    };
    match file.try_lock_shared() {
        Ok(()) => {
            let _ = file.unlock();
            false
        }
        Err(TryLockError::WouldBlock) => true,
        Err(TryLockError::Error(_)) => false,
    }
}

/// Who writes to the folder `dir` now ("pid 1234 (agvuav train, since …)"), or `None`
/// when no process holds its lock.
pub fn writer_of(dir: &Path) -> Option<String> {
    let path = dir.join(LOCK_FILE);
    if !is_locked(&path) {
        return None;
    }
    let mut text = String::new();
    let _ = File::open(&path).and_then(|mut f| f.read_to_string(&mut text));
    let text = text.trim();
    Some(if text.is_empty() {
        "another process".into()
    } else {
        format!("process {}", text.trim_start_matches("pid "))
    })
}

/// `path` with `tag` before its extension (`d.ron` → `d-2.ron`, `runs/a` → `runs/a-2`).
fn tagged(path: &Path, tag: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) if !path.is_dir() => format!("{stem}{tag}.{}", ext.to_string_lossy()),
        _ => format!(
            "{}{tag}",
            path.file_name()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
        ),
    };
    path.with_file_name(name)
}

/// The first of `path`, `<stem>-2.<ext>`, `<stem>-3.<ext>`, … that neither exists nor
/// has a partial file beside it (what `record` writes to instead of an existing demo).
pub fn next_free_name(path: &Path) -> PathBuf {
    let free = |p: &Path| !p.exists() && !partial_path(p).exists();
    if free(path) {
        return path.to_path_buf();
    }
    (2..)
        .map(|n| tagged(path, &format!("-{n}")))
        .find(|p| free(p))
        .expect("some name is free")
}

/// Moves a file or folder aside to the first free `<name>.replaced-N` (before the
/// extension for a file); returns where it went.
pub fn move_aside(path: &Path) -> Result<PathBuf, String> {
    let to = (1..)
        .map(|n| tagged(path, &format!(".replaced-{n}")))
        .find(|p| !p.exists())
        .expect("some name is free");
    std::fs::rename(path, &to).map_err(|e| {
        format!(
            "cannot move {} aside to {}: {e}",
            path.display(),
            to.display()
        )
    })?;
    Ok(to)
}

/// The temporary name a file is written under: `<name>.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// The error for an existing file or folder that a command would replace.
pub fn exists_error(path: &Path, what: &str) -> String {
    format!(
        "{} already exists ({what}); pass --force to replace it, or choose another name",
        path.display()
    )
}

/// A file written under `<name>.partial` (locked, so a second writer is refused) and
/// renamed into place by [`PartialFile::commit`]. Dropped without a commit (an error, a
/// panic), the partial file stays: its flushed prefix is kept, the final name untouched.
#[derive(Debug)]
pub struct PartialFile {
    file: Option<File>,
    partial: PathBuf,
    target: PathBuf,
    replace: bool,
}

impl PartialFile {
    /// Opens `<target>.partial` for writing. Refused when `target` exists and `replace`
    /// is false, when another process writes the partial file, and when a partial file
    /// left by a cut write holds data and `replace` is false (it may be a person's
    /// recording).
    pub fn create(target: &Path, replace: bool) -> std::io::Result<PartialFile> {
        use std::io::{Error, ErrorKind};
        if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        if target.exists() && !replace {
            return Err(Error::new(
                ErrorKind::AlreadyExists,
                exists_error(target, "a file"),
            ));
        }
        let partial = partial_path(target);
        if is_locked(&partial) {
            return Err(Error::new(
                ErrorKind::ResourceBusy,
                format!(
                    "{} is being written by another process ({} is in progress)",
                    target.display(),
                    partial.display()
                ),
            ));
        }
        if !replace && std::fs::metadata(&partial).is_ok_and(|m| m.len() > 0) {
            return Err(Error::new(
                ErrorKind::AlreadyExists,
                format!(
                    "{} holds a write that was cut (the flushed part of it); rename it to \
                     keep it, or pass --force to replace it",
                    partial.display()
                ),
            ));
        }
        let file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(&partial)?;
        if !lock_exclusive(&file)? {
            return Err(Error::new(
                ErrorKind::ResourceBusy,
                format!("{} is being written by another process", target.display()),
            ));
        }
        file.set_len(0)?;
        Ok(PartialFile {
            file: Some(file),
            partial,
            target: target.to_path_buf(),
            replace,
        })
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Syncs the file and renames it into place (once; later calls do nothing).
    pub fn commit(&mut self) -> std::io::Result<()> {
        let Some(file) = self.file.take() else {
            return Ok(());
        };
        file.sync_all()?;
        if !self.replace && self.target.exists() {
            self.file = Some(file);
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                format!(
                    "{} appeared while it was written; the data is kept in {}",
                    self.target.display(),
                    self.partial.display()
                ),
            ));
        }
        std::fs::rename(&self.partial, &self.target)?;
        drop(file);
        Ok(())
    }
}

impl Write for PartialFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.file.as_mut() {
            Some(file) => file.write(buf),
            None => Err(std::io::Error::other(format!(
                "{} is complete: nothing more can be written to it",
                self.target.display()
            ))),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().map_or(Ok(()), Write::flush)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("agvuav-guard-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_folder_has_one_writer_and_names_it() {
        let dir = scratch("lock").join("run");
        let first = FolderLock::acquire(&dir, "agvuav train").unwrap();
        let holder = writer_of(&dir).expect("the folder is locked");
        assert!(holder.contains(&std::process::id().to_string()), "{holder}");
        let err = FolderLock::acquire(&dir, "agvuav train").unwrap_err();
        assert!(
            err.contains("in use") && err.contains("agvuav train"),
            "{err}"
        );
        drop(first);
        assert_eq!(writer_of(&dir), None);
        FolderLock::acquire(&dir, "agvuav train").expect("free again once released");
    }

    #[test]
    fn names_for_the_free_and_the_moved_aside() {
        let dir = scratch("names");
        let demo = dir.join("d.ron");
        assert_eq!(next_free_name(&demo), demo);
        std::fs::write(&demo, "x").unwrap();
        std::fs::write(dir.join("d-2.ron.partial"), "x").unwrap();
        assert_eq!(next_free_name(&demo), dir.join("d-3.ron"));
        assert_eq!(move_aside(&demo).unwrap(), dir.join("d.replaced-1.ron"));
        let run = dir.join("run");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::create_dir_all(dir.join("run.replaced-1")).unwrap();
        assert_eq!(move_aside(&run).unwrap(), dir.join("run.replaced-2"));
        assert!(!run.exists());
    }

    #[test]
    fn a_partial_file_reaches_its_name_only_when_committed() {
        let dir = scratch("partial");
        let target = dir.join("d.ron");
        let mut w = PartialFile::create(&target, false).unwrap();
        w.write_all(b"half").unwrap();
        assert!(!target.exists());
        assert!(is_locked(&partial_path(&target)));
        let busy = PartialFile::create(&target, true).unwrap_err();
        assert_eq!(busy.kind(), std::io::ErrorKind::ResourceBusy, "{busy}");
        drop(w);
        // A cut write is kept: not replaced without `replace`.
        let cut = PartialFile::create(&target, false).unwrap_err();
        assert!(cut.to_string().contains("was cut"), "{cut}");
        let mut w = PartialFile::create(&target, true).unwrap();
        w.write_all(b"whole").unwrap();
        w.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "whole");
        assert!(!partial_path(&target).exists());
        let exists = PartialFile::create(&target, false).unwrap_err();
        assert!(exists.to_string().contains("--force"), "{exists}");
    }
}
