//! A host's bridge: the run's topics between the host's iceoryx2 services and zenoh.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future as _;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use super::{host_network, linked_peers, live_key, watch_tokens, Tokens};
use crate::config::Scenario;
use crate::runtime::child::BridgeArgs;
use crate::runtime::processes::Shutdown;
use crate::runtime::{tasks, RunError};
use crate::transport::auth::RunKey;
use crate::transport::ipc::{self, IpcEndpoint};
use crate::transport::zenoh::{self as zn, SessionSettings, ZenohEndpoint, ZenohNetwork};
use crate::transport::{Endpoint, Member, Network, Origin, Rejected, Topic, TransportError, WORLD};

/// What the bridge refused, over all its directions.
type Refused = Arc<Mutex<Rejected>>;

fn add(refused: &Refused, r: Rejected) {
    if r != Rejected::default() {
        let mut t = refused.lock().unwrap_or_else(PoisonError::into_inner);
        t.unauthenticated += r.unauthenticated;
        t.replayed += r.replayed;
        t.evicted += r.evicted;
    }
}

/// Forward verified frames from the host (iceoryx2) to zenoh: only those its own agents sealed.
async fn ipc_to_zenoh(
    mut from: IpcEndpoint,
    mut to: ZenohEndpoint,
    local: BTreeSet<Origin>,
    refused: Refused,
) -> Result<(), TransportError> {
    loop {
        from.readable().await?;
        let mut failed = None;
        from.drain_frames(&mut |origin, _, frame| {
            // Frames of other hosts' agents are this bridge's own, published into the host.
            if local.contains(&origin) {
                if let Err(e) = to.publish_frame(frame) {
                    failed = Some(e);
                }
            }
        })?;
        add(&refused, from.take_rejected());
        if let Some(e) = failed {
            tracing::debug!("forwarding to zenoh: {e}");
        }
    }
}

/// Forward verified frames from zenoh into the host: each origin by its own publisher; frames of
/// any other origin are dropped.
async fn zenoh_to_ipc(
    mut from: ZenohEndpoint,
    mut to: BTreeMap<Origin, IpcEndpoint>,
    refused: Refused,
) -> Result<(), TransportError> {
    let mut strays = 0u64;
    loop {
        from.readable().await?;
        let mut failed = None;
        from.drain_frames(&mut |origin, _, frame| match to.get_mut(&origin) {
            Some(p) => {
                if let Err(e) = p.publish_frame(frame) {
                    failed = Some(e);
                }
            }
            None => strays += 1,
        })?;
        let mut r = from.take_rejected();
        // A verified frame from a member that does not publish on this topic into this host.
        r.unauthenticated += std::mem::take(&mut strays);
        add(&refused, r);
        if let Some(e) = failed {
            tracing::debug!("forwarding into the host: {e}");
        }
    }
}

