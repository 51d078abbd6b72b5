//! The command line of the web view: `hetsearch view`, and what `hetsearch run --view` adds.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use super::gif::{self, GifOptions, Layer};
use super::{bind, router, serve, url, ViewError, ViewState};
use crate::report::replay::{self, Recorder};
use crate::runtime::frame::Frame;
use crate::runtime::Progress;

/// Where a view listens: `--port`, `--bind`.
#[derive(Debug, Clone, clap::Args)]
pub struct Listen {
    /// Port of the web view (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8737)]
    pub port: u16,
    /// Address to bind. Default 127.0.0.1: only this machine can open the page.
    #[arg(long, default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub bind: IpAddr,
}

impl Listen {
    fn addr(&self) -> SocketAddr {
        SocketAddr::new(self.bind, self.port)
    }

    /// The warning for an address other machines can reach (the page has no login), if it is one.
    fn exposure(&self) -> Option<String> {
        (!self.bind.is_loopback()).then(|| {
            format!(
                "warning: listening on {}, not on this machine only: anyone who can reach it can read the run \
                 (the page has no login)",
                self.bind
            )
        })
    }

    /// [`Listen::exposure`], on stderr.
    fn warn_if_exposed(&self) {
        if let Some(w) = self.exposure() {
            eprintln!("{w}");
        }
    }
}

/// `hetsearch view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// The run directory (with its replay.bin).
    #[arg(required_unless_present = "sample")]
    pub run_dir: Option<PathBuf>,
    /// The click-to-sample tool instead: a world from the scenario (CONFIG, or the built-in
    /// default), a reading wherever you click, the fast map beside the exact GP.
    #[arg(long, value_name = "CONFIG", num_args = 0..=1, conflicts_with_all = ["run_dir", "gif"])]
    pub sample: Option<Option<PathBuf>>,
    /// With --sample: override any key of the scenario.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Write an animation of the run to this GIF file instead of serving the page.
    #[arg(long, value_name = "OUT.gif")]
    pub gif: Option<PathBuf>,
    /// --gif: the layer under the agents.
    #[arg(long, value_enum, default_value = "mean")]
    pub layer: Layer,
    /// --gif, layer `agent`: whose own belief (a sampled agent).
    #[arg(long, default_value_t = 0)]
    pub agent: u32,
    /// --gif: pixels per cell (1..=16).
    #[arg(long, default_value_t = 4)]
    pub scale: u32,
    /// --gif: ticks per frame.
    #[arg(long, default_value_t = 1)]
    pub step: u32,
    /// --gif: milliseconds per frame.
    #[arg(long, default_value_t = 40)]
    pub delay_ms: u32,
    /// --gif: leave out the trajectories.
    #[arg(long)]
    pub no_trails: bool,
    /// --gif: leave out the targets and decoys.
    #[arg(long)]
    pub no_targets: bool,
    /// --gif: leave out the canopy.
    #[arg(long)]
    pub no_canopy: bool,
    /// --gif: leave out the partitions (each side's agents ringed, the cut between them).
    #[arg(long)]
    pub no_partitions: bool,
    /// Where the page listens.
    #[command(flatten)]
    pub listen: Listen,
}

fn runtime() -> Result<tokio::runtime::Runtime, ExitCode> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| {
            eprintln!("error: cannot start the web server's runtime: {e}");
            ExitCode::FAILURE
        })
}

fn fail(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(2)
}

/// Serve `app` on `listen` until interrupted, saying where.
fn serve_until_stopped(app: axum::Router, listen: &Listen, what: &str) -> ExitCode {
    let Ok(rt) = runtime() else {
        return ExitCode::FAILURE;
    };
    rt.block_on(async {
        let listener = match bind(listen.addr()).await {
            Ok(l) => l,
            Err(e) => return fail(e),
        };
        println!("serving {what} on {}", url(&listener));
        listen.warn_if_exposed();
        tokio::select! {
            r = serve(listener, app) => match r {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            },
            _ = tokio::signal::ctrl_c() => ExitCode::SUCCESS,
        }
    })
}

