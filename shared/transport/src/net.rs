//! Network addresses a gcnloc program listens on: whether one stays on this host. Nothing
//! listens beyond the host unasked (docs/deployment.md, "Security"): the bridge and the
//! viewer refuse a listening address that is not loopback unless told `--insecure`, since
//! this build authenticates no peer.

use std::net::IpAddr;

/// The host part of an address: `127.0.0.1:8765`, `[::1]:8765`, a Zenoh endpoint
/// `tcp/0.0.0.0:7447` (its protocol and any `#…` / `?…` metadata left out), `localhost:80`.
pub fn host_of(address: &str) -> &str {
    let rest = address.split_once('/').map_or(address, |(_, r)| r);
    let rest = rest.split(['#', '?']).next().unwrap_or(rest);
    let host = match rest.rsplit_once(':') {
        // An IPv6 address without brackets has colons of its own: no port to take off then.
        Some((h, _port)) if !h.contains(':') || h.ends_with(']') => h,
        _ => rest,
    };
    host.trim_start_matches('[').trim_end_matches(']')
}

/// Whether a listener on `address` is reachable only from this host: a loopback IP address
/// (127.0.0.0/8, ::1) or `localhost`. Everything else — 0.0.0.0, ::, a LAN address, another
/// host name — is not.
pub fn stays_on_host(address: &str) -> bool {
    let host = host_of(address);
    host.eq_ignore_ascii_case("localhost")
        || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_addresses_stay_on_the_host_and_others_do_not() {
        for a in [
            "127.0.0.1:8765",
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "localhost:1",
            "tcp/localhost:7447",
            "127.1.2.3:0",
            "tcp/127.0.0.1:7447#iface=lo",
        ] {
            assert!(stays_on_host(a), "{a}");
        }
        for a in [
            "0.0.0.0:8765",
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/192.168.1.20:7447",
            "10.0.0.1:80",
            "tcp/robot.local:7447",
            "udp/0.0.0.0:7447",
            "[::]:1",
        ] {
            assert!(!stays_on_host(a), "{a}");
        }
        assert_eq!(host_of("tcp/[::1]:7447"), "::1");
        assert_eq!(host_of("tcp/0.0.0.0:7447?x=1"), "0.0.0.0");
    }
}
