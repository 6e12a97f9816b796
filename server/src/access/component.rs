//! The `Access` component: who may do what. It owns the tokens, the
//! people's sign-ins (with their throttle), the sign-on proxy's mapping,
//! the single-use WebSocket tickets, the control lease and the audit log's
//! writing. Locks: the lease's, the tickets', the sign-ins' and the
//! throttle's own mutexes, each held for a lookup, and the accounts'
//! snapshot, swapped whole by its watcher thread; the journal is written by
//! its writer thread, never here. Password hashing (tens of ms) runs in
//! [`Access::sign_in`], which callers run off the async runtime.

use std::net::IpAddr;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use super::audit::AuditLog;
use super::watchers::{Watch, Watchers, Watching};
use super::{
    AccessError, AccountStore, ControlChange, ControlLease, Credential, Directory, Login, LoginLifetime, Logins,
    NewLogin, Principal, ProxyAuth, ProxyVerdict, SignInThrottle, Takeover, TicketPurpose, Tickets, TokenStore,
    host_name, origin_host, same_secret, sha256_hex, verify_nobody, verify_password,
};
use crate::journal::{Entry, EntryKind, JournalWriter};

type Result<T> = std::result::Result<T, AccessError>;

/// Tells the rest of the console who holds control now (the console
/// broadcasts it); called after the change is journalled.
pub type Announce = Box<dyn Fn(ControlChange) + Send + Sync>;

/// Password checks running at once at most (each takes 19 MiB and tens of
/// milliseconds); more sign-ins meanwhile are asked to retry.
pub const MAX_CONCURRENT_SIGN_INS: usize = 4;
/// How often the accounts on disk are looked at for changes (a removed
/// user's sign-ins end within this).
pub const ACCOUNTS_POLL: Duration = Duration::from_secs(1);

/// How a request says who it is, as the HTTP layer read it.
#[derive(Debug, Clone, Default)]
pub struct Credentials<'a> {
    /// `Authorization: Bearer …`.
    pub bearer: Option<&'a str>,
    /// The sign-in cookie's value.
    pub cookie: Option<&'a str>,
    /// The `X-CSRF-Token` header.
    pub csrf: Option<&'a str>,
    /// Whether the request may change anything (not GET, HEAD or OPTIONS).
    pub write: bool,
    /// Whether its `Origin` names this console; `None` without the header.
    pub same_origin: Option<bool>,
    /// The TCP peer (a proxy, when one is in front).
    pub peer: Option<IpAddr>,
    /// Arrived on the console's Unix socket (the proxy's, by file permissions).
    pub unix_socket: bool,
}

/// Options of the people side of access.
#[derive(Debug, Clone, Default)]
pub struct AccessOptions {
    pub lifetime: LoginLifetime,
    pub proxy: ProxyAuth,
}

pub struct Access {
    tokens: TokenStore,
    tickets: Tickets,
    lease: ControlLease,
    /// Pages that may open the WebSocket; empty: the console's own host.
    allowed_origins: Vec<String>,
    audit: AuditLog,
    announce: Announce,
    /// People and script tokens from the database, as last read.
    directory: Arc<RwLock<Arc<Directory>>>,
    logins: Logins,
    throttle: SignInThrottle,
    proxy: ProxyAuth,
    signing_in: AtomicUsize,
    /// Live connections now: who, how, since when.
    watchers: Watchers,
}

impl Access {
    pub fn new(
        tokens: TokenStore,
        lease: ControlLease,
        allowed_origins: Vec<String>,
        writer: JournalWriter,
        announce: Announce,
    ) -> Access {
        Access {
            tokens,
            tickets: Tickets::default(),
            lease,
            allowed_origins: allowed_origins
                .into_iter()
                .map(|o| o.trim_end_matches('/').to_ascii_lowercase())
                .collect(),
            audit: AuditLog::new(writer),
            announce,
            directory: Arc::default(),
            logins: Logins::new(LoginLifetime::default()),
            throttle: SignInThrottle::default(),
            proxy: ProxyAuth::default(),
            signing_in: AtomicUsize::new(0),
            watchers: Watchers::default(),
        }
    }

