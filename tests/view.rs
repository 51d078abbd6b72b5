//! The web view in a real browser: headless chromium driven over WebDriver (fantoccini).
//!
//! Each test starts its own `hetsearch` server ([`Server`]: `view DIR`, `run --view` or
//! `view --sample`) and its own [`Browser`]: a chromedriver on a free port, which starts chromium
//! in a fresh profile. Both are killed and reaped when the test ends, also when it fails.
//!
//! Console errors are read from chromium's own log (the `goog:loggingPrefs` capability, read
//! through chromedriver's log endpoint), so an error thrown while the page loads is caught too: a
//! hook injected by the test would come too late for that. The first test checks that this
//! detection catches a page that throws. Pictures are compared by reading a canvas's pixels in
//! the page. Each state a test reaches is saved as a PNG under `target/view-screenshots/` for a
//! person to look at.
//!
//! Without chromium and chromedriver on `PATH` every browser test says so and is skipped.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
use fantoccini::{Client, ClientBuilder, Locator};
use hyper_util::client::legacy::connect::HttpConnector;
use serde_json::{json, Value};

/// How long a page may take to show what a test waits for.
const PAGE_SECS: u64 = 30;

// ---------------------------------------------------------------------------------------------
// Plain HTTP: the view's API and chromedriver's log endpoint, with nothing between.
// ---------------------------------------------------------------------------------------------

/// `host:port` of an `http://host:port/...` URL.
fn authority(url: &str) -> &str {
    let rest = url.strip_prefix("http://").unwrap_or(url);
    rest.split('/').next().unwrap_or(rest)
}

/// One HTTP/1.1 request over a fresh connection; returns the status and the body.
///
/// The body is read by its length (or its chunks): chromedriver keeps the connection open
/// whatever the request asks.
fn http(authority: &str, method: &str, path: &str, body: Option<&Value>) -> (u16, String) {
    let mut stream = TcpStream::connect(authority).unwrap_or_else(|e| panic!("connect {authority}: {e}"));
    stream.set_read_timeout(Some(Duration::from_secs(30))).expect("timeout");
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    stream.write_all(request.as_bytes()).expect("write request");
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line).expect("status line");
    let status = line
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{method} {path}: a status line, not {line:?}"));
    let (mut length, mut chunked) = (None, false);
    loop {
        line.clear();
        reader.read_line(&mut line).expect("header line");
        let header = line.trim_end().to_ascii_lowercase();
        if header.is_empty() {
            break;
        }
        if let Some(n) = header.strip_prefix("content-length:") {
            length = Some(n.trim().parse::<usize>().expect("content-length"));
        }
        chunked |= header.starts_with("transfer-encoding:") && header.contains("chunked");
    }
    let mut payload = Vec::new();
    if chunked {
        loop {
            line.clear();
            reader.read_line(&mut line).expect("chunk size");
            let size = line.trim().split(';').next().unwrap_or_default();
            let size = usize::from_str_radix(size, 16).unwrap_or_else(|_| panic!("a chunk size, not {line:?}"));
            if size == 0 {
                break;
            }
            let mut chunk = vec![0; size + 2];
            reader.read_exact(&mut chunk).expect("chunk");
            payload.extend_from_slice(&chunk[..size]);
        }
    } else if let Some(n) = length {
        payload.resize(n, 0);
        reader.read_exact(&mut payload).expect("body");
    } else {
        reader.read_to_end(&mut payload).expect("body");
    }
    (status, String::from_utf8_lossy(&payload).into_owned())
}

/// `GET path` from the server at `url`, parsed as JSON; panics unless it is 200.
fn get_json(url: &str, path: &str) -> Value {
    let (status, body) = http(authority(url), "GET", path, None);
    assert_eq!(status, 200, "GET {path}: {body}");
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("GET {path}: {e}: {body}"))
}

