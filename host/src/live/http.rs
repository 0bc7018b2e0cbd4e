//! A small HTTP/1.1 server for the live page that one client cannot stall: every connection
//! is answered on its own thread with read and write timeouts and an overall deadline, at most
//! [`Limits::max_connections`] at once (more are answered `503` and closed), one request per
//! connection (`Connection: close`, so pipelined requests after the first are never read), a
//! request head of at most [`Limits::max_head_bytes`] (`431` beyond), and only `GET` and `HEAD`
//! (`405` with `Allow: GET, HEAD` for anything else).
//!
//! Uses only `std`; what a path answers is the caller's [`Handler`].

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The answer to a request: status code, content type and body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// HTTP status code.
    pub code: u16,
    /// `Content-Type`.
    pub kind: &'static str,
    /// The body (not sent for `HEAD`).
    pub body: Vec<u8>,
}

/// What a path (without the query) answers.
pub type Handler = dyn Fn(&str) -> Reply + Send + Sync;

/// The bounds of the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Connections handled at once.
    pub max_connections: usize,
    /// Bytes of the request line and headers.
    pub max_head_bytes: usize,
    /// Longest wait for one read or write of a connection.
    pub io_timeout: Duration,
    /// Longest life of a connection, from accept to close.
    pub deadline: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: 32,
            max_head_bytes: 8 * 1024,
            io_timeout: Duration::from_secs(5),
            deadline: Duration::from_secs(10),
        }
    }
}

/// A running server: the accepting thread, until [`HttpServer::stop`].
pub struct HttpServer {
    thread: JoinHandle<()>,
    done: Arc<AtomicBool>,
    addr: SocketAddr,
}