    /// People and their sign-ins, the proxy's mapping, and the accounts of
    /// `data_dir`, read now and then again whenever another process
    /// (`ilc-console user …`) changes them.
    pub fn with_accounts(mut self, data_dir: &Path, options: AccessOptions) -> Result<Access> {
        let store = AccountStore::open(data_dir).map_err(|e| AccessError::Storage(e.to_string()))?;
        // The version first: a change made while the first read runs is read again.
        let version = store.data_version().ok();
        let first = store.directory().map_err(|e| AccessError::Storage(e.to_string()))?;
        *self.directory.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(first);
        self.logins = Logins::new(options.lifetime);
        self.proxy = options.proxy;
        let shared = Arc::downgrade(&self.directory);
        std::thread::Builder::new()
            .name("accounts-watch".into())
            .spawn(move || watch_accounts(store, shared, version))
            .map_err(|e| AccessError::Unavailable(format!("cannot watch the accounts: {e}")))?;
        Ok(self)
    }

    /// The sign-ins of the last [`crate::access::KNOWN_FOR`], read back
    /// from the journal: who signed in where before a restart is still
    /// known there to the throttle.
    pub fn remember_sign_ins(&self, journal: &crate::journal::Journal) -> Result<usize> {
        let page = crate::journal::Page {
            limit: 100_000,
            newest_first: true,
            before: None,
        };
        let rows = journal.page(None, Some(EntryKind::SignedIn), page)?;
        let (now, now_s) = (Instant::now(), crate::clock::unix_s_now());
        let mut n = 0;
        for row in rows {
            let ago = Duration::try_from_secs_f64(now_s - row.at_unix_s).unwrap_or_default();
            let (Some(at), Some(address)) = (
                now.checked_sub(ago).filter(|_| ago < crate::access::KNOWN_FOR),
                row.detail["address"].as_str().and_then(|a| a.parse::<IpAddr>().ok()),
            ) else {
                continue;
            };
            self.throttle.remember(&row.actor, Some(address), at);
            n += 1;
        }
        Ok(n)
    }

