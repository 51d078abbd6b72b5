//! The click-to-sample tool (`hetsearch view --sample`): readings taken where the user clicks, the
//! fast predicted map and the exact GP of the same readings side by side.
//!
//! A `Sampler` holds the scenario's world and what the readings taken so far made of it: the belief
//! they are fused into, as the world fuses its agents' readings into the common belief, and the
//! samples of an exact GP (`crate::gp`). Each reading recomputes the three maps (`Maps`): the fast
//! predicted map ([`Belief::predict`]), the GP's mean and variance, and the responsible map
//! (`crate::decompose`) of the fast one; [`router`] serves them to one page (`sample.html`, embedded):
//!
//! | route | answer |
//! |---|---|
//! | `GET /` | the page |
//! | `GET /api/state` | the state (below) |
//! | `POST /api/sample` | `{"x", "y", "kind"}`: a reading of that kind at that cell; the new state |
//! | `POST /api/reset` | back to no reading; the state |
//!
//! The state is `{"width", "height", "kinds", "truth", "samples", "fast": {"mean", "var"}, "gp":
//! {"mean", "var"} | null, "gp_error", "responsible", "var_scale", "gp_cells", "max_gp_cells",
//! "max_samples"}`: maps are row-major bytes, means `0..1` as `0..255`, variances as fractions of
//! `var_scale` (the prior's largest variance), the responsible map a kind index per cell;
//! `samples` are `[x, y, kind]` in click order; `gp` is null (and `gp_error` says why) only if the
//! GP did not fit. A cell off the grid or an unknown kind is a 400, a full tool a 409, each with
//! `{"error"}`; anything else is axum's default fallback, a 404, which the caller may replace (a
//! custom fallback here would make the router impossible to merge with one that has its own).
//!
//! Reading `i` of kind `k` draws from the stream `(seed, Sensor, k, i, 0)`: the same clicks give
//! the same maps, and a reset starts the streams again.

use std::sync::{Arc, Mutex, PoisonError};

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

use crate::belief::{Belief, FixedSensor, PredictScratch, Predicted, Smoother};
use crate::config::Scenario;
use crate::decompose::Decomposer;
use crate::gp::{samples_from_measurement, ExactGp, GpParams, Sample};
use crate::grid::Pos;
use crate::rng::{self, Purpose};
use crate::sensor::{self, Measurement, Sensor};
use crate::world::{Prior, World};

/// The page.
const PAGE: &str = include_str!("sample.html");

/// Most clicks the tool takes before a reset.
const MAX_CLICKS: usize = 2_000;

/// Most distinct cells the exact GP holds, whatever the grid.
const MAX_GP_CELLS: usize = 2_000;

/// The GP's budget per refit, in `n²·m` (its variances' cost for `n` cells on an `m`-cell grid):
/// [`MAX_GP_CELLS`] on a 64 × 64 grid, so that a larger grid holds fewer cells and a click
/// still answers within seconds.
const GP_BUDGET: f64 = (MAX_GP_CELLS * MAX_GP_CELLS * 64 * 64) as f64;

/// How many readings the tool takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Limits {
    /// Clicks before a reset.
    clicks: usize,
    /// Distinct cells in the GP.
    gp_cells: usize,
}

impl Limits {
    /// The limits on a `width × height` grid.
    fn for_grid(width: usize, height: usize) -> Limits {
        let cells = (width * height).max(1) as f64;
        Limits {
            clicks: MAX_CLICKS,
            gp_cells: ((GP_BUDGET / cells).sqrt() as usize).clamp(1, MAX_GP_CELLS),
        }
    }
}

/// Why a click was refused; the state is left as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum SampleError {
    /// The cell is off the grid.
    #[error("cell ({x}, {y}) is off the {width} x {height} grid")]
    OffGrid {
        x: i64,
        y: i64,
        width: usize,
        height: usize,
    },
    /// No such kind.
    #[error("no kind {kind}: the scenario's kinds are 0..{count}")]
    UnknownKind { kind: i64, count: usize },
    /// The tool took as many clicks as it takes.
    #[error("{max} samples is the most the tool takes: reset to start again")]
    TooManyClicks { max: usize },
    /// The reading would grow the GP past what refits quickly.
    #[error("the exact GP holds at most {max} cells on this grid ({have} now, this reading adds {new}): reset to start again")]
    GpFull { max: usize, have: usize, new: usize },
}