// ---------------------------------------------------------------------------------------------
// The hetsearch side: a run directory and a server.
// ---------------------------------------------------------------------------------------------

/// The `--set` overrides of a replayed run: a fraction of a second, with drops (lossy links, and
/// a partition from tick 20 to 60) and a target marked on the way, so that every count on the
/// page changes along the run.
const REPLAY: [&str; 5] = [
    "max_ticks=150",
    "report.every=10",
    "report.replay=true",
    "comms.loss=0.2",
    r#"faults=[{ kind = "partition", groups = [[0, 1], [2, 3]], from = 20, to = 60 }]"#,
];

/// The `--set` overrides of a live run: 60 ticks paced to 9 s (`runtime.tick_ms`), so that the
/// page, which a loaded machine takes seconds to open, is seen following the run, not its end.
const LIVE: [&str; 4] = [
    "max_ticks=60",
    "report.every=10",
    "report.replay=true",
    "runtime.tick_ms=150",
];

fn with_sets(args: &mut Vec<String>, sets: &[&str]) {
    for s in sets {
        args.push("--set".into());
        args.push(s.to_string());
    }
}

/// A finished [`REPLAY`] run, written to `dir`.
fn replay_run(dir: &Path) {
    let mut args = vec![
        "run".to_string(),
        "--quiet".into(),
        "--out".into(),
        dir.display().to_string(),
    ];
    with_sets(&mut args, &REPLAY);
    let out = common::hetsearch().args(&args).output().expect("spawn hetsearch run");
    common::assert_success(&out, "hetsearch run");
    assert!(
        dir.join("replay.bin").is_file(),
        "the run wrote {}",
        dir.join("replay.bin").display()
    );
}

/// A running `hetsearch` that serves a page; killed and reaped when dropped.
struct Server {
    child: Child,
    /// The page's URL, from the line the server printed (`http://127.0.0.1:PORT/`).
    url: String,
    /// The file its stderr goes to, for the messages of a failing test.
    stderr: PathBuf,
}

impl Server {
    /// Starts `hetsearch args...` and waits for the line naming its URL.
    fn start(args: &[String], scratch: &Path) -> Server {
        let stderr = scratch.join("server.stderr");
        let mut child = common::hetsearch()
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .spawn()
            .expect("spawn hetsearch");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, lines) = mpsc::channel();
        // Reads stdout to its end, so the server never blocks on a full pipe.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut server = Server {
            child,
            url: String::new(),
            stderr,
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match lines.recv_timeout(left) {
                Ok(line) => {
                    if let Some(at) = line.find("http://") {
                        let url = line[at..].split_whitespace().next().unwrap_or_default();
                        server.url = url.to_string();
                        return server;
                    }
                }
                Err(_) => panic!(
                    "`hetsearch {}` printed no http:// line within 60 s; stderr: {}",
                    args.join(" "),
                    server.stderr_text()
                ),
            }
        }
    }

    /// `hetsearch view DIR --port 0`.
    fn view(dir: &Path, scratch: &Path) -> Server {
        let args = [
            "view".to_string(),
            dir.display().to_string(),
            "--port".into(),
            "0".into(),
        ];
        Server::start(&args, scratch)
    }

    fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

// ---------------------------------------------------------------------------------------------
// The browser side: chromedriver, chromium, a WebDriver session.
// ---------------------------------------------------------------------------------------------

/// The program `name` on `PATH`, if there is one.
fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(name)).find(|p| p.is_file())
}

/// Where the screenshots go: `target/view-screenshots/`, kept for a person to look at.
fn screenshot_dir() -> PathBuf {
    common::manifest_path("target/view-screenshots")
}

/// Removes the screenshots an earlier run of `test` left, so that the folder shows this run.
fn clear_screenshots(test: &str) {
    let prefix = format!("{test}-");
    for entry in std::fs::read_dir(screenshot_dir()).into_iter().flatten().flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// A canvas's pixels, summarised: a hash of all of them and how many distinct colours it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Picture {
    hash: u64,
    colours: u64,
}

