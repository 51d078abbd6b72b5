//! Tests of the animation: a real run's replay painted and encoded, read back with the decoder.

use std::sync::OnceLock;

use super::*;
use crate::report::replay::tests::recorded;
use crate::report::replay::TickRecord;

/// A 40-tick default-scenario run (canopy and decoys included), recorded once for every test.
fn replay() -> &'static Replay {
    static REPLAY: OnceLock<Replay> = OnceLock::new();
    REPLAY.get_or_init(|| recorded(&["max_ticks=40", "report.every=10", "runtime.stop=\"max_ticks\""]).2)
}

fn opts(layer: Layer) -> GifOptions {
    GifOptions {
        layer,
        ..GifOptions::default()
    }
}

fn pixels(replay: &Replay, o: &GifOptions, t: u64) -> Vec<u8> {
    render(replay, o, t).expect("a frame").2
}

/// The RGB of pixel `(x, y)` of a frame `w` pixels wide.
fn at(px: &[u8], w: u32, (x, y): (i32, i32)) -> [u8; 3] {
    let i = (y as usize * w as usize + x as usize) * 3;
    [px[i], px[i + 1], px[i + 2]]
}

/// Every frame of the GIF at `path`, composited as a viewer shows it, in RGB; and its size,
/// delays and repeat.
fn decode(path: &Path) -> ((u16, u16), Vec<u16>, ::gif::Repeat, Vec<Vec<u8>>) {
    let mut o = ::gif::DecodeOptions::new();
    o.set_color_output(::gif::ColorOutput::Indexed);
    let mut dec = o.read_info(std::fs::File::open(path).expect("open")).expect("a GIF");
    let (w, h) = (dec.width(), dec.height());
    let pal = dec.global_palette().expect("a global palette").to_vec();
    let mut screen = vec![0u8; usize::from(w) * usize::from(h)];
    let (mut delays, mut frames) = (Vec::new(), Vec::new());
    while let Some(f) = dec.read_next_frame().expect("a frame") {
        for (i, &p) in f.buffer.iter().enumerate() {
            let (x, y) = (
                usize::from(f.left) + i % usize::from(f.width),
                usize::from(f.top) + i / usize::from(f.width),
            );
            if Some(p) != f.transparent {
                screen[y * usize::from(w) + x] = p;
            }
        }
        delays.push(f.delay);
        frames.push(
            screen
                .iter()
                .flat_map(|&p| pal[usize::from(p) * 3..][..3].iter().copied())
                .collect(),
        );
    }
    ((w, h), delays, dec.repeat(), frames)
}

