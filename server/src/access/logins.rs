//! Browser sign-ins: a random session id in an HttpOnly cookie, a CSRF token
//! the page sends back as a header on writes, an idle timeout and an
//! absolute lifetime. Only SHA-256 hashes of the ids are kept, in memory:
//! a restart signs everyone out (the robot is holding after one anyway).

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::tokens::{Principal, generate_token, sha256_hex};

/// Sign-ins kept at most in all…
pub const MAX_LOGINS: usize = 10_000;
/// …and per person (the oldest goes first).
pub const MAX_LOGINS_PER_USER: usize = 32;

/// How long a sign-in lasts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoginLifetime {
    /// Without a request for this long it ends.
    pub idle: Duration,
    /// It ends this long after sign-in whatever happens.
    pub absolute: Duration,
}

impl Default for LoginLifetime {
    fn default() -> Self {
        LoginLifetime {
            idle: Duration::from_secs(30 * 60),
            absolute: Duration::from_secs(12 * 3600),
        }
    }
}

/// What a cookie stands for.
#[derive(Debug, Clone, PartialEq)]
pub struct Login {
    pub principal: Principal,
    pub csrf: String,
    /// The password generation it was made under.
    pub generation: i64,
    pub started: Instant,
    pub last_seen: Instant,
}

/// A new sign-in: the cookie's value and the CSRF token, each shown once.
#[derive(Debug, Clone)]
pub struct NewLogin {
    pub cookie: String,
    pub csrf: String,
}

pub struct Logins {
    open: Mutex<HashMap<String, Login>>,
    lifetime: LoginLifetime,
}

impl Logins {
    pub fn new(lifetime: LoginLifetime) -> Logins {
        Logins {
            open: Mutex::new(HashMap::new()),
            lifetime,
        }
    }

    pub fn lifetime(&self) -> LoginLifetime {
        self.lifetime
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Login>> {
        self.open.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn live(&self, l: &Login, now: Instant) -> bool {
        now.duration_since(l.last_seen) < self.lifetime.idle && now.duration_since(l.started) < self.lifetime.absolute
    }

    pub fn open(&self, principal: Principal, generation: i64) -> NewLogin {
        let (cookie, csrf) = (generate_token(), generate_token());
        let now = Instant::now();
        let mut open = self.lock();
        open.retain(|_, l| self.live(l, now));
        let mut mine: Vec<(Instant, String)> = open
            .iter()
            .filter(|(_, l)| l.principal.name == principal.name)
            .map(|(k, l)| (l.started, k.clone()))
            .collect();
        mine.sort();
        for (_, k) in mine.iter().take((mine.len() + 1).saturating_sub(MAX_LOGINS_PER_USER)) {
            open.remove(k);
        }
        if open.len() >= MAX_LOGINS
            && let Some(oldest) = open.iter().min_by_key(|(_, l)| l.last_seen).map(|(k, _)| k.clone())
        {
            open.remove(&oldest);
        }
        open.insert(
            sha256_hex(&cookie),
            Login {
                principal,
                csrf: csrf.clone(),
                generation,
                started: now,
                last_seen: now,
            },
        );
        NewLogin { cookie, csrf }
    }

    /// The sign-in behind a cookie, if still live; the request counts as
    /// activity. `valid` says whether its person still exists with the same
    /// role and password generation (otherwise it ends here).
    pub fn check(&self, cookie: &str, valid: impl Fn(&Login) -> bool) -> Option<Login> {
        let key = sha256_hex(cookie);
        let now = Instant::now();
        let mut open = self.lock();
        let l = open.get_mut(&key)?;
        if !self.live(l, now) || !valid(l) {
            open.remove(&key);
            return None;
        }
        l.last_seen = now;
        Some(l.clone())
    }

    /// Whether the sign-in whose cookie hashes to `cookie_sha256` is still
    /// live (an open socket of its page asks now and then, and counts as
    /// activity: the absolute lifetime, a sign-out or a new password end it).
    pub fn still_open(&self, cookie_sha256: &str, valid: impl Fn(&Login) -> bool) -> bool {
        let now = Instant::now();
        let mut open = self.lock();
        let Some(l) = open.get_mut(cookie_sha256) else {
            return false;
        };
        if !self.live(l, now) || !valid(l) {
            open.remove(cookie_sha256);
            return false;
        }
        l.last_seen = now;
        true
    }

    /// Ends one sign-in (sign-out).
    pub fn close(&self, cookie: &str) -> Option<Principal> {
        self.lock().remove(&sha256_hex(cookie)).map(|l| l.principal)
    }

    /// Sign-ins open now (expired ones are not counted).
    pub fn count(&self) -> usize {
        let now = Instant::now();
        self.lock().values().filter(|l| self.live(l, now)).count()
    }
}

/// Compares two secrets in time independent of where they differ.
pub fn same_secret(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::access::Role;

    fn ada() -> Principal {
        Principal {
            name: "ada".into(),
            role: Role::Operator,
        }
    }

    #[test]
    fn a_sign_in_ends_when_idle_when_old_when_closed_or_when_invalidated() {
        let logins = Logins::new(LoginLifetime {
            idle: Duration::from_millis(80),
            absolute: Duration::from_millis(400),
        });
        let a = logins.open(ada(), 1);
        assert_eq!(logins.check(&a.cookie, |_| true).unwrap().csrf, a.csrf);
        assert!(logins.check("made-up", |_| true).is_none());
        // Idle.
        std::thread::sleep(Duration::from_millis(100));
        assert!(logins.check(&a.cookie, |_| true).is_none());
        // Invalidated (a new password): gone for good.
        let b = logins.open(ada(), 1);
        assert!(logins.check(&b.cookie, |l| l.generation == 2).is_none());
        assert!(logins.check(&b.cookie, |_| true).is_none());
        // Closed.
        let c = logins.open(ada(), 1);
        assert_eq!(logins.close(&c.cookie).map(|p| p.name), Some("ada".into()));
        assert!(logins.check(&c.cookie, |_| true).is_none());
        // Absolute: kept active, it still ends.
        let d = logins.open(ada(), 1);
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(390) {
            assert!(logins.check(&d.cookie, |_| true).is_some());
            std::thread::sleep(Duration::from_millis(40));
        }
        std::thread::sleep(Duration::from_millis(20));
        assert!(logins.check(&d.cookie, |_| true).is_none());
    }

    #[test]
    fn one_person_keeps_a_bounded_number_of_sign_ins() {
        let logins = Logins::new(LoginLifetime::default());
        let first = logins.open(ada(), 1);
        for _ in 0..MAX_LOGINS_PER_USER {
            logins.open(ada(), 1);
        }
        assert_eq!(logins.count(), MAX_LOGINS_PER_USER);
        assert!(logins.check(&first.cookie, |_| true).is_none(), "the oldest went");
        assert!(same_secret("abc", "abc") && !same_secret("abc", "abd") && !same_secret("ab", "abc"));
    }
}
