//! Sign-on behind a proxy (oauth2-proxy and the like): from the addresses
//! in `trusted_proxies` only, the user named in `user_header` is the
//! caller, with the role that `users` or `groups` maps it to. From any
//! other address the headers mean nothing.

use std::collections::HashMap;
use std::net::IpAddr;

use serde::Deserialize;

use super::tokens::{Principal, Role};

/// Groups read from the group header at most.
pub const MAX_PROXY_GROUPS: usize = 64;

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ProxyAuth {
    /// Proxies whose headers are believed (IP addresses). Empty: none.
    pub trusted_proxies: Vec<IpAddr>,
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
        !self.trusted_proxies.is_empty()
    }

    pub fn trusts(&self, peer: Option<IpAddr>) -> bool {
        peer.is_some_and(|p| {
            self.trusted_proxies
                .iter()
                .any(|t| *t == p || canonical(*t) == canonical(p))
        })
    }

    /// The client behind a trusted proxy: the last address in
    /// `X-Forwarded-For` (every header line joined in order: the proxy adds
    /// its own last), as `ip`, `ip:port` or `[v6]:port`; `None` when that
    /// is missing or unreadable (never the proxy, which all clients share).
    /// From anyone else, the peer itself.
    pub fn client(&self, peer: Option<IpAddr>, forwarded_for: &[&str]) -> Option<IpAddr> {
        if !self.trusts(peer) {
            return peer;
        }
        let last = forwarded_for.iter().flat_map(|l| l.split(',')).next_back()?.trim();
        last.parse::<IpAddr>()
            .ok()
            .or_else(|| last.parse::<std::net::SocketAddr>().ok().map(|a| a.ip()))
    }

    /// The caller the proxy names, if `peer` is a trusted proxy.
    pub fn judge(&self, peer: Option<IpAddr>, header: impl Fn(&str) -> Option<String>) -> ProxyVerdict {
        if !self.trusts(peer) {
            return ProxyVerdict::NotApplicable;
        }
        let Some(user) = header(&self.user_header).map(|u| u.trim().to_string()) else {
            return ProxyVerdict::NotApplicable;
        };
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
            matches!(auth.judge(local, headers("ada", "")), ProxyVerdict::Principal(p) if p.role == Role::Operator)
        );
        assert!(
            matches!(auth.judge(mapped, headers("bo", "x, lab")), ProxyVerdict::Principal(p) if p.role == Role::Viewer)
        );
        assert!(matches!(
            auth.judge(local, headers("cy", "x")),
            ProxyVerdict::Refused(_)
        ));
        assert_eq!(auth.judge(other, headers("ada", "")), ProxyVerdict::NotApplicable);
        assert_eq!(auth.judge(None, headers("ada", "")), ProxyVerdict::NotApplicable);
        assert!(matches!(
            auth.judge(local, headers("a b", "")),
            ProxyVerdict::Refused(_)
        ));
        // The throttle's client: the last X-Forwarded-For entry, from the proxy only.
        let client: Option<IpAddr> = Some("192.0.2.7".parse().unwrap());
        assert_eq!(auth.client(local, &["203.0.113.9, 192.0.2.7"]), client);
        // A line the client sent comes first; the proxy's own is last.
        assert_eq!(auth.client(local, &["10.9.9.9", "192.0.2.7:5678"]), client);
        assert_eq!(
            auth.client(local, &["[2001:db8::1]:443"]),
            Some("2001:db8::1".parse().unwrap())
        );
        assert_eq!(auth.client(local, &["unknown"]), None);
        assert_eq!(auth.client(local, &[]), None);
        assert_eq!(auth.client(other, &["192.0.2.7"]), other);
    }
}
