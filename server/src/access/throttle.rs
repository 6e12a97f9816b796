//! Failed sign-ins slow down guessing: per name and per client address,
//! after [`FREE_FAILURES`] failures each further one doubles the wait
//! before the next try (1 s, 2 s, … up to [`MAX_WAIT`]). A success clears
//! the name's count; failures are forgotten after [`FORGET_AFTER`] quiet.
//!
//! A name's wait holds everywhere but at the addresses that name signed in
//! from before: whoever guesses at a name cannot lock its owner out of the
//! owner's usual machines, and rotating addresses gains a guesser nothing.
//! IPv6 addresses count by their /64 (one host holds a whole prefix).

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Failures allowed before any wait.
pub const FREE_FAILURES: u32 = 5;
/// The longest wait.
pub const MAX_WAIT: Duration = Duration::from_secs(15 * 60);
/// A key without failures for this long starts afresh.
pub const FORGET_AFTER: Duration = Duration::from_secs(60 * 60);
/// Keys tracked at most (the quietest go first).
const MAX_KEYS: usize = 100_000;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Key {
    Name(String),
    Address(IpAddr),
}

struct Record {
    failures: u32,
    last: Instant,
    blocked_until: Option<Instant>,
}

/// A name's sign-ins are remembered per address this long…
pub const KNOWN_FOR: Duration = Duration::from_secs(30 * 86_400);

#[derive(Default)]
pub struct SignInThrottle {
    keys: Mutex<HashMap<Key, Record>>,
    /// (name, address) pairs that signed in, and when last.
    known: Mutex<HashMap<(String, IpAddr), Instant>>,
}

fn keys(name: &str, address: Option<IpAddr>) -> Vec<Key> {
    let mut k = vec![Key::Name(name.to_lowercase())];
    k.extend(address.map(|a| Key::Address(prefix(a))));
    k
}

/// An address as the throttle counts it: IPv4 whole, IPv6 by its /64.
pub fn prefix(a: IpAddr) -> IpAddr {
    match a {
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => IpAddr::V6(std::net::Ipv6Addr::from(u128::from(v6) & !((1u128 << 64) - 1))),
        },
        v4 => v4,
    }
}

impl SignInThrottle {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Key, Record>> {
        self.keys.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// How long the caller must wait before trying `name` from `address`
    /// (`None`: try now).
    pub fn wait(&self, name: &str, address: Option<IpAddr>) -> Option<Duration> {
        let now = Instant::now();
        let map = self.lock();
        // Where the name signed in before, its wait does not hold.
        let known = address.is_some_and(|a| {
            self.known
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .get(&(name.to_lowercase(), prefix(a)))
                .is_some_and(|at| now.duration_since(*at) < KNOWN_FOR)
        });
        keys(name, address)
            .iter()
            .filter(|k| matches!(k, Key::Address(_)) || !known)
            .filter_map(|k| map.get(k)?.blocked_until)
            .filter(|until| *until > now)
            .map(|until| until - now)
            .max()
    }

    /// Counts a failure; the wait it now imposes, if any.
    pub fn failed(&self, name: &str, address: Option<IpAddr>) -> Option<Duration> {
        let now = Instant::now();
        let mut map = self.lock();
        if map.len() >= MAX_KEYS {
            map.retain(|_, r| now.duration_since(r.last) < FORGET_AFTER);
            if map.len() >= MAX_KEYS
                && let Some(k) = map.iter().min_by_key(|(_, r)| r.last).map(|(k, _)| k.clone())
            {
                map.remove(&k);
            }
        }
        let mut longest = None;
        for k in keys(name, address) {
            let r = map.entry(k).or_insert(Record {
                failures: 0,
                last: now,
                blocked_until: None,
            });
            if now.duration_since(r.last) >= FORGET_AFTER {
                r.failures = 0;
            }
            r.failures += 1;
            r.last = now;
            if r.failures > FREE_FAILURES {
                let wait = Duration::from_secs(1u64 << (r.failures - FREE_FAILURES - 1).min(20)).min(MAX_WAIT);
                r.blocked_until = Some(now + wait);
                longest = longest.max(Some(wait));
            }
        }
        longest
    }

    /// A success: remembered for the name at this address (the counts
    /// stay: a guesser elsewhere gains nothing from the owner's sign-in).
    pub fn succeeded(&self, name: &str, address: Option<IpAddr>) {
        let Some(a) = address else { return };
        let now = Instant::now();
        let mut known = self.known.lock().unwrap_or_else(|e| e.into_inner());
        if known.len() >= MAX_KEYS {
            known.retain(|_, at| now.duration_since(*at) < KNOWN_FOR);
            if known.len() >= MAX_KEYS
                && let Some(k) = known.iter().min_by_key(|(_, at)| **at).map(|(k, _)| k.clone())
            {
                known.remove(&k);
            }
        }
        known.insert((name.to_lowercase(), prefix(a)), now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_begin_after_the_free_failures_and_double() {
        let t = SignInThrottle::default();
        let a: IpAddr = "10.0.0.7".parse().unwrap();
        let home: IpAddr = "10.0.0.8".parse().unwrap();
        let fresh: IpAddr = "10.0.0.9".parse().unwrap();
        // Ada signed in from home before.
        t.succeeded("ada", Some(home));
        for _ in 0..FREE_FAILURES {
            assert_eq!(t.failed("ada", Some(a)), None);
        }
        assert_eq!(t.wait("ada", Some(a)), None);
        assert_eq!(t.failed("ada", Some(a)), Some(Duration::from_secs(1)));
        assert_eq!(t.failed("ada", Some(a)), Some(Duration::from_secs(2)));
        assert!(t.wait("ADA", None).is_some(), "names are throttled whatever their case");
        assert!(
            t.wait("bob", Some(a)).is_some(),
            "the address is throttled for any name"
        );
        assert!(t.wait("bob", Some(fresh)).is_none());
        // A fresh address gains a guesser nothing; ada's home is not locked out.
        assert!(t.wait("ada", Some(fresh)).is_some());
        assert!(t.wait("ada", Some(home)).is_none());
        // IPv6 counts by /64.
        let v6a: IpAddr = "2001:db8:1:2::1".parse().unwrap();
        let v6b: IpAddr = "2001:db8:1:2::ffff".parse().unwrap();
        for _ in 0..=FREE_FAILURES {
            t.failed("cy", Some(v6a));
        }
        assert!(t.wait("dee", Some(v6b)).is_some(), "the same /64");
        assert!(t.wait("dee", Some("2001:db8:1:3::1".parse().unwrap())).is_none());
    }
}
