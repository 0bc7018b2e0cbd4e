//! A board on a UART for the end-to-end check: the line between a capture board and
//! `freespace gateway`, carried over a loopback TCP stream to one client, with noise injected
//! between frames. The board is either the firmware itself, running in QEMU with its UART on
//! a TCP port and its camera lines fed at the recording's pace ([`Firmware`]), or a simulation
//! that writes the map frames the host computes for the board's cameras, COBS-framed as the
//! firmware sends them, at the recording's pace. Uses std, core's capture format,
//! `io::recording`, and the broker module's program and port look-ups.

use super::broker::{find_program, free_port};
use anyhow::{bail, Context, Result};
use freespace_core::capture::replay;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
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

/// Where the line's frames come from.
pub enum Board {
    /// Map frames computed on the host, written at `fps`: frame `i` at `start + i / fps` (the
    /// schedule the other nodes' replays keep, as a frame-sync line would).
    Simulated {
        /// The COBS-framed map frames, delimiter included.
        frames: Vec<Vec<u8>>,
        /// Frames per second.
        fps: f64,
        /// When frame 0 is due.
        start: Instant,
    },
    /// The byte stream of a UART (the firmware's, from QEMU), forwarded frame by frame as it
    /// comes, until it ends.
    Uart(TcpStream),
}

/// Listens on a free loopback port; once a client connects, writes the board's frames with
/// noise after every [`NOISE_EVERY`]th (and before the first), then closes. Returns the port
/// and the thread, which yields what it wrote.
pub fn serve(board: Board) -> Result<(u16, JoinHandle<Served>)> {
    let listener = TcpListener::bind("127.0.0.1:0").context("cannot bind a loopback port")?;
    let port = listener.local_addr()?.port();
    let handle = std::thread::spawn(move || {
        let mut served = Served::default();
        let Ok((mut stream, _)) = listener.accept() else {
            return served;
        };
        // Noise before the first frame too, closed by a delimiter, as after a line glitch.
        let _ = stream.write_all(&[0x42, 0x17, 0x99, 0x00]);
        served.bad += 1;
        let mut send = |i: usize, f: &[u8]| -> bool {
            if stream.write_all(f).is_err() {
                return false;
            }
            served.frames += 1;
            if i % NOISE_EVERY == NOISE_EVERY - 1 {
                let mut noise = damaged(f);
                noise.extend_from_slice(&[0x5A, 0xC3, 0x00, 0x00, 0xFF, 0x00]);
                if stream.write_all(&noise).is_err() {
                    return false;
                }
                served.bad += 3;
            }
            true
        };
        match board {
            Board::Simulated { frames, fps, start } => {
                let period = Duration::from_secs_f64(1.0 / fps.max(0.1));
                for (i, f) in frames.iter().enumerate() {
                    let due = start + period * i as u32;
                    std::thread::sleep(due.saturating_duration_since(Instant::now()));
                    if !send(i, f) {
                        break;
                    }
                }
            }
            Board::Uart(uart) => {
                let mut uart = BufReader::new(uart);
                let mut f = Vec::new();
                let mut i = 0;
                loop {
                    f.clear();
                    match uart.read_until(0, &mut f) {
                        Ok(0) | Err(_) => break,
                        Ok(_) if f.last() != Some(&0) => break,
                        Ok(_) => {}
                    }
                    if !send(i, &f) {
                        break;
                    }
                    i += 1;
                }
            }
        }
        let _ = stream.flush();
        served
    });
    Ok((port, handle))
}

