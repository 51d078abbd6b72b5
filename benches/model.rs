//! Benchmarks of the model: belief update throughput, predicted and responsible maps, and the
//! exact GP against the fast predicted map on the same readings.
//!
//! `cargo bench --bench model` runs everything: the criterion groups `belief_update`,
//! `predicted_map` and `responsible_map`, then a summary of their medians against the targets,
//! then the exact-GP comparison table (plain timing: the GP at 4000 samples takes seconds).
//! `cargo bench --bench model -- belief_update` runs one criterion group (and skips the GP
//! table unless the filter matches `gp`). Results are recorded in `benches/README.md`.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput};
use rand::Rng as _;

use hetsearch::belief::{map_error, Belief, FixedSensor, PredictScratch, Smoother, LENGTH_SCALES};
use hetsearch::config::{
    parse_kind, BeliefConfig, DecomposeConfig, KindConfig, SensorConfig, WorldConfig, BUILTIN_KINDS,
};
use hetsearch::decompose::Decomposer;
use hetsearch::gp::{samples_from_measurement, ExactGp, GpParams, Sample};
use hetsearch::grid::{Grid, Pos};
use hetsearch::rng::{self, Purpose};
use hetsearch::sensor::{Measurement, Sensor};
use hetsearch::world::{Prior, World};

fn kind(name: &str) -> KindConfig {
    let text = BUILTIN_KINDS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .expect("built-in kind");
    parse_kind(text).expect("valid built-in kind")
}

fn flat_prior(w: usize, h: usize) -> Prior {
    let b = BeliefConfig::default();
    Prior {
        mean: Grid::filled(w, h, b.prior_mean as f32),
        var: Grid::filled(w, h, b.prior_var as f32),
    }
}

fn world(size: usize, seed: u64) -> World {
    World::generate(
        &WorldConfig {
            width: size,
            height: size,
            ..WorldConfig::default()
        },
        seed,
    )
}

/// `Belief::apply` of whole (unclipped) uav and ugv footprints on a 64×64 belief.
///
/// Plain: the world and belief without canopy or decoys. `_canopy_decoys`: the default world's
/// canopy (cover 0.35) and 6 decoys, with a belief that knows the canopy and reasons about decoys.
fn belief_update(c: &mut Criterion) {
    let mut g = c.benchmark_group("belief_update");
    for (name, rich) in [("uav", false), ("ugv", false), ("uav", true), ("ugv", true)] {
        let w = if rich {
            let mut cfg = WorldConfig {
                width: 64,
                height: 64,
                decoys: 6,
                ..WorldConfig::default()
            };
            cfg.canopy.cover = 0.35;
            World::generate(&cfg, 1)
        } else {
            world(64, 1)
        };
        let k = kind(name);
        let s = Sensor::new(&k.sensor);
        let fs = FixedSensor::new(&s);
        let r = s.radius;
        let mut rng = rng::stream(1, Purpose::Test, 1, 0, 0);
        let ms: Vec<Measurement> = (0..256)
            .map(|_| {
                let at = Pos::new(rng.random_range(r..64 - r), rng.random_range(r..64 - r));
                s.measure(&w, at, &mut rng)
            })
            .collect();
        let cells = (s.side() * s.side()) as u64;
        let mut belief = Belief::new(&flat_prior(64, 64), 6.0 / 4096.0, 0.99);
        if rich {
            belief = belief.with_decoys(6.0 / 4096.0, 6.0 / 4096.0).with_canopy(&w.canopy);
        }
        let suffix = if rich { "_canopy_decoys" } else { "" };
        g.throughput(Throughput::Elements(cells));
        g.bench_function(
            BenchmarkId::from_parameter(format!("{name}_{0}x{0}{suffix}", s.side())),
            |b| {
                let mut i = 0usize;
                b.iter(|| {
                    let m = &ms[i % ms.len()];
                    i += 1;
                    black_box(belief.apply(&fs, black_box(m)))
                })
            },
        );
    }
    g.finish();
}