impl SampleError {
    fn status(&self) -> StatusCode {
        match self {
            SampleError::OffGrid { .. } | SampleError::UnknownKind { .. } => StatusCode::BAD_REQUEST,
            SampleError::TooManyClicks { .. } | SampleError::GpFull { .. } => StatusCode::CONFLICT,
        }
    }
}

/// A map as bytes: mean `0..1` and variance `0..var_scale` as `0..255`.
#[derive(Debug, Clone, PartialEq, Serialize)]
struct ByteMap {
    mean: Vec<u8>,
    var: Vec<u8>,
}

impl ByteMap {
    fn of(p: &Predicted, var_scale: f32) -> ByteMap {
        ByteMap {
            mean: p.mean.as_slice().iter().map(|&v| byte(v)).collect(),
            var: p.var.as_slice().iter().map(|&v| byte(v / var_scale)).collect(),
        }
    }
}

/// `v` in `0..=1` as `0..=255`; outside, the nearest end (NaN: 0).
fn byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The maps of the readings so far, as the page draws them.
#[derive(Debug, Clone, PartialEq)]
struct Maps {
    fast: ByteMap,
    /// The GP's maps, or why it did not fit.
    gp: Result<ByteMap, String>,
    responsible: Vec<u8>,
}

/// The tool's state: the world, and the readings taken in it so far.
///
/// Synchronous and self-contained, so the handlers only lock it and the tests drive it directly.
struct Sampler {
    scenario: Arc<Scenario>,
    world: World,
    prior: Prior,
    sensors: Vec<Sensor>,
    fixed: Vec<FixedSensor>,
    smoother: Smoother,
    scratch: PredictScratch,
    decomposer: Decomposer,
    gp_params: GpParams,
    limits: Limits,
    var_scale: f32,
    truth: Vec<u8>,
    belief: Belief,
    /// `(cell, kind)` per click, in order.
    clicks: Vec<(Pos, usize)>,
    /// Per cell, the GP readings' summed precision and precision-weighted sum.
    ///
    /// Readings of one cell with independent noise are, to a GP, one reading of their
    /// precision-weighted mean with the summed precision: the posterior is the same, and the GP
    /// grows with the cells read rather than with the readings, so overlapping footprints cost
    /// nothing more.
    gp_prec: Vec<f64>,
    gp_info: Vec<f64>,
    gp_cells: usize,
    maps: Maps,
}

impl Sampler {
    /// The tool for `scenario`, with no reading yet.
    fn new(scenario: Arc<Scenario>) -> Sampler {
        let cfg = &scenario.config;
        let world = World::generate(&cfg.world, cfg.seed);
        let b = &cfg.belief;
        let prior = world.configured_prior(cfg);
        let sensors: Vec<Sensor> = scenario.kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
        let gp_params = GpParams {
            length_scale: b.length_scale,
            signal_var: b.prior_var,
            prior_mean: b.prior_mean,
        };
        let var_scale = prior.var.max_value().max(b.prior_var as f32);
        let (w, h) = (world.width(), world.height());
        let placeholder = Maps {
            fast: ByteMap {
                mean: Vec::new(),
                var: Vec::new(),
            },
            gp: Err(String::new()),
            responsible: Vec::new(),
        };
        let mut s = Sampler {
            fixed: sensors.iter().map(FixedSensor::new).collect(),
            sensors,
            smoother: Smoother::new(b.length_scale),
            scratch: PredictScratch::default(),
            decomposer: Decomposer::new(&scenario.kinds, &cfg.decompose),
            gp_params,
            limits: Limits::for_grid(w, h),
            var_scale,
            truth: world.field.as_slice().iter().map(|&v| byte(v)).collect(),
            belief: Belief::for_scenario(&scenario, &prior),
            clicks: Vec::new(),
            gp_prec: vec![0.0; w * h],
            gp_info: vec![0.0; w * h],
            gp_cells: 0,
            maps: placeholder,
            prior,
            world,
            scenario,
        };
        s.refresh();
        s
    }