/// The bridge of host `args.host`: runs until SIGTERM or SIGINT, until the launcher dies when it
/// started the bridge, or (with `linger_ms`) once it has had no link to the world that long.
///
/// Must be called within a multi-threaded tokio runtime.
pub async fn bridge_main(args: BridgeArgs, key: RunKey, scenario: Scenario) -> Result<(), RunError> {
    // Die with the launcher, as its agents do.
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag on this process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
    let n = scenario.team_size();
    let host = &args.host;
    if let Some(a) = args.agents.iter().find(|&&a| a as usize >= n) {
        return Err(RunError::Launch(format!(
            "bridge {host}: agent {a} is not in a team of {n}"
        )));
    }
    let mut shutdown = Shutdown::install()?;
    let run_id = &args.run_id;
    let domain = ipc::host_domain(run_id, host);
    // What a crashed bridge of this run and host left behind.
    let _ = ipc::cleanup_dead_nodes_of_run(&domain);
    let _ = ipc::remove_run_services(&domain);
    let _ = ipc::raise_fd_limit();
    let ipc_net = host_network(run_id, host, &scenario, key.clone())?;
    let local: BTreeSet<u32> = args.agents.iter().copied().collect();
    let topics = [Topic::Peers, Topic::Actions]
        .into_iter()
        .chain(local.iter().map(|&i| Topic::Control(i)));
    let services = ipc_net.create_topics(topics)?;
    let local_origins: BTreeSet<Origin> = local.iter().map(|&a| Member::Agent(a).origin()).collect();

    let session = zn::open_session(&SessionSettings {
        listen: vec![args.listen.clone()],
        connect: args.connect.clone(),
        lease_ms: args.lease_ms,
        max_message: tasks::sizing(&scenario).max_message,
    })
    .await
    .map_err(|e| RunError::Launch(format!("bridge {host}: listen {:?}: {e}", args.listen)))?;
    let z = ZenohNetwork::new(session.clone(), run_id, tasks::sizing(&scenario), key)?;

    let refused: Refused = Arc::default();
    let mut forwarders = Vec::new();
    let peers_in = ipc_net.endpoint(Member::World, None, Some(Topic::Peers))?;
    let peers_out = z.endpoint(Member::World, Some(Topic::Peers), None)?;
    forwarders.push(tokio::spawn(ipc_to_zenoh(
        peers_in,
        peers_out,
        local_origins.clone(),
        refused.clone(),
    )));
    let actions_in = ipc_net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let actions_out = z.endpoint(Member::World, Some(Topic::Actions), None)?;
    forwarders.push(tokio::spawn(ipc_to_zenoh(
        actions_in,
        actions_out,
        local_origins.clone(),
        refused.clone(),
    )));
    let mut proxies = BTreeMap::new();
    for j in (0..n as u32).filter(|j| !local.contains(j)) {
        let m = Member::Agent(j);
        proxies.insert(m.origin(), ipc_net.endpoint(m, Some(Topic::Peers), None)?);
    }
    let remote_peers = z.endpoint_skipping(Member::World, None, Some(Topic::Peers), local_origins)?;
    forwarders.push(tokio::spawn(zenoh_to_ipc(remote_peers, proxies, refused.clone())));
    for &i in &local {
        let from = z.endpoint(Member::World, None, Some(Topic::Control(i)))?;
        let to = ipc_net.endpoint(Member::World, Some(Topic::Control(i)), None)?;
        forwarders.push(tokio::spawn(zenoh_to_ipc(
            from,
            BTreeMap::from([(WORLD, to)]),
            refused.clone(),
        )));
    }

    // Up once subscribed; ready once linked to the world and every other host that is up.
    let zid = session.zid().to_string();
    let (_watch, mut events) = watch_tokens(&session, run_id).await?;
    let declare = |what: String| {
        let session = session.clone();
        async move {
            session
                .liveliness()
                .declare_token(live_key(run_id, &format!("{what}/{zid}", zid = session.zid())))
                .await
                .map_err(|e| TransportError::backend("declare zenoh liveliness token", e))
        }
    };
    let _up = declare(format!("up/{host}")).await?;
    let mut tokens = Tokens::new(run_id);
    let mut ready = None;
    let mut world_zid: Option<String> = None;
    let mut last_linked = BTreeSet::new();
    let mut world_seen = tokio::time::Instant::now();
    let linger = args.linger_ms.map(Duration::from_millis);
    tracing::debug!(%host, %zid, "bridge up");
    let outcome = loop {
        if ready.is_none() {
            let linked = linked_peers(&session).await;
            let wanted = std::iter::once("world".to_owned()).chain(args.others.iter().map(|o| format!("up/{o}")));
            let all = wanted
                .into_iter()
                .all(|w| tokens.zid(&w).is_some_and(|z| linked.contains(z)));
            if all {
                world_zid = tokens.zid("world").map(str::to_owned);
                world_seen = tokio::time::Instant::now();
                ready = Some(declare(format!("ready/{host}")).await?);
                tracing::debug!(%host, "bridge ready");
            }
        }
        let poll = if ready.is_none() {
            Duration::from_millis(50)
        } else {
            Duration::from_millis(500)
        };
        // With --linger-ms, the world is gone when this bridge has had no link to it that long
        // (its liveliness token alone is no proof: zenoh may withdraw a copy of it that came by
        // another host).
        if let (Some(_), Some(world), Some(linger)) = (&ready, &world_zid, linger) {
            let linked = linked_peers(&session).await;
            if linked != last_linked {
                tracing::debug!(%host, ?linked, "linked peers changed");
                last_linked = linked.clone();
            }
            if linked.contains(world) {
                world_seen = tokio::time::Instant::now();
            } else if world_seen.elapsed() > linger {
                tracing::info!(%host, "no link to the world for --linger-ms; the bridge stops");
                break Ok(());
            }
        }
        tokio::select! {
            Some(ev) = events.recv() => tokens.take(ev),
            _ = tokio::time::sleep(poll) => {}
            _ = shutdown.recv() => break Ok(()),
            finished = futures_first(&mut forwarders) => {
                break Err(RunError::Launch(format!("bridge {host}: a forwarder stopped: {finished}")));
            }
        }
    };
    for f in &forwarders {
        f.abort();
    }
    for f in forwarders {
        let _ = f.await;
    }
    let r = *refused.lock().unwrap_or_else(PoisonError::into_inner);
    if r != Rejected::default() {
        tracing::info!(
            %host,
            unauthenticated = r.unauthenticated,
            replayed = r.replayed,
            evicted = r.evicted,
            "bridge dropped frames"
        );
    }
    drop(ready);
    drop(_up);
    drop(services);
    drop(ipc_net);
    let _ = session.close().await;
    let _ = ipc::remove_run_services(&domain);
    outcome
}

/// The first of `tasks` to finish, as a line.
async fn futures_first(tasks: &mut [tokio::task::JoinHandle<Result<(), TransportError>>]) -> String {
    std::future::poll_fn(|cx| {
        for t in tasks.iter_mut() {
            if let std::task::Poll::Ready(r) = std::pin::Pin::new(t).poll(cx) {
                return std::task::Poll::Ready(match r {
                    Ok(Ok(())) => "ended".to_owned(),
                    Ok(Err(e)) => e.to_string(),
                    Err(e) => e.to_string(),
                });
            }
        }
        std::task::Poll::Pending
    })
    .await
}
