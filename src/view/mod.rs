//! The web view: a run replayed or live, and the report's click-to-sample tool.
//!
//! [`serve`] serves a [`Router`] on a local address (127.0.0.1 unless told otherwise). The run
//! page is one HTML file embedded in the binary (`page.html`, no build step), drawing with a
//! canvas from the JSON routes of [`router`]:
//!
//! | route | answer |
//! |---|---|
//! | `GET /` | the page |
//! | `GET /api/header` | the replay's [`Header`], with `"live"` and `"finished"` |
//! | `GET /api/ticks?from=N` | tick records `N..` |
//! | `GET /api/tick/T` | tick `T`'s record; 404 past the run |
//! | `GET /api/snapshots?from=N` | snapshots `N..` |
//! | `GET /api/events` | live only: every new record as a server-sent event, then `end` |
//! | `GET /files/NAME` | a file of the run directory itself (`results.json`, figures) |
//!
//! Anything else is a 404 (a wrong method a 405); no route reads outside the run directory: a
//! file name is one plain path component of the directory's own regular files.
//!
//! A replay comes from a run directory's `replay.bin` ([`ViewState::open`]); a live view
//! ([`ViewState::live`]) is fed by a [`Recorder`]'s sink while the run goes. The click-to-sample
//! tool is [`sample::router`]; animations for papers are [`gif::write_gif`].

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, PoisonError, RwLock};

use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use tokio::sync::broadcast;

use crate::report::replay::{self, Header, Record, Recorder, ReplayError, Snapshot, TickRecord};

pub mod cli;
pub mod gif;
pub mod sample;

/// The run page.
const PAGE: &str = include_str!("page.html");

/// What goes wrong starting a view: one line each.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// Not a directory.
    #[error("{0}: no such run directory")]
    NoDir(String),
    /// A directory without a replay.
    #[error("{0}: no replay.bin here (not a run directory, or a run with report.replay = false)")]
    NoReplay(String),
    /// The replay does not read.
    #[error("{0}")]
    Replay(#[from] ReplayError),
    /// The address is taken or not ours.
    #[error("cannot listen on {addr}: {reason}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why, e.g. the port is in use.
        reason: String,
    },
    /// The server stopped.
    #[error("the web view stopped: {0}")]
    Serve(String),
}

/// What a view serves: a replay's records, growing while a live run goes.
#[derive(Debug)]
pub struct ViewState {
    header: Header,
    ticks: RwLock<Vec<TickRecord>>,
    snapshots: RwLock<Vec<Snapshot>>,
    /// Live only: new records for `/api/events` (`None`: the run is over).
    events: Option<broadcast::Sender<Option<Arc<Record>>>>,
    finished: AtomicBool,
    /// The run directory whose own files `/files/` serves.
    dir: Option<PathBuf>,
}

impl ViewState {
    /// The replay of run directory `dir`.
    pub fn open(dir: &Path) -> Result<Arc<ViewState>, ViewError> {
        if !dir.is_dir() {
            return Err(ViewError::NoDir(dir.display().to_string()));
        }
        let file = dir.join(replay::FILE);
        if !file.is_file() {
            return Err(ViewError::NoReplay(dir.display().to_string()));
        }
        let r = replay::read(&file)?;
        Ok(Arc::new(ViewState {
            header: r.header,
            ticks: RwLock::new(r.ticks),
            snapshots: RwLock::new(r.snapshots),
            events: None,
            finished: AtomicBool::new(true),
            dir: Some(dir.to_path_buf()),
        }))
    }

    /// A live view of the run `recorder` records, its files in `dir` once written: the
    /// recorder, now also feeding the view, and the view's state.
    pub fn live(recorder: Recorder, dir: &Path) -> (Recorder, Arc<ViewState>) {
        let (tx, _) = broadcast::channel(1024);
        let state = Arc::new(ViewState {
            header: recorder.header().clone(),
            ticks: RwLock::default(),
            snapshots: RwLock::default(),
            events: Some(tx),
            finished: AtomicBool::new(false),
            dir: Some(dir.to_path_buf()),
        });
        let feed = state.clone();
        (recorder.with_sink(move |r| feed.push(r)), state)
    }

    /// Take in a live record.
    fn push(&self, r: &Record) {
        match r {
            Record::Tick(t) => self
                .ticks
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .push(t.clone()),
            Record::Snapshot(s) => self
                .snapshots
                .write()
                .unwrap_or_else(PoisonError::into_inner)
                .push(s.clone()),
        }
        // Copied only for someone listening, and written as JSON by the listener's task, not
        // here on the run's.
        if let Some(tx) = self.events.as_ref().filter(|tx| tx.receiver_count() > 0) {
            let _ = tx.send(Some(Arc::new(r.clone())));
        }
    }

    /// The run is over (its report written): say so to the page.
    pub fn finish(&self) {
        self.finished.store(true, Ordering::SeqCst);
        if let Some(tx) = &self.events {
            let _ = tx.send(None);
        }
    }
}

/// `?from=N`.
#[derive(Debug, Deserialize)]
struct From {
    #[serde(default)]
    from: usize,
}

fn not_found(what: impl std::fmt::Display) -> Response {
    (StatusCode::NOT_FOUND, format!("not found: {what}\n")).into_response()
}

async fn page() -> Html<&'static str> {
    Html(PAGE)
}