    /// This tool with other limits (for tests: a full GP without thousands of readings).
    #[cfg(test)]
    fn with_limits(mut self, limits: Limits) -> Sampler {
        self.limits = limits;
        self
    }

    /// Take a reading of kind `kind` at cell `(x, y)`, fuse it, and recompute the maps.
    ///
    /// Refused (and nothing changed) off the grid, for an unknown kind, or past the limits.
    fn sample(&mut self, x: i64, y: i64, kind: i64) -> Result<(), SampleError> {
        let (w, h) = (self.world.width(), self.world.height());
        let k = usize::try_from(kind)
            .ok()
            .filter(|&k| k < self.sensors.len())
            .ok_or(SampleError::UnknownKind {
                kind,
                count: self.sensors.len(),
            })?;
        let coord = |v: i64, n: usize| i32::try_from(v).ok().filter(|&v| v >= 0 && (v as usize) < n);
        let (Some(cx), Some(cy)) = (coord(x, w), coord(y, h)) else {
            return Err(SampleError::OffGrid {
                x,
                y,
                width: w,
                height: h,
            });
        };
        if self.clicks.len() >= self.limits.clicks {
            return Err(SampleError::TooManyClicks {
                max: self.limits.clicks,
            });
        }
        let pos = Pos::new(cx, cy);
        let mut r = rng::stream(
            self.scenario.config.seed,
            Purpose::Sensor,
            k as u64,
            self.clicks.len() as u64,
            0,
        );
        let m = self.sensors[k].measure(&self.world, pos, &mut r);
        let readings = self.gp_readings(k, &m);
        let new = readings.iter().filter(|s| self.gp_prec[self.cell(s.0)] == 0.0).count();
        if self.gp_cells + new > self.limits.gp_cells {
            return Err(SampleError::GpFull {
                max: self.limits.gp_cells,
                have: self.gp_cells,
                new,
            });
        }
        for &(c, z, v) in &readings {
            let i = self.cell(c);
            self.gp_prec[i] += 1.0 / v;
            self.gp_info[i] += z / v;
        }
        self.gp_cells += new;
        self.belief.apply(&self.fixed[k], &m);
        self.clicks.push((pos, k));
        self.refresh();
        Ok(())
    }

    /// Kind `k`'s measurement `m` as GP samples, each with the noise the belief fuses it with:
    /// under canopy by the cover the reading reports when the run learns the canopy, else by the
    /// canopy the belief knows. Readings that are not finite are left out.
    fn gp_readings(&self, k: usize, m: &Measurement) -> Vec<Sample> {
        let reported = (!m.cover.is_empty()).then(|| sensor::cover_mask(&m.cover, m.rect.area()));
        let covered = |j: usize, c: Pos| match &reported {
            Some(mask) => mask.get(j).is_some_and(|&v| v != 0),
            None => self.belief.covered_at(self.cell(c)),
        };
        samples_from_measurement(&self.sensors[k], m, covered)
            .into_iter()
            .filter(|&(_, z, v)| z.is_finite() && v.is_finite() && v > 0.0)
            .collect()
    }

    /// Forget every reading.
    fn reset(&mut self) {
        self.belief = Belief::for_scenario(&self.scenario, &self.prior);
        self.clicks.clear();
        self.gp_prec.iter_mut().for_each(|p| *p = 0.0);
        self.gp_info.iter_mut().for_each(|e| *e = 0.0);
        self.gp_cells = 0;
        self.refresh();
    }

    fn cell(&self, c: Pos) -> usize {
        c.y as usize * self.world.width() + c.x as usize
    }

    /// The GP's samples: one per cell read, in row-major order.
    fn gp_samples(&self) -> Vec<Sample> {
        let w = self.world.width();
        (0..self.gp_prec.len())
            .filter(|&i| self.gp_prec[i] > 0.0)
            .map(|i| {
                let c = Pos::new((i % w) as i32, (i / w) as i32);
                (c, self.gp_info[i] / self.gp_prec[i], 1.0 / self.gp_prec[i])
            })
            .collect()
    }

