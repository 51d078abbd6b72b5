//! The world's lockstep loop: measure, send, wait for every live agent's action, apply.
//!
//! Over 600 lines: the loop is one function whose state (positions, counts, claims, the common
//! map) every phase of a tick reads and writes; split, each phase would take a dozen of them.

use crate::belief::{map_error, Belief, FixedSensor, MapError, PredictScratch, Smoother};
use crate::config::{FaultConfig, PriorKind, Scenario, StopRule};
use crate::grid::Move;
use crate::grid::{Grid, Pos, Rect};
use crate::ownership::metrics::{ClaimTracker, DuplicateTracker};
use crate::rng::{self, Purpose};
use crate::sensor::{Measurement, Sensor};
use crate::transport::{Endpoint, Member, Message};
use crate::wire::{self, Action, Control, DropCause, DropCounts, FinalReport};
use crate::world::World;
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

mod assembly;

use super::frame::{Common, Frame};
use super::record::{mean_error, rms_difference, sampled_agents};
use super::{AgentMaps, Progress, Reassignment, RunError, RunRecord, Supervisor, TimelineRow};
use assembly::{Assembly, Part};

/// The action in `m`, if it decodes and names the member that published it.
///
/// Anything else is counted in `refused`.
fn admit(m: Message<'_>, refused: &mut DropCounts) -> Option<Action> {
    let Ok(action) = wire::decode::<Action>(m.bytes) else {
        refused.add(DropCause::Malformed, 1);
        return None;
    };
    let agent = match &action {
        Action::Hello { agent, .. }
        | Action::Act { agent, .. }
        | Action::MapRows { agent, .. }
        | Action::Final { agent, .. } => *agent,
    };
    if m.origin != Member::Agent(agent).origin() {
        refused.add(DropCause::Forged, 1);
        return None;
    }
    // An action's drops by cause are its drop count split up; counts that disagree are not
    // recorded as though they did.
    if let Action::Act { counters, dropped, .. } = &action {
        if dropped.total() != counters[2] {
            refused.add(DropCause::Malformed, 1);
            return None;
        }
    }
    Some(action)
}

/// Column `i` of the agents' counters summed, saturating: the counts come from the agents.
fn column(counters: &[[u64; 4]], i: usize) -> u64 {
    counters.iter().fold(0, |s, c| s.saturating_add(c[i]))
}

/// What a control message says of the peer messages published so far: with `reorders`, each
/// agent's count from its last action (`counters[a][0]`); else nothing.
fn peers_sent(counters: &[[u64; 4]], reorders: bool) -> wire::PeersSent {
    counters.iter().filter(|_| reorders).map(|c| c[0]).collect()
}

/// Sleep until `at`; with `timed` false, forever.
async fn sleep_or_never(at: tokio::time::Instant, timed: bool) {
    if timed {
        tokio::time::sleep_until(at).await;
    } else {
        std::future::pending::<()>().await;
    }
}