/// `hetsearch view`: serve a run's replay, the click-to-sample tool, or write an animation.
pub fn view(args: ViewArgs) -> ExitCode {
    if let Some(config) = args.sample {
        let scenario = match crate::model::load_scenario(config.as_deref(), &args.set) {
            Ok(s) => s,
            Err(e) => return fail(e),
        };
        return serve_until_stopped(
            super::sample::router(Arc::new(scenario)),
            &args.listen,
            "the sampling tool",
        );
    }
    let Some(dir) = args.run_dir else {
        return fail("view: a run directory, or --sample");
    };
    if let Some(out) = args.gif {
        let replay = match open_replay(&dir) {
            Ok(r) => r,
            Err(e) => return fail(e),
        };
        let opts = GifOptions {
            layer: args.layer,
            agent: args.agent,
            canopy: !args.no_canopy,
            targets: !args.no_targets,
            trails: !args.no_trails,
            partitions: !args.no_partitions,
            scale: args.scale,
            step: args.step,
            delay_ms: args.delay_ms,
        };
        return match gif::write_gif(&replay, &opts, &out) {
            Ok(frames) => {
                println!("{}: {frames} frames", out.display());
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        };
    }
    let state = match ViewState::open(&dir) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    serve_until_stopped(router(state), &args.listen, &dir.display().to_string())
}

/// The replay of run directory `dir`, with the view's errors.
fn open_replay(dir: &Path) -> Result<replay::Replay, ViewError> {
    if !dir.is_dir() {
        return Err(ViewError::NoDir(dir.display().to_string()));
    }
    let file = dir.join(replay::FILE);
    if !file.is_file() {
        return Err(ViewError::NoReplay(dir.display().to_string()));
    }
    Ok(replay::read(&file)?)
}

/// What `hetsearch run` records and serves: the replay's recorder and, with `--view`, the live
/// page; a [`Progress`] for the run.
#[derive(Debug, Default)]
pub struct RunView {
    recorder: Option<Recorder>,
    live: Option<Arc<ViewState>>,
    write: bool,
}

impl RunView {
    /// For a run of `scenario` into `out`: a recorder if it records a replay (`report.replay`)
    /// or `listen` asks for a live view, whose page is then served on `listen` from now on (a
    /// task on the current runtime, until the process ends).
    pub async fn start(
        scenario: &crate::config::Scenario,
        out: &Path,
        listen: Option<&Listen>,
    ) -> Result<Self, ViewError> {
        let write = replay::enabled(scenario);
        let Some(listen) = listen else {
            return Ok(Self {
                recorder: write.then(|| Recorder::new(scenario)),
                live: None,
                write,
            });
        };
        let listener = bind(listen.addr()).await?;
        let (recorder, state) = ViewState::live(Recorder::new(scenario), out);
        println!("serving the run live on {}", url(&listener));
        listen.warn_if_exposed();
        let app = router(state.clone());
        tokio::spawn(async move {
            if let Err(e) = serve(listener, app).await {
                tracing::warn!("{e}");
            }
        });
        Ok(Self {
            recorder: Some(recorder),
            live: Some(state),
            write,
        })
    }

    /// The run's report is in `out`: write its replay (if it records one) and tell the live
    /// page the run is over. Returns the replay's size in bytes, if written.
    pub fn finish(&mut self, out: &Path) -> Result<Option<u64>, ViewError> {
        let written = match self.recorder.take() {
            Some(r) if self.write => Some(replay::write(out, &r.finish())?),
            _ => None,
        };
        if let Some(state) = &self.live {
            state.finish();
        }
        Ok(written)
    }

    /// Whether a live page is being served.
    pub fn is_live(&self) -> bool {
        self.live.is_some()
    }
}

impl Progress for RunView {
    fn wants_frames(&self) -> bool {
        self.recorder.is_some()
    }

    fn frame(&mut self, frame: &Frame<'_>) {
        if let Some(r) = self.recorder.as_mut() {
            r.frame(frame);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Only an address other machines can reach draws the warning.
    #[test]
    fn only_a_reachable_address_is_warned_of() {
        let at = |ip: &str| Listen {
            port: 0,
            bind: ip.parse().expect("an address"),
        };
        assert_eq!(at("127.0.0.1").exposure(), None);
        assert_eq!(at("::1").exposure(), None);
        for ip in ["0.0.0.0", "10.1.2.3", "::"] {
            let w = at(ip).exposure().unwrap_or_default();
            assert!(w.contains(ip) && w.contains("no login"), "{ip}: {w:?}");
        }
    }
}
