//! Codec hot path: decode one measurement and encode one command.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fri::{CMD_SIZE, Command, MSR_SIZE, Measurement};

fn fri_decode_encode(c: &mut Criterion) {
    let mut m = Measurement::default();
    for (i, v) in m.jacobian.iter_mut().enumerate() {
        *v = i as f32 * 0.01;
    }
    let mut msr = [0u8; MSR_SIZE];
    m.encode(&mut msr);
    let mut out = [0u8; CMD_SIZE];
    c.bench_function("fri_decode_encode", |b| {
        b.iter(|| {
            let m = Measurement::decode(black_box(&msr)).unwrap();
            let mut cmd = Command::default();
            cmd.header.refl_seq = m.header.send_seq;
            cmd.jnt_pos = m.cmd_jnt_pos;
            cmd.encode(&mut out);
            black_box(out[0])
        })
    });
}

criterion_group!(benches, fri_decode_encode);
criterion_main!(benches);
