//! The click-to-sample tool over real HTTP: a server on a free local port, raw HTTP/1.1 requests.

use std::net::SocketAddr;
use std::time::Duration;

use serde_json::Value;
use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};

use super::*;

fn scenario() -> Arc<Scenario> {
    Arc::new(Scenario::default_with(&[]).expect("the default scenario is valid"))
}

/// Serve `app` on a free port of 127.0.0.1.
async fn serve(app: Router) -> SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("local address");
    tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    addr
}

/// One request on a fresh connection: the status and the body.
async fn request(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, String) {
    let exchange = async {
        let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
        let req = format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\
             Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        );
        s.write_all(req.as_bytes()).await.expect("write");
        let mut raw = Vec::new();
        s.read_to_end(&mut raw).await.expect("read");
        raw
    };
    let raw = tokio::time::timeout(Duration::from_secs(120), exchange)
        .await
        .expect("an answer within the deadline");
    let text = String::from_utf8(raw).expect("a UTF-8 answer");
    let (head, body) = text.split_once("\r\n\r\n").expect("a header and a body");
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("a status line");
    let chunked = head.to_ascii_lowercase().contains("transfer-encoding: chunked");
    (status, if chunked { dechunk(body) } else { body.to_string() })
}

fn dechunk(mut body: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = body.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).expect("a chunk size");
        if n == 0 {
            break;
        }
        out.push_str(&rest[..n]);
        body = &rest[n + 2..];
    }
    out
}

async fn state(addr: SocketAddr) -> Value {
    let (status, body) = request(addr, "GET", "/api/state", "").await;
    assert_eq!(status, 200, "{body}");
    serde_json::from_str(&body).expect("JSON state")
}

