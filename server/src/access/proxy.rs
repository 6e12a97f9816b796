//! Sign-on behind a proxy (oauth2-proxy and the like): from the addresses
//! in `trusted_proxies` only (or the console's Unix socket, which file
//! permissions guard), the user named in `user_header` is the caller, with
//! the role that `users` or `groups` maps it to. From any other address the
//! headers mean nothing. With a shared secret, the proxy must also send it
//! in `secret_header` (compared in constant time): an address alone, above
//! all a loopback one any local process can use, is not enough.

use std::collections::HashMap;
use std::net::IpAddr;

use serde::Deserialize;

use super::tokens::{Principal, Role};

/// Groups read from the group header at most.
pub const MAX_PROXY_GROUPS: usize = 64;

/// An address or a range of them: `10.0.0.0/8`, `2001:db8::/32`, `127.0.0.1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cidr {
    addr: IpAddr,
    prefix: u8,
}

impl std::str::FromStr for Cidr {
    type Err = String;
    fn from_str(s: &str) -> Result<Cidr, String> {
        let bad = || format!("`{s}` is not an address or a range (`10.0.0.0/8`)");
        let (addr, prefix) = match s.trim().split_once('/') {
            Some((a, p)) => (
                a.parse::<IpAddr>().map_err(|_| bad())?,
                Some(p.parse::<u8>().map_err(|_| bad())?),
            ),
            None => (s.trim().parse::<IpAddr>().map_err(|_| bad())?, None),
        };
        let addr = canonical(addr);
        let max = if addr.is_ipv4() { 32 } else { 128 };
        let prefix = prefix.unwrap_or(max);
        if prefix > max {
            return Err(bad());
        }
        Ok(Cidr { addr, prefix })
    }
}

impl<'de> Deserialize<'de> for Cidr {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Cidr, D::Error> {
        String::deserialize(d)?.parse().map_err(serde::de::Error::custom)
    }
}

impl Cidr {
    pub fn contains(&self, ip: IpAddr) -> bool {
        let bits = |ip: IpAddr| -> (u128, u8) {
            match ip {
                IpAddr::V4(v4) => (u128::from(u32::from(v4)) << 96, 32),
                IpAddr::V6(v6) => (u128::from(v6), 128),
            }
        };
        let ip = canonical(ip);
        if ip.is_ipv4() != self.addr.is_ipv4() {
            return false;
        }
        let ((a, _), (b, _)) = (bits(self.addr), bits(ip));
        let mask = if self.prefix == 0 {
            0
        } else {
            u128::MAX << (128 - u32::from(self.prefix))
        };
        a & mask == b & mask
    }

    /// Whether any loopback address is in it.
    pub fn has_loopback(&self) -> bool {
        ["127.0.0.1", "::1"]
            .iter()
            .any(|l| self.contains(l.parse().expect("an address")))
    }
}

/// The header a proxy's shared secret comes in, by default.
pub const DEFAULT_SECRET_HEADER: &str = "X-ILC-Proxy-Secret";

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ProxyAuth {
    /// Proxies whose headers are believed (addresses or ranges). Empty: none.
    pub trusted_proxies: Vec<Cidr>,
    /// Requests on the console's Unix socket (`[server] unix_socket`, file
    /// permissions decide who may connect) come from the proxy.
    #[serde(skip)]
    pub unix_socket: bool,
    /// The shared secret the proxy adds (`[server.auth] proxy_secret_file`);
    /// without it, a trusted address is enough.
    #[serde(skip)]
    pub secret: Option<Vec<u8>>,
    /// The header that carries it.
    pub secret_header: String,
    /// The header naming the signed-in user.
    pub user_header: String,
    /// The header listing the user's groups, comma-separated.
    pub groups_header: String,
    /// Roles of users by name…
    pub users: HashMap<String, Role>,
    /// …else of their groups (operator wins when several match). A user
    /// matched by neither is refused.
    pub groups: HashMap<String, Role>,
}

impl Default for ProxyAuth {
    fn default() -> Self {
        ProxyAuth {
            trusted_proxies: Vec::new(),
            unix_socket: false,
            secret: None,
            secret_header: DEFAULT_SECRET_HEADER.into(),
            user_header: "X-Forwarded-User".into(),
            groups_header: "X-Forwarded-Groups".into(),
            users: HashMap::new(),
            groups: HashMap::new(),
        }
    }
}

