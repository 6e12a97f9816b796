//! Hosts as browsers name them in `Origin` and `Host`, for the origin checks.

/// `host[:port]` without its port; an IPv6 literal keeps its brackets.
pub fn host_name(host: &str) -> &str {
    if host.starts_with('[') {
        return host.find(']').map_or(host, |end| &host[..=end]);
    }
    host.rsplit_once(':').map_or(host, |(name, _)| name)
}

/// The `host[:port]` of an `Origin` (`scheme://host[:port]`), lowercase;
/// empty for anything but http and https.
pub fn origin_host(origin: &str) -> String {
    let origin = origin.trim_end_matches('/').to_ascii_lowercase();
    origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .unwrap_or("")
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_and_schemes_come_off() {
        assert_eq!(host_name("console.lab:8080"), "console.lab");
        assert_eq!(host_name("console.lab"), "console.lab");
        assert_eq!(host_name("[::1]:8080"), "[::1]");
        assert_eq!(host_name("[::1]"), "[::1]");
        assert_eq!(origin_host("HTTPS://Console.Lab:8443/"), "console.lab:8443");
        assert_eq!(origin_host("file://x"), "");
    }
}
