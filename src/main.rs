//! The `hetsearch` command line: parse arguments, then hand over to the library.

/// The allocator: jemalloc instead of the system's.
///
/// With agents on several worker threads, glibc's malloc serialises them on its arena locks (a
/// message is allocated on the thread that sends it and freed on the one that drops it last).
#[global_allocator]
static ALLOCATOR: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand};
use hetsearch::view::cli::RunView;

use hetsearch::config::{FaultConfig, RuntimeMode, Scenario};
use hetsearch::runtime::child::{agent, bridge, load_hosts, run_hosts, runtime_for, BridgeArgs};
use hetsearch::runtime::{self, Progress};

/// Heterogeneous multi-agent search: decentralised agents, lossy links, consensus.
#[derive(Debug, Parser)]
#[command(name = "hetsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one search scenario (the built-in default when no CONFIG is given).
    Run {
        /// Scenario file (TOML). Default: the embedded configs/default.toml.
        config: Option<PathBuf>,
        /// Output directory. Default: runs/<timestamp>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override any key, e.g. --set comms.loss=0.3 --set team[0].count=4.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Override runtime.mode (`hosts` needs --hosts, and a build with `--features zenoh`).
        #[arg(long, value_parser = ["tasks", "processes", "hosts"])]
        mode: Option<String>,
        /// Hosts mode: the hosts file saying where each agent runs.
        #[arg(long, value_name = "HOSTS.toml")]
        hosts: Option<PathBuf>,
        /// Hosts mode: override runtime.listen, the zenoh endpoint the world listens on.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// No progress bar and no summary.
        #[arg(long, short)]
        quiet: bool,
        /// Run id naming the iceoryx2 services in processes mode (default: a fresh one).
        #[arg(long)]
        run_id: Option<String>,
        /// Kill agent A at tick T: `A@T` (SIGKILL in processes mode, task abort in tasks mode).
        #[arg(long, value_name = "A@T")]
        kill: Vec<String>,
        /// Silence agent A for N ticks from tick T: `A@T+N`.
        #[arg(long, value_name = "A@T+N")]
        pause: Vec<String>,
        /// Cut the links between two groups from tick T1 to T2: `0,1/2,3@T1..T2`.
        #[arg(long, value_name = "G1/G2@T1..T2")]
        partition: Vec<String>,
        /// Serve the web view live while the run goes (and after it, until Ctrl-C).
        #[arg(long)]
        view: bool,
        /// With --view: where the page listens.
        #[command(flatten)]
        listen_view: hetsearch::view::cli::Listen,
    },
    /// See a run in the browser: its replay, or the click-to-sample tool; or write an animation.
    View(hetsearch::view::cli::ViewArgs),
    /// Run one agent of a processes-mode run.
    ///
    /// Started by the launcher; reads the scenario as JSON on standard input.
    #[command(hide = true)]
    Agent {
        /// The run id naming the iceoryx2 services.
        #[arg(long)]
        run_id: String,
        /// The agent's id.
        #[arg(long)]
        id: u32,
        /// Hosts mode: the host the agent runs on (its host's services of the run).
        #[arg(long)]
        host: Option<String>,
    },
    /// Run one host's bridge of a hosts-mode run: its agents' topics to zenoh and back.
    ///
    /// Started by the launcher through the host's exec prefix; reads the run key and the scenario
    /// on standard input, as an agent does. Stops on SIGTERM.
    #[command(hide = true)]
    Bridge(BridgeArgs),
    /// Train the TD policy's models.
    ///
    /// N episodes of real runs on fresh worlds (world seeds 1,000,000 + SEED + episode, disjoint
    /// from evaluation seeds), in rounds of --batch episodes from the same weights, whose agents'
    /// weights are then averaged per kind. Writes <kind>.bin per TD kind,
    /// learning_curve.{csv,png}, learning_blocks.csv and a checkpoint to resume from.
    Train {
        /// Scenario file (TOML) with at least one `policy = "td"` team entry.
        config: PathBuf,
        /// Episodes to run (per replica).
        #[arg(long)]
        episodes: u64,
        /// Episodes per round: run from the same weights, then combined. The models depend on
        /// it, not on --jobs.
        #[arg(long, default_value_t = 2)]
        batch: u64,
        /// Episodes run at once. Default: one per core.
        #[arg(long)]
        jobs: Option<usize>,
        /// Independent trainings (replica r on training seed SEED + r·10⁹), for the curve's
        /// band; replica 0's models are written at the top of --out.
        #[arg(long, default_value_t = 1)]
        replicas: u64,
        /// Episodes per block of the learning curve.
        #[arg(long, default_value_t = 10)]
        block: u64,
        /// Continue from OUT/checkpoint.bin if it is there.
        #[arg(long)]
        resume: bool,
        /// Output folder for the models and the learning curve.
        #[arg(long, default_value = "models")]
        out: PathBuf,
        /// Training seed: episode e runs on world seed 1,000,000 + SEED + e.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Override any key, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress bar and no summary.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Compare policies (and team make-ups) on the same held-out seeds.
    Compare(hetsearch::experiment::compare::CompareArgs),
    /// Run (or resume) a parameter sweep from a sweep file.
    Sweep(hetsearch::experiment::sweep::SweepArgs),
    /// Validate a scenario file and print the team it describes.
    Check {
        /// Scenario file (TOML).
        config: Option<PathBuf>,
        /// Overrides, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            config,
            out,
            seed,
            mut set,
            mode,
            hosts,
            listen,
            quiet,
            run_id,
            kill,
            pause,
            partition,
            view,
            listen_view,
        } => {
            if let Some(s) = seed {
                set.push(format!("seed={s}"));
            }
            if let Some(m) = mode {
                set.push(format!("runtime.mode=\"{m}\""));
            }
            if let Some(l) = listen {
                set.push(format!("runtime.listen={}", toml::Value::String(l)));
            }
            let scenario = match load(config.as_deref(), &set) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let scenario = match with_faults(scenario, config.as_deref(), &kill, &pause, &partition) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            run(scenario, out, quiet, run_id, hosts, view.then_some(listen_view))
        }
        Command::View(args) => hetsearch::view::cli::view(args),
        Command::Agent { run_id, id, host } => agent(&run_id, id, host.as_deref()),
        Command::Bridge(args) => bridge(args),
        Command::Train {
            config,
            episodes,
            batch,
            jobs,
            replicas,
            block,
            resume,
            out,
            seed,
            set,
            quiet,
        } => match load(Some(&config), &set) {
            Ok(_) if block == 0 => {
                eprintln!("error: command line: --block: 0 is out of range; allowed at least 1");
                ExitCode::FAILURE
            }
            Ok(s) => {
                // The command as a user would type it: the program's name, not its path.
                let command = std::iter::once("hetsearch".to_string())
                    .chain(std::env::args().skip(1))
                    .collect::<Vec<_>>()
                    .join(" ");
                let opts = hetsearch::train::TrainOptions {
                    episodes,
                    seed,
                    batch,
                    jobs: jobs.unwrap_or_else(hetsearch::experiment::default_jobs),
                    replicas,
                    command,
                    checkpoint: Some(out.join("checkpoint.bin")),
                    resume,
                };
                train(s, &opts, block, &out, quiet)
            }
            Err(code) => code,
        },
        Command::Compare(args) => hetsearch::experiment::compare_main(&args),
        Command::Sweep(args) => hetsearch::experiment::sweep_main(&args),
        Command::Check { config, set } => match load(config.as_deref(), &set) {
            Ok(s) => {
                let c = &s.config;
                println!(
                    "ok: {}x{} world, {} targets, {} agents ({}), seed {}",
                    c.world.width,
                    c.world.height,
                    c.world.targets,
                    s.team_size(),
                    c.team
                        .iter()
                        .map(|t| format!("{} {} ({})", t.count, t.kind, t.policy.name()))
                        .collect::<Vec<_>>()
                        .join(", "),
                    c.seed
                );
                ExitCode::SUCCESS
            }
            Err(code) => code,
        },
    }
}

