//! Failures of a command and their exit codes. Every failure is one line on stderr.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 2 | bad input: a file, a flag or a `--set` (one line naming file:line:col or option, and field) |
//! | 3 | the simulated hardware deadlocked (the watchdog's diagnosis) |
//! | 4 | a model bug: the engine refused a configuration that had been validated, a unit misused a link, or the cycle model's image is not bit exact with the bit-true functional model's |
//! | 5 | `vvsim sweep`: some points failed (each recorded with its own code; `cmd_sweep::EXIT_POINTS_FAILED`) |
//! | 130 | interrupted (Ctrl-C, SIGINT): every output already written is complete, none is half-written, no temporary file is left |

use vv_scene::Frame;
use vv_sim::SimError;

/// Bad input: a file, a flag or an override.
pub(crate) const EXIT_BAD_INPUT: u8 = 2;
/// The simulated hardware deadlocked.
pub(crate) const EXIT_DEADLOCK: u8 = 3;
/// A bug in the models, not in the input.
pub(crate) const EXIT_MODEL_BUG: u8 = 4;

/// Interrupted by Ctrl-C (SIGINT), as shells report it (128 + 2).
pub(crate) const EXIT_INTERRUPTED: u8 = 130;

/// Installs the Ctrl-C (SIGINT) handler: it waits for an atomic write in progress to finish
/// (it takes `vv_scene::frame::PENDING`, which every atomic write holds from its temporary
/// file to its rename), removes the temporary files of trace files being written and the
/// still-empty folders this run created, says so on stderr and exits with 130. The models
/// are not asked to stop: nothing they hold needs saving, and every output is either
/// complete (renamed into place) or absent.
pub(crate) fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        let g = vv_scene::frame::pending();
        for t in &g.tmp_files {
            let _ = std::fs::remove_file(t);
        }
        for d in g.created_dirs.iter().rev() {
            let _ = std::fs::remove_dir(d); // only if still empty
        }
        eprintln!("error: interrupted (Ctrl-C): outputs already written are complete, none is half-written");
        std::process::exit(EXIT_INTERRUPTED.into());
    });
}

/// A user-facing failure: one line and an exit code.
#[derive(Debug)]
pub(crate) struct Fail {
    pub(crate) msg: String,
    pub(crate) code: u8,
}

/// A bad-input failure (exit code 2).
pub(crate) fn fail(msg: String) -> Fail {
    Fail {
        msg,
        code: EXIT_BAD_INPUT,
    }
}

/// Any error converted with `?` is bad input (exit code 2); the other codes are chosen
/// explicitly, below.
impl<E: std::fmt::Display> From<E> for Fail {
    fn from(e: E) -> Self {
        fail(e.to_string())
    }
}

/// A failed cycle-model run: a deadlock is the simulated hardware's (exit code 3, with the
/// watchdog's diagnosis); anything else is a bug in the model, because the architecture was
/// validated before the engine saw it (exit code 4).
pub(crate) fn sim_failure(e: SimError) -> Fail {
    match e {
        SimError::Deadlock(_) => Fail {
            msg: format!("the simulated hardware deadlocked: {e}"),
            code: EXIT_DEADLOCK,
        },
        other => Fail {
            msg: format!("model bug in the cycle model (the architecture was valid): {other}"),
            code: EXIT_MODEL_BUG,
        },
    }
}

/// Pixels in which two frames differ (every pixel when their sizes differ).
pub(crate) fn differing_pixels(a: &Frame, b: &Frame) -> usize {
    if (a.width, a.height) != (b.width, b.height) {
        return a.rgb.len().max(b.rgb.len());
    }
    a.rgb.iter().zip(&b.rgb).filter(|(p, q)| p != q).count()
}

/// The cycle model's image must equal the bit-true functional model's: timing decides when,
/// never what. A difference is a model bug (exit code 4).
pub(crate) fn check_bit_exact(cycle: &Frame, functional: &Frame) -> Result<(), Fail> {
    match differing_pixels(cycle, functional) {
        0 => Ok(()),
        n => Err(Fail {
            msg: format!(
                "model bug: the cycle model's image differs from the bit-true functional model's in {n} of {} pixels",
                functional.rgb.len()
            ),
            code: EXIT_MODEL_BUG,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vv_sim::{ConfigError, PortOp};

    #[test]
    fn engine_errors_after_validation_are_model_bugs() {
        let e = sim_failure(SimError::PortMisuse {
            cycle: 7,
            unit: "p0.texture".into(),
            fifo: "p0.shader->accumulator".into(),
            op: PortOp::Push,
        });
        assert_eq!(e.code, 4);
        assert!(
            e.msg.contains("model bug") && e.msg.contains("p0.texture"),
            "{}",
            e.msg
        );
        let e = sim_failure(SimError::Config(ConfigError::InvalidConfig("x".into())));
        assert_eq!(e.code, 4);
        assert!(e.msg.contains("model bug"), "{}", e.msg);
    }

    #[test]
    fn other_errors_are_bad_input() {
        let e: Fail = std::io::Error::other("nope").into();
        assert_eq!(e.code, 2);
        assert_eq!(fail("x".into()).code, 2);
        assert_eq!(
            (EXIT_BAD_INPUT, EXIT_DEADLOCK, EXIT_MODEL_BUG),
            (2, 3, 4),
            "the codes README.md documents"
        );
    }

    #[test]
    fn a_cycle_image_off_by_one_pixel_is_exit_4() {
        let a = Frame::new(4, 3);
        assert!(check_bit_exact(&a, &a.clone()).is_ok());
        let mut b = a.clone();
        b.rgb[5][1] = 1.0 / 4096.0;
        b.rgb[11] = [1.0; 3];
        let e = check_bit_exact(&b, &a).unwrap_err();
        assert_eq!(e.code, 4);
        assert!(e.msg.contains("in 2 of 12 pixels"), "{}", e.msg);
        assert_eq!(e.msg.lines().count(), 1);
        assert_eq!(differing_pixels(&a, &Frame::new(2, 2)), 12);
    }
}
