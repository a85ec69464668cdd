//! This host only, at the socket: while [`loopback_only`] is on, a socket this process binds
//! to the wildcard address (`0.0.0.0`, `::`) is bound to loopback instead (`127.0.0.1`,
//! `::1`).
//!
//! Why it is here: RustDDS binds its discovery, user-traffic and sending sockets to
//! `0.0.0.0` whatever it is told (`DomainParticipantBuilder::with_only_networks` limits what
//! it advertises and where it joins multicast, not where it listens), so a participant meant
//! for this host would still take datagrams from any host that sends to its ports. gcnloc's
//! rule is that nothing listens beyond loopback unasked (docs/ros2.md), so in the localhost
//! discovery range this process's own `bind(2)` — defined here, and found before the C
//! library's by every call in the binary — binds such sockets to loopback. Nothing else
//! changes: a socket bound to a given address, a Unix socket (iceoryx2's), or any socket
//! while the switch is off, goes to the kernel as asked.

use std::sync::atomic::{AtomicBool, Ordering};

static LOOPBACK_ONLY: AtomicBool = AtomicBool::new(false);

/// From now on, wildcard binds go to loopback.
pub fn loopback_only() {
    LOOPBACK_ONLY.store(true, Ordering::SeqCst);
}

/// `bind(2)`, with a wildcard IPv4 or IPv6 address made loopback's while [`loopback_only`]
/// is on.
///
/// # Safety
/// As `bind(2)`: `addr` points to `len` readable bytes of a socket address.
#[no_mangle]
pub unsafe extern "C" fn bind(
    fd: libc::c_int,
    addr: *const libc::sockaddr,
    len: libc::socklen_t,
) -> libc::c_int {
    let real = |addr: *const libc::sockaddr| unsafe {
        libc::syscall(libc::SYS_bind, fd, addr, len) as libc::c_int
    };
    if addr.is_null() || !LOOPBACK_ONLY.load(Ordering::SeqCst) {
        return real(addr);
    }
    // SAFETY: the caller's address, read as the family it says it is, `len` permitting.
    match i32::from(unsafe { (*addr).sa_family }) {
        libc::AF_INET if len as usize >= std::mem::size_of::<libc::sockaddr_in>() => {
            let mut v4 = unsafe { *(addr as *const libc::sockaddr_in) };
            if v4.sin_addr.s_addr == libc::INADDR_ANY {
                v4.sin_addr.s_addr = u32::from(std::net::Ipv4Addr::LOCALHOST).to_be();
            }
            real(&v4 as *const libc::sockaddr_in as *const libc::sockaddr)
        }
        libc::AF_INET6 if len as usize >= std::mem::size_of::<libc::sockaddr_in6>() => {
            let mut v6 = unsafe { *(addr as *const libc::sockaddr_in6) };
            if v6.sin6_addr.s6_addr == [0; 16] {
                v6.sin6_addr.s6_addr = std::net::Ipv6Addr::LOCALHOST.octets();
            }
            real(&v6 as *const libc::sockaddr_in6 as *const libc::sockaddr)
        }
        _ => real(addr),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::UdpSocket;

    #[test]
    fn wildcard_binds_go_to_loopback_once_asked() {
        let before = UdpSocket::bind("0.0.0.0:0").unwrap();
        assert!(before.local_addr().unwrap().ip().is_unspecified());
        loopback_only();
        let after = UdpSocket::bind("0.0.0.0:0").unwrap();
        assert!(after.local_addr().unwrap().ip().is_loopback());
        let given = UdpSocket::bind("127.0.0.1:0").unwrap();
        assert!(given.local_addr().unwrap().ip().is_loopback());
    }
}
