//! The exit codes README.md documents are the ones `vvsim` returns: 0 success, 2 bad input,
//! 3 deadlock (4, a model bug, cannot be triggered from outside; its mapping is unit-tested in
//! `crates/vvsim/src/failure.rs`).

mod support;
use support::*;

fn code_and_err(args: &[&str]) -> (Option<i32>, String) {
    let o = vvsim(args);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    (o.status.code(), err)
}

#[test]
fn readme_documents_every_code() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let line = readme
        .lines()
        .find(|l| l.contains("Exit codes"))
        .expect("README.md lists the exit codes");
    let para: String = readme[readme.find(line).unwrap()..]
        .lines()
        .take(4)
        .collect();
    for code in [
        "0 success",
        "2 bad input",
        "3 the simulated",
        "4 a model bug",
    ] {
        assert!(para.contains(code), "README.md: `{code}` in: {para}");
    }
    let reports = std::fs::read_to_string(root().join("docs/REPORTS.md")).unwrap();
    assert!(reports.contains("## Exit codes"), "docs/REPORTS.md");
}

#[test]
fn success_is_0_and_bad_input_is_2() {
    let scene = root().join("configs/scenes/sphere.ron");
    let arch = root().join("configs/arch/baseline.ron");
    let (code, err) = code_and_err(&["check", scene.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    let d = tmpdir("exit-codes");
    let out = d.join("out");
    let out = out.to_str().unwrap();
    let bad_scene = root().join("tests/data/near-far.ron");
    for args in [
        vec!["check", "/no/such/file.ron"],
        vec!["check", bad_scene.to_str().unwrap()],
        vec![
            "check",
            "--arch",
            arch.to_str().unwrap(),
            "--set",
            "cycle.pipelines=0",
        ],
        vec![
            "check",
            "--arch",
            arch.to_str().unwrap(),
            "--set",
            "cycle.nope=1",
        ],
        vec![
            "check",
            "--arch",
            arch.to_str().unwrap(),
            "--set",
            "no-equals-sign",
        ],
        vec!["run", "--width", "0", "--out", out],
        vec![
            "run",
            "--no-truth",
            "--scene",
            bad_scene.to_str().unwrap(),
            "--out",
            out,
        ],
        vec!["render", "--out", "x.jpg"],
        vec!["render", "--model", "nope", "--out", "x.png"],
        vec!["compare", "/no/a.png", "/no/b.png"],
        vec!["frobnicate"],
    ] {
        let (code, err) = code_and_err(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
    }
}

#[test]
fn deadlock_is_3_in_one_line() {
    let dl = root().join("tests/data/deadlock-arch.ron");
    let d = tmpdir("exit-deadlock");
    let (code, err) = code_and_err(&[
        "run",
        "--arch",
        dl.to_str().unwrap(),
        "--out",
        d.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "32",
        "--no-truth",
    ]);
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.starts_with("error: the simulated hardware deadlocked"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