    fn directory(&self) -> Arc<Directory> {
        self.directory.read().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The caller behind a bearer token, and the token as a socket's
    /// credential.
    pub fn authenticate(&self, token: &str) -> Option<(Principal, Credential)> {
        let p = self
            .tokens
            .authenticate(token)
            .or_else(|| self.directory().tokens.authenticate(token))?;
        Some((
            p,
            Credential::Token {
                sha256: sha256_hex(token),
            },
        ))
    }

    /// The caller of a request: a bearer token, a sign-on proxy's header
    /// (from a trusted address only), or a sign-in cookie, whose writes
    /// also need the CSRF token and a same-origin `Origin`.
    pub fn identify(
        &self,
        c: &Credentials<'_>,
        header: impl Fn(&str) -> Option<String>,
    ) -> Result<(Principal, Credential)> {
        if let Some(token) = c.bearer {
            return self
                .authenticate(token)
                .ok_or_else(|| AccessError::Unauthenticated("the bearer token is not valid".into()));
        }
        match self.proxy.judge(c.peer, c.unix_socket, header) {
            ProxyVerdict::Principal(p) => {
                // The proxy's cookie rides along on any request to it: a
                // write must come from this console's own page.
                if c.write && c.same_origin != Some(true) {
                    return Err(AccessError::Forbidden(
                        "a write through the sign-on proxy needs this console's Origin".into(),
                    ));
                }
                return Ok((p, Credential::Proxy));
            }
            ProxyVerdict::Refused(why) => return Err(AccessError::Forbidden(why)),
            ProxyVerdict::NotApplicable => {}
        }
        let Some(cookie) = c.cookie else {
            return Err(AccessError::Unauthenticated("sign in, or send a bearer token".into()));
        };
        let directory = self.directory();
        let login = self
            .logins
            .check(cookie, |l| still_valid(&directory, l))
            .ok_or_else(|| AccessError::Unauthenticated("the sign-in has ended; sign in again".into()))?;
        if c.write {
            if !c.csrf.is_some_and(|t| same_secret(t, &login.csrf)) {
                return Err(AccessError::Forbidden(
                    "X-CSRF-Token: a write with the sign-in cookie needs the token the sign-in returned".into(),
                ));
            }
            if c.same_origin != Some(true) {
                return Err(AccessError::Forbidden(
                    "Origin: a write with the sign-in cookie must come from this console's page".into(),
                ));
            }
        }
        let credential = Credential::SignIn {
            cookie_sha256: sha256_hex(cookie),
            generation: login.generation,
        };
        Ok((login.principal, credential))
    }

    /// The CSRF token of a live sign-in (the page reloaded).
    pub fn sign_in_csrf(&self, cookie: &str) -> Option<(Principal, String)> {
        let directory = self.directory();
        self.logins
            .check(cookie, |l| still_valid(&directory, l))
            .map(|l| (l.principal, l.csrf))
    }

    pub fn login_lifetime(&self) -> LoginLifetime {
        self.logins.lifetime()
    }

    /// Checks a name and password (slow on purpose: call it off the async
    /// runtime). Failures are throttled per name and per address and
    /// journalled; a success opens a sign-in.
    pub fn sign_in(&self, name: &str, password: &str, peer: Option<IpAddr>) -> Result<(Principal, NewLogin)> {
        if let Some(wait) = self.throttle.wait(name, peer) {
            return Err(throttled(wait));
        }
        /// A place among the password checks running; given back on drop
        /// (a panic in a check included).
        struct Checking<'a>(&'a AtomicUsize);
        impl Drop for Checking<'_> {
            fn drop(&mut self) {
                self.0.fetch_sub(1, Ordering::AcqRel);
            }
        }
        let place = Checking(&self.signing_in);
        if self.signing_in.fetch_add(1, Ordering::AcqRel) >= MAX_CONCURRENT_SIGN_INS {
            return Err(AccessError::SignInsBusy);
        }
        let directory = self.directory();
        let user = directory.users.get(name);
        let ok = match user {
            Some(u) => verify_password(password, &u.password_hash),
            None => {
                verify_nobody(password);
                false
            }
        };
        drop(place);
        let address = peer.map(|p| p.to_string());
        match user {
            Some(u) if ok => {
                self.throttle.succeeded(name, peer);
                let principal = Principal {
                    name: name.to_string(),
                    role: u.role,
                };
                let login = self.logins.open(principal.clone(), u.generation);
                self.audit.writer().later(
                    Entry::new(EntryKind::SignedIn, name)
                        .detail(serde_json::json!({"role": u.role, "address": address})),
                );
                Ok((principal, login))
            }
            _ => {
                let wait = self.throttle.failed(name, peer);
                // A name nobody has is often a password typed one field too
                // early: it is kept only as a short hash, which tells
                // repeated tries apart and reveals nothing.
                let (actor, name_sha256) = match user {
                    Some(_) => (name.to_string(), None),
                    None => (
                        "unknown".to_string(),
                        Some(sha256_hex(&name.to_lowercase())[..12].to_string()),
                    ),
                };
                // Bounded like the audit log: per address, a burst then a rate.
                let from = peer.map(crate::access::address_prefix);
                if self.audit.allowed(&format!("sign-in failures from {from:?}")) {
                    tracing::warn!(name = %actor, ?name_sha256, ?address, "sign-in failed");
                    let entry = Entry::new(EntryKind::SignInFailed, actor).detail(serde_json::json!({
                        "address": address,
                        "reason": if user.is_some() { "wrong password" } else { "no such user" },
                        "name_sha256": name_sha256,
                        "wait_s": wait.map(|w| w.as_secs()),
                    }));
                    if !self.audit.writer().later_audit(entry) {
                        self.audit.count_dropped();
                    }
                } else {
                    self.audit.count_dropped();
                }
                Err(match wait {
                    Some(w) => throttled(w),
                    None => AccessError::Unauthenticated("wrong name or password".into()),
                })
            }
        }
    }

    /// Ends the sign-in behind `cookie` (journalled).
    pub fn sign_out(&self, cookie: &str) -> Option<Principal> {
        let p = self.logins.close(cookie)?;
        self.audit
            .writer()
            .later(Entry::new(EntryKind::SignedOut, p.name.clone()));
        Some(p)
    }

    /// The client a request comes from, as the sign-in throttle counts it.
    pub fn client_address(&self, peer: Option<IpAddr>, unix_socket: bool, forwarded_for: &[&str]) -> Option<IpAddr> {
        self.proxy.client(peer, unix_socket, forwarded_for)
    }

    /// Whether `p`, connected with `credential`, may still be served (an
    /// open WebSocket checks now and then): a token still known; a person
    /// still on the accounts with the same role and password; a proxy's
    /// user while the proxy is configured (it cannot be asked again).
    pub fn still_allowed(&self, p: &Principal, credential: &Credential) -> bool {
        let directory = self.directory();
        match credential {
            Credential::Token { sha256 } => self.tokens.has(sha256, p) || directory.tokens.has(sha256, p),
            Credential::SignIn {
                cookie_sha256,
                generation,
            } => {
                directory
                    .users
                    .get(&p.name)
                    .is_some_and(|u| u.role == p.role && u.generation == *generation)
                    && self.logins.still_open(cookie_sha256, |l| still_valid(&directory, l))
            }
            Credential::Proxy => self.proxy.enabled(),
        }
    }

    /// Registers a live connection of `p` until the guard drops.
    pub fn watch(&self, p: &Principal, how: Watch) -> Watching {
        self.watchers.watch(p, how, &self.audit)
    }

    /// Journals every open connection as ended now (shutdown).
    pub fn end_watches(&self) {
        self.watchers.end_all(&self.audit)
    }

    /// Who watches now: (name, how, since when).
    pub fn watchers(&self) -> Vec<(String, Watch, f64)> {
        self.watchers.list()
    }

    /// Records an authenticated write through the API (see [`AuditLog::request`]).
    pub fn audit(&self, who: &Principal, method: &str, path: &str, route: Option<&str>, status: u16) {
        self.audit.request(who, method, path, route, status)
    }

    /// Audit entries not logged since start (over a caller's rate, or the
    /// journal's queue full).
    pub fn audit_dropped(&self) -> u64 {
        self.audit.dropped()
    }

    /// Sign-ins open now.
    pub fn signed_in(&self) -> usize {
        self.logins.count()
    }

    /// `p` holds control (operators only).
    pub fn require(&self, p: &Principal) -> Result<()> {
        Ok(self.lease.require(p)?)
    }

    /// `p` is an operator, holding control or not (notes command nothing).
    pub fn require_operator(&self, p: &Principal) -> Result<()> {
        Ok(ControlLease::require_operator(p)?)
    }

    /// Takes control: free, from a holder idle beyond the limit, or with
    /// `force` (a reason) from anyone. Takeovers are journalled and broadcast.
    pub fn take_control(&self, p: &Principal, force: Option<&str>) -> Result<Takeover> {
        let held_already = self.lease.holder().as_deref() == Some(p.name.as_str());
        let how = self.lease.take(p, force)?;
        let (previous, reason) = match &how {
            Takeover::Free => (None, None),
            Takeover::FromIdle { previous } => (Some(previous.clone()), Some("the holder was idle".to_string())),
            Takeover::Forced { previous, reason } => (Some(previous.clone()), Some(reason.clone())),
        };
        if previous.is_some() {
            tracing::warn!(by = %p.name, ?previous, ?reason, "control taken over");
        }
        // On disk before the answer: who holds control is evidence. If the
        // journal cannot take it, nobody holds control (nobody can approve).
        if !self.audit.writer().durable(
            Entry::new(EntryKind::ControlTaken, p.name.clone())
                .detail(serde_json::json!({"taken_from": previous, "reason": reason})),
            crate::journal::DURABLE_DEADLINE,
        ) {
            // A holder taking again keeps what it had (and was journalled).
            if !held_already {
                match self.lease.release(p) {
                    Ok(()) => (self.announce)(ControlChange {
                        holder: None,
                        taken_from: None,
                        reason: Some("the journal could not record the takeover".into()),
                    }),
                    Err(e) => tracing::error!("control could not be given up after a journal failure: {e}"),
                }
            }
            return Err(AccessError::Unavailable(
                "the control change could not be journalled".into(),
            ));
        }
        (self.announce)(ControlChange {
            holder: Some(p.name.clone()),
            taken_from: previous,
            reason,
        });
        Ok(how)
    }

    pub fn release_control(&self, p: &Principal) -> Result<()> {
        self.lease.release(p)?;
        // Releasing cannot make anything move: it stands even if the
        // journal fails (logged by the writer).
        let _ = self.audit.writer().durable(
            Entry::new(EntryKind::ControlReleased, p.name.clone()),
            crate::journal::DURABLE_DEADLINE,
        );
        (self.announce)(ControlChange {
            holder: None,
            taken_from: None,
            reason: None,
        });
        Ok(())
    }

    pub fn control_holder(&self) -> Option<String> {
        self.lease.holder()
    }

    /// A single-use WebSocket ticket for `p`, whose socket stands while
    /// `credential` does.
    pub fn ws_ticket(&self, p: &Principal, credential: Credential, purpose: TicketPurpose) -> String {
        self.tickets.issue(p, credential, purpose)
    }

    /// Whether a page from `origin` may open the WebSocket of the console
    /// reached as `host`: one of the configured origins, or, with none
    /// configured, the console's own host.
    pub fn origin_allowed(&self, origin: &str, host: &str) -> bool {
        self.origin_matches(origin, host, false)
    }

    /// The same for the e-stop's own listener, on another port of the
    /// console's host: with no origins configured, any port of `host`.
    pub fn origin_allowed_any_port(&self, origin: &str, host: &str) -> bool {
        self.origin_matches(origin, host, true)
    }

    fn origin_matches(&self, origin: &str, host: &str, any_port: bool) -> bool {
        if !self.allowed_origins.is_empty() {
            return self
                .allowed_origins
                .contains(&origin.trim_end_matches('/').to_ascii_lowercase());
        }
        let (origin_host, host) = (origin_host(origin), host.to_ascii_lowercase());
        let name = |h: &str| {
            if any_port {
                host_name(h).to_string()
            } else {
                h.to_string()
            }
        };
        !host.is_empty() && name(&origin_host) == name(&host)
    }

    /// The caller behind a WebSocket ticket that opens `what` (spent by this call).
    pub fn redeem_ticket(&self, ticket: &str, what: TicketPurpose) -> Option<(Principal, Credential)> {
        self.tickets.redeem(ticket, what)
    }
}