/// What the proxy's headers say about a request.
#[derive(Debug, Clone, PartialEq)]
pub enum ProxyVerdict {
    /// Not from a trusted proxy, or no user header: other credentials decide.
    NotApplicable,
    /// A user the mapping gives a role.
    Principal(Principal),
    /// A user the mapping does not know (or a malformed header).
    Refused(String),
}

impl ProxyAuth {
    pub fn enabled(&self) -> bool {
        !self.trusted_proxies.is_empty() || self.unix_socket
    }

    /// Whether the connection is the proxy's: a trusted address, or the
    /// Unix socket.
    pub fn trusts(&self, peer: Option<IpAddr>, unix_socket: bool) -> bool {
        (unix_socket && self.unix_socket) || peer.is_some_and(|p| self.trusted_proxies.iter().any(|t| t.contains(p)))
    }

    /// Whether the request carries the shared secret (always, without one).
    fn secret_ok(&self, header: &impl Fn(&str) -> Option<String>) -> bool {
        let Some(secret) = &self.secret else { return true };
        let Some(sent) = header(&self.secret_header) else {
            return false;
        };
        // Constant time over the secret's length: no byte-by-byte timing.
        let sent = sent.trim().as_bytes();
        let mut diff = u8::from(sent.len() != secret.len());
        for (i, b) in secret.iter().enumerate() {
            diff |= b ^ sent.get(i).copied().unwrap_or(!*b);
        }
        diff == 0
    }

    /// The client behind a trusted proxy: the last address in
    /// `X-Forwarded-For` (every header line joined in order: the proxy adds
    /// its own last), as `ip`, `ip:port` or `[v6]:port`; `None` when that
    /// is missing or unreadable (never the proxy, which all clients share).
    /// From anyone else, the peer itself.
    pub fn client(&self, peer: Option<IpAddr>, unix_socket: bool, forwarded_for: &[&str]) -> Option<IpAddr> {
        if !self.trusts(peer, unix_socket) {
            return peer;
        }
        let last = forwarded_for.iter().flat_map(|l| l.split(',')).next_back()?.trim();
        last.parse::<IpAddr>()
            .ok()
            .or_else(|| last.parse::<std::net::SocketAddr>().ok().map(|a| a.ip()))
    }

    /// The caller the proxy names, if `peer` is a trusted proxy.
    pub fn judge(
        &self,
        peer: Option<IpAddr>,
        unix_socket: bool,
        header: impl Fn(&str) -> Option<String>,
    ) -> ProxyVerdict {
        if !self.trusts(peer, unix_socket) {
            return ProxyVerdict::NotApplicable;
        }
        let Some(user) = header(&self.user_header).map(|u| u.trim().to_string()) else {
            return ProxyVerdict::NotApplicable;
        };
        if !self.secret_ok(&header) {
            return ProxyVerdict::Refused(format!(
                "{} names a user, but the proxy's secret ({}) is missing or wrong",
                self.user_header, self.secret_header
            ));
        }
        if !super::directory::valid_name(&user) {
            return ProxyVerdict::Refused(format!("{}: not a valid user name", self.user_header));
        }
        let role = self.users.get(&user).copied().or_else(|| {
            let groups = header(&self.groups_header).unwrap_or_default();
            groups
                .split(',')
                .take(MAX_PROXY_GROUPS)
                .filter_map(|g| self.groups.get(g.trim()).copied())
                .max_by_key(|r| matches!(r, Role::Operator))
        });
        match role {
            Some(role) => ProxyVerdict::Principal(Principal { name: user, role }),
            None => ProxyVerdict::Refused(format!(
                "{user} has no role on this console ([server.auth] users or groups)"
            )),
        }
    }
}

