//! A board on a UART, simulated for the end-to-end check: its map frames, COBS-framed as the
//! firmware sends them, served to one client over a loopback TCP stream at the recording's
//! pace, with noise injected between frames. Uses std and core's wire format.

use anyhow::{Context, Result};
use std::io::Write;
use std::net::TcpListener;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Noise injected after every `NOISE_EVERY`th frame: bytes of no frame, and a damaged copy of
/// the frame, each closed by a delimiter.
pub const NOISE_EVERY: usize = 5;

/// What the served stream held.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Served {
    /// Good frames written.
    pub frames: u64,
    /// Bad frames written (noise and damaged copies).
    pub bad: u64,
}

/// `frame` with one data byte changed (never a COBS code byte, so only the CRC catches it).
pub fn damaged(frame: &[u8]) -> Vec<u8> {
    let mut out = frame.to_vec();
    let body = out.len().saturating_sub(1);
    let mut codes = Vec::new();
    let mut at = 0;
    while at < body {
        codes.push(at);
        at += out[at].max(1) as usize;
    }
    if let Some(i) = (body / 2..body).find(|i| !codes.contains(i)) {
        out[i] = if out[i] == 1 { 3 } else { out[i] ^ 1 };
    }
    out
}

/// Listens on a free loopback port; once a client connects, writes `frames` at `fps`, frame `i`
/// at `start + i / fps` (the schedule the other nodes' replays keep, as a frame-sync line
/// would), with noise after every [`NOISE_EVERY`]th, then closes. Returns the port and the
/// thread, which yields what it wrote.
pub fn serve(frames: Vec<Vec<u8>>, fps: f64, start: Instant) -> Result<(u16, JoinHandle<Served>)> {
    let listener = TcpListener::bind("127.0.0.1:0").context("cannot bind a loopback port")?;
    let port = listener.local_addr()?.port();
    let period = Duration::from_secs_f64(1.0 / fps.max(0.1));
    let handle = std::thread::spawn(move || {
        let mut served = Served::default();
        let Ok((mut stream, _)) = listener.accept() else {
            return served;
        };
        // Noise before the first frame too, closed by a delimiter, as after a line glitch.
        let _ = stream.write_all(&[0x42, 0x17, 0x99, 0x00]);
        served.bad += 1;
        for (i, f) in frames.iter().enumerate() {
            let due = start + period * i as u32;
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            if stream.write_all(f).is_err() {
                break;
            }
            served.frames += 1;
            if i % NOISE_EVERY == NOISE_EVERY - 1 {
                let mut noise = damaged(f);
                noise.extend_from_slice(&[0x5A, 0xC3, 0x00, 0x00, 0xFF, 0x00]);
                if stream.write_all(&noise).is_err() {
                    break;
                }
                served.bad += 3;
            }
        }
        let _ = stream.flush();
        served
    });
    Ok((port, handle))
}
