//! Tests of the run page's server: its routes over a real replay, over real HTTP.

use std::sync::Arc;

use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};

use super::*;
use crate::config::Scenario;
use crate::report::replay::{self, Recorder};

/// A run directory holding a real replay of a short run, and `results.json`.
fn run_dir() -> tempfile::TempDir {
    let (_, _, recorded) = replay::tests::recorded(&["max_ticks=30", "report.every=10"]);
    let dir = tempfile::tempdir().expect("tempdir");
    replay::write(dir.path(), &recorded).expect("write");
    std::fs::write(dir.path().join("results.json"), "{\"messages\": {}}").expect("results");
    dir
}

/// Status and body of `GET path` (or another request line) on `addr`.
async fn get(addr: SocketAddr, request_line: &str) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let req = format!("{request_line} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.expect("write");
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.expect("read");
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("a status line");
    let body = text.split_once("\r\n\r\n").map(|x| x.1.to_owned()).unwrap_or_default();
    (status, body)
}

/// The page, the header and the ticks are served; what is not the run's is refused with a 4xx:
/// ticks past the run, unknown routes, file names that leave the directory, other methods.
#[test]
fn the_server_answers_its_routes_and_refuses_the_rest_with_4xx() {
    let dir = run_dir();
    let state = ViewState::open(dir.path()).expect("open");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let listener = bind("127.0.0.1:0".parse().expect("addr")).await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(serve(listener, router(state)));
        let (code, body) = get(addr, "GET /").await;
        assert_eq!(code, 200);
        assert!(body.contains("id=\"map\""), "the page");
        let (code, body) = get(addr, "GET /api/header").await;
        assert_eq!(code, 200);
        let h: serde_json::Value = serde_json::from_str(&body).expect("json");
        assert_eq!(h["live"], false);
        assert_eq!(h["width"].as_u64(), Some(64));
        let (code, body) = get(addr, "GET /api/ticks?from=28").await;
        assert_eq!(code, 200);
        let t: Vec<serde_json::Value> = serde_json::from_str(&body).expect("json");
        assert_eq!(
            t.iter().map(|r| r["tick"].as_u64().unwrap_or(99)).collect::<Vec<_>>(),
            vec![28, 29]
        );
        assert_eq!(get(addr, "GET /api/tick/29").await.0, 200);
        for bad in [
            "GET /api/tick/30",
            "GET /api/tick/18446744073709551615",
            "GET /api/tick/-1",
            "GET /api/tick/abc",
            "GET /api/ticks?from=x",
            "GET /api/events",
            "GET /nothing/here",
            "GET /files/..%2FCargo.toml",
            "GET /files/../Cargo.toml",
            "GET /files/.hidden",
            "GET /files/missing.png",
            "GET /files/%2Fetc%2Fpasswd",
            "POST /api/header",
        ] {
            let (code, _) = get(addr, bad).await;
            assert!((400..500).contains(&code), "{bad}: {code}");
        }
        let (code, body) = get(addr, "GET /files/results.json").await;
        assert_eq!((code, body.as_str()), (200, "{\"messages\": {}}"));
        // A symbolic link in the directory is not the directory's own file.
        std::os::unix::fs::symlink("/etc/hostname", dir.path().join("link.txt")).expect("symlink");
        assert_eq!(get(addr, "GET /files/link.txt").await.0, 404);
    });
}

/// A missing directory, one without a replay, a foreign file and an old replay are each one
/// line naming the problem; so is a port in use.
#[test]
fn bad_directories_replays_and_ports_are_one_line_each() {
    let e = ViewState::open(Path::new("/nonexistent/run")).expect_err("no dir");
    assert_eq!(e.to_string(), "/nonexistent/run: no such run directory");
    let empty = tempfile::tempdir().expect("tempdir");
    let e = ViewState::open(empty.path()).expect_err("no replay");
    assert!(e.to_string().contains("no replay.bin"), "{e}");
    std::fs::write(empty.path().join(replay::FILE), b"PNG and more").expect("write");
    let e = ViewState::open(empty.path()).expect_err("foreign");
    assert!(e.to_string().contains("not a hetsearch replay"), "{e}");
    let dir = run_dir();
    let file = dir.path().join(replay::FILE);
    let mut bytes = std::fs::read(&file).expect("read");
    bytes[8] = 0;
    bytes[9] = 0;
    std::fs::write(&file, &bytes).expect("write");
    let e = ViewState::open(dir.path()).expect_err("old");
    assert!(e.to_string().contains("replay version 0"), "{e}");
    assert!(!e.to_string().contains('\n'), "one line: {e}");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let taken = bind("127.0.0.1:0".parse().expect("addr")).await.expect("bind");
        let addr = taken.local_addr().expect("addr");
        let e = bind(addr).await.expect_err("in use");
        assert!(e.to_string().contains("the port is in use"), "{e}");
    });
}

/// A live view serves the records as the run makes them, and streams them as events.
#[test]
fn a_live_view_serves_records_as_they_come_and_streams_them() {
    let sets: Vec<String> = ["max_ticks=20", "report.every=10"].iter().map(|&s| s.into()).collect();
    let s = Arc::new(Scenario::default_with(&sets).expect("scenario"));
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut rec, state) = ViewState::live(Recorder::new(&s), dir.path());
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let listener = bind("127.0.0.1:0".parse().expect("addr")).await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(serve(listener, router(state.clone())));
        // Subscribe before the run: every record comes as an event, then `end`.
        let mut events = tokio::net::TcpStream::connect(addr).await.expect("connect");
        events
            .write_all(b"GET /api/events HTTP/1.1\r\nHost: localhost\r\n\r\n")
            .await
            .expect("write");
        let mut head = [0u8; 64];
        let n = events.read(&mut head).await.expect("read");
        assert!(String::from_utf8_lossy(&head[..n]).starts_with("HTTP/1.1 200"));
        while state.events.as_ref().map_or(0, |t| t.receiver_count()) == 0 {
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        let record = crate::runtime::tasks::run(s.clone(), &mut rec).await.expect("run");
        state.finish();
        let (code, body) = get(addr, "GET /api/ticks").await;
        assert_eq!(code, 200);
        let t: Vec<serde_json::Value> = serde_json::from_str(&body).expect("json");
        assert_eq!(t.len() as u64, record.ticks);
        let mut streamed = String::new();
        let mut buf = vec![0u8; 1 << 16];
        while !streamed.contains("event: end") {
            let n = tokio::time::timeout(std::time::Duration::from_secs(10), events.read(&mut buf))
                .await
                .expect("events in time")
                .expect("read");
            assert!(n > 0, "the stream ended before `end`");
            streamed.push_str(&String::from_utf8_lossy(&buf[..n]));
        }
        let ticks = streamed.matches("\"type\":\"tick\"").count() as u64;
        assert_eq!(ticks, record.ticks, "every tick streamed");
        assert!(streamed.contains("\"type\":\"snapshot\""));
        let (_, h) = get(addr, "GET /api/header").await;
        assert!(h.contains("\"finished\":true") && h.contains("\"live\":true"), "{h}");
    });
}