async fn click(addr: SocketAddr, x: i64, y: i64, kind: i64) -> (u16, Value) {
    let (status, body) = request(
        addr,
        "POST",
        "/api/sample",
        &format!(r#"{{"x":{x},"y":{y},"kind":{kind}}}"#),
    )
    .await;
    (status, serde_json::from_str(&body).unwrap_or(Value::Null))
}

fn bytes(v: &Value) -> Vec<i64> {
    v.as_array()
        .expect("a byte map")
        .iter()
        .map(|b| b.as_i64().expect("a byte"))
        .collect()
}

/// The cell, at least `margin` from every edge, whose truth is furthest from the prior mean.
fn striking_cell(s: &Value, margin: i64) -> (i64, i64) {
    let (w, h) = (
        s["width"].as_i64().expect("width"),
        s["height"].as_i64().expect("height"),
    );
    let truth = bytes(&s["truth"]);
    let mut best = (margin, margin);
    let mut far = -1;
    for y in margin..h - margin {
        for x in margin..w - margin {
            let d = (truth[(y * w + x) as usize] - 128).abs();
            if d > far {
                (far, best) = (d, (x, y));
            }
        }
    }
    best
}

/// Checks that one click at `(cx, cy)` moved `before` to `after` near the click only, and toward
/// the truth there.
fn moved_near(before: &[i64], after: &[i64], truth: &[i64], w: i64, (cx, cy): (i64, i64), what: &str) {
    let mut near_err = (0, 0);
    for (i, (&b, &a)) in before.iter().zip(after).enumerate() {
        let (x, y) = (i as i64 % w, i as i64 / w);
        let d = (x - cx).abs().max((y - cy).abs());
        if d > 16 {
            assert_eq!(a, b, "{what}: cell ({x}, {y}) far from the click changed");
        }
        if d <= 1 {
            near_err.0 += (b - truth[i]).abs();
            near_err.1 += (a - truth[i]).abs();
        }
    }
    assert_ne!(before, after, "{what}: the click changed nothing");
    assert!(
        near_err.1 * 2 < near_err.0,
        "{what}: around the click the error to the truth went from {} to {}",
        near_err.0,
        near_err.1
    );
}

#[tokio::test]
async fn a_sample_moves_the_fast_and_gp_means_near_the_click() {
    let addr = serve(router(scenario())).await;
    let s0 = state(addr).await;
    assert_eq!(s0["kinds"], serde_json::json!(["uav", "ugv"]));
    assert_eq!(s0["samples"], serde_json::json!([]));
    let w = s0["width"].as_i64().expect("width");
    let at = striking_cell(&s0, 8);
    let (status, s1) = click(addr, at.0, at.1, 1).await;
    assert_eq!(status, 200, "{s1}");
    assert_eq!(s1["samples"], serde_json::json!([[at.0, at.1, 1]]));
    let truth = bytes(&s0["truth"]);
    for map in ["fast", "gp"] {
        let (b, a) = (bytes(&s0[map]["mean"]), bytes(&s1[map]["mean"]));
        moved_near(&b, &a, &truth, w, at, map);
        // A reading makes the map surer where it was taken.
        let i = (at.1 * w + at.0) as usize;
        assert!(
            bytes(&s1[map]["var"])[i] < bytes(&s0[map]["var"])[i],
            "{map}: variance at the click"
        );
    }
    assert_eq!(state(addr).await, s1, "GET /api/state answers what the click answered");
}

#[tokio::test]
async fn a_click_off_the_grid_or_of_no_kind_is_a_400_and_changes_nothing() {
    let addr = serve(router(scenario())).await;
    click(addr, 10, 10, 0).await;
    let before = state(addr).await;
    let w = before["width"].as_i64().expect("width");
    let h = before["height"].as_i64().expect("height");
    for (x, y, k) in [
        (-1, 0, 0),
        (w, 0, 0),
        (0, h, 1),
        (0, -5, 1),
        (i64::MAX, 0, 0),
        (3, 3, 2),
        (3, 3, -1),
    ] {
        let (status, body) = click(addr, x, y, k).await;
        assert_eq!(status, 400, "({x}, {y}) kind {k}: {body}");
        assert!(body["error"].is_string(), "({x}, {y}) kind {k}: {body}");
    }
    assert_eq!(state(addr).await, before);
}

#[tokio::test]
async fn malformed_json_is_a_4xx_and_changes_nothing() {
    let addr = serve(router(scenario())).await;
    let before = state(addr).await;
    for body in [
        "{not json",
        r#"{"x":1,"y":2}"#,
        r#"{"x":1.5,"y":2,"kind":0}"#,
        r#"{"x":1,"y":2,"kind":0,"z":3}"#,
        "",
    ] {
        let (status, answer) = request(addr, "POST", "/api/sample", body).await;
        assert!((400..500).contains(&status), "{body:?} gave {status}: {answer}");
    }
    assert_eq!(state(addr).await, before);
}

#[tokio::test]
async fn reset_empties_the_samples_and_the_maps() {
    let addr = serve(router(scenario())).await;
    let empty = state(addr).await;
    click(addr, 20, 20, 0).await;
    let (_, s) = click(addr, 40, 30, 1).await;
    assert_eq!(s["samples"].as_array().map(Vec::len), Some(2));
    assert_ne!(s["fast"], empty["fast"]);
    let (status, body) = request(addr, "POST", "/api/reset", "").await;
    assert_eq!(status, 200, "{body}");
    let reset: Value = serde_json::from_str(&body).expect("JSON state");
    assert_eq!(reset, empty);
    // The streams start again: the same click reads the same values as before the reset.
    let (_, again) = click(addr, 20, 20, 0).await;
    let (_, first) = {
        let other = serve(router(scenario())).await;
        click(other, 20, 20, 0).await
    };
    assert_eq!(again, first);
}

#[tokio::test]
async fn unknown_routes_are_404_and_the_page_is_html() {
    let addr = serve(router(scenario())).await;
    for path in ["/nope", "/api", "/api/state/1", "/sample.html"] {
        let (status, _) = request(addr, "GET", path, "").await;
        assert_eq!(status, 404, "{path}");
    }
    let (status, page) = request(addr, "GET", "/", "").await;
    assert_eq!(status, 200);
    for id in [
        "world",
        "show-truth",
        "kind",
        "fast-mean",
        "fast-var",
        "gp-mean",
        "gp-var",
        "responsible",
        "reset",
        "samples",
        "rmse",
    ] {
        assert!(page.contains(&format!("id=\"{id}\"")), "the page has no #{id}");
    }
}

#[tokio::test]
async fn a_full_gp_is_a_409_and_changes_nothing() {
    // Room for one ugv footprint (7 x 7 cells) and a little more.
    let sampler = Sampler::new(scenario()).with_limits(Limits {
        clicks: 3,
        gp_cells: 60,
    });
    let addr = serve(routes(sampler)).await;
    assert_eq!(click(addr, 20, 20, 1).await.0, 200);
    let before = state(addr).await;
    assert_eq!(before["gp_cells"], 49);
    let (status, body) = click(addr, 40, 40, 1).await;
    assert_eq!(status, 409, "{body}");
    assert!(body["error"].is_string());
    assert_eq!(state(addr).await, before);
    // The same cells again add readings, not GP cells; then the click limit is reached.
    assert_eq!(click(addr, 20, 20, 1).await.0, 200);
    assert_eq!(click(addr, 20, 20, 1).await.0, 200);
    let (status, body) = click(addr, 20, 20, 1).await;
    assert_eq!(status, 409, "{body}");
    assert_eq!(state(addr).await["samples"].as_array().map(Vec::len), Some(3));
}

#[test]
fn repeated_cells_merged_give_the_gp_of_every_reading() {
    let sc = scenario();
    let mut s = Sampler::new(sc.clone());
    let clicks = [(20, 20, 1), (22, 21, 1), (20, 20, 0), (21, 20, 1)];
    let mut all: Vec<Sample> = Vec::new();
    for (i, &(x, y, k)) in clicks.iter().enumerate() {
        s.sample(x, y, k).expect("a reading");
        let sensor = Sensor::new(&sc.kinds[k as usize].sensor);
        let mut r = rng::stream(sc.config.seed, Purpose::Sensor, k as u64, i as u64, 0);
        let m = sensor.measure(&s.world, Pos::new(x as i32, y as i32), &mut r);
        all.extend(s.gp_readings(k as usize, &m));
    }
    assert!(s.gp_cells < all.len(), "the clicks overlap");
    let (w, h) = (s.world.width(), s.world.height());
    let merged = ExactGp::fit(&s.gp_samples(), s.gp_params)
        .expect("fit")
        .predict_grid(w, h);
    let every = ExactGp::fit(&all, s.gp_params).expect("fit").predict_grid(w, h);
    for (i, (a, b)) in merged.mean.as_slice().iter().zip(every.mean.as_slice()).enumerate() {
        assert!((a - b).abs() < 1e-3, "mean at cell {i}: {a} vs {b}");
    }
    for (i, (a, b)) in merged.var.as_slice().iter().zip(every.var.as_slice()).enumerate() {
        assert!((a - b).abs() < 1e-4, "variance at cell {i}: {a} vs {b}");
    }
}

/// The exact GP weighs each reading as the fast map does: under canopy a reading is noisier, and
/// the precision the GP adds at every cell is the precision the belief added there.
#[test]
fn the_gp_gives_each_reading_the_fast_maps_noise_under_canopy_and_in_the_open() {
    let sc = scenario();
    let mut s = Sampler::new(sc.clone());
    let (w, h) = (s.world.width(), s.world.height());
    let covered: Vec<usize> = (0..w * h).filter(|&i| s.belief.covered_at(i)).collect();
    assert!(
        !covered.is_empty() && covered.len() < w * h,
        "the default world has canopy and open ground"
    );
    // Clicks at a covered cell and an open one, with both kinds.
    let open = (0..w * h).find(|i| !s.belief.covered_at(*i)).expect("an open cell");
    for (n, &i) in [covered[covered.len() / 2], open].iter().enumerate() {
        for k in 0..sc.kinds.len() {
            s.sample((i % w) as i64, (i / w) as i64, k as i64)
                .unwrap_or_else(|e| panic!("click {n}: {e}"));
        }
    }
    let added = s.belief.reading_precision();
    let (mut under, mut outside) = (0, 0);
    for (i, (&gp, &fast)) in s.gp_prec.iter().zip(added.as_slice()).enumerate() {
        let fast = f64::from(fast);
        assert!(
            (gp - fast).abs() <= 1e-4 * fast.max(1.0),
            "cell {i}: GP precision {gp}, fast map {fast}"
        );
        if gp > 0.0 {
            if s.belief.covered_at(i) {
                under += 1;
            } else {
                outside += 1;
            }
        }
    }
    assert!(
        under > 0 && outside > 0,
        "readings under canopy ({under}) and in the open ({outside})"
    );
}

#[test]
fn a_large_grid_holds_fewer_gp_cells() {
    assert_eq!(Limits::for_grid(64, 64).gp_cells, MAX_GP_CELLS);
    assert_eq!(Limits::for_grid(16, 16).gp_cells, MAX_GP_CELLS);
    assert_eq!(Limits::for_grid(256, 256).gp_cells, MAX_GP_CELLS / 4);
    assert_eq!(Limits::for_grid(0, 0).gp_cells, MAX_GP_CELLS);
}
