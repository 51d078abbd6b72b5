//! What membership costs a message between processes: sealing a frame (keyed BLAKE3 over the
//! message and its trailer) and opening it (the same hash, compared in constant time), at the
//! sizes peer messages have.
//!
//! `cargo bench --bench auth`. Tasks mode neither seals nor opens; the whole-run figures of
//! processes mode against the commit before membership are in benches/README.md ("Membership").

use criterion::{BenchmarkId, Criterion, Throughput};
use hetsearch::transport::auth::{RunKey, TRAILER};
use hetsearch::transport::Member;

fn frames(c: &mut Criterion) {
    let key = RunKey::from_bytes([9; RunKey::LEN]).topic("hetsearch/bench/peers");
    // An empty digest, a ugv and a uav observation (as benches/model.rs `peer_decode` has them),
    // and the largest message.
    let sizes = [64usize, 223, 1188, 16 * 1024];
    let mut g = c.benchmark_group("auth");
    for n in sizes {
        let msg: Vec<u8> = (0..n).map(|i| (i * 7) as u8).collect();
        let mut frame = vec![0u8; n + TRAILER];
        g.throughput(Throughput::Elements(1));
        g.bench_with_input(BenchmarkId::new("seal", n), &msg, |b, msg| {
            let mut seq = 0u64;
            b.iter(|| {
                seq += 1;
                key.seal_into(std::hint::black_box(msg), Member::Agent(3), seq, &mut frame);
            })
        });
        key.seal_into(&msg, Member::Agent(3), 1, &mut frame);
        g.bench_with_input(BenchmarkId::new("open", n), &frame, |b, frame| {
            b.iter(|| key.open(std::hint::black_box(frame)).map(|o| o.seq))
        });
    }
    g.finish();
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    frames(&mut c);
    c.final_summary();
}