async fn header_of(State(s): State<Arc<ViewState>>) -> Response {
    let mut v = match serde_json::to_value(&s.header) {
        Ok(v) => v,
        Err(e) => return (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    };
    if let Some(o) = v.as_object_mut() {
        o.insert("live".into(), s.events.is_some().into());
        o.insert("finished".into(), s.finished.load(Ordering::SeqCst).into());
    }
    Json(v).into_response()
}

async fn ticks(State(s): State<Arc<ViewState>>, Query(q): Query<From>) -> Response {
    let t = s.ticks.read().unwrap_or_else(PoisonError::into_inner);
    Json(t.get(q.from..).unwrap_or(&[])).into_response()
}

async fn tick(State(s): State<Arc<ViewState>>, UrlPath(t): UrlPath<u64>) -> Response {
    let ticks = s.ticks.read().unwrap_or_else(PoisonError::into_inner);
    match usize::try_from(t).ok().and_then(|i| ticks.get(i)) {
        Some(r) => Json(r).into_response(),
        None => not_found(format_args!("tick {t} (the run has {} ticks)", ticks.len())),
    }
}

async fn snapshots(State(s): State<Arc<ViewState>>, Query(q): Query<From>) -> Response {
    let all = s.snapshots.read().unwrap_or_else(PoisonError::into_inner);
    Json(all.get(q.from..).unwrap_or(&[])).into_response()
}

async fn events(State(s): State<Arc<ViewState>>) -> Response {
    let Some(tx) = &s.events else {
        return not_found("events (a replay, not a live run)");
    };
    let rx = tx.subscribe();
    // Where the stream is: records to come, the end to say, or said.
    #[derive(Clone, Copy, PartialEq)]
    enum Phase {
        Records,
        End,
        Done,
    }
    let start = if s.finished.load(Ordering::SeqCst) {
        Phase::Done
    } else {
        Phase::Records
    };
    let stream = futures_util::stream::unfold((rx, start), |(mut rx, phase)| async move {
        let end = || Event::default().event("end").data("{\"type\":\"end\"}");
        match phase {
            Phase::Done => return None,
            Phase::End => return Some((Ok::<_, std::convert::Infallible>(end()), (rx, Phase::Done))),
            Phase::Records => {}
        }
        loop {
            let first = match rx.recv().await {
                Ok(Some(r)) => r,
                Ok(None) => return Some((Ok(end()), (rx, Phase::Done))),
                // The page fetches what it missed by its tick numbers.
                Err(broadcast::error::RecvError::Lagged(_)) => {
                    return Some((Ok(Event::default().event("lagged").data("")), (rx, Phase::Records)));
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            };
            // What else is waiting goes in the same event: one write per batch, not one per
            // record, when the run outpaces the page.
            let mut batch = vec![first];
            let mut next = Phase::Records;
            while batch.len() < 256 {
                match rx.try_recv() {
                    Ok(Some(r)) => batch.push(r),
                    Ok(None) => {
                        next = Phase::End;
                        break;
                    }
                    Err(_) => break,
                }
            }
            let records: Vec<&Record> = batch.iter().map(|r| &**r).collect();
            let Ok(json) = serde_json::to_string(&records) else {
                continue;
            };
            return Some((Ok(Event::default().event("records").data(json)), (rx, next)));
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

/// Whether `name` is one plain file name: no separator, no `..`, no leading dot.
fn plain_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
}

async fn file(State(s): State<Arc<ViewState>>, UrlPath(name): UrlPath<String>) -> Response {
    let Some(dir) = &s.dir else {
        return not_found("files (no run directory)");
    };
    if !plain_name(&name) {
        return (StatusCode::BAD_REQUEST, "a file of the run directory: one plain name\n").into_response();
    }
    let path = dir.join(&name);
    // The directory's own regular files only: a symbolic link could lead anywhere.
    match std::fs::symlink_metadata(&path) {
        Ok(m) if m.is_file() => {}
        _ => return not_found(&name),
    }
    let kind = match path.extension().and_then(|e| e.to_str()) {
        Some("png") => "image/png",
        Some("gif") => "image/gif",
        Some("json") => "application/json",
        Some("csv") => "text/csv; charset=utf-8",
        Some("md" | "txt" | "toml") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    };
    match tokio::task::spawn_blocking(move || std::fs::read(path)).await {
        Ok(Ok(bytes)) => ([(header::CONTENT_TYPE, kind)], bytes).into_response(),
        _ => not_found(&name),
    }
}

async fn unknown(uri: axum::http::Uri) -> Response {
    not_found(uri.path())
}

/// The run page's routes over `state`.
pub fn router(state: Arc<ViewState>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/header", get(header_of))
        .route("/api/ticks", get(ticks))
        .route("/api/tick/{t}", get(tick))
        .route("/api/snapshots", get(snapshots))
        .route("/api/events", get(events))
        .route("/files/{name}", get(file))
        .fallback(unknown)
        .with_state(state)
}

/// Listen on `addr` (port 0: any free one).
pub async fn bind(addr: SocketAddr) -> Result<tokio::net::TcpListener, ViewError> {
    tokio::net::TcpListener::bind(addr).await.map_err(|e| ViewError::Bind {
        addr,
        reason: if e.kind() == std::io::ErrorKind::AddrInUse {
            "the port is in use (pick another with --port)".into()
        } else {
            e.to_string()
        },
    })
}

/// The page's address on `listener`, as printed.
pub fn url(listener: &tokio::net::TcpListener) -> String {
    match listener.local_addr() {
        Ok(a) => format!("http://{a}/"),
        Err(_) => "(unknown address)".into(),
    }
}

/// Serve `app` on `listener` until the process is stopped.
pub async fn serve(listener: tokio::net::TcpListener, app: Router) -> Result<(), ViewError> {
    axum::serve(listener, app)
        .await
        .map_err(|e| ViewError::Serve(e.to_string()))
}

#[cfg(test)]
mod tests;