/// Add the command line's faults to the scenario and validate it again.
fn with_faults(
    scenario: Scenario,
    config: Option<&Path>,
    kill: &[String],
    pause: &[String],
    partition: &[String],
) -> Result<Scenario, String> {
    if kill.is_empty() && pause.is_empty() && partition.is_empty() {
        return Ok(scenario);
    }
    let num = |s: &str, flag: &str, what: &str| -> Result<u64, String> {
        s.trim().parse().map_err(|_| format!("{flag}: `{s}` is not a {what}"))
    };
    let mut cfg = scenario.config;
    for k in kill {
        let (a, t) = k.split_once('@').ok_or(format!("--kill {k}: expected A@T"))?;
        cfg.faults.push(FaultConfig::Kill {
            agent: num(a, "--kill", "agent index")? as usize,
            tick: num(t, "--kill", "tick")?,
        });
    }
    for p in pause {
        let (a, rest) = p.split_once('@').ok_or(format!("--pause {p}: expected A@T+N"))?;
        let (t, n) = rest.split_once('+').ok_or(format!("--pause {p}: expected A@T+N"))?;
        cfg.faults.push(FaultConfig::Pause {
            agent: num(a, "--pause", "agent index")? as usize,
            tick: num(t, "--pause", "tick")?,
            ticks: num(n, "--pause", "number of ticks")?,
        });
    }
    for p in partition {
        let (groups, span) = p
            .split_once('@')
            .ok_or(format!("--partition {p}: expected G1/G2@T1..T2"))?;
        let (g1, g2) = groups
            .split_once('/')
            .ok_or(format!("--partition {p}: expected G1/G2@T1..T2"))?;
        let (t1, t2) = span
            .split_once("..")
            .ok_or(format!("--partition {p}: expected G1/G2@T1..T2"))?;
        let group = |g: &str| -> Result<Vec<usize>, String> {
            g.split(',')
                .map(|a| num(a, "--partition", "agent index").map(|v| v as usize))
                .collect()
        };
        cfg.faults.push(FaultConfig::Partition {
            groups: [group(g1)?, group(g2)?],
            from: num(t1, "--partition", "tick")?,
            to: num(t2, "--partition", "tick")?,
        });
    }
    let base = config.and_then(Path::parent).unwrap_or(Path::new("."));
    Scenario::validate(cfg, base).map_err(|e| e.to_string())
}