/// A sign-in stands while its person exists with the same role and password.
fn still_valid(directory: &Directory, l: &Login) -> bool {
    directory
        .users
        .get(&l.principal.name)
        .is_some_and(|u| u.generation == l.generation && u.role == l.principal.role)
}

fn throttled(wait: Duration) -> AccessError {
    AccessError::Throttled {
        retry_after_s: wait.as_secs_f64().ceil().max(1.0) as u64,
    }
}

/// Re-reads the accounts whenever another connection changed the database;
/// ends with the console (when the snapshot's owner is gone).
fn watch_accounts(store: AccountStore, shared: std::sync::Weak<RwLock<Arc<Directory>>>, mut version: Option<i64>) {
    let mut failing = false;
    loop {
        std::thread::sleep(ACCOUNTS_POLL);
        let Some(shared) = shared.upgrade() else { return };
        let now = store.data_version().ok();
        if now == version && !failing {
            continue;
        }
        version = now;
        match store.directory() {
            Ok(d) => {
                *shared.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(d);
                if failing {
                    tracing::info!("the accounts can be read again");
                }
                failing = false;
            }
            Err(e) => {
                // The last snapshot stays in force; said once, retried each poll.
                if !failing {
                    tracing::error!("the accounts could not be re-read (the last ones stay in force): {e}");
                }
                failing = true;
            }
        }
    }
}