    /// Recompute the maps from the readings.
    fn refresh(&mut self) {
        let (w, h) = (self.world.width(), self.world.height());
        let fast = self.belief.predict(&self.smoother, &mut self.scratch);
        let responsible = self.decomposer.decompose(&fast, &self.belief).cells.into_vec();
        let gp = ExactGp::fit(&self.gp_samples(), self.gp_params)
            .map(|gp| ByteMap::of(&gp.predict_grid(w, h), self.var_scale))
            .map_err(|e| e.to_string());
        self.maps = Maps {
            fast: ByteMap::of(&fast, self.var_scale),
            gp,
            responsible,
        };
    }

    /// The state as the page reads it.
    fn state(&self) -> StateJson<'_> {
        StateJson {
            width: self.world.width(),
            height: self.world.height(),
            kinds: self.scenario.kinds.iter().map(|k| k.name.as_str()).collect(),
            truth: &self.truth,
            samples: self
                .clicks
                .iter()
                .map(|&(p, k)| [p.x as usize, p.y as usize, k])
                .collect(),
            fast: &self.maps.fast,
            gp: self.maps.gp.as_ref().ok(),
            gp_error: self.maps.gp.as_ref().err().map(String::as_str),
            responsible: &self.maps.responsible,
            var_scale: self.var_scale,
            gp_cells: self.gp_cells,
            max_gp_cells: self.limits.gp_cells,
            max_samples: self.limits.clicks,
        }
    }
}

/// The JSON of `/api/state`.
#[derive(Debug, Serialize)]
struct StateJson<'a> {
    width: usize,
    height: usize,
    kinds: Vec<&'a str>,
    truth: &'a [u8],
    samples: Vec<[usize; 3]>,
    fast: &'a ByteMap,
    gp: Option<&'a ByteMap>,
    gp_error: Option<&'a str>,
    responsible: &'a [u8],
    var_scale: f32,
    gp_cells: usize,
    max_gp_cells: usize,
    max_samples: usize,
}

/// The body of `POST /api/sample`.
///
/// Signed and wide, so that a cell off the grid is a clear 400 rather than a parse error.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleRequest {
    x: i64,
    y: i64,
    kind: i64,
}

type Shared = Arc<Mutex<Sampler>>;

/// The tool's state and routes for `scenario`.
///
/// The world is drawn from the scenario's seed; no reading is taken until the page asks.
pub fn router(scenario: Arc<Scenario>) -> Router {
    routes(Sampler::new(scenario))
}

fn routes(sampler: Sampler) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/state", get(state_of))
        .route("/api/sample", post(sample))
        .route("/api/reset", post(reset))
        .with_state(Arc::new(Mutex::new(sampler)))
}

async fn page() -> Html<&'static str> {
    Html(PAGE)
}

async fn state_of(State(s): State<Shared>) -> Response {
    with_sampler(s, |_| Ok(())).await
}

async fn sample(State(s): State<Shared>, Json(req): Json<SampleRequest>) -> Response {
    with_sampler(s, move |t| t.sample(req.x, req.y, req.kind)).await
}

async fn reset(State(s): State<Shared>) -> Response {
    with_sampler(s, |t| {
        t.reset();
        Ok(())
    })
    .await
}

/// Run `f` on the tool, then answer with its state, or with `f`'s error.
///
/// On a blocking thread: a refit of a full GP takes seconds, and a request waiting for the lock
/// waits as long. The lock is a `std` one since nothing awaits while it is held.
async fn with_sampler<F>(s: Shared, f: F) -> Response
where
    F: FnOnce(&mut Sampler) -> Result<(), SampleError> + Send + 'static,
{
    let job = tokio::task::spawn_blocking(move || {
        let mut t = s.lock().unwrap_or_else(PoisonError::into_inner);
        f(&mut t).map(|()| serde_json::to_vec(&t.state()))
    });
    match job.await {
        Ok(Ok(Ok(body))) => ([(header::CONTENT_TYPE, "application/json")], body).into_response(),
        Ok(Ok(Err(e))) => error(StatusCode::INTERNAL_SERVER_ERROR, &e),
        Ok(Err(e)) => error(e.status(), &e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, &e),
    }
}

fn error(status: StatusCode, e: &dyn std::fmt::Display) -> Response {
    (status, Json(serde_json::json!({ "error": e.to_string() }))).into_response()
}

#[cfg(test)]
mod tests;
