//! One listener's open connections: admission at the cap (shedding the
//! oldest unauthenticated one), the timeouts, and the counters.

use crate::sync::lock;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::Waker;
use std::time::{Duration, Instant};

/// What one listener has seen since start (`/api/status` → `connections`).
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct ListenerStats {
    /// `console`, `estop` or `unix`.
    pub listener: String,
    /// Connections it holds at most.
    pub cap: usize,
    pub open: usize,
    pub accepted: u64,
    /// Closed at the cap to make room for a newer connection (the oldest
    /// that had not authenticated).
    pub shed: u64,
    /// Closed at once: the cap was reached and every open connection had
    /// authenticated or had a request in flight.
    pub refused: u64,
    /// Closed for not sending a complete request head (or finishing a TLS
    /// handshake) in time.
    pub head_timeouts: u64,
    /// Keep-alive connections closed after their idle time.
    pub idle_closed: u64,
}

/// One open connection, as its stream, its service and the reaper see it.
pub struct ConnState {
    id: u64,
    opened: Instant,
    authenticated: AtomicBool,
    upgraded: AtomicBool,
    /// It has sent something: not merely an idle socket.
    spoke: AtomicBool,
    requests: AtomicU64,
    in_flight: AtomicUsize,
    /// Since the registry's epoch (ms): when the last request ended.
    idle_since_ms: AtomicU64,
    closed: AtomicBool,
    /// The read and the write side's wakers, woken by [`ConnState::close`].
    wakers: Mutex<[Option<Waker>; 2]>,
}

impl ConnState {
    pub(super) fn is_closed(&self) -> bool {
        self.closed.load(Ordering::Acquire)
    }

    /// Remembers who to wake when the connection is closed from outside.
    pub(super) fn park(&self, side: usize, waker: &Waker) {
        let mut w = lock(&self.wakers);
        match &mut w[side] {
            Some(old) if old.will_wake(waker) => {}
            slot => *slot = Some(waker.clone()),
        }
    }

    /// Closes the connection: its stream fails its next poll, and a task
    /// waiting on it is woken to see that.
    fn close(&self) {
        self.closed.store(true, Ordering::Release);
        let wakers = std::mem::take(&mut *lock(&self.wakers));
        for w in wakers.into_iter().flatten() {
            w.wake();
        }
    }

    pub(super) fn request_started(&self) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        self.in_flight.fetch_add(1, Ordering::AcqRel);
    }

    pub(super) fn request_ended(&self, now_ms: u64) {
        self.idle_since_ms.store(now_ms, Ordering::Relaxed);
        self.in_flight.fetch_sub(1, Ordering::AcqRel);
    }

    pub(super) fn upgraded(&self) {
        self.upgraded.store(true, Ordering::Release);
        self.authenticated.store(true, Ordering::Release);
    }

    pub(super) fn spoke(&self) {
        if !self.spoke.load(Ordering::Relaxed) {
            self.spoke.store(true, Ordering::Relaxed);
        }
    }

    /// Whether shedding may close it, and how readily (lower first): a
    /// socket that never sent a byte, then one with no complete request
    /// (slow), then an unauthenticated keep-alive. Never one that
    /// authenticated, became a WebSocket, or has a request in flight (a
    /// stop is in flight before its handler checks the token).
    fn shed_rank(&self) -> Option<u8> {
        if self.authenticated.load(Ordering::Acquire)
            || self.upgraded.load(Ordering::Acquire)
            || self.is_closed()
            || self.in_flight.load(Ordering::Acquire) > 0
        {
            return None;
        }
        Some(if !self.spoke.load(Ordering::Relaxed) {
            0
        } else if self.requests.load(Ordering::Relaxed) == 0 {
            1
        } else {
            2
        })
    }
}

/// A request's handle on its connection (a request extension): a request
/// that authenticates marks its connection, which shedding then spares.
#[derive(Clone)]
pub struct Conn(pub(super) Arc<ConnState>);

impl Conn {
    pub fn authenticated(&self) {
        self.0.authenticated.store(true, Ordering::Release);
    }
}

