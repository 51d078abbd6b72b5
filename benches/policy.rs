//! Benchmarks of the policies' agent-step: the coverage policies `ergodic` and `hedac`, and the
//! TD policy (its network and its linear value function) against `greedy`.
//!
//! A team of 4 (2 uav, 2 ugv, the built-in kinds) steps round-robin on a generated world's field,
//! used as the agents' predicted map, with its responsible map. Every agent-step calls
//! [`Policy::select`] once, with each of the 3 peers reporting a new position — so an ergodic step
//! counts 4 trajectory samples (`O(K²)` each) and computes the control (`O(K²)`), and a HEDAC step
//! deposits 4 footprints and runs its Gauss–Seidel sweeps. The maps are not refreshed during the
//! step groups; the refresh (re-projecting or re-binning the target) is timed separately.
//!
//! A TD step (`td_step`) on a decision tick computes the inputs of the nine candidate moves from
//! the agent's view, values them, and learns from the previous move (SARSA(λ) with traces):
//! everything a TD agent adds to a tick. With the default hold of 5 ticks, four steps in five
//! only keep the move (`network`, `linear`); `*_hold1` decides every step. `td_refresh` is the
//! same on a tick that rebuilds the tables. The
//! `greedy_step` group is the baseline the TD policy is held against.
//!
//! `cargo bench --bench policy` runs the groups `ergodic_step`, `ergodic_refresh`, `hedac_step`,
//! `hedac_refresh`, `td_step`, `td_refresh` and `greedy_step` twice: timed by the wall clock, and (groups suffixed `_cpu`) by the
//! thread's CPU clock, which a machine shared with other builds inflates much less — preemption
//! is not counted. Then it prints their medians against the 125 µs reference. Results are
//! recorded in `benches/README.md` ("Policies").

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BenchmarkId, Criterion};

use hetsearch::belief::{Belief, PredictScratch, Predicted, Smoother};
use hetsearch::config::{
    parse_kind, DecomposeConfig, ErgodicConfig, HedacConfig, KindConfig, TdConfig, ValueKind, WorldConfig,
    BUILTIN_KINDS,
};
use hetsearch::decompose::{Decomposer, ResponsibleMap};
use hetsearch::grid::{Grid, Pos};
use hetsearch::policy::td::{fresh_network, Td, PRIOR};
use hetsearch::policy::{Band, Ergodic, Feedback, Footprint, Greedy, Hedac, PeerState, PeerTable, Policy, View};
use hetsearch::rng::{self, Purpose, Rng};
use hetsearch::world::{Prior, World};

/// The reference the ergodic step is measured against: 125 µs per agent-step.
const REFERENCE_NS: f64 = 125_000.0;

fn kind(name: &str) -> KindConfig {
    let text = BUILTIN_KINDS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .expect("built-in kind");
    parse_kind(text).expect("valid built-in kind")
}

/// A belief, predicted map and responsible map of one size, fixed for the benchmark.
struct Maps {
    size: usize,
    belief: Belief,
    predicted: Predicted,
    responsible: ResponsibleMap,
}

impl Maps {
    fn new(size: usize, kinds: &[KindConfig]) -> Self {
        let world = World::generate(
            &WorldConfig {
                width: size,
                height: size,
                ..WorldConfig::default()
            },
            11,
        );
        let prior = Prior {
            mean: world.field.clone(),
            var: Grid::filled(size, size, 0.05),
        };
        let belief = Belief::new(&prior, 6.0 / (size * size) as f64, 0.99);
        let predicted = belief.predict(&Smoother::default(), &mut PredictScratch::default());
        let responsible = Decomposer::new(kinds, &DecomposeConfig::default()).decompose(&predicted, &belief);
        Maps {
            size,
            belief,
            predicted,
            responsible,
        }
    }
}

/// Four agents stepping round-robin; each knows the other three's latest positions.
struct Team<P> {
    policies: Vec<P>,
    kinds: Vec<usize>,
    speeds: Vec<u32>,
    radii: Vec<i32>,
    pos: Vec<Pos>,
    peers: Vec<PeerTable>,
    next: usize,
    tick: u64,
    rng: Rng,
}

