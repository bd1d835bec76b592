//! Black-box helpers: a temporary directory to work in and the `mrmap` binary run inside it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// What a run of the binary did.
pub struct Outcome {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

/// A scratch directory that the binary runs in.
pub struct TestEnv {
    dir: tempfile::TempDir,
}

impl TestEnv {
    pub fn new() -> Self {
        Self {
            dir: tempfile::tempdir().expect("temporary directory"),
        }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Writes a file (parents created) and returns its path.
    pub fn write(&self, name: &str, content: impl AsRef<[u8]>) -> PathBuf {
        let p = self.dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, content).unwrap();
        p
    }

    /// Runs `mrmap args…` in the directory.
    pub fn run(&self, args: &[&str]) -> Outcome {
        self.run_with(args, &[])
    }

    /// Runs `mrmap args…` in the directory with the environment variables `vars` set.
    pub fn run_with(&self, args: &[&str], vars: &[(&str, &str)]) -> Outcome {
        let out = Command::new(env!("CARGO_BIN_EXE_mrmap"))
            .args(args)
            .envs(vars.iter().copied())
            .current_dir(self.dir.path())
            .output()
            .expect("run mrmap");
        Outcome {
            code: out.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }
}

/// PNG bytes of a `w × h` world with a wall border and the given extra wall boxes (in pixels).
pub fn box_world_png(w: u32, h: u32, boxes: &[(u32, u32, u32, u32)]) -> Vec<u8> {
    let img = image::GrayImage::from_fn(w, h, |x, y| {
        let border = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
        let inside = boxes
            .iter()
            .any(|&(x0, y0, x1, y1)| x >= x0 && x < x1 && y >= y0 && y < y1);
        image::Luma([if border || inside { 0 } else { 255 }])
    });
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

/// A Python that can import `modules` (comma-separated, as in an `import` statement), for tests
/// whose other side is a Python implementation: `MRMAP_TEST_PYTHON`, else the environment
/// `.ci/run` makes in `target/test-venv`. `None` (and why, on stderr) where there is none and CI
/// does not require one.
pub fn test_python(modules: &str) -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = std::env::var_os("MRMAP_TEST_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain([Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-venv/bin/python")])
        .collect();
    let check = format!("import {modules}");
    for p in &candidates {
        let ok = Command::new(p)
            .args(["-c", &check])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(p.clone());
        }
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must provide a Python with {modules} (tried {candidates:?})"
    );
    eprintln!("skipped: no Python with {modules} (set MRMAP_TEST_PYTHON)");
    None
}