/// The firmware of a capture board running in QEMU (`mps2-an386`, as `firmware/qemu-run.sh`
/// runs it) as one node of a site: its UART0 on a loopback TCP port ([`Firmware::uart`]),
/// its camera lines fed by the host at the recording's pace through a named pipe in place of
/// the `data/replay.bin` it reads over semihosting (a capture interface delivers lines as the
/// cameras take them; the firmware keeps no time of its own). Only the node's cameras'
/// lines are fed: the others are another node's, and the firmware's map is this node's
/// evidence (the streaming kernel's missing-camera rule). Dropping it stops QEMU.
pub struct Firmware {
    /// The firmware's UART byte stream.
    pub uart: TcpStream,
    /// Starts the feed: frame `i` is fed at the instant sent plus `i / fps`.
    pub go: mpsc::Sender<Instant>,
    feeder: Option<JoinHandle<Result<u32>>>,
    /// The firmware's log: decoded by `defmt-print` when it is on PATH, raw defmt otherwise.
    pub log: PathBuf,
    children: Vec<Child>,
}

impl Drop for Firmware {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// What [`Firmware::start`] runs.
pub struct FirmwareRun<'a> {
    /// The firmware ELF, built for the site (its embedded LUT is the site's device LUT).
    pub elf: &'a Path,
    /// A folder of its own: QEMU's working directory, with `data/replay.bin` the pipe.
    pub dir: &'a Path,
    /// The node's cameras, the LUT's indices.
    pub cameras: &'a [usize],
    /// The recording whose frames are fed.
    pub recording: &'a Path,
    /// Its frame rate.
    pub fps: f64,
}