impl<P: Policy> Team<P> {
    fn new(size: usize, kinds: &[KindConfig], make: impl Fn(usize) -> P) -> Self {
        let team_kinds = vec![0usize, 0, 1, 1];
        let n = team_kinds.len();
        let pos: Vec<Pos> = (0..n)
            .map(|i| Pos::new(((2 * i + 1) * size / (2 * n)) as i32, 0))
            .collect();
        let peers = (0..n)
            .map(|me| {
                let mut t = PeerTable::new();
                for j in (0..n).filter(|&j| j != me) {
                    t.insert(
                        j as u32,
                        PeerState {
                            pos: pos[j],
                            tick: 0,
                            kind: team_kinds[j],
                        },
                    );
                }
                t
            })
            .collect();
        Team {
            policies: team_kinds.iter().map(|&k| make(k)).collect(),
            speeds: team_kinds.iter().map(|&k| kinds[k].speed).collect(),
            radii: team_kinds.iter().map(|&k| kinds[k].sensor.radius as i32).collect(),
            kinds: team_kinds,
            pos,
            peers,
            next: 0,
            tick: 0,
            rng: rng::stream(3, Purpose::Test, 0, 0, 0),
        }
    }

    /// One agent-step of the next agent in turn; `refreshed` as the agent's maps would be.
    fn step(&mut self, maps: &Maps, refreshed: bool) {
        let a = self.next;
        for j in (0..self.pos.len()).filter(|&j| j != a) {
            let p = PeerState {
                pos: self.pos[j],
                tick: self.tick,
                kind: self.kinds[j],
            };
            self.peers[a].insert(j as u32, p);
        }
        let view = View {
            id: a as u32,
            tick: self.tick + 1,
            pos: self.pos[a],
            kind: self.kinds[a],
            speed: self.speeds[a],
            radius: self.radii[a],
            rank: (a % 2, 2),
            width: maps.size,
            height: maps.size,
            belief: &maps.belief,
            predicted: &maps.predicted,
            responsible: &maps.responsible,
            refreshed,
            owned_tiles: &[],
            peer_tiles: &[],
            peers: &self.peers[a],
        };
        let fb = Feedback {
            info_gain: 0.5,
            footprint: 49,
            ..Feedback::default()
        };
        self.policies[a].learn(&fb, &view);
        let mv = self.policies[a].select(black_box(&view), &mut self.rng);
        self.pos[a] = mv.apply(self.pos[a], self.speeds[a], maps.size, maps.size);
        self.next += 1;
        if self.next == self.policies.len() {
            self.next = 0;
            self.tick += 1;
        }
    }
}

/// The calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): time the benchmark thread ran.
struct ThreadCpuTime;

static WALL: WallTime = WallTime;