/// IPv4-mapped IPv6 (`::ffff:127.0.0.1`) as the IPv4 address it is.
fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_counts_from_a_trusted_address_only() {
        let auth = ProxyAuth {
            trusted_proxies: vec!["127.0.0.1".parse().unwrap()],
            users: [("ada".to_string(), Role::Operator)].into(),
            groups: [("lab".to_string(), Role::Viewer)].into(),
            ..ProxyAuth::default()
        };
        let headers = |user: &'static str, groups: &'static str| {
            move |h: &str| match h {
                "X-Forwarded-User" => Some(user.to_string()),
                "X-Forwarded-Groups" => Some(groups.to_string()),
                _ => None,
            }
        };
        let local = Some("127.0.0.1".parse().unwrap());
        let mapped = Some("::ffff:127.0.0.1".parse().unwrap());
        let other = Some("10.1.2.3".parse().unwrap());
        assert!(
            matches!(auth.judge(local, false, headers("ada", "")), ProxyVerdict::Principal(p) if p.role == Role::Operator)
        );
        assert!(
            matches!(auth.judge(mapped, false, headers("bo", "x, lab")), ProxyVerdict::Principal(p) if p.role == Role::Viewer)
        );
        assert!(matches!(
            auth.judge(local, false, headers("cy", "x")),
            ProxyVerdict::Refused(_)
        ));
        assert_eq!(
            auth.judge(other, false, headers("ada", "")),
            ProxyVerdict::NotApplicable
        );
        assert_eq!(auth.judge(None, false, headers("ada", "")), ProxyVerdict::NotApplicable);
        assert!(matches!(
            auth.judge(local, false, headers("a b", "")),
            ProxyVerdict::Refused(_)
        ));
        // The throttle's client: the last X-Forwarded-For entry, from the proxy only.
        let client: Option<IpAddr> = Some("192.0.2.7".parse().unwrap());
        assert_eq!(auth.client(local, false, &["203.0.113.9, 192.0.2.7"]), client);
        // A line the client sent comes first; the proxy's own is last.
        assert_eq!(auth.client(local, false, &["10.9.9.9", "192.0.2.7:5678"]), client);
        assert_eq!(
            auth.client(local, false, &["[2001:db8::1]:443"]),
            Some("2001:db8::1".parse().unwrap())
        );
        assert_eq!(auth.client(local, false, &["unknown"]), None);
        assert_eq!(auth.client(local, false, &[]), None);
        assert_eq!(auth.client(other, false, &["192.0.2.7"]), other);
    }

    #[test]
    fn ranges_the_unix_socket_and_the_shared_secret() {
        let range: Cidr = "10.0.0.0/8".parse().unwrap();
        assert!(range.contains("10.200.3.4".parse().unwrap()));
        assert!(!range.contains("11.0.0.1".parse().unwrap()));
        assert!(range.contains("::ffff:10.1.1.1".parse().unwrap()));
        let v6: Cidr = "2001:db8::/32".parse().unwrap();
        assert!(v6.contains("2001:db8:1::9".parse().unwrap()));
        assert!(!v6.contains("2001:db9::1".parse().unwrap()));
        assert!("127.0.0.1".parse::<Cidr>().unwrap().has_loopback());
        assert!(!range.has_loopback());
        assert!("10.0.0.0/33".parse::<Cidr>().is_err());
        assert!("ten".parse::<Cidr>().is_err());

        let auth = ProxyAuth {
            trusted_proxies: vec!["127.0.0.1".parse().unwrap()],
            unix_socket: true,
            secret: Some(b"s3cret-s3cret-s3cret".to_vec()),
            users: [("ada".to_string(), Role::Operator)].into(),
            ..ProxyAuth::default()
        };
        let with = |secret: Option<&'static str>| {
            move |h: &str| match h {
                "X-Forwarded-User" => Some("ada".to_string()),
                DEFAULT_SECRET_HEADER => secret.map(str::to_string),
                _ => None,
            }
        };
        let local = Some("127.0.0.1".parse().unwrap());
        assert!(matches!(auth.judge(local, false, with(None)), ProxyVerdict::Refused(_)));
        assert!(matches!(
            auth.judge(local, false, with(Some("s3cret-s3cret-s3creT"))),
            ProxyVerdict::Refused(_)
        ));
        assert!(matches!(
            auth.judge(local, false, with(Some("s3cret"))),
            ProxyVerdict::Refused(_)
        ));
        assert!(matches!(
            auth.judge(local, false, with(Some("s3cret-s3cret-s3cret"))),
            ProxyVerdict::Principal(_)
        ));
        assert!(matches!(
            auth.judge(None, true, with(Some("s3cret-s3cret-s3cret"))),
            ProxyVerdict::Principal(_)
        ));
        assert_eq!(
            auth.judge(None, false, with(Some("s3cret-s3cret-s3cret"))),
            ProxyVerdict::NotApplicable
        );
    }
}
