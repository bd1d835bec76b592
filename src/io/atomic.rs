//! Atomic outputs: a file is written beside its destination and renamed over it; an output
//! directory is filled in a hidden staging directory that replaces the destination only when
//! everything in it has been written. A failed or interrupted run leaves no half-written result.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The folder `path` names, if it names one (`out.json` names none: the working directory).
fn parent_dir(path: &Path) -> Option<&Path> {
    path.parent().filter(|p| !p.as_os_str().is_empty())
}

/// Whether process `pid` is gone (so a staging entry it left can go too). Where that cannot be
/// told, it is not gone.
fn process_is_gone(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else {
            return false;
        };
        // Signal 0 checks existence without sending anything; EPERM means someone else's.
        // SAFETY: kill with signal 0 has no effect on any process.
        let alive = unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH);
        !alive
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        false
    }
}

/// Removes what runs killed before they finished left beside `path`: its hidden staging folders
/// and temporary files (`.<name>.partial-<pid>`, `.<name>.tmp-<pid>`) whose process is gone. A
/// live run's are left alone. Failures are ignored: the sweep is tidying, not the run's work.
fn sweep_dead_runs(path: &Path) {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let parent = parent_dir(path).unwrap_or(Path::new("."));
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let pid = ["partial", "tmp"].iter().find_map(|tag| {
            file.strip_prefix(&format!(".{name}.{tag}-"))?
                .parse::<u32>()
                .ok()
        });
        let Some(pid) = pid else {
            continue;
        };
        if pid == std::process::id() || !process_is_gone(pid) {
            continue;
        }
        let p = entry.path();
        let _ = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
    }
}

fn staging_name(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let parent = parent_dir(path).unwrap_or(Path::new("."));
    parent.join(format!(".{name}.{tag}-{}", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename; a
/// missing parent directory is created first (as `--out` directories are).
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = parent_dir(path) {
        std::fs::create_dir_all(parent).map_err(|e| Error::output(parent, e))?;
    }
    sweep_dead_runs(path);
    let tmp = staging_name(path, "tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Error::output(path, e)
        })
}

/// Writes `value` to `path` as pretty JSON with a final newline, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).expect("mrmap's reports serialise");
    write_file_atomically(path, (text + "\n").as_bytes())
}

/// A directory being filled; it becomes `target` on `commit`, and vanishes if dropped before.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl StagedDir {
    /// Starts staging the directory `target`. `target` may not exist yet; if it does, it must be an
    /// empty directory or one that holds `marker` (an earlier output of the same kind), since it
    /// will be replaced whole: a typo must not delete someone's home directory.
    pub fn new(target: &Path, marker: &str) -> Result<Self> {
        let named = target.file_name().is_some_and(|n| n != "." && n != "..");
        if !named {
            return Err(Error::bad_input(
                target,
                "an output directory needs a name of its own (not `.`, `..` or `/`)",
            ));
        }
        if target.exists() {
            let replaceable = target.is_dir()
                && (target.join(marker).is_file()
                    || std::fs::read_dir(target)
                        .map(|mut d| d.next().is_none())
                        .unwrap_or(false));
            if !replaceable {
                return Err(Error::bad_input(
                    target,
                    format!(
                        "exists and is not an earlier output (no `{marker}` in it); it would be replaced, so choose another --out"
                    ),
                ));
            }
        }
        sweep_dead_runs(target);
        let staging = staging_name(target, "partial");
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| Error::output(&staging, e))?;
        }
        std::fs::create_dir_all(&staging).map_err(|e| Error::output(&staging, e))?;
        Ok(Self {
            target: target.to_path_buf(),
            staging,
            committed: false,
        })
    }

    /// Path of `relative` inside the staging directory; its parent directories are created.
    pub fn path(&self, relative: impl AsRef<Path>) -> Result<PathBuf> {
        let p = self.staging.join(relative);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).map_err(|e| Error::output(parent, e))?;
        }
        Ok(p)
    }

    /// The final location.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Replaces `target` by the staged directory.
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.target.exists() {
            std::fs::remove_dir_all(&self.target).map_err(|e| Error::output(&self.target, e))?;
        }
        std::fs::rename(&self.staging, &self.target).map_err(|e| Error::output(&self.target, e))?;
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// A file being written in place of `target`: it becomes `target` on `commit`, and vanishes if
/// dropped before (a failed run leaves no half-written file).
#[derive(Debug)]
pub struct StagedFile {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl StagedFile {
    /// Starts `target` (its parent folders made), returning the file to write into.
    pub fn create(target: &Path) -> Result<(Self, std::fs::File)> {
        if target.is_dir() {
            return Err(Error::bad_input(target, "is a folder, not a file to write"));
        }
        if let Some(parent) = parent_dir(target) {
            std::fs::create_dir_all(parent).map_err(|e| Error::output(parent, e))?;
        }
        sweep_dead_runs(target);
        let staging = staging_name(target, "tmp");
        let file = std::fs::File::create(&staging).map_err(|e| Error::output(target, e))?;
        Ok((
            Self {
                target: target.to_path_buf(),
                staging,
                committed: false,
            },
            file,
        ))
    }

