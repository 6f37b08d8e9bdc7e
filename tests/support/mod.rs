//! Helpers shared by the end-to-end tests (each test file includes this module; not every
//! file uses every helper).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use vv_scene::{Frame, Scene};

/// Every shipped scene.
pub const SCENES: [&str; 8] = [
    "sphere",
    "quadrics",
    "freeform",
    "cloud",
    "figure4",
    "figure4-untextured",
    "fog",
    "offscreen",
];

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A shipped scene at size×size pixels.
pub fn scene(name: &str, size: u32) -> Scene {
    arm_deadline();
    let path = root().join(format!("configs/scenes/{name}.ron"));
    let src = std::fs::read_to_string(&path).unwrap();
    Scene::parse(&src, name, path.parent().unwrap(), Some((size, size))).unwrap()
}

/// Time limit of one run of the program in a test, seconds: a run still going then is
/// killed and the test fails (a hang is a failure, never a stuck CI). Generous: the slowest
/// single run of the suite takes a few seconds on 2 cores. `VVSIM_TEST_TIMEOUT_S` overrides it.
pub const RUN_TIMEOUT_S: u64 = 300;

/// The time limit in force ([`RUN_TIMEOUT_S`] or `VVSIM_TEST_TIMEOUT_S`).
pub fn run_timeout() -> Duration {
    let s = std::env::var("VVSIM_TEST_TIMEOUT_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(RUN_TIMEOUT_S);
    Duration::from_secs(s)
}

/// Runs the `vvsim` binary under the time limit ([`run_timeout`]).
pub fn vvsim(args: &[&str]) -> Output {
    arm_deadline();
    let mut c = Command::new(env!("CARGO_BIN_EXE_vvsim"));
    c.args(args);
    output_within(c, run_timeout())
}

/// Runs `cmd` to completion like `Command::output`, but kills it and panics if it is still
/// running after `limit` (the test then fails with the command line, instead of hanging).
pub fn output_within(mut cmd: Command, limit: Duration) -> Output {
    try_output_within(&mut cmd, limit).unwrap_or_else(|| {
        panic!(
            "timed out after {:.0} s and was killed: {cmd:?}",
            limit.as_secs_f64()
        )
    })
}

/// [`output_within`] without the panic: `None` when the time limit killed the child.
pub fn try_output_within(cmd: &mut Command, limit: Duration) -> Option<Output> {
    use std::io::Read;
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the command starts");
    // Read both pipes while waiting, so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = out.read_to_end(&mut v);
        v
    });
    let t_err = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err.read_to_end(&mut v);
        v
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break Some(st);
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout = t_out.join().unwrap_or_default();
    let stderr = t_err.join().unwrap_or_default();
    status.map(|status| Output {
        status,
        stdout,
        stderr,
    })
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh, empty temporary folder for this test process.
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vvsim-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// PSNR of two frames' 8-bit quantisations.
pub fn psnr(a: &Frame, b: &Frame) -> f64 {
    vv_report::compare(
        &a.to_rgb8(),
        &b.to_rgb8(),
        a.width as usize,
        a.height as usize,
    )
    .psnr_db
}

/// Largest channel difference of two frames' 8-bit quantisations.
pub fn max_level_diff(a: &Frame, b: &Frame) -> u8 {
    a.to_rgb8()
        .iter()
        .zip(b.to_rgb8())
        .map(|(x, y)| x.abs_diff(y))
        .max()
        .unwrap_or(0)
}

/// `Command::output` under the time limit ([`run_timeout`]), for command chains.
pub trait Limited {
    fn output_limited(&mut self) -> Output;
}

impl Limited for Command {
    fn output_limited(&mut self) -> Output {
        let limit = run_timeout();
        try_output_within(self, limit).unwrap_or_else(|| {
            panic!(
                "timed out after {:.0} s and was killed: {self:?}",
                limit.as_secs_f64()
            )
        })
    }
}

/// Wall-clock limit of a whole test binary that runs models in-process, seconds: past it the
/// process prints which limit fired and exits with 101 (a failed test run), so a cycle model
/// that never finishes (a unit reported busy forever keeps the watchdog from firing) fails
/// CI instead of hanging it. `VVSIM_TEST_DEADLINE_S` overrides it.
pub const BINARY_DEADLINE_S: u64 = 1800;

/// Arms the [`BINARY_DEADLINE_S`] deadline once per test process (every helper that loads a
/// scene or runs the program calls it).
pub fn arm_deadline() {
    static ARMED: std::sync::Once = std::sync::Once::new();
    ARMED.call_once(|| {
        let s = std::env::var("VVSIM_TEST_DEADLINE_S")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(BINARY_DEADLINE_S);
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs(s));
            eprintln!("test binary still running after its {s} s deadline (tests/support/mod.rs): a model hangs; failing");
            std::process::exit(101);
        });
    });
}