/// A headless chromium under a chromedriver of its own, with a WebDriver session on it.
///
/// chromedriver runs in a process group of its own, which its chromium joins; dropping the
/// browser kills the whole group and reaps chromedriver, so nothing is left running when a test
/// fails.
struct Browser {
    client: Client,
    driver: Child,
    /// `127.0.0.1:PORT` of chromedriver.
    driver_at: String,
    session: String,
    /// The test's name: the screenshots' prefix.
    test: String,
    /// The browser's profile (`--user-data-dir`).
    _profile: tempfile::TempDir,
}

impl Browser {
    /// Starts chromedriver and a session on a fresh chromium; `None` (and a line on stderr) when
    /// chromium or chromedriver is not installed.
    async fn start(test: &str) -> Option<Browser> {
        let (Some(driver), Some(chromium)) = (on_path("chromedriver"), on_path("chromium")) else {
            eprintln!("SKIPPED {test}: chromium/chromedriver not installed — apt-get install chromium chromium-driver");
            return None;
        };
        clear_screenshots(test);
        let profile = tempfile::tempdir().expect("profile dir");
        // Port 0: chromedriver binds a port the system picks and logs it. A port picked here
        // and released could be taken (by another test's view server) before chromedriver binds
        // it, and the session would then be asked of whatever listens there.
        let log_path = profile.path().join("chromedriver.log");
        let child = Command::new(driver)
            .arg("--port=0")
            .arg(format!("--log-path={}", log_path.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("spawn chromedriver");
        // From here on, a panic kills the group: the guard holds the child before any wait.
        let mut guard = DriverGuard(Some(child));
        let deadline = Instant::now() + Duration::from_secs(20);
        let port = loop {
            let log = std::fs::read_to_string(&log_path).unwrap_or_default();
            let said = log
                .lines()
                .find_map(|l| l.split("started successfully on port ").nth(1));
            if let Some(port) = said.and_then(|p| p.trim().trim_end_matches('.').parse::<u16>().ok()) {
                break port;
            }
            let exited = guard.0.as_mut().and_then(|c| c.try_wait().ok().flatten());
            assert!(
                exited.is_none(),
                "chromedriver exited ({exited:?}) before listening; its log:\n{log}"
            );
            assert!(
                Instant::now() < deadline,
                "chromedriver did not listen within 20 s; its log:\n{log}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        };
        let driver_at = format!("127.0.0.1:{port}");
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(&driver_at).is_err() {
            assert!(
                Instant::now() < deadline,
                "chromedriver did not listen on {driver_at} within 20 s"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let caps = json!({
            "goog:chromeOptions": {
                "args": [
                    "--headless=new",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--window-size=1400,1000",
                    format!("--user-data-dir={}", profile.path().join("chromium").display()),
                ],
                "binary": chromium,
            },
            "goog:loggingPrefs": { "browser": "ALL" },
        });
        let Value::Object(caps) = caps else { unreachable!() };
        let client = ClientBuilder::new(HttpConnector::new())
            .capabilities(caps)
            .connect(&format!("http://{driver_at}"))
            .await
            .unwrap_or_else(|e| {
                let log = std::fs::read_to_string(&log_path).unwrap_or_default();
                let tail: Vec<&str> = log
                    .lines()
                    .rev()
                    .take(20)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                panic!(
                    "a WebDriver session on chromium: {e}\nchromedriver's log ends:\n{}",
                    tail.join("\n")
                )
            });
        let session = client.session_id().await.expect("session id").expect("a session id");
        let driver = guard.0.take().expect("driver");
        Some(Browser {
            client,
            driver,
            driver_at,
            session,
            test: test.to_string(),
            _profile: profile,
        })
    }

    /// Ends the session (chromium quits), then the guard kills what is left.
    async fn close(self) {
        let _ = self.client.clone().close().await;
    }

    async fn goto(&self, url: &str) {
        self.client
            .goto(url)
            .await
            .unwrap_or_else(|e| panic!("open {url}: {e}"));
    }

    /// The value of `script` (a function body; `arguments[i]` are `args`) run in the page.
    async fn js(&self, script: &str, args: Vec<Value>) -> Value {
        self.client
            .execute(script, args)
            .await
            .unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
    }

    /// `document.body.dataset[key]`, if the body has it.
    async fn dataset(&self, key: &str) -> Option<String> {
        let v = self
            .js(
                "return document.body ? document.body.dataset[arguments[0]] : null;",
                vec![json!(key)],
            )
            .await;
        v.as_str().map(String::from)
    }

    /// The text of the element `#id`.
    async fn text(&self, id: &str) -> String {
        let v = self
            .js(
                "const e = document.getElementById(arguments[0]); return e ? e.textContent : null;",
                vec![json!(id)],
            )
            .await;
        v.as_str()
            .unwrap_or_else(|| panic!("the page has an element #{id}"))
            .to_string()
    }

    /// Polls `check` (a script returning a truthy value when done) until it holds; panics naming
    /// `what` after [`PAGE_SECS`].
    async fn wait_for(&self, what: &str, check: &str, args: Vec<Value>) {
        let deadline = Instant::now() + Duration::from_secs(PAGE_SECS);
        loop {
            let v = self.js(check, args.clone()).await;
            if v.as_bool() == Some(true) {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "timed out after {PAGE_SECS} s waiting for: {what}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Waits for `document.body.dataset.ready === "1"`: the first frame is drawn.
    async fn wait_ready(&self) {
        self.wait_for(
            "the page to draw its first frame (body data-ready=1)",
            "return !!document.body && document.body.dataset.ready === '1';",
            vec![],
        )
        .await;
    }

    /// Waits until the page has painted: two animation frames.
    async fn settle(&self) {
        self.client
            .execute_async(
                "const done = arguments[arguments.length - 1]; \
                 requestAnimationFrame(() => requestAnimationFrame(() => done(true)));",
                vec![],
            )
            .await
            .expect("animation frames");
    }

    /// The pixels of the 2-D canvas `#id`.
    async fn picture(&self, id: &str) -> Picture {
        let v = self
            .js(
                "const c = document.getElementById(arguments[0]);
                 if (!c || !c.getContext) return {error: 'no canvas #' + arguments[0]};
                 if (!c.width || !c.height) return {error: 'canvas #' + arguments[0] + ' has no size'};
                 const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                 let h = 0x811c9dc5, l = 0x01000193;
                 const seen = new Set();
                 for (let i = 0; i < d.length; i += 4) {
                   const px = ((d[i] << 24) | (d[i + 1] << 16) | (d[i + 2] << 8) | d[i + 3]) >>> 0;
                   if (seen.size < 4096) seen.add(px);
                   h = Math.imul(h ^ px, 0x01000193) >>> 0;
                   l = Math.imul(l + px, 0x9e3779b1) >>> 0;
                 }
                 return {hi: h, lo: l, colours: seen.size};",
                vec![json!(id)],
            )
            .await;
        if let Some(e) = v.get("error") {
            panic!("{e}");
        }
        Picture {
            hash: v["hi"].as_u64().expect("hash") << 32 | v["lo"].as_u64().expect("hash"),
            colours: v["colours"].as_u64().expect("colours"),
        }
    }

    /// The errors chromium logged since the last call: uncaught exceptions, `console.error`,
    /// failed loads (level SEVERE). The log is read from chromedriver, which empties it.
    fn console_errors(&self) -> Vec<String> {
        let path = format!("/session/{}/se/log", self.session);
        let (status, body) = http(&self.driver_at, "POST", &path, Some(&json!({"type": "browser"})));
        assert_eq!(status, 200, "chromedriver's browser log: {body}");
        let v: Value = serde_json::from_str(&body).expect("log json");
        v["value"]
            .as_array()
            .expect("log entries")
            .iter()
            .filter(|e| e["level"] == "SEVERE")
            .map(|e| e["message"].as_str().unwrap_or_default().to_string())
            // chromium asks every site for a favicon; a page without one is not broken.
            .filter(|m| !m.contains("favicon.ico"))
            .collect()
    }

    /// Saves a screenshot as `target/view-screenshots/<test>-<state>.png` and prints its path.
    async fn screenshot(&self, state: &str) -> PathBuf {
        let png = self.client.screenshot().await.expect("screenshot");
        let dir = screenshot_dir();
        std::fs::create_dir_all(&dir).expect("screenshot dir");
        let path = dir.join(format!("{}-{state}.png", self.test));
        std::fs::write(&path, &png).expect("write screenshot");
        assert!(png.starts_with(common::PNG_MAGIC), "a screenshot is a PNG");
        eprintln!("screenshot: {}", path.display());
        path
    }

    /// A left click at (`dx`, `dy`) pixels from the centre of the element `#id`.
    async fn click_at(&self, id: &str, dx: f64, dy: f64) {
        let element = self
            .client
            .find(Locator::Id(id))
            .await
            .unwrap_or_else(|e| panic!("#{id}: {e}"));
        let mouse = MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element,
                duration: None,
                x: dx,
                y: dy,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            });
        self.client.perform_actions(mouse).await.expect("click");
        self.client.release_actions().await.expect("release");
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        kill_group(&mut self.driver);
    }
}

/// Holds chromedriver while a [`Browser`] is being built.
struct DriverGuard(Option<Child>);

impl Drop for DriverGuard {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            kill_group(child);
        }
    }
}

/// Kills the process group led by `child` (chromedriver and its chromium) and reaps `child`.
fn kill_group(child: &mut Child) {
    let pid = child.id() as libc::pid_t;
    // SAFETY: a plain kill(2) of the group this test made; no memory is involved.
    unsafe {
        libc::kill(-pid, libc::SIGKILL);
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// Runs one test's async body on the tests' usual runtime.
fn block_on<F: std::future::Future>(f: F) -> F::Output {
    common::runtime().block_on(f)
}

// ---------------------------------------------------------------------------------------------
// What the page should show, from the API.
// ---------------------------------------------------------------------------------------------

/// Totals up to and including tick `t`, from `/api/ticks`: (marked, sent, delivered, dropped).
fn totals_up_to(ticks: &[Value], t: u64) -> (u64, u64, u64, u64) {
    let (mut sent, mut delivered, mut dropped, mut marked) = (0, 0, 0, 0);
    for r in ticks.iter().filter(|r| r["tick"].as_u64().expect("tick") <= t) {
        for m in r["messages"].as_array().expect("messages") {
            sent += m[0].as_u64().expect("sent");
            delivered += m[1].as_u64().expect("delivered");
            dropped += m[2].as_u64().expect("dropped");
        }
        marked = r["targets_marked"].as_u64().expect("targets_marked");
    }
    (marked, sent, delivered, dropped)
}

/// Tick `t`'s drops by cause, from `/api/ticks`: every agent's counts of each cause added.
fn causes_at(ticks: &[Value], t: u64) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    let r = ticks.iter().find(|r| r["tick"].as_u64() == Some(t)).expect("the tick");
    for d in r["dropped_by_cause"].as_array().expect("dropped_by_cause") {
        let cause = d[1].as_str().expect("a cause's name").to_string();
        *out.entry(cause).or_insert(0) += d[2].as_u64().expect("a count");
    }
    out
}

/// The number after `word` in `text` (`marked 3` → 3).
fn number_after(text: &str, word: &str) -> Option<u64> {
    let at = text.find(word)? + word.len();
    let digits: String = text[at..]
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.parse().ok()
}

// ---------------------------------------------------------------------------------------------
// The tests.
// ---------------------------------------------------------------------------------------------

#[test]
fn console_error_detection_catches_a_page_that_throws() {
    block_on(async {
        let Some(b) = Browser::start("harness").await else {
            return;
        };
        b.goto("data:text/html,<p>quiet</p>").await;
        assert_eq!(b.console_errors(), Vec::<String>::new(), "a quiet page logs no error");
        b.goto(
            "data:text/html,<script>console.error('view-test-logged'); throw new Error('view-test-thrown');</script>",
        )
        .await;
        let errors = b.console_errors();
        assert!(
            errors.iter().any(|e| e.contains("view-test-thrown")),
            "the uncaught error is caught: {errors:?}"
        );
        assert!(
            errors.iter().any(|e| e.contains("view-test-logged")),
            "console.error is caught: {errors:?}"
        );
        b.close().await;
    });
}

/// Moves the replay page's slider to tick `t` as a person would (an `input` event) and waits
/// until the page shows it.
async fn show_tick(b: &Browser, t: u64) {
    b.js(
        "const s = document.getElementById('tick'); s.value = String(arguments[0]); \
         s.dispatchEvent(new Event('input', {bubbles: true}));",
        vec![json!(t)],
    )
    .await;
    b.wait_for(
        &format!("the page to show tick {t} (body data-tick)"),
        "return document.body.dataset.tick === String(arguments[0]);",
        vec![json!(t)],
    )
    .await;
}

/// A finished [`REPLAY`] run served by `hetsearch view`, and a browser on its page, drawn.
async fn replay_page(test: &str) -> Option<(tempfile::TempDir, Server, Browser)> {
    let browser = Browser::start(test).await?;
    let scratch = tempfile::tempdir().expect("tempdir");
    let dir = scratch.path().join("run");
    replay_run(&dir);
    let server = Server::view(&dir, scratch.path());
    browser.goto(&server.url).await;
    browser.wait_ready().await;
    Some((scratch, server, browser))
}

#[test]
fn the_replay_page_loads_without_console_errors_and_draws_the_map() {
    block_on(async {
        let Some((_scratch, server, b)) = replay_page("replay-load").await else {
            return;
        };
        b.settle().await;
        b.screenshot("loaded").await;
        let errors = b.console_errors();
        assert!(
            errors.is_empty(),
            "the replay page logs no errors: {errors:#?}\nserver: {}",
            server.stderr_text()
        );
        let map = b.picture("map").await;
        assert!(map.colours > 1, "the map is drawn, not blank: {map:?}");
        let timeline = b.picture("timeline").await;
        assert!(timeline.colours > 1, "the timeline is drawn, not blank: {timeline:?}");
        b.close().await;
    });
}

#[test]
fn the_replay_slider_shows_that_ticks_counts() {
    block_on(async {
        let Some((_scratch, server, b)) = replay_page("replay-slider").await else {
            return;
        };
        let ticks = get_json(&server.url, "/api/ticks");
        let ticks = ticks.as_array().expect("/api/ticks is an array");
        let tick_of = |r: &Value| r["tick"].as_u64().expect("tick");
        let last = tick_of(ticks.last().expect("the run has ticks"));
        assert!(last > 100, "a 150-tick run has its ticks: last is {last}");
        // The tick a target is first marked, and the one before: an off-by-one shows there.
        let marked = ticks
            .iter()
            .find(|r| r["targets_marked"].as_u64() > Some(0))
            .map(tick_of)
            .expect("the run marks a target");
        // A tick of the partition (20..60) at which it dropped messages, beside the link's loss.
        let cut = (20..60)
            .find(|&t| causes_at(ticks, t).contains_key("partition"))
            .expect("the partition drops messages");
        let mut pictures = BTreeSet::new();
        let shown_ticks = BTreeSet::from([marked - 1, marked, cut, last]);
        for &t in &shown_ticks {
            show_tick(&b, t).await;
            b.settle().await;
            b.screenshot(&format!("tick-{t}")).await;
            let label = b.text("tick-label").await;
            assert_eq!(
                number_after(&label, "tick"),
                Some(t),
                "#tick-label names tick {t}: {label:?}"
            );
            let counts = b.text("counts").await;
            let (marked, sent, delivered, dropped) = totals_up_to(ticks, t);
            for (word, want) in [
                ("marked", marked),
                ("sent", sent),
                ("delivered", delivered),
                ("dropped", dropped),
            ] {
                assert_eq!(
                    number_after(&counts, word),
                    Some(want),
                    "#counts at tick {t} shows `{word} {want}`: {counts:?}"
                );
            }
            let shown = b.text("tick-causes").await;
            let want = causes_at(ticks, t);
            for (cause, n) in &want {
                assert_eq!(
                    number_after(&shown, cause),
                    Some(*n),
                    "#tick-causes at tick {t} shows `{cause} {n}`: {shown:?}"
                );
            }
            if want.is_empty() {
                assert!(
                    shown.ends_with("none"),
                    "#tick-causes at tick {t} shows none: {shown:?}"
                );
            }
            let detail = b.text("detail").await;
            assert_eq!(
                detail.contains("partition {0,1} | {2,3}"),
                (20..60).contains(&t),
                "#detail names the partition only while it holds (tick {t}): {detail:?}"
            );
            pictures.insert(b.picture("map").await);
        }
        assert_eq!(
            pictures.len(),
            shown_ticks.len(),
            "the map differs between the ticks {shown_ticks:?}: {pictures:?}"
        );
        let errors = b.console_errors();
        assert!(errors.is_empty(), "moving the slider logs no errors: {errors:#?}");
        b.close().await;
    });
}

#[test]
fn a_layer_change_redraws_the_replay_map() {
    block_on(async {
        let Some((_scratch, server, b)) = replay_page("replay-layer").await else {
            return;
        };
        let options = b
            .js(
                "return Array.from(document.getElementById('layer').options).map(o => o.value);",
                vec![],
            )
            .await;
        let options: Vec<String> = options
            .as_array()
            .expect("options")
            .iter()
            .map(|o| o.as_str().unwrap_or_default().to_string())
            .collect();
        for want in ["truth", "mean", "var", "agent", "responsible", "owners", "none"] {
            assert!(options.iter().any(|o| o == want), "#layer offers `{want}`: {options:?}");
        }
        let ticks = get_json(&server.url, "/api/ticks");
        let last = ticks.as_array().and_then(|t| t.last()).expect("the run has ticks")["tick"].clone();
        show_tick(&b, last.as_u64().expect("tick")).await;
        let mut seen = Vec::new();
        for layer in ["truth", "mean", "var", "responsible", "owners"] {
            b.js(
                "const s = document.getElementById('layer'); s.value = arguments[0]; \
                 s.dispatchEvent(new Event('change', {bubbles: true}));",
                vec![json!(layer)],
            )
            .await;
            b.settle().await;
            b.screenshot(layer).await;
            let picture = b.picture("map").await;
            assert!(picture.colours > 1, "layer {layer} draws a picture: {picture:?}");
            assert!(
                seen.iter().all(|(_, p)| *p != picture),
                "layer {layer} changes the map: same pixels as {:?}",
                seen.iter().find(|(_, p)| *p == picture).map(|(l, _)| l)
            );
            seen.push((layer, picture));
        }
        let errors = b.console_errors();
        assert!(errors.is_empty(), "changing layers logs no errors: {errors:#?}");
        b.close().await;
    });
}

#[test]
fn the_live_page_follows_a_run_to_its_last_tick() {
    block_on(async {
        let Some(b) = Browser::start("live").await else { return };
        let scratch = tempfile::tempdir().expect("tempdir");
        let dir = scratch.path().join("run");
        let mut args = vec![
            "run".to_string(),
            "--quiet".into(),
            "--view".into(),
            "--port".into(),
            "0".into(),
        ];
        args.extend(["--out".into(), dir.display().to_string()]);
        with_sets(&mut args, &LIVE);
        let server = Server::start(&args, scratch.path());
        b.goto(&server.url).await;
        b.wait_ready().await;
        b.screenshot("started").await;
        let (mut shown, mut last) = (Vec::new(), None);
        let deadline = Instant::now() + Duration::from_secs(PAGE_SECS);
        loop {
            if let Some(t) = b.dataset("tick").await.and_then(|t| t.parse::<u64>().ok()) {
                if shown.last() != Some(&t) {
                    shown.push(t);
                }
            }
            if last.is_none() && get_json(&server.url, "/api/header")["finished"] == true {
                let ticks = get_json(&server.url, "/api/ticks");
                let ticks = ticks.as_array().expect("/api/ticks is an array");
                last = Some(
                    ticks.last().expect("a finished run has ticks")["tick"]
                        .as_u64()
                        .expect("tick"),
                );
            }
            if last.is_some() && shown.last() == last.as_ref() {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "the live page reaches the run's last tick {last:?} within {PAGE_SECS} s; it showed {shown:?}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        b.settle().await;
        b.screenshot("ended").await;
        assert!(shown.len() >= 3, "the live page showed ticks advancing: {shown:?}");
        assert!(
            shown.windows(2).all(|w| w[0] < w[1]),
            "ticks only go forward: {shown:?}"
        );
        let errors = b.console_errors();
        assert!(
            errors.is_empty(),
            "the live page logs no errors: {errors:#?}\nserver: {}",
            server.stderr_text()
        );
        b.close().await;
    });
}

#[test]
fn a_click_on_the_sample_world_takes_a_sample_and_redraws_the_maps() {
    block_on(async {
        let Some(b) = Browser::start("sample").await else {
            return;
        };
        let scratch = tempfile::tempdir().expect("tempdir");
        let args = ["view".to_string(), "--sample".into(), "--port".into(), "0".into()];
        let server = Server::start(&args, scratch.path());
        b.goto(&server.url).await;
        b.wait_ready().await;
        b.settle().await;
        b.screenshot("start").await;
        let samples = |s: Option<String>| {
            s.and_then(|s| s.parse::<u64>().ok())
                .expect("body data-samples is a number")
        };
        let before = samples(b.dataset("samples").await);
        let fast = b.picture("fast-mean").await;
        let gp = b.picture("gp-mean").await;
        b.click_at("world", -20.0, 15.0).await;
        b.wait_for(
            "a click on #world to take a sample (body data-samples)",
            "return Number(document.body.dataset.samples) > arguments[0];",
            vec![json!(before)],
        )
        .await;
        b.settle().await;
        b.screenshot("clicked").await;
        assert_eq!(
            samples(b.dataset("samples").await),
            before + 1,
            "one click takes one sample"
        );
        assert_ne!(
            b.picture("fast-mean").await,
            fast,
            "the sample changes the fast map's mean"
        );
        assert_ne!(b.picture("gp-mean").await, gp, "the sample changes the GP's mean");
        b.client
            .find(Locator::Id("reset"))
            .await
            .expect("#reset")
            .click()
            .await
            .expect("click #reset");
        b.wait_for(
            "#reset to forget the samples (body data-samples=0)",
            "return document.body.dataset.samples === '0';",
            vec![],
        )
        .await;
        b.settle().await;
        b.screenshot("reset").await;
        let errors = b.console_errors();
        assert!(
            errors.is_empty(),
            "the sample page logs no errors: {errors:#?}\nserver: {}",
            server.stderr_text()
        );
        b.close().await;
    });
}