    /// The final location.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Replaces `target` by the staged file.
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.staging, &self.target).map_err(|e| Error::output(&self.target, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.staging);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_written_whole_into_folders_made_for_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a/b/report.json");
        write_json(&path, &serde_json::json!({ "k": 1 })).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "{\n  \"k\": 1\n}\n"
        );
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["report.json"], "no temporary file left");
        let blocked = dir.path().join("a/b/report.json/inside.json");
        let e = write_file_atomically(&blocked, b"x").unwrap_err();
        assert!(e.to_string().contains("report.json"), "{e}");
    }

    #[test]
    fn staged_dir_appears_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        {
            let staged = StagedDir::new(&target, "done").unwrap();
            std::fs::write(staged.path("a/b.txt").unwrap(), "x").unwrap();
            assert!(!target.exists());
        }
        assert!(!target.exists());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "staging removed"
        );
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("old.txt"), "old").unwrap();
        assert!(
            StagedDir::new(&target, "done").is_err(),
            "a foreign directory is not replaced"
        );
        std::fs::write(target.join("done"), "").unwrap();
        let staged = StagedDir::new(&target, "done").unwrap();
        std::fs::write(staged.path("new.txt").unwrap(), "new").unwrap();
        staged.commit().unwrap();
        assert!(target.join("new.txt").exists() && !target.join("old.txt").exists());
        for bad in [".", "..", "/"] {
            assert!(
                StagedDir::new(Path::new(bad), "done")
                    .unwrap_err()
                    .is_bad_input()
            );
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_later_run_removes_what_a_killed_run_left_and_spares_a_live_ones() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        // A process that has ended, and one that is alive (this test's parent).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        // SAFETY: getppid has no preconditions.
        let live = unsafe { libc::getppid() } as u32;
        let left = |tag: &str, pid: u32| dir.path().join(format!(".out.{tag}-{pid}"));
        std::fs::create_dir_all(left("partial", dead).join("robots")).unwrap();
        std::fs::write(left("partial", dead).join("robots/map.pgm"), "half").unwrap();
        std::fs::write(left("tmp", dead), "half").unwrap();
        std::fs::create_dir(left("partial", live)).unwrap();
        // Another output's leftovers are not this one's to remove.
        let other = dir.path().join(format!(".other.partial-{dead}"));
        std::fs::create_dir(&other).unwrap();
        let staged = StagedDir::new(&target, "done").unwrap();
        std::fs::write(staged.path("done").unwrap(), "").unwrap();
        staged.commit().unwrap();
        assert!(!left("partial", dead).exists(), "a dead run's folder stays");
        assert!(!left("tmp", dead).exists(), "a dead run's file stays");
        assert!(left("partial", live).exists(), "a live run's folder went");
        assert!(other.exists());
        assert!(target.join("done").exists());
    }
}
