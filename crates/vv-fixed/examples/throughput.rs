//! Rough hot-loop cost of counted datapath operations:
//! `cargo run --release -p vv-fixed --example throughput`

use std::hint::black_box;
use std::time::Instant;
use vv_fixed::lut::{FunctionUnit, LutConfig, Reciprocal};
use vv_fixed::{DatapathRegistry, Fx, QFormat, Rounding};

fn main() {
    let q = QFormat::signed(24, 12).with_rounding(Rounding::HalfEven);
    let mut reg = DatapathRegistry::new();
    let add = reg.register("add", q).unwrap();
    let mul = reg.register("mul", q).unwrap();
    let n = 20_000_000u64;
    let mut x = Fx::from_f64(1.25, q).unwrap().0;
    let y = Fx::from_f64(0.999, q).unwrap().0;
    let t = Instant::now();
    for _ in 0..n {
        x = add.add(x, black_box(y), &mut reg);
    }
    println!(
        "counted add: {:.2} ns/op",
        t.elapsed().as_nanos() as f64 / n as f64
    );
    let t = Instant::now();
    for _ in 0..n {
        x = mul.mul(x, black_box(y), &mut reg);
    }
    println!(
        "counted mul: {:.2} ns/op",
        t.elapsed().as_nanos() as f64 / n as f64
    );
    let t = Instant::now();
    let mut a = 5i128;
    for i in 0..n {
        a = vv_fixed::arith::add(black_box(a), &q, (i & 0xff) as i128, &q, &q).0;
    }
    println!(
        "raw add, no counting: {:.2} ns/op ({a})",
        t.elapsed().as_nanos() as f64 / n as f64
    );
    let t = Instant::now();
    let mut a = 5i128;
    for i in 0..n {
        a = black_box(a)
            .wrapping_add((i & 0xff) as i128)
            .clamp(-1 << 23, (1 << 23) - 1);
    }
    println!(
        "plain i128 add+clamp: {:.2} ns/op ({a})",
        t.elapsed().as_nanos() as f64 / n as f64
    );
    let r = Reciprocal::new(LutConfig::new(8, 18, true), QFormat::unsigned(16, 8), q).unwrap();
    let t = Instant::now();
    let mut acc = 0i128;
    for i in 0..n {
        acc ^= r.eval_raw(black_box((i & 0xffff) as i128 | 1)).0;
    }
    println!(
        "reciprocal (2^8, interp): {:.2} ns/op ({acc})",
        t.elapsed().as_nanos() as f64 / n as f64
    );
    black_box(x);
}