/// A `size × size` belief that has fused some uav and ugv measurements.
fn used_belief(w: &World, size: usize) -> Belief {
    let mut b = Belief::new(&flat_prior(size, size), 6.0 / (size * size) as f64, 0.99);
    let mut rng = rng::stream(2, Purpose::Test, size as u64, 0, 0);
    for name in ["uav", "ugv"] {
        let s = Sensor::new(&kind(name).sensor);
        let fs = FixedSensor::new(&s);
        for _ in 0..size * size / 64 {
            let at = Pos::new(rng.random_range(0..size as i32), rng.random_range(0..size as i32));
            b.apply(&fs, &s.measure(w, at, &mut rng));
        }
    }
    b
}

/// `Belief::predict` and `Decomposer::decompose` (uav + ugv) at 64×64 and 256×256.
fn maps(c: &mut Criterion) {
    let smoother = Smoother::new(BeliefConfig::default().length_scale);
    let kinds = [kind("uav"), kind("ugv")];
    let cases: Vec<(usize, Belief)> = [64usize, 256]
        .into_iter()
        .map(|size| (size, used_belief(&world(size, 3), size)))
        .collect();
    let mut g = c.benchmark_group("predicted_map");
    for (size, belief) in &cases {
        let mut scratch = PredictScratch::default();
        g.throughput(Throughput::Elements((size * size) as u64));
        g.bench_function(BenchmarkId::from_parameter(format!("{size}x{size}")), |b| {
            b.iter(|| black_box(belief.predict(&smoother, &mut scratch)))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("responsible_map");
    for (size, belief) in &cases {
        let pred = belief.predict(&smoother, &mut PredictScratch::default());
        let d = Decomposer::new(&kinds, &DecomposeConfig::default());
        g.throughput(Throughput::Elements((size * size) as u64));
        g.bench_function(BenchmarkId::from_parameter(format!("{size}x{size}")), |b| {
            b.iter(|| black_box(d.decompose(&pred, belief)))
        });
    }
    g.finish();
}

/// Median of criterion's estimate for `group/id`, in ns, from `target/criterion`.
fn criterion_median(group: &str, id: &str) -> Option<f64> {
    let root = std::env::var_os("CRITERION_HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let target = std::env::var_os("CARGO_TARGET_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| "target".into());
            target.join("criterion")
        });
    let text = std::fs::read_to_string(root.join(group).join(id).join("new").join("estimates.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["median"]["point_estimate"].as_f64()
}

fn summary() {
    println!("\n== Summary of medians against targets ==");
    println!("{:<34} {:>12} {:>22} {:>18}", "benchmark", "median", "rate", "target");
    for (id, cells) in [
        ("uav_17x17", 289.0),
        ("ugv_7x7", 49.0),
        ("uav_17x17_canopy_decoys", 289.0),
        ("ugv_7x7_canopy_decoys", 49.0),
    ] {
        if let Some(ns) = criterion_median("belief_update", id) {
            let rate = cells / ns * 1e3; // M cell-updates/s
            let ok = if rate >= 100.0 { "met" } else { "MISSED" };
            println!(
                "{:<34} {:>9.1} ns {:>10.0} M cells/s {:>11} ({ok})",
                format!("belief_update/{id}"),
                ns,
                rate,
                ">= 100 M/s"
            );
        }
    }
    for (group, limit_ms) in [("predicted_map", 2.0), ("responsible_map", 20.0)] {
        for size in [64, 256] {
            if let Some(ns) = criterion_median(group, &format!("{size}x{size}")) {
                let ms = ns / 1e6;
                let target = if size == 256 {
                    let ok = if ms <= limit_ms { "met" } else { "MISSED" };
                    format!("<= {limit_ms} ms ({ok})")
                } else {
                    "-".to_string()
                };
                let rate = (size * size) as f64 / ns * 1e3;
                println!(
                    "{:<34} {:>9.3} ms {:>10.0} M cells/s {:>18}",
                    format!("{group}/{size}x{size}"),
                    ms,
                    rate,
                    target
                );
            }
        }
    }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

/// Time `f` `runs` times; the median and the last result.
fn timed<T>(runs: usize, mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut times = Vec::with_capacity(runs);
    let mut out = None;
    for _ in 0..runs {
        let t = Instant::now();
        out = Some(black_box(f()));
        times.push(t.elapsed());
    }
    (median(times), out.expect("at least one run"))
}

/// The hyper-parameters of the comparison, fixed before any number was seen.
///
/// Field components have std in [0.03, 0.12]·64 = [1.9, 7.7] cells; a random superposition of
/// Gaussian bumps of std s has an RBF covariance of length scale s·√2, and the narrowest bumps
/// make the normalised field's peaks: ℓ = 3 cells ≈ 1.9·√2. Signal variance and prior mean are
/// the belief's flat prior (1/12 and 0.5), so both maps start from the same prior.
const ELL: f64 = 3.0;

struct Readings {
    belief_input: Vec<Measurement>,
    samples: Vec<Sample>,
    distinct: usize,
}

/// `n` readings of uniformly drawn cells with a single-cell accurate sensor (σ0 = 0.05).
fn readings(w: &World, sensor: &Sensor, n: usize, seed: u64) -> Readings {
    let mut rng = rng::stream(seed, Purpose::Test, 7, n as u64, 0);
    let mut seen = Grid::filled(w.width(), w.height(), false);
    let mut belief_input = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let at = Pos::new(
            rng.random_range(0..w.width() as i32),
            rng.random_range(0..w.height() as i32),
        );
        seen[at] = true;
        let m = sensor.measure(w, at, &mut rng);
        // The world has no canopy: every reading has open ground's noise.
        samples.extend(samples_from_measurement(sensor, &m, |_, _| false));
        belief_input.push(m);
    }
    Readings {
        belief_input,
        samples,
        distinct: seen.as_slice().iter().filter(|&&s| s).count(),
    }
}

struct Row {
    time: Duration,
    kl: f64,
    rmse: f64,
    ell: f64,
}

fn compare(w: &World, sensor: &Sensor, n: usize, seed: u64, runs_gp: usize, runs_fast: usize) -> (usize, [Row; 3]) {
    let fs = FixedSensor::new(sensor);
    let prior = flat_prior(w.width(), w.height());
    let b = BeliefConfig::default();
    let rd = readings(w, sensor, n, seed);
    let params = GpParams {
        length_scale: ELL,
        signal_var: b.prior_var,
        prior_mean: b.prior_mean,
    };
    let (t_gp, gp) = timed(runs_gp, || {
        let gp = ExactGp::fit(&rd.samples, params).expect("GP fits");
        gp.predict_grid(w.width(), w.height())
    });
    // The fast map from the same readings: fuse them into a fresh belief, then predict.
    let mut scratch = PredictScratch::default();
    let fuse = || {
        let mut belief = Belief::new(&prior, 0.001, 0.99);
        for m in &rd.belief_input {
            belief.apply(&fs, m);
        }
        belief
    };
    let fixed = Smoother::new(ELL);
    let (t_fixed, p_fixed) = timed(runs_fast, || fuse().predict(&fixed, &mut scratch));
    let (t_loo, (p_loo, ell)) = timed(runs_fast, || {
        let belief = fuse();
        let sm = belief.select_smoother(&LENGTH_SCALES, &mut scratch);
        (belief.predict(&sm, &mut scratch), sm.length_scale())
    });
    let row = |time, p: &Grid<f32>, ell| {
        let e = map_error(&w.field, p);
        Row {
            time,
            kl: e.kl,
            rmse: e.rmse,
            ell,
        }
    };
    (
        rd.distinct,
        [
            row(t_gp, &gp.mean, ELL),
            row(t_fixed, &p_fixed.mean, ELL),
            row(t_loo, &p_loo.mean, ell),
        ],
    )
}

fn fmt_time(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.1} ms", s * 1e3)
    } else {
        format!("{:.0} µs", s * 1e6)
    }
}

fn gp_vs_fast() {
    let size = 64;
    let seed = 1;
    let w = world(size, seed);
    let sensor = Sensor::new(&SensorConfig {
        radius: 0,
        spread: 1.0,
        noise: 0.05,
        detect: 0.9,
        false_alarm: 0.001,
        occlusion: 0.0,
        discrimination: 1.0,
    });
    println!("\n== Exact GP vs fast predicted map: 64x64, world seed {seed}, single-cell sensor σ0 = 0.05 ==");
    println!("GP: RBF ℓ = {ELL} cells, σf² = 1/12, prior mean 0.5, per-sample noise σ0² = 0.0025; fit + mean + variance on every cell.");
    println!("fast: Belief::apply of the readings into a fresh belief + Belief::predict (flat prior 0.5, 1/12);");
    println!(
        "      ℓ fixed = {ELL}, or chosen by Belief::select_smoother (leave-one-cell-out) from {LENGTH_SCALES:?}."
    );
    println!(
        "{:>7} {:>8}  {:<26} {:>10} {:>9} {:>8} {:>10} {:>10}",
        "samples", "distinct", "method", "time", "KL", "RMSE", "KL/GP", "GP time /"
    );
    for (n, runs_gp) in [(250usize, 5usize), (1000, 5), (4000, 3)] {
        let (distinct, rows) = compare(&w, &sensor, n, seed, runs_gp, 51);
        let gp = (rows[0].kl, rows[0].time);
        let names = [
            "exact GP".to_string(),
            format!("fast, ℓ = {ELL} fixed"),
            "fast, ℓ by LOO".to_string(),
        ];
        for (i, (r, name)) in rows.iter().zip(names).enumerate() {
            let name = if i == 2 {
                format!("{name} (chose {})", r.ell)
            } else {
                name
            };
            let (ratio, speed) = if i == 0 {
                ("-".to_string(), "-".to_string())
            } else {
                (
                    format!("{:.2}x", r.kl / gp.0),
                    format!("{:.0}x", gp.1.as_secs_f64() / r.time.as_secs_f64()),
                )
            };
            println!(
                "{:>7} {:>8}  {:<26} {:>10} {:>9.5} {:>8.4} {:>10} {:>10}",
                n,
                distinct,
                name,
                fmt_time(r.time),
                r.kl,
                r.rmse,
                ratio,
                speed
            );
        }
    }
    // The same comparison over more worlds (one run each; KL ratios only).
    let seeds = 1..=5u64;
    println!("\nKL of the fast map / KL of the exact GP over world seeds {seeds:?} (one run each):");
    println!("{:>7}  {:<18} {:<40} {:>6}", "samples", "method", "per seed", "mean");
    for n in [250usize, 1000, 4000] {
        let mut ratios = [Vec::new(), Vec::new()];
        let mut chose = Vec::new();
        for s in seeds.clone() {
            let (_, rows) = compare(&world(size, s), &sensor, n, s, 1, 1);
            ratios[0].push(rows[1].kl / rows[0].kl);
            ratios[1].push(rows[2].kl / rows[0].kl);
            chose.push(rows[2].ell);
        }
        for (name, r) in ["fast, ℓ fixed", "fast, ℓ by LOO"].iter().zip(&ratios) {
            let per: Vec<String> = r.iter().map(|x| format!("{x:.2}")).collect();
            println!(
                "{:>7}  {:<18} {:<40} {:>6.2}",
                n,
                name,
                per.join(" "),
                r.iter().sum::<f64>() / r.len() as f64
            );
        }
        println!("{:>7}  {:<18} {:?}", "", "LOO chose ℓ", chose);
    }
}

/// The floor that all-to-all sharing puts under a tick: every one of `n` agents, each with its
/// own `size × size` belief, fuses the other `n − 1` agents' footprints (half uav, half ugv,
/// at random positions). One thread, timed by hand; the beliefs do not fit in cache, as in a
/// real run. Prints the median time per tick and the ticks/s ceiling it implies on 2 cores.
fn fusion_floor() {
    println!("\n## All-to-all fusion floor (one thread; ceiling assumes 2 cores and nothing else)\n");
    println!("| agents | grid | footprints fused per tick | median per tick | ceiling, ticks/s on 2 cores | next footprint prefetched (as agents fuse) | its ceiling |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for (n, size) in [(256usize, 256usize), (256, 64), (32, 256)] {
        let w = world(size, 3);
        let kinds = [kind("uav"), kind("ugv")];
        let sensors: Vec<Sensor> = kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
        let fixed: Vec<FixedSensor> = sensors.iter().map(FixedSensor::new).collect();
        let mut rng = rng::stream(5, Purpose::Test, n as u64, size as u64, 0);
        let mut beliefs: Vec<Belief> = (0..n)
            .map(|_| Belief::new(&flat_prior(size, size), 6.0 / (size * size) as f64, 0.99))
            .collect();
        let mut ticks = Vec::new();
        let mut pticks = Vec::new();
        for _ in 0..5 {
            let ms: Vec<(usize, Measurement)> = (0..n)
                .map(|a| {
                    let k = a % 2;
                    let at = Pos::new(rng.random_range(0..size as i32), rng.random_range(0..size as i32));
                    (k, sensors[k].measure(&w, at, &mut rng))
                })
                .collect();
            let t0 = Instant::now();
            for (i, b) in beliefs.iter_mut().enumerate() {
                for (j, (k, m)) in ms.iter().enumerate() {
                    if i != j {
                        black_box(b.apply(&fixed[*k], m));
                    }
                }
            }
            ticks.push(t0.elapsed());
            let t0 = Instant::now();
            for (i, b) in beliefs.iter_mut().enumerate() {
                let others: Vec<&(usize, Measurement)> =
                    ms.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, x)| x).collect();
                for (j, (k, m)) in others.iter().enumerate() {
                    if let Some((_, next)) = others.get(j + 1) {
                        b.prefetch(next.rect);
                    }
                    black_box(b.apply(&fixed[*k], m));
                }
            }
            pticks.push(t0.elapsed());
        }
        let (t, p) = (median(ticks), median(pticks));
        println!(
            "| {n} | {size}×{size} | {} | {:.1} ms | {:.0} | {:.1} ms | {:.0} |",
            n * (n - 1),
            t.as_secs_f64() * 1e3,
            2.0 / t.as_secs_f64(),
            p.as_secs_f64() * 1e3,
            2.0 / p.as_secs_f64()
        );
    }
}

