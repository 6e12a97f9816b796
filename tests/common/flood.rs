//! A connection flood, as an attacker with no credentials would send it:
//! idle sockets that never speak and slow-loris ones that send a request
//! head a byte a second, each reconnecting whenever the console closes it.
//! Shared by `tests/listeners.rs` and the flood part of
//! `benches/under_load.rs`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Holds a connection that sends nothing until the console closes it, and
/// reconnects a second later while the flood lasts. Nothing here ever
/// closes a connection: whatever goes, the console closed.
pub async fn idle(addr: String, stop: Arc<AtomicBool>) {
    while !stop.load(Ordering::Relaxed) {
        if let Ok(mut s) = TcpStream::connect(&addr).await {
            wait_closed(&mut s).await;
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

async fn wait_closed(s: &mut TcpStream) {
    let mut b = [0u8; 256];
    while matches!(s.read(&mut b).await, Ok(n) if n > 0) {}
}

/// Sends a request head one byte a second while the flood lasts, holding
/// the connection until the console closes it; reconnects a second later.
pub async fn slow_loris(addr: String, stop: Arc<AtomicBool>) {
    let head = b"POST /api/estop HTTP/1.1\r\nHost: x\r\nX-Slow: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa";
    while !stop.load(Ordering::Relaxed) {
        if let Ok(s) = TcpStream::connect(&addr).await {
            let (mut r, mut w) = s.into_split();
            let writer = {
                let stop = stop.clone();
                async move {
                    for b in head.iter().cycle() {
                        if stop.load(Ordering::Relaxed) || w.write_all(&[*b]).await.is_err() {
                            break;
                        }
                        tokio::time::sleep(Duration::from_secs(1)).await;
                    }
                    // Stopped writing: hold the connection open.
                    std::future::pending::<()>().await;
                }
            };
            let mut b = [0u8; 256];
            let reader = async { while matches!(r.read(&mut b).await, Ok(n) if n > 0) {} };
            tokio::select! {
                _ = writer => {}
                _ = reader => {}
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

pub fn host_port(url: &str) -> String {
    url.trim_start_matches("http://").split('/').next().unwrap().to_string()
}