impl HttpServer {
    /// Serves `handler` on `listener` within `limits`.
    pub fn start(
        listener: TcpListener,
        limits: Limits,
        handler: Arc<Handler>,
    ) -> io::Result<HttpServer> {
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let done = Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let thread = std::thread::spawn(move || accept_loop(&listener, limits, &handler, &d));
        Ok(HttpServer { thread, done, addr })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting and waits for the accepting thread (connections in flight end by
    /// their deadline).
    pub fn stop(self) {
        self.done.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
    }
}

/// Accepts connections until `done` (checked every 20 ms while idle).
fn accept_loop(listener: &TcpListener, limits: Limits, handler: &Arc<Handler>, done: &AtomicBool) {
    let active = Arc::new(AtomicUsize::new(0));
    while !done.load(Ordering::Relaxed) {
        let stream = match listener.accept() {
            Ok((s, _)) => s,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            Err(_) => continue,
        };
        // Accepted sockets may inherit the listener's non-blocking mode.
        if stream.set_nonblocking(false).is_err() {
            continue;
        }
        if active.load(Ordering::SeqCst) >= limits.max_connections {
            let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
            let _ = respond(&stream, false, &text(503, "too many connections"));
            continue;
        }
        active.fetch_add(1, Ordering::SeqCst);
        let (mine, handler) = (active.clone(), handler.clone());
        let spawned = std::thread::Builder::new().spawn(move || {
            let _ = connection(stream, limits, &*handler);
            mine.fetch_sub(1, Ordering::SeqCst);
        });
        if spawned.is_err() {
            // No thread for it: the stream was dropped (closed) with the closure.
            active.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// A plain-text reply.
fn text(code: u16, msg: &str) -> Reply {
    Reply {
        code,
        kind: "text/plain; charset=utf-8",
        body: msg.as_bytes().to_vec(),
    }
}

/// The request line and headers of a connection, up to the blank line.
enum Head {
    /// The request line (`METHOD TARGET VERSION`).
    Request(String),
    /// More than the limit before the blank line.
    TooLarge,
    /// The client closed, timed out or sent no request line.
    Nothing,
}

/// Reads the head of one request, at most `limits.max_head_bytes`, before `deadline`.
fn read_head(stream: &mut TcpStream, limits: Limits, deadline: Instant) -> Head {
    let mut head = Vec::with_capacity(512);
    let mut buf = [0u8; 1024];
    loop {
        if let Some(end) = find_blank_line(&head) {
            let text = String::from_utf8_lossy(&head[..end]);
            return match text.lines().next() {
                Some(line) if !line.trim().is_empty() => Head::Request(line.to_string()),
                _ => Head::Nothing,
            };
        }
        if head.len() > limits.max_head_bytes {
            return Head::TooLarge;
        }
        if Instant::now() >= deadline {
            return Head::Nothing;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => return Head::Nothing,
            Ok(n) => head.extend_from_slice(&buf[..n]),
        }
    }
}

/// Where the head ends (the index of the blank line), if it has.
fn find_blank_line(b: &[u8]) -> Option<usize> {
    b.windows(4).position(|w| w == b"\r\n\r\n")
}

/// Answers one request of `stream` and closes it.
fn connection(mut stream: TcpStream, limits: Limits, handler: &Handler) -> io::Result<()> {
    let deadline = Instant::now() + limits.deadline;
    stream.set_read_timeout(Some(limits.io_timeout))?;
    stream.set_write_timeout(Some(limits.io_timeout))?;
    let line = match read_head(&mut stream, limits, deadline) {
        Head::Request(line) => line,
        Head::TooLarge => return respond(&stream, false, &text(431, "request too large")),
        Head::Nothing => return Ok(()),
    };
    let mut parts = line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or("/"));
    let head_only = method == "HEAD";
    if method != "GET" && !head_only {
        return respond(&stream, false, &text(405, "only GET and HEAD"));
    }
    let path = target.split('?').next().unwrap_or("/");
    respond(&stream, head_only, &handler(path))
}

fn reason(code: u16) -> &'static str {
    match code {
        200 => "OK",
        404 => "Not Found",
        405 => "Method Not Allowed",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "",
    }
}

/// Writes `reply` (headers only when `head_only`) and closes the connection.
fn respond(mut stream: &TcpStream, head_only: bool, reply: &Reply) -> io::Result<()> {
    let mut out = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\n\
         Connection: close\r\n",
        reply.code,
        reason(reply.code),
        reply.kind,
        reply.body.len()
    );
    if reply.code == 405 {
        out.push_str("Allow: GET, HEAD\r\n");
    }
    out.push_str("\r\n");
    let mut bytes = out.into_bytes();
    if !head_only {
        bytes.extend_from_slice(&reply.body);
    }
    stream.write_all(&bytes)?;
    stream.flush()?;
    let _ = stream.shutdown(std::net::Shutdown::Write);
    // Give the client its answer before the close: unread request bytes left in our buffer
    // would make the kernel reset the connection and could drop the reply.
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let mut sink = [0u8; 4096];
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(200) {
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(_) => {}
        }
    }
    Ok(())
}

/// One `GET` of `path` from the server at `addr` (`host:port`), HTTP/1.0, 2 s to connect and
/// 5 s to read: the status code and the body. The client of the checks and tests of the
/// page; a browser is the real one.
pub fn get(addr: &str, path: &str) -> anyhow::Result<(u16, Vec<u8>)> {
    use anyhow::Context;
    let to = addr
        .parse::<SocketAddr>()
        .with_context(|| format!("{addr}: not an address:port"))?;
    let mut s = TcpStream::connect_timeout(&to, Duration::from_secs(2))
        .with_context(|| format!("cannot connect to {addr}"))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n")?;
    let mut out = Vec::new();
    s.read_to_end(&mut out)
        .with_context(|| format!("reading {path} from {addr}"))?;
    let split = out
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .with_context(|| format!("{path} from {addr}: no end of the headers"))?;
    let head = String::from_utf8_lossy(&out[..split]);
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .with_context(|| format!("{path} from {addr}: no status code"))?;
    Ok((code, out[split + 4..].to_vec()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::BufRead;

    fn server(limits: Limits) -> HttpServer {
        let listener = TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let handler: Arc<Handler> = Arc::new(|path: &str| match path {
            "/" => text(200, "page"),
            "/big" => Reply {
                code: 200,
                kind: "image/png",
                body: vec![7; 1 << 20],
            },
            _ => text(404, "not found"),
        });
        HttpServer::start(listener, limits, handler).unwrap()
    }

    /// Sends `request` (from another thread, so that a refused one cannot block) and reads
    /// the whole answer (the server closes after it).
    fn ask(addr: SocketAddr, request: &[u8]) -> String {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut w = s.try_clone().unwrap();
        let request = request.to_vec();
        let writer = std::thread::spawn(move || {
            let _ = w.write_all(&request);
        });
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        drop(s);
        let _ = writer.join();
        String::from_utf8_lossy(&out).into_owned()
    }

    #[test]
    fn get_and_head_are_answered_and_other_methods_are_405() {
        let srv = server(Limits::default());
        let a = srv.addr();
        let r = ask(a, b"GET /?x=1 HTTP/1.1\r\nHost: x\r\n\r\n");
        assert!(r.starts_with("HTTP/1.1 200 OK\r\n"), "{r}");
        assert!(r.ends_with("\r\n\r\npage"), "{r}");
        let r = ask(a, b"HEAD / HTTP/1.1\r\n\r\n");
        assert!(r.starts_with("HTTP/1.1 200 OK\r\n"), "{r}");
        assert!(
            r.contains("Content-Length: 4\r\n") && r.ends_with("\r\n\r\n"),
            "{r}"
        );
        for m in ["POST", "DELETE", "PUT", "OPTIONS"] {
            let r = ask(
                a,
                format!("{m} / HTTP/1.1\r\nContent-Length: 0\r\n\r\n").as_bytes(),
            );
            assert!(r.starts_with("HTTP/1.1 405 "), "{m}: {r}");
            assert!(r.contains("Allow: GET, HEAD\r\n"), "{m}: {r}");
        }
        assert!(ask(a, b"GET /nope HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 404 "));
        srv.stop();
    }

    #[test]
    fn oversized_requests_are_refused_without_reading_them_all() {
        let srv = server(Limits::default());
        let a = srv.addr();
        let t = Instant::now();
        let mut long_url = b"GET /".to_vec();
        long_url.resize(10 << 20, b'a');
        long_url.extend_from_slice(b" HTTP/1.1\r\n\r\n");
        assert!(ask(a, &long_url).starts_with("HTTP/1.1 431 "));
        let mut long_header = b"GET / HTTP/1.1\r\nX: ".to_vec();
        long_header.resize(10 << 20, b'b');
        long_header.extend_from_slice(b"\r\n\r\n");
        assert!(ask(a, &long_header).starts_with("HTTP/1.1 431 "));
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
        srv.stop();
    }

    #[test]
    fn connections_beyond_the_cap_get_503_and_idle_ones_time_out() {
        let limits = Limits {
            max_connections: 4,
            io_timeout: Duration::from_millis(500),
            deadline: Duration::from_secs(1),
            ..Limits::default()
        };
        let srv = server(limits);
        let a = srv.addr();
        let idle: Vec<TcpStream> = (0..4).map(|_| TcpStream::connect(a).unwrap()).collect();
        std::thread::sleep(Duration::from_millis(100));
        assert!(ask(a, b"GET / HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 503 "));
        // The idle ones are closed by their timeout; then there is room again.
        std::thread::sleep(Duration::from_millis(1500));
        let mut first = String::new();
        let mut r = std::io::BufReader::new(TcpStream::connect(a).unwrap());
        r.get_mut().write_all(b"GET / HTTP/1.1\r\n\r\n").unwrap();
        r.read_line(&mut first).unwrap();
        assert_eq!(first, "HTTP/1.1 200 OK\r\n");
        drop(idle);
        srv.stop();
    }

    #[test]
    fn a_client_that_pipelines_and_never_reads_does_not_delay_another() {
        let srv = server(Limits::default());
        let a = srv.addr();
        // 400 pipelined requests for a 1 MiB answer each, never read, held for 10 s.
        let stalled = std::thread::spawn(move || {
            let mut s = TcpStream::connect(a).unwrap();
            s.set_write_timeout(Some(Duration::from_secs(10))).unwrap();
            let reqs = b"GET /big HTTP/1.1\r\nHost: x\r\n\r\n".repeat(400);
            let _ = s.write_all(&reqs);
            std::thread::sleep(Duration::from_secs(10));
            drop(s);
        });
        std::thread::sleep(Duration::from_millis(300));
        for _ in 0..5 {
            let t = Instant::now();
            let r = ask(a, b"GET / HTTP/1.1\r\n\r\n");
            assert!(r.ends_with("page"), "{r}");
            assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
            std::thread::sleep(Duration::from_millis(500));
        }
        stalled.join().unwrap();
        srv.stop();
    }
}