impl Firmware {
    /// Starts QEMU with the firmware (the semihosting command line names the node's
    /// cameras), connects to its UART, and returns once the firmware has booted and opened
    /// its line feed (at most 60 s).
    pub fn start(run: &FirmwareRun<'_>) -> Result<Firmware> {
        let qemu = find_program("qemu-system-arm").context(
            "qemu-system-arm is not on PATH (the firmware's board runs in it; the README's \
             test command installs it)",
        )?;
        // QEMU runs in `run.dir`.
        let elf = std::fs::canonicalize(run.elf).with_context(|| {
            format!(
                "{}: no firmware there (build it in firmware/ with `cargo build --release`)",
                run.elf.display()
            )
        })?;
        let data = run.dir.join("data");
        std::fs::create_dir_all(&data)
            .with_context(|| format!("{}: cannot create folder", data.display()))?;
        let pipe = data.join("replay.bin");
        let _ = std::fs::remove_file(&pipe);
        let made = Command::new("mkfifo")
            .arg(&pipe)
            .status()
            .context("cannot run mkfifo")?;
        if !made.success() {
            bail!("{}: mkfifo failed", pipe.display());
        }
        let port = free_port()?;
        let mut semi = "enable=on,target=native,arg=freespace-firmware".to_string();
        for c in run.cameras {
            semi.push_str(&format!(",arg=camera={c}"));
        }
        let qemu_log = std::fs::File::create(run.dir.join("qemu.log"))?;
        let mut qemu = Command::new(qemu)
            .current_dir(run.dir)
            .args(["-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic"])
            .args(["-monitor", "none", "-icount", "shift=5"])
            .arg("-serial")
            .arg(format!("tcp:127.0.0.1:{port},server=on,wait=on"))
            .arg("-semihosting-config")
            .arg(semi)
            .arg("-kernel")
            .arg(&elf)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(qemu_log)
            .spawn()
            .context("cannot start qemu-system-arm")?;
        let mut children = Vec::new();
        let defmt = qemu.stdout.take();
        let log;
        match (find_program("defmt-print"), defmt) {
            (Some(decoder), Some(out)) => {
                log = run.dir.join("firmware.log");
                let f = std::fs::File::create(&log)?;
                children.push(qemu);
                children.push(
                    Command::new(decoder)
                        .arg("-e")
                        .arg(&elf)
                        .stdin(out)
                        .stdout(f.try_clone()?)
                        .stderr(f)
                        .spawn()
                        .context("cannot start defmt-print")?,
                );
            }
            (_, out) => {
                log = run.dir.join("firmware.defmt");
                let mut f = std::fs::File::create(&log)?;
                children.push(qemu);
                if let Some(mut out) = out {
                    std::thread::spawn(move || std::io::copy(&mut out, &mut f));
                }
            }
        }
        let qemu_log = run.dir.join("qemu.log");
        let exited = |children: &mut Vec<Child>| -> Result<()> {
            if let Some(Ok(Some(status))) = children.first_mut().map(|q| q.try_wait()) {
                let text = std::fs::read_to_string(&qemu_log).unwrap_or_default();
                bail!(
                    "QEMU stopped ({status}): {}",
                    text.lines().last().unwrap_or("no message")
                );
            }
            Ok(())
        };
        // QEMU listens, then waits for this connection before the firmware runs.
        let deadline = Instant::now() + Duration::from_secs(20);
        let uart = loop {
            exited(&mut children)?;
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => {
                    return Err(e).with_context(|| {
                        format!(
                            "QEMU did not serve the firmware's UART on port {port} (see {})",
                            qemu_log.display()
                        )
                    })
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        let (go, started) = mpsc::channel::<Instant>();
        let (opened, is_open) = mpsc::channel::<()>();
        let cams = run.cameras.to_vec();
        let rec = run.recording.to_path_buf();
        let fps = run.fps;
        let feeder = std::thread::spawn(move || feed(&pipe, &rec, &cams, fps, &opened, &started));
        let mut fw = Firmware {
            uart,
            go,
            feeder: Some(feeder),
            log,
            children,
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if is_open.recv_timeout(Duration::from_millis(100)).is_ok() {
                return Ok(fw);
            }
            exited(&mut fw.children)?;
            if let Some(Err(e)) = fw.fed() {
                return Err(e);
            }
            if Instant::now() > deadline {
                bail!(
                    "the firmware did not open its line feed within 60 s (see {})",
                    fw.log.display()
                );
            }
        }
    }

    /// Once the feed has ended: the groups fed, or why it stopped. `None` while it is still
    /// feeding (the firmware has stopped taking lines), or when asked before.
    pub fn fed(&mut self) -> Option<Result<u32>> {
        if !self.feeder.as_ref()?.is_finished() {
            return None;
        }
        let done = self.feeder.take()?.join();
        Some(done.unwrap_or_else(|_| Err(anyhow::anyhow!("the feeder panicked"))))
    }
}

/// Writes the recording's lines of `cams` into the pipe in the replay format: the header at
/// once, group `i` at the instant `started` brings plus `i / fps`, then the end record.
fn feed(
    pipe: &Path,
    rec: &Path,
    cams: &[usize],
    fps: f64,
    opened: &mpsc::Sender<()>,
    started: &mpsc::Receiver<Instant>,
) -> Result<u32> {
    let mut replay = crate::io::recording::Replay::open(rec)?;
    // Blocks until the firmware opens its end.
    let out = std::fs::OpenOptions::new()
        .write(true)
        .open(pipe)
        .with_context(|| format!("{}: cannot open the line feed", pipe.display()))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 16, out);
    out.write_all(&replay::header())?;
    out.flush()?;
    let _ = opened.send(());
    let start = started.recv().context("the check never started the feed")?;
    let period = Duration::from_secs_f64(1.0 / fps.max(0.1));
    let mut seq = 0u32;
    while let Some(g) = replay.next_group() {
        let due = start + period * seq;
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        out.write_all(&replay::frame_start(seq, g.timestamp_us))?;
        for &c in cams {
            let Some((_, px)) = g.frames.get(c).and_then(|f| f.as_ref()) else {
                continue;
            };
            let width = replay.info().camera[c].width as usize;
            for (row, line) in px.chunks_exact(width.max(1)).enumerate() {
                out.write_all(&replay::line_head(c as u8, row as u16, width as u16))?;
                out.write_all(line)?;
            }
        }
        out.write_all(&[replay::FRAME_END])?;
        out.flush()?;
        seq += 1;
    }
    out.write_all(&[replay::END])?;
    out.flush()?;
    Ok(seq)
}
