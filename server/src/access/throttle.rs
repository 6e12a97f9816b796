//! Failed sign-ins slow down guessing: after [`FREE_FAILURES`] failures
//! each further one doubles the wait before the next try (1 s, 2 s, … up
//! to [`MAX_WAIT`]); failures are forgotten after [`FORGET_AFTER`] quiet.
//!
//! What is counted depends on whether the name signed in from the address
//! before (within [`KNOWN_FOR`], remembered across restarts through the
//! journal):
//! - a name at an address it never signed in from counts against the name
//!   (everywhere but at its known addresses: a guesser cannot lock the
//!   owner out of the owner's usual machines, and rotating addresses gains
//!   nothing) and against the address (one host guessing many names);
//! - a name at one of its known addresses counts against that pair only,
//!   and the address's wait does not hold for it: a guesser behind a lab's
//!   NAT does not lock out the colleagues who sign in there every day,
//!   and guessing their names from there is still throttled, per name.
//!
//! IPv6 addresses count by their /64 (one host holds a whole prefix).

use crate::sync::lock;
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
/// A name's sign-in is remembered at its address this long.
pub const KNOWN_FOR: Duration = Duration::from_secs(30 * 86_400);
/// Keys tracked at most, and known pairs at most (the quietest go first).
const MAX_KEYS: usize = 100_000;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Key {
    Name(String),
    Address(IpAddr),
    /// A name at an address it signed in from before.
    Pair(String, IpAddr),
}

struct Record {
    failures: u32,
    last: Instant,
    blocked_until: Option<Instant>,
}

#[derive(Default)]
pub struct SignInThrottle {
    keys: Mutex<HashMap<Key, Record>>,
    /// (name, address) pairs that signed in, and when last.
    known: Mutex<HashMap<(String, IpAddr), Instant>>,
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

/// Makes room for one more entry: the stale first, then the quietest.
fn make_room<K: Clone + Eq + std::hash::Hash, V>(
    map: &mut HashMap<K, V>,
    stale: impl Fn(&V) -> bool,
    age: impl Fn(&V) -> Instant,
) {
    if map.len() < MAX_KEYS {
        return;
    }
    map.retain(|_, v| !stale(v));
    if map.len() >= MAX_KEYS
        && let Some(k) = map.iter().min_by_key(|(_, v)| age(v)).map(|(k, _)| k.clone())
    {
        map.remove(&k);
    }
}

impl SignInThrottle {
    fn known(&self, name: &str, address: Option<IpAddr>, now: Instant) -> Option<IpAddr> {
        let a = prefix(address?);
        lock(&self.known)
            .get(&(name.to_lowercase(), a))
            .is_some_and(|at| now.duration_since(*at) < KNOWN_FOR)
            .then_some(a)
    }

    /// What a try of `name` from `address` counts against.
    fn keys(&self, name: &str, address: Option<IpAddr>, now: Instant) -> Vec<Key> {
        let name = name.to_lowercase();
        match self.known(&name, address, now) {
            Some(a) => vec![Key::Pair(name, a)],
            None => {
                let mut k = vec![Key::Name(name)];
                k.extend(address.map(|a| Key::Address(prefix(a))));
                k
            }
        }
    }

    /// How long the caller must wait before trying `name` from `address`
    /// (`None`: try now).
    pub fn wait(&self, name: &str, address: Option<IpAddr>) -> Option<Duration> {
        let now = Instant::now();
        let keys = self.keys(name, address, now);
        let map = lock(&self.keys);
        keys.iter()
            .filter_map(|k| map.get(k)?.blocked_until)
            .filter(|until| *until > now)
            .map(|until| until - now)
            .max()
    }

    /// Counts a failure; the wait it now imposes, if any.
    pub fn failed(&self, name: &str, address: Option<IpAddr>) -> Option<Duration> {
        let now = Instant::now();
        let keys = self.keys(name, address, now);
        let mut map = lock(&self.keys);
        make_room(&mut map, |r| now.duration_since(r.last) >= FORGET_AFTER, |r| r.last);
        let mut longest = None;
        for k in keys {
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

    /// A success: remembered for the name at this address, and that pair's
    /// count cleared (the name's and the address's stay: a guesser
    /// elsewhere gains nothing from the owner's sign-in).
    pub fn succeeded(&self, name: &str, address: Option<IpAddr>) {
        self.remember(name, address, Instant::now());
        if let Some(a) = address {
            lock(&self.keys).remove(&Key::Pair(name.to_lowercase(), prefix(a)));
        }
    }

    /// A sign-in of `name` from `address` at `at` (a past one, read back
    /// from the journal at start, or one now).
    pub fn remember(&self, name: &str, address: Option<IpAddr>, at: Instant) {
        let Some(a) = address else { return };
        let now = Instant::now();
        let mut known = lock(&self.known);
        make_room(&mut known, |at| now.duration_since(*at) >= KNOWN_FOR, |at| *at);
        let slot = known.entry((name.to_lowercase(), prefix(a))).or_insert(at);
        *slot = (*slot).max(at);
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

    #[test]
    fn a_guesser_behind_a_shared_address_does_not_lock_out_those_known_there() {
        let t = SignInThrottle::default();
        let nat: IpAddr = "192.0.2.1".parse().unwrap();
        t.succeeded("ada", Some(nat));
        // Someone behind the same NAT guesses names.
        for name in ["root", "admin", "ops", "lab", "test", "x", "y", "z"] {
            t.failed(name, Some(nat));
        }
        assert!(
            t.wait("newcomer", Some(nat)).is_some(),
            "unknown names wait at the address"
        );
        assert!(t.wait("ada", Some(nat)).is_none(), "ada signs in there every day");
        // Guessing ada's password from there is throttled all the same…
        for _ in 0..FREE_FAILURES {
            assert_eq!(t.failed("ada", Some(nat)), None);
        }
        assert_eq!(t.failed("ada", Some(nat)), Some(Duration::from_secs(1)));
        assert!(t.wait("ada", Some(nat)).is_some());
        // …without locking ada out of her other known place.
        let home: IpAddr = "198.51.100.4".parse().unwrap();
        t.remember("ada", Some(home), Instant::now() - Duration::from_secs(86_400));
        assert!(t.wait("ada", Some(home)).is_none());
    }

    #[test]
    fn a_sign_in_too_long_ago_is_not_known() {
        let t = SignInThrottle::default();
        let a: IpAddr = "10.1.0.1".parse().unwrap();
        let Some(long_ago) = Instant::now().checked_sub(KNOWN_FOR + Duration::from_secs(1)) else {
            return; // a machine up for less than KNOWN_FOR cannot express it
        };
        t.remember("ada", Some(a), long_ago);
        for _ in 0..=FREE_FAILURES {
            t.failed("bob", Some(a));
        }
        assert!(t.wait("ada", Some(a)).is_some());
    }
}