fn thread_cpu_now() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux supports.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for ThreadCpuTime {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        thread_cpu_now()
    }
    fn end(&self, start: Duration) -> Duration {
        thread_cpu_now().saturating_sub(start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn ergodic<M: Measurement>(c: &mut Criterion<M>, suffix: &str) {
    let kinds = [kind("uav"), kind("ugv")];
    let maps = Maps::new(50, &kinds);
    let cfg = ErgodicConfig {
        coefficients: 20,
        ..ErgodicConfig::default()
    };
    let make = |_k: usize| Ergodic::new(&cfg, 50, 50, Band::ALL);
    let mut g = c.benchmark_group(format!("ergodic_step{suffix}"));
    let mut team = Team::new(50, &kinds, make);
    for _ in 0..8 {
        team.step(&maps, true); // every agent projects its target once
    }
    g.bench_function(BenchmarkId::from_parameter("50x50_k20_4agents"), |b| {
        b.iter(|| team.step(&maps, false))
    });
    g.finish();
    let mut g = c.benchmark_group(format!("ergodic_refresh{suffix}"));
    let mut team = Team::new(50, &kinds, make);
    g.bench_function(BenchmarkId::from_parameter("50x50_k20"), |b| {
        b.iter(|| team.step(&maps, true))
    });
    g.finish();
}

fn hedac<M: Measurement>(c: &mut Criterion<M>, suffix: &str) {
    let kinds = [kind("uav"), kind("ugv")];
    let footprints: Vec<Footprint> = kinds
        .iter()
        .map(|k| Footprint {
            radius: k.sensor.radius,
            spread: k.sensor.spread,
        })
        .collect();
    let cfg = HedacConfig::default();
    for size in [50usize, 256] {
        let maps = Maps::new(size, &kinds);
        let make = |k: usize| Hedac::new(&cfg, size, size, k, &footprints);
        let mut team = Team::new(size, &kinds, make);
        for _ in 0..8 {
            team.step(&maps, true); // the cold solve and the first target
        }
        let mut g = c.benchmark_group(format!("hedac_step{suffix}"));
        g.bench_function(BenchmarkId::from_parameter(format!("{size}x{size}")), |b| {
            b.iter(|| team.step(&maps, false))
        });
        g.finish();
        let mut g = c.benchmark_group(format!("hedac_refresh{suffix}"));
        g.bench_function(BenchmarkId::from_parameter(format!("{size}x{size}")), |b| {
            b.iter(|| team.step(&maps, true))
        });
        g.finish();
    }
}

fn td<M: Measurement>(c: &mut Criterion<M>, suffix: &str) {
    let kinds = [kind("uav"), kind("ugv")];
    let size = 64;
    let maps = Maps::new(size, &kinds);
    let net = TdConfig::default();
    let lin = TdConfig {
        value: ValueKind::Linear,
        ..TdConfig::default()
    };
    let network = |k: usize| Td::network(&net, fresh_network(1, k, net.hidden as usize), 3000, 6);
    // Every step a decision: the inputs of nine moves, their values and a SARSA(λ) update.
    let decide = |k: usize| Td::network(&net, fresh_network(1, k, net.hidden as usize), 3000, 6).holding(1);
    let linear = |_k: usize| Td::linear(&lin, &PRIOR);
    let linear_decide = |_k: usize| Td::linear(&lin, &PRIOR).holding(1);
    for (name, make) in [
        ("network", &network as &dyn Fn(usize) -> Td),
        ("network_hold1", &decide),
        ("linear", &linear),
        ("linear_hold1", &linear_decide),
    ] {
        let mut team = Team::new(size, &kinds, make);
        for _ in 0..8 {
            team.step(&maps, true);
        }
        let mut g = c.benchmark_group(format!("td_step{suffix}"));
        g.bench_function(BenchmarkId::from_parameter(format!("{name}_{size}x{size}")), |b| {
            b.iter(|| team.step(&maps, false))
        });
        g.finish();
        let mut g = c.benchmark_group(format!("td_refresh{suffix}"));
        g.bench_function(BenchmarkId::from_parameter(format!("{name}_{size}x{size}")), |b| {
            b.iter(|| team.step(&maps, true))
        });
        g.finish();
    }
    let mut team = Team::new(size, &kinds, |_| Greedy::default());
    for _ in 0..8 {
        team.step(&maps, true);
    }
    let mut g = c.benchmark_group(format!("greedy_step{suffix}"));
    g.bench_function(BenchmarkId::from_parameter(format!("{size}x{size}")), |b| {
        b.iter(|| team.step(&maps, false))
    });
    g.finish();
}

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
    println!("\n== Summary: medians per agent-step against the 125 µs reference ==");
    println!(
        "{:<30} {:>12} {:>8} {:>12} {:>8}",
        "benchmark", "wall", "ratio", "thread CPU", "ratio"
    );
    let rows = [
        ("ergodic_step", "50x50_k20_4agents"),
        ("ergodic_refresh", "50x50_k20"),
        ("hedac_step", "50x50"),
        ("hedac_refresh", "50x50"),
        ("hedac_step", "256x256"),
        ("hedac_refresh", "256x256"),
        ("td_step", "network_64x64"),
        ("td_refresh", "network_64x64"),
        ("td_step", "network_hold1_64x64"),
        ("td_refresh", "network_hold1_64x64"),
        ("td_step", "linear_64x64"),
        ("td_refresh", "linear_64x64"),
        ("td_step", "linear_hold1_64x64"),
        ("td_refresh", "linear_hold1_64x64"),
        ("greedy_step", "64x64"),
    ];
    let show = |ns: Option<f64>| match ns {
        Some(ns) => format!("{:>9.3} µs {:>7.0}x", ns / 1e3, REFERENCE_NS / ns),
        None => format!("{:>12} {:>8}", "-", "-"),
    };
    for (group, id) in rows {
        let wall = criterion_median(group, id);
        let cpu = criterion_median(&format!("{group}_cpu"), id);
        let note = match (group, wall.or(cpu)) {
            ("ergodic_step", Some(_)) => {
                let best = [wall, cpu].into_iter().flatten().fold(f64::MAX, f64::min);
                if REFERENCE_NS / best >= 100.0 {
                    "  target >= 100x: met"
                } else {
                    "  target >= 100x: MISSED"
                }
            }
            _ => "",
        };
        println!("{:<30} {} {}{note}", format!("{group}/{id}"), show(wall), show(cpu));
    }
}

fn main() {
    let mut c = Criterion::default()
        .configure_from_args()
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(4));
    ergodic(&mut c, "");
    hedac(&mut c, "");
    td(&mut c, "");
    c.final_summary();
    let mut c = Criterion::default()
        .with_measurement(ThreadCpuTime)
        .configure_from_args()
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(4));
    ergodic(&mut c, "_cpu");
    hedac(&mut c, "_cpu");
    td(&mut c, "_cpu");
    c.final_summary();
    summary();
}