/// The world's loop.
///
/// `controls[i]` publishes on agent i's control topic; `actions` subscribes to the actions topic;
/// `deaths` yields the id of every agent whose task or process ended.
pub async fn drive<C: Endpoint, A: Endpoint>(
    scenario: &Scenario,
    controls: &mut [C],
    actions: &mut A,
    deaths: &mut mpsc::UnboundedReceiver<u32>,
    supervisor: &mut dyn Supervisor,
    progress: &mut dyn Progress,
    launched: Instant,
) -> Result<RunRecord, RunError> {
    let cfg = &scenario.config;
    let n = scenario.team_size();
    let (w, h) = (cfg.world.width, cfg.world.height);
    let world = World::generate(&cfg.world, cfg.seed);
    let sensors: Vec<Sensor> = scenario.kinds.iter().map(|k| Sensor::new(&k.sensor)).collect();
    let deadline = Duration::from_millis(cfg.runtime.deadline_ms);
    let sampled = sampled_agents(n);

    let mut pos: Vec<Pos> = scenario.agents.iter().map(|a| a.start).collect();
    let mut live: BTreeSet<u32> = (0..n as u32).collect();
    let mut lost: Vec<Option<(u64, String)>> = vec![None; n];
    let mut trajectories: Vec<Vec<Pos>> = pos.iter().map(|&p| vec![p]).collect();
    let mut distance = vec![0.0f64; n];
    let mut marked_at: Vec<Option<u64>> = vec![None; world.targets.len()];
    let target_index: BTreeMap<Pos, usize> = world.targets.iter().enumerate().map(|(i, &p)| (p, i)).collect();
    let mut false_marks = 0u64;
    let mut false_marked: BTreeMap<Pos, u64> = BTreeMap::new();
    let mut covered = Grid::filled(w, h, false);
    let mut covered_count = 0usize;
    let mut timeline = Vec::new();
    let mut counters: Vec<[u64; 4]> = vec![[0; 4]; n];
    let mut dropped: Vec<DropCounts> = vec![DropCounts::default(); n];
    let mut claims: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let tile = cfg.decompose.tile.max(1);
    let mut claim_tracker = ClaimTracker::new(scenario.kinds.len(), w.div_ceil(tile) * h.div_ceil(tile));
    let mut duplicates = DuplicateTracker::new(scenario.kinds.len(), w, h);
    // Per kind: footprint cells looked at, and those under canopy.
    let mut canopy_looks: Vec<(u64, u64)> = vec![(0, 0); scenario.kinds.len()];
    let has_canopy = cfg.world.canopy.cover > 0.0;
    let mut reassignments: Vec<Reassignment> = Vec::new();
    let mut last_error: Option<MapError> = None;
    let mut finals: Vec<Option<FinalReport>> = vec![None; n];
    let mut maps: BTreeMap<u32, AgentMaps> = BTreeMap::new();
    // Actions refused: not from the member they name, undecodable, refused by the transport.
    let mut refused = DropCounts::default();

    // Hello: every agent is connected before tick 0, so no early message is lost. Only the
    // agent itself can say its hello (see `admit`).
    let mut waiting: BTreeSet<u32> = live.clone();
    // Across hosts, agents may be started by hand: they have as long as the hosts had.
    let mut hello_wait = deadline.max(Duration::from_secs(10));
    if cfg.runtime.mode == crate::config::RuntimeMode::Hosts {
        hello_wait = hello_wait.max(Duration::from_millis(cfg.runtime.connect_timeout_ms));
    }
    let hello_deadline = tokio::time::Instant::now() + hello_wait;
    while !waiting.is_empty() {
        actions.drain(&mut |m| {
            if let Some(Action::Hello { agent, .. }) = admit(m, &mut refused) {
                waiting.remove(&agent);
            }
        })?;
        actions.take_rejected().count_into(&mut refused);
        if waiting.is_empty() {
            break;
        }
        tokio::select! {
            r = actions.readable() => r?,
            Some(d) = deaths.recv() => {
                if waiting.remove(&d) {
                    live.remove(&d);
                    lost[d as usize] = Some((0, "exited before the first tick".into()));
                }
            }
            _ = tokio::time::sleep_until(hello_deadline) => {
                for &a in &waiting {
                    live.remove(&a);
                    lost[a as usize] = Some((0, "never connected".into()));
                }
                waiting.clear();
            }
        }
    }
    let lost_at_start: Vec<String> = lost
        .iter()
        .enumerate()
        .filter_map(|(a, l)| l.as_ref().map(|(_, why)| format!("agent {a} ({why})")))
        .collect();
    if !lost_at_start.is_empty() {
        tracing::warn!(agents = ?lost_at_start, "agents lost before the first tick");
        if !cfg.runtime.allow_lost_at_start {
            return Err(RunError::LostAtStart(lost_at_start.join(", ")));
        }
    }
    if cfg.world.prior == PriorKind::Given {
        let prior = world.configured_prior(cfg);
        let per = wire::rows_per_chunk(w, 8);
        for &a in &live {
            let mut y0 = 0;
            while y0 < h {
                let y1 = (y0 + per).min(h);
                let msg = Control::Prior {
                    version: wire::VERSION,
                    rows: [y0 as u32, y1 as u32],
                    mean: prior.mean.as_slice()[y0 * w..y1 * w].to_vec(),
                    var: prior.var.as_slice()[y0 * w..y1 * w].to_vec(),
                };
                controls[a as usize].publish(&wire::encode(&msg)?)?;
                y0 = y1;
            }
        }
    }

    let b = &cfg.belief;
    let central_prior = world.configured_prior(cfg);
    let mut common = Belief::for_scenario(scenario, &central_prior);
    let fixed: Vec<FixedSensor> = sensors.iter().map(FixedSensor::new).collect();
    let smoother = Smoother::new(b.length_scale);
    let mut scratch = PredictScratch::default();
    let mut divergence: Option<f64> = None;
    let mut agreeing: Option<usize> = None;

    let start = Instant::now();
    let startup_seconds = start.duration_since(launched).as_secs_f64();
    let every = u64::from(cfg.report.every);
    let timed = supervisor.deadlines();
    let mut ticks = 0u64;
    let pace = Duration::from_millis(cfg.runtime.tick_ms);
    let mut tick_started = tokio::time::Instant::now();
    for tick in 0..cfg.max_ticks {
        ticks = tick + 1;
        if !pace.is_zero() {
            if tick > 0 {
                tokio::time::sleep_until(tick_started + pace).await;
            }
            tick_started = tokio::time::Instant::now();
        }
        for f in &cfg.faults {
            if let FaultConfig::Kill { agent, tick: t } = f {
                if *t == tick && live.contains(&(*agent as u32)) {
                    supervisor.kill(*agent as u32);
                }
            }
        }
        let paused = |a: u32| {
            cfg.faults.iter().any(|f| {
                matches!(f, FaultConfig::Pause { agent, tick: t, ticks } if *agent as u32 == a && tick >= *t && tick < t + ticks)
            })
        };
        let snapshot = tick % every == 0;
        let peers_sent = peers_sent(&counters, supervisor.reorders_peers());
        let blind = cfg
            .faults
            .iter()
            .any(|f| matches!(f, FaultConfig::Blind { from, to } if tick >= *from && tick < *to));
        let mut waiting: BTreeSet<u32> = BTreeSet::new();
        for &a in &live {
            if paused(a) {
                continue;
            }
            let spec = &scenario.agents[a as usize];
            let p = pos[a as usize];
            let m = if blind {
                Measurement {
                    pos: p,
                    rect: Rect {
                        x0: p.x,
                        y0: p.y,
                        x1: p.x,
                        y1: p.y,
                    },
                    readings: Vec::new(),
                    alarms: Vec::new(),
                    cover: Vec::new(),
                }
            } else {
                let mut r = rng::stream(cfg.seed, Purpose::Sensor, u64::from(a), tick, 0);
                sensors[spec.kind].measure(&world, p, &mut r)
            };
            if !blind {
                common.apply(&fixed[spec.kind], &m);
                duplicates.look(spec.kind, a, m.rect);
                // Only a world with canopy reports it; without, every look is in the open.
                if has_canopy {
                    let under = m.rect.cells().filter(|&c| world.canopy[c] >= 0.5).count();
                    let k = &mut canopy_looks[spec.kind];
                    *k = (k.0 + m.rect.area() as u64, k.1 + under as u64);
                }
            }
            for c in m.rect.cells() {
                if !covered[c] {
                    covered[c] = true;
                    covered_count += 1;
                }
            }
            let msg = Control::Measure {
                version: wire::VERSION,
                tick,
                measurement: m,
                snapshot: snapshot && sampled.contains(&a),
                peers_sent: peers_sent.clone(),
            };
            controls[a as usize].publish(&wire::encode(&msg)?)?;
            waiting.insert(a);
        }
        progress.measured(tick, &waiting);
        let mut moves: BTreeMap<u32, Move> = BTreeMap::new();
        let mut marks: BTreeMap<u32, Vec<Pos>> = BTreeMap::new();
        let mut snaps: BTreeMap<u32, Assembly> = BTreeMap::new();
        let mut hashes: BTreeMap<u32, u64> = BTreeMap::new();
        // With a given prior, the first tick also builds every agent (its belief and first
        // maps: an agent waits for the prior first), which on a large team takes far longer
        // than a tick: it gets the start-up allowance as well.
        let allowance = if tick == 0 {
            Duration::from_secs(10) + Duration::from_millis(20) * n as u32
        } else {
            Duration::ZERO
        };
        let tick_deadline = tokio::time::Instant::now() + deadline + allowance;
        let mut dead: Vec<u32> = Vec::new();
        loop {
            actions.drain(&mut |m| match admit(m, &mut refused) {
                Some(Action::Act {
                    agent,
                    tick: t,
                    mv,
                    marks: mk,
                    counters: c,
                    dropped: d,
                    field_hash,
                    owned,
                    ..
                }) if t == tick && waiting.remove(&agent) => {
                    claims.insert(agent, owned);
                    moves.insert(agent, mv);
                    marks.insert(agent, mk);
                    counters[agent as usize] = c;
                    dropped[agent as usize] = d;
                    if let Some(fh) = field_hash {
                        hashes.insert(agent, fh);
                    }
                }
                Some(Action::MapRows {
                    agent,
                    tick: t,
                    rows,
                    mean,
                    ..
                }) if t == tick && waiting.contains(&agent) => {
                    snaps.entry(agent).or_default().add(
                        w,
                        h,
                        Part {
                            rows,
                            mean: &mean,
                            var: &[],
                            responsible: &[],
                            precision: &[],
                        },
                    );
                }
                _ => {}
            })?;
            actions.take_rejected().count_into(&mut refused);
            // A death is acted on only after a drain, so whatever the agent sent first counts.
            for d in dead.drain(..) {
                if live.remove(&d) {
                    waiting.remove(&d);
                    moves.remove(&d);
                    lost[d as usize] = Some((tick, "exited".into()));
                    progress.lost(tick, d);
                    tracing::warn!(agent = d, tick, "agent exited; the run goes on without it");
                }
            }
            if waiting.is_empty() {
                break;
            }
            tokio::select! {
                r = actions.readable() => r?,
                Some(d) = deaths.recv() => dead.push(d),
                _ = sleep_or_never(tick_deadline, timed) => {
                    for &a in &waiting {
                        live.remove(&a);
                        lost[a as usize] = Some((tick, format!("missed the {} ms deadline", cfg.runtime.deadline_ms)));
                        progress.lost(tick, a);
                        tracing::warn!(agent = a, tick, "agent missed its deadline; declared lost");
                    }
                    waiting.clear();
                }
            }
        }
        for (&a, mv) in &moves {
            let spec = &scenario.agents[a as usize];
            let from = pos[a as usize];
            let to = mv.apply(from, scenario.kinds[spec.kind].speed, w, h);
            distance[a as usize] += from.distance(to);
            pos[a as usize] = to;
            trajectories[a as usize].push(to);
        }
        for mk in marks.values() {
            for c in mk {
                match target_index.get(c) {
                    Some(&i) => {
                        if marked_at[i].is_none() {
                            marked_at[i] = Some(tick);
                        }
                    }
                    None => {
                        false_marks += 1;
                        false_marked.entry(*c).or_insert(tick);
                    }
                }
            }
        }
        let mut complete: Vec<(u32, Grid<f32>, f64)> = snaps
            .iter()
            .filter(|(_, s)| s.rows == h)
            .filter_map(|(&a, s)| Some((a, Grid::from_vec(w, h, s.mean.clone())?, 0.0)))
            .collect();
        let errors: Vec<MapError> = complete.iter().map(|g| map_error(&world.field, &g.1)).collect();
        let mut reference = None;
        if !complete.is_empty() {
            let r = reference.insert(common.predict(&smoother, &mut scratch));
            for (_, g, d) in complete.iter_mut() {
                *d = rms_difference(g, &r.mean);
            }
            divergence = complete.iter().map(|g| g.2).max_by(f64::total_cmp);
            let ch = common.field_hash();
            agreeing = Some(hashes.values().filter(|&&x| x == ch).count());
        }
        if let Some(e) = mean_error(&errors) {
            last_error = Some(e);
        }
        // Ownership: conflicts among live claims; lost agents' tiles still without a live owner.
        for (a, l) in lost.iter().enumerate() {
            if let (Some((t, _)), Some(tiles)) = (l, claims.get(&(a as u32))) {
                if !tiles.is_empty() && !reassignments.iter().any(|r| r.agent == a as u32) {
                    reassignments.push(Reassignment {
                        agent: a as u32,
                        lost_at: *t,
                        tiles: tiles.len(),
                        reassigned_at: None,
                    });
                }
            }
        }
        let live_claims: Vec<(u32, Vec<u32>)> = claims
            .iter()
            .filter(|(a, _)| live.contains(a))
            .map(|(&a, t)| (a, t.clone()))
            .collect();
        // Tiles are negotiated within a kind: a conflict is two live agents of one kind claiming
        // the same tile.
        let now = claim_tracker.record(
            tick,
            live_claims
                .iter()
                .map(|(a, t)| (scenario.agents[*a as usize].kind, *a, t.as_slice())),
        );
        let duplicated = duplicates.end_tick();
        let mut orphans = 0;
        for r in reassignments.iter_mut() {
            let tiles = claims.get(&r.agent).cloned().unwrap_or_default();
            let left = crate::ownership::orphans(&tiles, &live_claims, &live);
            orphans += left;
            if left == 0 && r.reassigned_at.is_none() {
                r.reassigned_at = Some(tick);
            }
        }
        let marked = marked_at.iter().filter(|m| m.is_some()).count();
        progress.moved(tick, &pos, &marked_at);
        timeline.push(TimelineRow {
            conflicts: now.conflicts,
            handovers: now.handovers,
            duplicated,
            orphans,
            tick,
            kl: last_error.map(|e| e.kl),
            rmse: last_error.map(|e| e.rmse),
            coverage: covered_count as f64 / (w * h) as f64,
            targets_marked: marked,
            sent: column(&counters, 0),
            delivered: column(&counters, 1),
            dropped: column(&counters, 2),
            repair_bytes: column(&counters, 3),
            divergence,
            agreeing,
            live: live.len(),
        });
        if let Some(row) = timeline.last() {
            progress.frame(&Frame {
                tick,
                positions: &pos,
                marks: &marks,
                marked_at: &marked_at,
                counters: &counters,
                dropped: &dropped,
                live: &live,
                claims: &claims,
                row,
                common: reference.as_ref().map(|predicted| Common {
                    belief: &common,
                    predicted,
                    agents: &complete,
                }),
            });
        }
        progress.tick(tick, marked);
        let found = marked == marked_at.len() && cfg.runtime.stop == StopRule::Found;
        if found || live.is_empty() {
            break;
        }
    }
    let wall_seconds = start.elapsed().as_secs_f64();

    // Stop: collect final reports and the sampled agents' final maps.
    let stop = wire::encode(&Control::Stop {
        version: wire::VERSION,
        peers_sent: peers_sent(&counters, supervisor.reorders_peers()),
    })?;
    for &a in &live {
        controls[a as usize].publish(&stop)?;
    }
    let mut waiting: BTreeSet<u32> = live.clone();
    let mut assemblies: BTreeMap<u32, Assembly> = BTreeMap::new();
    let stop_deadline = tokio::time::Instant::now() + deadline.max(Duration::from_secs(5));
    // Agents whose process ended, and until when their final report is still awaited.
    let grace = supervisor.final_grace();
    let mut gone: BTreeMap<u32, tokio::time::Instant> = BTreeMap::new();
    while !waiting.is_empty() {
        actions.drain(&mut |m| match admit(m, &mut refused) {
            Some(Action::Final { agent, mut report, .. }) if waiting.remove(&agent) => {
                // A learned-weights report that is unbounded or not finite is dropped, not trusted.
                if report.learned.as_ref().is_some_and(|l| !l.is_valid()) {
                    report.learned = None;
                }
                // More ticks in its region than it acted, or more acted than the run lasted, is not
                // a count: none is kept.
                if report.ticks_in_region > report.ticks_acted || report.ticks_acted > ticks.saturating_add(1) {
                    report.ticks_in_region = 0;
                    report.ticks_acted = 0;
                }
                finals[agent as usize] = Some(*report);
            }
            Some(Action::MapRows {
                agent,
                tick: u64::MAX,
                rows,
                mean,
                var,
                responsible,
                precision,
                ..
            }) if waiting.contains(&agent) && sampled.contains(&agent) => {
                assemblies.entry(agent).or_default().add(
                    w,
                    h,
                    Part {
                        rows,
                        mean: &mean,
                        var: &var,
                        responsible: &responsible,
                        precision: &precision,
                    },
                );
            }
            _ => {}
        })?;
        actions.take_rejected().count_into(&mut refused);
        let now = tokio::time::Instant::now();
        gone.retain(|d, until| {
            if *until <= now {
                waiting.remove(d);
            }
            *until > now && waiting.contains(d)
        });
        if waiting.is_empty() {
            break;
        }
        let next_gone = gone.values().min().copied().unwrap_or(stop_deadline);
        tokio::select! {
            r = actions.readable() => r?,
            Some(d) = deaths.recv() => { gone.insert(d, tokio::time::Instant::now() + grace); }
            _ = tokio::time::sleep_until(next_gone), if next_gone < stop_deadline => {}
            _ = tokio::time::sleep_until(stop_deadline) => {
                tracing::warn!(agents = ?waiting, "no final report before the deadline");
                break;
            }
        }
    }
    for (a, s) in assemblies {
        if let (true, Some(mean), Some(var), Some(responsible), Some(precision)) = (
            s.rows == h,
            Grid::from_vec(w, h, s.mean),
            Grid::from_vec(w, h, s.var),
            Grid::from_vec(w, h, s.responsible),
            Grid::from_vec(w, h, s.precision),
        ) {
            maps.insert(
                a,
                AgentMaps {
                    mean,
                    var,
                    responsible,
                    precision,
                },
            );
        }
    }
    let final_error = if maps.is_empty() {
        last_error
    } else {
        let errs: Vec<MapError> = maps.values().map(|m| map_error(&world.field, &m.mean)).collect();
        mean_error(&errs)
    };
    Ok(RunRecord {
        scenario: scenario.clone(),
        world,
        ticks,
        marked_at,
        false_marks,
        false_marked,
        trajectories,
        distance,
        lost,
        timeline,
        finals,
        maps,
        final_error,
        covered,
        common,
        claims,
        reassignments,
        claim_stats: claim_tracker.finish(ticks),
        duplicated: duplicates.fraction(),
        looks_under_canopy: canopy_looks
            .iter()
            .map(|&(all, under)| if all == 0 { 0.0 } else { under as f64 / all as f64 })
            .collect(),
        wall_seconds,
        startup_seconds,
        refused,
    })
}

#[cfg(test)]
mod tests;