/// One listener's connections.
pub struct Connections {
    name: &'static str,
    cap: usize,
    epoch: Instant,
    next_id: AtomicU64,
    /// By id: the oldest first.
    open: Mutex<BTreeMap<u64, Arc<ConnState>>>,
    accepted: AtomicU64,
    shed: AtomicU64,
    refused: AtomicU64,
    head_timeouts: AtomicU64,
    idle_closed: AtomicU64,
    /// Since the epoch (ms): when the last warning went to the log.
    warned_ms: AtomicU64,
    /// Its reaper runs (one per registry, on the runtime that started it).
    reaping: AtomicBool,
}

impl Connections {
    pub fn new(name: &'static str, cap: usize) -> Arc<Connections> {
        Arc::new(Connections {
            name,
            cap: cap.max(1),
            epoch: Instant::now(),
            next_id: AtomicU64::new(1),
            open: Mutex::new(BTreeMap::new()),
            accepted: AtomicU64::new(0),
            shed: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            head_timeouts: AtomicU64::new(0),
            idle_closed: AtomicU64::new(0),
            warned_ms: AtomicU64::new(u64::MAX),
            reaping: AtomicBool::new(false),
        })
    }

    pub fn cap(&self) -> usize {
        self.cap
    }

    pub(super) fn now_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64
    }

    /// Registers a new connection. At the cap the oldest connection that
    /// has not authenticated is closed to make room; when every one has,
    /// the new one is refused (`None`).
    pub(super) fn admit(&self) -> Option<Arc<ConnState>> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let state = Arc::new(ConnState {
            id,
            opened: Instant::now(),
            authenticated: AtomicBool::new(false),
            upgraded: AtomicBool::new(false),
            spoke: AtomicBool::new(false),
            requests: AtomicU64::new(0),
            in_flight: AtomicUsize::new(0),
            idle_since_ms: AtomicU64::new(self.now_ms()),
            closed: AtomicBool::new(false),
            wakers: Mutex::new([None, None]),
        });
        let shed = {
            let mut open = lock(&self.open);
            // Closed ones still count until their stream is dropped: the
            // descriptor is only free then.
            let shed = if open.len() >= self.cap {
                // The oldest of the most readily shed kind.
                let mut victim: Option<(u8, &Arc<ConnState>)> = None;
                for c in open.values() {
                    match (c.shed_rank(), victim) {
                        (Some(0), _) => {
                            victim = Some((0, c));
                            break;
                        }
                        (Some(r), Some((best, _))) if r < best => victim = Some((r, c)),
                        (Some(r), None) => victim = Some((r, c)),
                        _ => {}
                    }
                }
                match victim.map(|(_, c)| c) {
                    Some(victim) => {
                        victim.close();
                        true
                    }
                    None => {
                        drop(open);
                        self.refused.fetch_add(1, Ordering::Relaxed);
                        self.warn("refused a connection: at the cap, every open one authenticated or busy");
                        return None;
                    }
                }
            } else {
                false
            };
            open.insert(id, state.clone());
            shed
        };
        self.accepted.fetch_add(1, Ordering::Relaxed);
        if shed {
            self.shed.fetch_add(1, Ordering::Relaxed);
            self.warn("shed the oldest unauthenticated connection: at the cap");
        }
        Some(state)
    }

    /// Its stream is gone: the descriptor is free.
    pub(super) fn remove(&self, state: &ConnState) {
        lock(&self.open).remove(&state.id);
    }

    /// Starts the reaper on the current runtime, unless it runs already:
    /// [`Connections::reap`] four times a second, for as long as the process.
    pub fn start_reaper(self: &Arc<Self>, limits: super::ConnectionLimits) {
        if self.reaping.swap(true, Ordering::AcqRel) {
            return;
        }
        let conns = self.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(250));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                conns.reap(limits.request_head_timeout(), limits.keep_alive_idle());
            }
        });
    }

    /// Closes the connections that overstayed: no complete first request
    /// head within `head`, or no request for `idle` (WebSockets are spared).
    pub fn reap(&self, head: Duration, idle: Duration) {
        let now_ms = self.now_ms();
        let idle_ms = idle.as_millis() as u64;
        let (mut heads, mut idles) = (0, 0);
        // Under the table's lock (closing takes only each connection's own);
        // it is released before the warning reads the counts.
        for c in lock(&self.open).values() {
            if c.is_closed() || c.upgraded.load(Ordering::Acquire) || c.in_flight.load(Ordering::Acquire) > 0 {
                continue;
            }
            if c.requests.load(Ordering::Relaxed) == 0 {
                if c.opened.elapsed() > head {
                    c.close();
                    heads += 1;
                }
            } else if now_ms.saturating_sub(c.idle_since_ms.load(Ordering::Relaxed)) > idle_ms {
                c.close();
                idles += 1;
            }
        }
        if heads > 0 {
            self.head_timeouts.fetch_add(heads, Ordering::Relaxed);
            self.warn("closed connections that sent no complete request head in time");
        }
        self.idle_closed.fetch_add(idles, Ordering::Relaxed);
    }

    /// Warns at most once a second, with the counters.
    fn warn(&self, what: &str) {
        let now = self.now_ms();
        let last = self.warned_ms.load(Ordering::Relaxed);
        if last != u64::MAX && now.saturating_sub(last) < 1000 {
            return;
        }
        if self
            .warned_ms
            .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
            .is_ok()
        {
            let s = self.stats();
            tracing::warn!(
                listener = self.name,
                open = s.open,
                cap = s.cap,
                shed = s.shed,
                refused = s.refused,
                head_timeouts = s.head_timeouts,
                "{what}"
            );
        }
    }

    pub fn stats(&self) -> ListenerStats {
        ListenerStats {
            listener: self.name.to_string(),
            cap: self.cap,
            open: lock(&self.open).len(),
            accepted: self.accepted.load(Ordering::Relaxed),
            shed: self.shed.load(Ordering::Relaxed),
            refused: self.refused.load(Ordering::Relaxed),
            head_timeouts: self.head_timeouts.load(Ordering::Relaxed),
            idle_closed: self.idle_closed.load(Ordering::Relaxed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_the_cap_the_oldest_unauthenticated_connection_is_shed() {
        let c = Connections::new("test", 3);
        let a = c.admit().unwrap();
        Conn(a.clone()).authenticated();
        let b = c.admit().unwrap();
        let d = c.admit().unwrap();
        d.spoke();
        let e = c.admit().unwrap();
        assert!(!a.is_closed(), "authenticated: spared");
        assert!(b.is_closed(), "the oldest unauthenticated one");
        assert!(!d.is_closed() && !e.is_closed());
        assert_eq!(c.stats().shed, 1);
        // The shed one's descriptor is free once its stream drops.
        c.remove(&b);
        assert_eq!(c.stats().open, 3);
        // A request in flight is spared: d (which spoke) goes.
        e.request_started();
        let f = c.admit().unwrap();
        assert!(d.is_closed() && !e.is_closed() && !f.is_closed());
        c.remove(&d);
        // A silent socket goes before an older one that spoke.
        e.request_ended(c.now_ms());
        e.spoke();
        let g = c.admit().unwrap();
        assert!(f.is_closed(), "the silent one, though newer than e");
        assert!(!g.is_closed() && !e.is_closed());
    }

    #[test]
    fn when_everyone_authenticated_a_new_connection_is_refused() {
        let c = Connections::new("test", 2);
        for _ in 0..2 {
            Conn(c.admit().unwrap()).authenticated();
        }
        assert!(c.admit().is_none());
        assert_eq!(c.stats().refused, 1);
    }

    #[test]
    fn silent_and_idle_connections_are_reaped_websockets_are_not() {
        let c = Connections::new("test", 10);
        let silent = c.admit().unwrap();
        let socket = c.admit().unwrap();
        socket.request_started();
        socket.upgraded();
        let busy = c.admit().unwrap();
        busy.request_started();
        let kept = c.admit().unwrap();
        kept.request_started();
        kept.request_ended(c.now_ms());
        std::thread::sleep(Duration::from_millis(30));
        c.reap(Duration::from_millis(10), Duration::from_secs(60));
        assert!(silent.is_closed());
        assert!(!socket.is_closed() && !busy.is_closed() && !kept.is_closed());
        c.reap(Duration::from_millis(10), Duration::from_millis(10));
        assert!(kept.is_closed(), "idle keep-alive");
        assert!(!socket.is_closed() && !busy.is_closed());
        let s = c.stats();
        assert_eq!((s.head_timeouts, s.idle_closed), (1, 1));
    }
}
