//! Unit tests of the iceoryx2 transport: limits, membership, sequences, service creation.

use super::*;

#[test]
fn prefix_is_stable_and_short() {
    let p = run_prefix("some-run");
    assert_eq!(p, run_prefix("some-run"));
    assert_ne!(p, run_prefix("other-run"));
    assert!(p.starts_with(PREFIX_START) && p.ends_with('_'));
    assert_eq!(p.len(), PREFIX_START.len() + 17);
}

#[test]
fn limits_stay_small_for_large_teams() {
    let l = IpcLimits::from_sizing(&Sizing {
        agents: 256,
        max_message: 16 * 1024,
        per_publisher_backlog: 8,
    });
    assert_eq!(l.ports, 264);
    assert_eq!(l.pool_samples, 8 + 2 + 32 + 2);
    // Whole team under 200 MiB of data segments.
    assert!(256 * l.publisher_segment_bytes() < 200 << 20);
}

fn tiny() -> Sizing {
    Sizing {
        agents: 2,
        max_message: 64,
        per_publisher_backlog: 8,
    }
}

fn drain(ep: &mut IpcEndpoint) -> Vec<(Origin, Vec<u8>)> {
    let mut got = Vec::new();
    ep.drain(&mut |m| got.push((m.origin, m.bytes.to_vec())))
        .expect("drain");
    got
}

#[test]
fn a_member_is_received_as_itself_and_a_stranger_not_at_all() -> Result<(), TransportError> {
    let run = format!("unit-auth-{}", std::process::id());
    let key = RunKey::from_bytes([1; 32]);
    let net = IpcNetwork::new(&run, tiny(), key.clone())?;
    let mut sub = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let mut a1 = net.endpoint(Member::Agent(1), Some(Topic::Actions), None)?;
    assert_eq!(a1.origin(), Member::Agent(1).origin());
    a1.publish(b"from agent 1")?;
    // Another key: a process that knows the run id but not the secret.
    let stranger = IpcNetwork::new(&run, tiny(), RunKey::from_bytes([2; 32]))?;
    let mut s = stranger.endpoint(Member::Agent(0), Some(Topic::Actions), None)?;
    s.publish(b"claims to be agent 0")?;
    s.publish(b"and again")?;
    assert_eq!(
        drain(&mut sub),
        vec![(Member::Agent(1).origin(), b"from agent 1".to_vec())]
    );
    let r = sub.take_rejected();
    assert_eq!((r.unauthenticated, r.replayed, r.evicted), (2, 0, 0));
    assert_eq!(sub.take_rejected(), Rejected::default(), "taken once");
    Ok(())
}

#[test]
fn replays_and_evictions_are_counted() -> Result<(), TransportError> {
    let run = format!("unit-seq-{}", std::process::id());
    let key = RunKey::from_bytes([3; 32]);
    let net = IpcNetwork::new(&run, tiny(), key.clone())?;
    let mut sub = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    // A raw publisher on the service, sending frames sealed with the run's key, as a replay
    // of captured frames would be.
    let topic = key.topic(&Topic::Actions.service_name(&run));
    let guard = net.inner.node.lock().unwrap_or_else(PoisonError::into_inner);
    let node = guard.as_ref().ok_or(TransportError::Closed)?;
    let raw = net
        .open_pubsub(node, Topic::Actions, false)?
        .publisher_builder()
        .initial_max_slice_len(256)
        .create()
        .map_err(|e| TransportError::backend("raw publisher", e))?;
    drop(guard);
    let send = |seq: u64| -> Result<(), TransportError> {
        let f = topic.seal(b"act", Member::Agent(0), seq);
        let sample = raw
            .loan_slice_uninit(f.len())
            .map_err(|e| TransportError::backend("loan", e))?;
        sample
            .write_from_slice(&f)
            .send()
            .map(|_| ())
            .map_err(|e| TransportError::backend("send", e))
    };
    for seq in [1, 1, 2, 6, 3] {
        send(seq)?;
    }
    assert_eq!(drain(&mut sub).len(), 3, "seq 1, 2 and 6 taken in");
    let r = sub.take_rejected();
    assert_eq!((r.unauthenticated, r.replayed, r.evicted), (0, 2, 3));
    Ok(())
}

#[test]
fn a_subscriber_beyond_the_members_is_refused() -> Result<(), TransportError> {
    let run = format!("unit-readers-{}", std::process::id());
    let net = IpcNetwork::new(&run, tiny(), RunKey::from_bytes([4; 32]))?;
    let _world = net.endpoint(Member::World, None, Some(Topic::Control(0)))?;
    assert!(net.endpoint(Member::Agent(1), None, Some(Topic::Control(0))).is_err());
    let _a = net.endpoint(Member::Agent(0), None, Some(Topic::Peers))?;
    let _b = net.endpoint(Member::Agent(1), None, Some(Topic::Peers))?;
    assert!(net.endpoint(Member::Agent(0), None, Some(Topic::Peers)).is_err());
    Ok(())
}

#[test]
fn services_made_by_another_process_are_refused() -> Result<(), TransportError> {
    let run = format!("unit-create-{}", std::process::id());
    let squatter = IpcNetwork::new(&run, tiny(), RunKey::from_bytes([5; 32]))?;
    let _held = squatter.endpoint(Member::Agent(0), Some(Topic::Peers), None)?;
    let launcher = IpcNetwork::new(&run, tiny(), RunKey::from_bytes([6; 32]))?;
    let err = launcher
        .create_services(2)
        .expect_err("the peers service exists already");
    assert!(err.to_string().contains("another process"), "{err}");
    Ok(())
}

#[test]
fn messages_iceoryx2_evicts_from_a_full_queue_are_counted() -> Result<(), TransportError> {
    let run = format!("unit-evict-{}", std::process::id());
    let net = IpcNetwork::new(&run, tiny(), RunKey::from_bytes([8; 32]))?;
    let mut sub = net.endpoint(Member::World, None, Some(Topic::Actions))?;
    let mut p = net.endpoint(Member::Agent(0), Some(Topic::Actions), None)?;
    let buffer = tiny().per_publisher_backlog;
    for i in 0..buffer + 5 {
        p.publish(&[i as u8])?;
    }
    let got = drain(&mut sub);
    assert_eq!(got.len(), buffer, "the queue keeps the newest");
    assert_eq!(got[0].1, vec![5u8]);
    assert_eq!(sub.take_rejected().evicted, 5);
    Ok(())
}
