//! Prints the worst-case error table of docs/FIXED_POINT.md:
//! `cargo run --release -p vv-fixed --example lut_errors`

use vv_fixed::lut::{Exp2, FunctionUnit, Log2, LutConfig, Reciprocal};
use vv_fixed::{QFormat, Rounding};

fn row(name: &str, cfg: LutConfig, io: &str, u: &dyn FunctionUnit, range: (f64, f64)) {
    let s = u.error_stats_in(range.0, range.1);
    println!(
        "| {name} | {} | {} | {} | {} | {io} | {:.3e} | {:.2} | {:.4} | {} | {} |",
        cfg.index_bits,
        cfg.entry_bits,
        if cfg.interpolate { "yes" } else { "no" },
        cfg.newton_steps,
        s.max_abs_error,
        s.max_ulps,
        s.max_bound_ratio,
        if s.monotone { "yes" } else { "NO" },
        s.points,
    );
}

const ALL: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);

fn configs(newton: bool) -> Vec<LutConfig> {
    let mut v = vec![
        LutConfig::new(4, 12, false),
        LutConfig::new(6, 12, false),
        LutConfig::new(8, 16, false),
        LutConfig::new(4, 16, true),
        LutConfig::new(6, 16, true),
        LutConfig::new(8, 18, true),
        LutConfig::new(8, 24, true),
        LutConfig::new(10, 24, true),
    ];
    if newton {
        v.extend([
            LutConfig::new(4, 8, false).with_newton(1, 30),
            LutConfig::new(6, 10, false).with_newton(1, 30),
            LutConfig::new(4, 8, true).with_newton(1, 30),
            LutConfig::new(4, 8, false).with_newton(2, 30),
            LutConfig::new(8, 16, true).with_newton(1, 40),
        ]);
    }
    v
}

fn main() {
    let near = Rounding::HalfEven;
    println!("### Table accuracy (reduced argument, fine output)\n");
    header();
    let (inp, out) = (
        QFormat::unsigned(20, 19),
        QFormat::unsigned(32, 30).with_rounding(near),
    );
    for cfg in configs(true) {
        let u = Reciprocal::new(cfg, inp, out).unwrap();
        row(
            "reciprocal",
            cfg,
            "x in [1,2): U1.19 → U2.30",
            &u,
            (1.0, 2.0),
        );
    }
    let out = QFormat::signed(32, 30).with_rounding(near);
    for cfg in configs(false) {
        let u = Log2::new(cfg, inp, out).unwrap();
        row("log2", cfg, "x in [1,2): U1.19 → S1.30", &u, (1.0, 2.0));
    }
    let (inp, out) = (
        QFormat::signed(20, 19),
        QFormat::unsigned(32, 30).with_rounding(near),
    );
    for cfg in configs(false) {
        let u = Exp2::new(cfg, inp, out).unwrap();
        row("exp2", cfg, "x in [-1,0): S0.19 → U2.30", &u, (-1.0, 0.0));
    }

    println!("\n### Whole input range of a typical datapath\n");
    header();

    let rin = QFormat::unsigned(16, 8);
    let rout = QFormat::unsigned(32, 16).with_rounding(near);
    let io = "U8.8 → U16.16";
    for cfg in [
        LutConfig::new(6, 12, false),
        LutConfig::new(8, 16, false),
        LutConfig::new(6, 16, true),
        LutConfig::new(8, 18, true),
        LutConfig::new(10, 24, true),
        LutConfig::new(6, 10, false).with_newton(1, 30),
        LutConfig::new(4, 8, true).with_newton(1, 30),
        LutConfig::new(4, 8, false).with_newton(1, 30),
        LutConfig::new(4, 8, false).with_newton(2, 30),
    ] {
        row(
            "reciprocal",
            cfg,
            io,
            &Reciprocal::new(cfg, rin, rout).unwrap(),
            ALL,
        );
    }

    let lin = QFormat::unsigned(20, 10);
    let lout = QFormat::signed(24, 16).with_rounding(near);
    let io = "U10.10 → S7.16";
    for cfg in [
        LutConfig::new(6, 12, false),
        LutConfig::new(8, 16, false),
        LutConfig::new(6, 16, true),
        LutConfig::new(8, 18, true),
        LutConfig::new(10, 24, true),
    ] {
        row("log2", cfg, io, &Log2::new(cfg, lin, lout).unwrap(), ALL);
    }

    let ein = QFormat::signed(20, 14);
    let eout = QFormat::unsigned(24, 20).with_rounding(near);
    let io = "S5.14 → U4.20";
    for cfg in [
        LutConfig::new(6, 12, false),
        LutConfig::new(8, 16, false),
        LutConfig::new(6, 16, true),
        LutConfig::new(8, 18, true),
        LutConfig::new(10, 24, true),
    ] {
        row("exp2", cfg, io, &Exp2::new(cfg, ein, eout).unwrap(), ALL);
    }
}

fn header() {
    println!("| unit | index_bits | entry_bits | interp | newton | domain / formats | max abs error | output ulps | error/bound | monotone | points |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
}