/// Encoding and decoding one peer observation, as its sender and every receiver do each tick,
/// with the crate's own peer layout (`wire::encode_peer`, `wire::decode_peer`).
fn peer_decode() {
    use hetsearch::sensor::Observation;
    use hetsearch::wire::{self, Header, PeerBody, PeerMessage};
    println!("\n## Encoding and decoding a peer observation (one thread, per message)\n");
    println!("| kind | bytes | encode (`wire::encode_peer`) | decode (`wire::decode_peer`) |");
    println!("|---|---:|---:|---:|");
    let w = world(64, 3);
    let mut rng = rng::stream(5, Purpose::Test, 1, 0, 0);
    for name in ["uav", "ugv"] {
        let sensor = Sensor::new(&kind(name).sensor);
        let m = sensor.measure(&w, Pos::new(30, 30), &mut rng);
        let msg = PeerMessage {
            header: Header {
                version: wire::VERSION,
                sender: 3,
                seq: 1234,
                tick: 617,
                pos: m.pos,
            },
            body: PeerBody::Observation(
                Observation {
                    agent: 3,
                    kind: 0,
                    number: 617,
                    tick: 617,
                    measurement: m,
                }
                .into(),
            ),
        };
        let Ok(bytes) = wire::encode_peer(&msg) else { return };
        let reps = 200_000;
        let time = |f: &dyn Fn() -> bool| {
            let mut v = Vec::new();
            for _ in 0..5 {
                let t0 = Instant::now();
                for _ in 0..reps {
                    black_box(f());
                }
                v.push(t0.elapsed() / reps);
            }
            median(v)
        };
        let encode = time(&|| wire::encode_peer(black_box(&msg)).is_ok());
        let decode = time(&|| wire::decode_peer(black_box(&bytes)).is_ok());
        println!(
            "| {name} | {} | {} ns | {} ns |",
            bytes.len(),
            encode.as_nanos(),
            decode.as_nanos()
        );
    }
}

fn main() {
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let mut c = Criterion::default().configure_from_args();
    belief_update(&mut c);
    maps(&mut c);
    c.final_summary();
    summary();
    if filter
        .as_deref()
        .is_none_or(|f| "gp_vs_fast".contains(f) || f.contains("gp"))
    {
        gp_vs_fast();
    }
    if filter.as_deref().is_none_or(|f| f.contains("decode")) {
        peer_decode();
    }
    if filter.as_deref().is_none_or(|f| f.contains("fusion")) {
        fusion_floor();
    }
}
