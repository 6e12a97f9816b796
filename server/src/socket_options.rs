//! Socket options std does not offer, for the UDP sockets of the robot
//! link, robot-sim and NatNet.

use std::net::UdpSocket;

/// The receive buffer each of those sockets asks for: a burst of junk from
/// anywhere must not fill it before its thread drains it.
pub const RECEIVE_BUFFER_BYTES: libc::c_int = 4 << 20;

/// `SO_RCVBUF` of [`RECEIVE_BUFFER_BYTES`], as far as the system allows (a
/// refusal keeps its default).
pub fn set_receive_buffer(socket: &UdpSocket) {
    let bytes = RECEIVE_BUFFER_BYTES;
    #[cfg(unix)]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: a valid socket descriptor and an int of the size passed.
        let _ = unsafe {
            libc::setsockopt(
                socket.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&bytes as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
    }
    #[cfg(not(unix))]
    let _ = (socket, bytes);
}

/// `IP_MULTICAST_IF`: the interface multicast datagrams leave by.
pub fn set_multicast_interface(socket: &UdpSocket, interface: std::net::Ipv4Addr) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let addr = libc::in_addr {
        s_addr: u32::from_ne_bytes(interface.octets()),
    };
    // SAFETY: a valid socket descriptor, and an in_addr of the size passed.
    let rc = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::IPPROTO_IP,
            libc::IP_MULTICAST_IF,
            (&addr as *const libc::in_addr).cast(),
            std::mem::size_of::<libc::in_addr>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}