/// The scenario, validated, with its model files checked.
///
/// A file that cannot be used is the config's error, reported before anything runs (the runs read
/// the files again).
fn load(config: Option<&Path>, set: &[String]) -> Result<Scenario, ExitCode> {
    hetsearch::model::load_scenario(config, set).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })
}

struct Bar(indicatif::ProgressBar, usize);

impl Progress for Bar {
    fn tick(&mut self, tick: u64, marked: usize) {
        self.0.set_position(tick + 1);
        if tick.is_multiple_of(16) {
            self.0.set_message(format!("{marked}/{} targets", self.1));
        }
    }
}

fn run(
    scenario: Scenario,
    out: Option<PathBuf>,
    quiet: bool,
    run_id: Option<String>,
    hosts: Option<PathBuf>,
    view: Option<hetsearch::view::cli::Listen>,
) -> ExitCode {
    let mode = scenario.config.runtime.mode;
    let hosts = match (mode, hosts) {
        (RuntimeMode::Hosts, None) => {
            eprintln!("error: runtime.mode: \"hosts\" needs a hosts file: --hosts HOSTS.toml");
            return ExitCode::from(2);
        }
        (RuntimeMode::Hosts, Some(path)) => match load_hosts(&path, scenario.team_size()) {
            Ok(h) => Some(h),
            Err(code) => return code,
        },
        (_, Some(_)) => {
            eprintln!("error: --hosts: only for runtime.mode = \"hosts\" (--mode hosts)");
            return ExitCode::from(2);
        }
        (_, None) => None,
    };
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(timestamp()));
    let rt = match runtime_for(&scenario) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    let targets = scenario.config.world.targets;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(scenario.config.max_ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} tick {pos}/{len} {wide_bar} {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let scenario = Arc::new(scenario);
    let run_view = match rt.block_on(RunView::start(&scenario, &out, view.as_ref())) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut progress = (Bar(bar, targets), run_view);
    let record = rt.block_on(async {
        match mode {
            RuntimeMode::Tasks => runtime::tasks::run(scenario.clone(), &mut progress).await,
            RuntimeMode::Processes => match std::env::current_exe() {
                Ok(exe) => {
                    let mut launch = runtime::processes::Launch::new(exe);
                    if let Some(id) = run_id {
                        launch.run_id = id;
                    }
                    tracing::info!(run_id = %launch.run_id, "launching agent processes");
                    runtime::processes::run(scenario.clone(), &launch, &mut progress).await
                }
                Err(e) => Err(runtime::RunError::Launch(format!("cannot find this executable: {e}"))),
            },
            RuntimeMode::Hosts => run_hosts(scenario.clone(), hosts, run_id, &out, &mut progress).await,
        }
    });
    progress.0 .0.finish_and_clear();
    let record = match record {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: run failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    let results = match hetsearch::report::write(&out, &record) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: writing the report: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut run_view = progress.1;
    if let Err(e) = run_view.finish(&out) {
        eprintln!("error: writing the replay: {e}");
        return ExitCode::FAILURE;
    }
    if !quiet {
        let all = results
            .ticks_to_mark_all
            .map_or("not all".to_string(), |t| format!("in {t} ticks"));
        println!(
            "{}/{} targets marked {all}; {} false marks; map KL {:.4}, RMSE {:.4}; {} messages sent, {} delivered, {} dropped; {:.0} ticks/s",
            results.targets_marked,
            results.targets_total,
            results.false_marks,
            results.map_error.kl_final.unwrap_or(f64::NAN),
            results.map_error.rmse_final.unwrap_or(f64::NAN),
            results.messages.sent,
            results.messages.delivered,
            results.messages.dropped,
            results.ticks_per_second
        );
        let lost: Vec<String> = results
            .agents
            .iter()
            .filter_map(|a| a.lost_at.map(|t| format!("agent {} at tick {t}", a.id)))
            .collect();
        if !lost.is_empty() {
            println!("lost: {}", lost.join(", "));
        }
        println!("report: {}", out.display());
    }
    if run_view.is_live() {
        println!("the run is over; the page stays up until Ctrl-C");
        let _ = rt.block_on(tokio::signal::ctrl_c());
    }
    ExitCode::SUCCESS
}

/// The training bar: episodes done, episodes per second, and the curve's last value.
struct EpisodeBar {
    bar: indicatif::ProgressBar,
    started: std::time::Instant,
    run: u64,
    recent: std::collections::VecDeque<u64>,
}

impl hetsearch::train::TrainProgress for EpisodeBar {
    fn start(&mut self, total: u64, done: u64) {
        self.bar.set_length(total);
        if done > 0 {
            self.bar.println(format!("resuming after {done} episodes"));
        }
        self.started = std::time::Instant::now();
    }

    fn episode(&mut self, row: &hetsearch::train::EpisodeRow) {
        self.run += 1;
        if self.recent.len() == 20 {
            self.recent.pop_front();
        }
        self.recent.push_back(row.ticks);
        let rate = self.run as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        let mean = self.recent.iter().sum::<u64>() as f64 / self.recent.len() as f64;
        self.bar.inc(1);
        self.bar.set_message(format!(
            "{rate:.2} episodes/s, mean ticks of the last {}: {mean:.0}",
            self.recent.len()
        ));
    }
}

fn train(scenario: Scenario, opts: &hetsearch::train::TrainOptions, block: u64, out: &Path, quiet: bool) -> ExitCode {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} episode {pos}/{len} {wide_bar} {msg} [{elapsed_precise}, ETA {eta_precise}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(200));
        b
    };
    let mut progress = EpisodeBar {
        bar,
        started: std::time::Instant::now(),
        run: 0,
        recent: std::collections::VecDeque::new(),
    };
    let outcome = hetsearch::train::train(&scenario, opts, &mut progress);
    progress.bar.finish_and_clear();
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: training failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    let files = match hetsearch::train::write_outputs(out, &outcome, block) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: writing the training outputs: {e}");
            return ExitCode::FAILURE;
        }
    };
    if !quiet {
        let rows = hetsearch::train::blocks(&outcome.curve, block);
        let (first, last) = (rows.first(), rows.last());
        println!(
            "{} episodes in {:.1} s ({:.2} episodes/s); block mean ticks (median over {} replicas): first {}, last {}",
            outcome.episodes_run,
            outcome.wall_seconds,
            outcome.episodes_run as f64 / outcome.wall_seconds.max(1e-9),
            outcome.models.len(),
            first.map_or("-".into(), |b| format!("{:.0}", b.ticks_median)),
            last.map_or("-".into(), |b| format!("{:.0}", b.ticks_median)),
        );
        for f in files {
            println!("wrote {}", f.display());
        }
    }
    ExitCode::SUCCESS
}

/// `YYYYmmdd-HHMMSS` in UTC, for default output directories.
fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}