/// The file holds one frame per step and one at the last tick, at the frame size, looping, and
/// each frame, as a viewer composites it, is the one [`render`] paints for its tick.
#[test]
fn a_written_gif_decodes_to_the_rendered_frame_of_each_step() {
    let r = replay();
    let o = GifOptions {
        scale: 2,
        step: 3,
        ..opts(Layer::Mean)
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sub/run.gif");
    let n = write_gif(r, &o, &path).expect("write");
    let last = r.ticks.last().expect("a tick").tick;
    let mut ticks: Vec<u64> = (0..=last).step_by(3).collect();
    if ticks.last() != Some(&last) {
        ticks.push(last);
    }
    assert_eq!(n, ticks.len());
    let ((w, h), delays, repeat, frames) = decode(&path);
    assert_eq!((u32::from(w), u32::from(h)), (r.header.width * 2, r.header.height * 2));
    assert_eq!(frames.len(), n);
    assert!(delays.iter().all(|&d| d == 4), "40 ms is 4 cs: {delays:?}");
    assert_eq!(repeat, ::gif::Repeat::Infinite);
    for (frame, &t) in frames.iter().zip(&ticks) {
        assert!(*frame == pixels(r, &o, t), "the frame of tick {t}");
    }
}

/// A replay far longer than the frame bound is played with a larger step, still ending at its
/// last tick.
#[test]
fn a_long_replay_is_bounded_to_max_frames_by_a_larger_step() {
    let mut r = replay().clone();
    let tail = r.ticks.last().expect("a tick").clone();
    r.ticks
        .extend((r.ticks.len() as u64..5000).map(|tick| TickRecord { tick, ..tail.clone() }));
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("long.gif");
    let o = GifOptions {
        scale: 1,
        ..opts(Layer::None)
    };
    let n = write_gif(&r, &o, &path).expect("write");
    assert!(n <= MAX_FRAMES && n > MAX_FRAMES / 2, "{n} frames");
    assert_eq!(decode(&path).3.len(), n);
    assert_eq!(frame_ticks(5, 2), vec![0, 2, 4, 5]);
    let huge = frame_ticks(10_000_000, 1);
    assert!(huge.len() <= MAX_FRAMES && huge.last() == Some(&10_000_000));
}

/// Each layer is its own picture of the same tick.
#[test]
fn each_layer_paints_a_different_picture() {
    let r = replay();
    let t = r.ticks.last().expect("a tick").tick;
    let layers = [
        Layer::Truth,
        Layer::Mean,
        Layer::Var,
        Layer::Responsible,
        Layer::Owners,
        Layer::None,
    ];
    let pics: Vec<Vec<u8>> = layers.iter().map(|&l| pixels(r, &opts(l), t)).collect();
    for i in 0..pics.len() {
        for j in i + 1..pics.len() {
            assert!(pics[i] != pics[j], "{:?} and {:?} look the same", layers[i], layers[j]);
        }
    }
    // The mean follows the snapshots: the map at the last tick is not the prior of tick 0.
    let bare = GifOptions {
        trails: false,
        targets: false,
        ..opts(Layer::Mean)
    };
    assert!(pixels(r, &bare, 0) != pixels(r, &bare, t));
}

/// Trails draw the path up to the tick: none at tick 0, a path later.
#[test]
fn trails_draw_each_agents_path_so_far() {
    let r = replay();
    let t = r.ticks.last().expect("a tick").tick;
    let with = GifOptions {
        targets: false,
        ..opts(Layer::None)
    };
    let without = GifOptions {
        trails: false,
        ..with.clone()
    };
    assert_eq!(pixels(r, &with, 0), pixels(r, &without, 0), "no path at tick 0");
    let (a, b) = (pixels(r, &with, t), pixels(r, &without, t));
    let kind0 = {
        let (r, g, b) = category_color(0);
        [r, g, b]
    };
    let count = |px: &[u8]| px.chunks(3).filter(|c| *c == kind0).count();
    assert!(
        count(&a) > count(&b) + 10,
        "trail pixels: {} vs {}",
        count(&a),
        count(&b)
    );
    assert!(pixels(r, &with, t / 2) != a, "the trail grows");
}

/// A target marked is filled white from its mark on; an agent lost is grey from its loss on.
#[test]
fn marked_targets_are_filled_and_lost_agents_are_grey() {
    let mut r = replay().clone();
    let o = GifOptions {
        canopy: false,
        trails: false,
        ..opts(Layer::None)
    };
    let pos = r.ticks[5].pos.clone();
    let far = |p: [u16; 2], q: [u16; 2], d: i32| {
        (i32::from(p[0]) - i32::from(q[0]))
            .abs()
            .max((i32::from(p[1]) - i32::from(q[1])).abs())
            > d
    };
    let target = *r
        .header
        .targets
        .iter()
        .find(|&&p| pos.iter().all(|&q| far(p, q, 3)))
        .expect("a target away from the agents");
    r.ticks[2].marks.push((0, target));
    r.ticks[2].lost.push(0);
    let (w, _, before) = render(&r, &o, 1).expect("a frame");
    let after = pixels(&r, &o, 5);
    let c = centre(r.header.height, o.scale as i32, target);
    assert_ne!(at(&before, w, c), [255; 3], "unmarked: hollow");
    assert_eq!(at(&after, w, c), [255; 3], "marked: filled");
    let a = centre(r.header.height, o.scale as i32, pos[0]);
    let beside = (a.0 + 1, a.1);
    assert_eq!(at(&after, w, beside), [150; 3], "lost: grey");
    assert_eq!(at(&after, w, a), [0; 3], "lost: crossed");
    let kind = r.header.agents[0].kind;
    let (cr, cg, cb) = category_color(usize::from(kind));
    assert_eq!(
        at(&pixels(replay(), &o, 5), w, beside),
        [cr, cg, cb],
        "live: its kind's colour"
    );
}

/// Canopy shading changes exactly the cells under canopy.
#[test]
fn canopy_shades_only_the_cells_under_canopy() {
    let r = replay();
    let bare = GifOptions {
        trails: false,
        targets: false,
        scale: 1,
        ..opts(Layer::Truth)
    };
    assert!(r.header.canopy.iter().any(|&c| c > 0), "the default world has canopy");
    let shaded = pixels(r, &bare, 0);
    let plain = pixels(
        r,
        &GifOptions {
            canopy: false,
            ..bare.clone()
        },
        0,
    );
    let (gw, gh) = (r.header.width as usize, r.header.height as usize);
    let mut changed = 0;
    for (i, (a, b)) in shaded.chunks(3).zip(plain.chunks(3)).enumerate() {
        let cell = (gh - 1 - i / gw) * gw + i % gw;
        if a != b {
            changed += 1;
            assert!(r.header.canopy[cell] >= 128, "pixel {i} shaded outside the canopy");
        }
    }
    let under = r.header.canopy.iter().filter(|&&c| c >= 128).count();
    assert!(changed > under / 2, "{changed} of {under} canopy cells shaded");
}

/// The agent layer shows the chosen sampled agent's own map, and the first sampled agent's for an
/// agent the snapshot did not sample.
#[test]
fn the_agent_layer_shows_the_chosen_agent_or_the_first_sampled() {
    let mut r = replay().clone();
    let t = r.ticks.last().expect("a tick").tick;
    let cells = (r.header.width * r.header.height) as usize;
    let snap = r.snapshots.last_mut().expect("a snapshot");
    snap.agents = vec![(2, vec![255; cells], 0.0), (1, vec![0; cells], 0.0)];
    snap.mean = vec![128; cells];
    let pick = |layer, agent| pixels(&r, &GifOptions { agent, ..opts(layer) }, t);
    assert!(pick(Layer::Agent, 1) != pick(Layer::Agent, 2), "each agent's own map");
    assert_eq!(
        pick(Layer::Agent, 3),
        pick(Layer::Agent, 2),
        "unsampled: the first sampled"
    );
    assert!(pick(Layer::Agent, 2) != pick(Layer::Mean, 2), "not the common map");
}

/// A frame of `layer` at the last tick with nothing over the cells, and the RGB of cell `(x, y)`
/// in it, from a pixel away from every agent.
fn bare_cell(r: &Replay, layer: Layer, (x, y): (u16, u16)) -> [u8; 3] {
    let o = GifOptions {
        canopy: false,
        trails: false,
        targets: false,
        ..opts(layer)
    };
    let t = r.ticks.last().expect("a tick").tick;
    let (w, _, px) = render(r, &o, t).expect("a frame");
    let s = o.scale as i32;
    let (cx, cy) = centre(r.header.height, s, [x, y]);
    let clear = r.ticks[t as usize].pos.iter().all(|p| {
        let (ax, ay) = centre(r.header.height, s, *p);
        (ax - cx).abs() > 2 * s || (ay - cy).abs() > 2 * s
    });
    assert!(clear, "cell ({x}, {y}) is under an agent");
    at(&px, w, (cx, cy))
}

/// Each layer colours a cell from its own map: the mean and the variance on their ramps, the
/// responsible kind and the tile's claimant in category colours, unclaimed tiles grey.
#[test]
fn each_layer_colours_a_cell_from_its_own_map() {
    let mut r = replay().clone();
    let (gw, tile) = (r.header.width as usize, r.header.tile as usize);
    let tiles_w = gw.div_ceil(tile);
    let snap = r.snapshots.last_mut().expect("a snapshot");
    snap.mean.fill(0);
    snap.var.fill(255);
    snap.responsible.fill(1);
    snap.owners.fill(u32::MAX);
    snap.owners[tiles_w + 1] = 3;
    let cell = (tile as u16 + 1, tile as u16 + 1);
    let tint = |c: usize| {
        let (r, g, b) = category_color(c);
        mix([r, g, b], [255; 3], CATEGORY_TINT)
    };
    assert_eq!(bare_cell(&r, Layer::Mean, cell), VIRIDIS[0]);
    assert_eq!(bare_cell(&r, Layer::Var, cell), MAGMA[8]);
    let truth = r.header.truth[usize::from(cell.1) * gw + usize::from(cell.0)];
    let level = usize::from(level(truth));
    assert_eq!(bare_cell(&r, Layer::Truth, cell), ramp(&VIRIDIS, level as f32 / 110.0));
    assert_eq!(bare_cell(&r, Layer::Responsible, cell), tint(1));
    assert_eq!(
        bare_cell(&r, Layer::Owners, cell),
        tint(3),
        "tile {} claimed",
        tiles_w + 1
    );
    assert_eq!(bare_cell(&r, Layer::Owners, (1, 1)), NO_DATA_RGB, "tile 0 unclaimed");
}

/// Options out of range, a replay without ticks and an unwritable path are errors naming the
/// problem; [`render`] gives nothing for them.
#[test]
fn bad_options_and_paths_are_refused_with_their_reason() {
    let r = replay();
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("x.gif");
    for scale in [0, 17] {
        let o = GifOptions {
            scale,
            ..GifOptions::default()
        };
        let e = write_gif(r, &o, &out).expect_err("a bad scale");
        assert!(
            matches!(e, GifError::Scale(s) if s == scale) && e.to_string().contains("--scale"),
            "{e}"
        );
        assert!(render(r, &o, 0).is_none());
    }
    let o = GifOptions {
        step: 0,
        ..GifOptions::default()
    };
    assert!(matches!(write_gif(r, &o, &out), Err(GifError::Step)));
    let empty = Replay {
        ticks: Vec::new(),
        ..r.clone()
    };
    let e = write_gif(&empty, &GifOptions::default(), &out).expect_err("no ticks");
    assert_eq!(e.to_string(), "no ticks in the replay");
    assert!(render(r, &GifOptions::default(), 1_000_000).is_none(), "no such tick");
    std::fs::write(dir.path().join("file"), b"").expect("a file");
    let under_file = dir.path().join("file/x.gif");
    let e = write_gif(r, &GifOptions::default(), &under_file).expect_err("a file as folder");
    assert!(
        matches!(e, GifError::Io { .. }) && e.to_string().contains("file"),
        "{e}"
    );
    assert!(!out.exists(), "nothing written on a refused option");
}

/// While a partition holds, each side's agents are ringed in the side's colour and the cut is
/// drawn; before and after it, and with `partitions` off, the frame is as without it. Faults
/// that do not parse, or that name agents outside the team, draw nothing and do not fail.
#[test]
fn a_partition_rings_each_side_and_draws_the_cut_while_it_holds() {
    let mut r = replay().clone();
    let team = r.header.agents.len();
    assert!(team >= 2, "the default team has agents on both sides");
    let with = GifOptions {
        trails: false,
        targets: false,
        ..opts(Layer::None)
    };
    let without = GifOptions {
        partitions: false,
        ..with.clone()
    };
    let before = (pixels(&r, &with, 20), pixels(&r, &with, 5));
    assert_eq!(before.0, pixels(&r, &without, 20), "no partition fault, nothing drawn");
    let side = |g: std::ops::Range<usize>| g.map(|a| a.to_string()).collect::<Vec<_>>().join(",");
    r.header.faults_json = format!(
        r#"[{{"kind":"partition","groups":[[{}],[{},999]],"from":10,"to":30}},{{"kind":"blind","from":0,"to":3}}]"#,
        side(0..team / 2),
        side(team / 2..team)
    );
    let (inside, plain) = (pixels(&r, &with, 20), pixels(&r, &without, 20));
    let changed: Vec<[u8; 3]> = inside
        .chunks(3)
        .zip(plain.chunks(3))
        .filter(|(a, b)| a != b)
        .map(|(a, _)| [a[0], a[1], a[2]])
        .collect();
    let count = |c: [u8; 3]| changed.iter().filter(|&&p| p == c).count();
    let (blue, yellow) = (OVERLAY_RGB[usize::from(SIDE[0])], OVERLAY_RGB[usize::from(SIDE[1])]);
    assert!(
        count(blue) > 20 && count(yellow) > 20,
        "rings: {} blue, {} yellow",
        count(blue),
        count(yellow)
    );
    assert_eq!(
        count(blue) + count(yellow),
        changed.len(),
        "only rings and the cut are added"
    );
    assert_eq!(pixels(&r, &with, 5), before.1, "not before the partition");
    assert_eq!(pixels(&r, &with, 30), pixels(&r, &without, 30), "not once it heals");
    for junk in [
        "not json",
        r#"[{"kind":"partition","groups":[[],[]],"from":0,"to":40}]"#,
    ] {
        r.header.faults_json = junk.into();
        assert_eq!(pixels(&r, &with, 20), plain, "{junk}");
    }
}
