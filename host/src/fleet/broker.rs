//! A real mosquitto broker for tests and checks: started on a free loopback port with a
//! generated configuration (no anonymous clients, a password file written by
//! `mosquitto_passwd`, an ACL file), restarted on the same port on request, stopped when
//! dropped. Its log is kept in its folder.
//! Uses std only (and the `mosquitto` and `mosquitto_passwd` programs).

use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What a user may do with a topic filter (mosquitto's ACL words).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Subscribe and receive.
    Read,
    /// Publish.
    Write,
}

/// A broker user, its password and its ACL entries.
#[derive(Debug, Clone)]
pub struct User {
    /// The user name.
    pub name: String,
    /// The password.
    pub password: String,
    /// Topic filters the user may read or write.
    pub acl: Vec<(Access, String)>,
}

/// A running mosquitto.
pub struct TestBroker {
    child: Child,
    /// Its loopback port.
    pub port: u16,
    log: PathBuf,
    program: PathBuf,
    conf: PathBuf,
}

/// Finds a program on `PATH` or in the system folders Debian puts it in.
pub fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/bin", "/sbin"].iter().map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// A loopback port free at the time of the call.
pub(super) fn free_port() -> Result<u16> {
    let l = TcpListener::bind("127.0.0.1:0").context("cannot bind a loopback port")?;
    Ok(l.local_addr()?.port())
}

impl TestBroker {
    /// Writes the configuration into `dir` and starts mosquitto, logging everything (denied
    /// publishes included); returns once it accepts connections.
    pub fn start(dir: &Path, users: &[User]) -> Result<TestBroker> {
        Self::start_logging(dir, users, "all", None)
    }

    /// [`TestBroker::start`] with a TLS listener (`mqtts://`) on the certificate and key of
    /// `tls`: a client must trust `tls.ca`.
    pub fn start_tls(dir: &Path, users: &[User], tls: &TlsFiles) -> Result<TestBroker> {
        Self::start_logging(dir, users, "all", Some(tls))
    }

    /// [`TestBroker::start`] logging only errors and warnings (for load runs, where a line
    /// per message would cost the broker more than the messages).
    pub fn start_quiet(dir: &Path, users: &[User]) -> Result<TestBroker> {
        Self::start_logging(dir, users, "error\nlog_type warning", None)
    }

    /// Password file, ACL, configuration, start and the wait for the port, in order.
    fn start_logging(
        dir: &Path,
        users: &[User],
        log_type: &str,
        tls: Option<&TlsFiles>,
    ) -> Result<TestBroker> {
        let Some(mosquitto) = find_program("mosquitto") else {
            bail!(
                "mosquitto not found (Debian: apt-get install mosquitto; tests/run.sh installs it)"
            );
        };
        let Some(passwd) = find_program("mosquitto_passwd") else {
            bail!("mosquitto_passwd not found (it comes with the mosquitto package)");
        };
        let pw = dir.join("passwords");
        let acl = dir.join("acl");
        let _ = std::fs::remove_file(&pw);
        for (i, u) in users.iter().enumerate() {
            let mut cmd = Command::new(&passwd);
            if i == 0 {
                cmd.arg("-c");
            }
            let out = cmd
                .arg("-b")
                .arg(&pw)
                .arg(&u.name)
                .arg(&u.password)
                .output()
                .with_context(|| format!("{}: cannot run", passwd.display()))?;
            if !out.status.success() {
                bail!(
                    "mosquitto_passwd failed for user {}: {}",
                    u.name,
                    String::from_utf8_lossy(&out.stderr).trim()
                );
            }
        }
        let mut text = String::new();
        for u in users {
            let _ = writeln!(text, "user {}", u.name);
            for (a, topic) in &u.acl {
                let word = match a {
                    Access::Read => "read",
                    Access::Write => "write",
                };
                let _ = writeln!(text, "topic {word} {topic}");
            }
            text.push('\n');
        }
        std::fs::write(&acl, text).with_context(|| format!("{}: cannot write", acl.display()))?;
        let port = free_port()?;
        let conf = dir.join("mosquitto.conf");
        // `user root`: started as root, mosquitto would otherwise drop to its own user and
        // could not read the files of this private folder. `set_tcp_nodelay`: without it the
        // broker's small writes wait for the previous one's acknowledgement (about 40 ms).
        let tls_lines = tls.map_or(String::new(), |t| {
            format!(
                "cafile {}\ncertfile {}\nkeyfile {}\n",
                t.ca.display(),
                t.cert.display(),
                t.key.display()
            )
        });
        let body = format!(
            "listener {port} 127.0.0.1\n{tls_lines}allow_anonymous false\npassword_file {}\nacl_file {}\n\
             persistence false\nset_tcp_nodelay true\nuser root\nlog_dest stderr\nlog_type {log_type}\n",
            pw.display(),
            acl.display()
        );
        std::fs::write(&conf, body).with_context(|| format!("{}: cannot write", conf.display()))?;
        let log = dir.join("mosquitto.log");
        let child = launch(&mosquitto, &conf, &log, port, false)?;
        Ok(TestBroker {
            child,
            port,
            log,
            program: mosquitto,
            conf,
        })
    }

    /// Stops mosquitto (SIGKILL: no clean goodbye to its clients, no last wills), waits
    /// `pause`, and starts it again on the same port with the same configuration; returns once
    /// it accepts connections. Retained messages and sessions are lost with the process
    /// (`persistence false`): clients must publish their retained messages again. Its log goes
    /// on in the same file.
    pub fn restart(&mut self, pause: Duration) -> Result<()> {
        let _ = self.child.kill();
        let _ = self.child.wait();
        std::thread::sleep(pause);
        self.child = launch(&self.program, &self.conf, &self.log, self.port, true)?;
        Ok(())
    }

    /// `mqtt://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }

    /// The port it listens on (loopback).
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The broker's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The broker's log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

/// Starts `program` with `conf` (which listens on `port`), its log into `log` (appended to
/// when `append`), and waits up to 10 s for the port to accept connections.
fn launch(program: &Path, conf: &Path, log: &Path, port: u16, append: bool) -> Result<Child> {
    let log_file = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(log)
        .with_context(|| format!("{}: cannot write", log.display()))?;
    let mut child = Command::new(program)
        .arg("-c")
        .arg(conf)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .spawn()
        .with_context(|| format!("{}: cannot start", program.display()))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Ok(child);
        }
        if let Ok(Some(status)) = child.try_wait() {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            bail!(
                "mosquitto exited ({status}) at start: {}",
                text.lines().last().unwrap_or("")
            );
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            bail!("mosquitto does not accept connections on port {port} after 10 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Drop for TestBroker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::mqtt::{BrokerConfig, BrokerUrl, Credentials, Event, Session};

    /// A session comes back by itself after the broker restarts on the same port, and the
    /// broker's log goes on in the same file.
    #[test]
    fn sessions_reconnect_after_a_restart_on_the_same_port() {
        if find_program("mosquitto").is_none() {
            eprintln!("mosquitto not installed: skipped");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let users = [User {
            name: "u".into(),
            password: "p".into(),
            acl: vec![(Access::Write, "t/#".into()), (Access::Read, "t/#".into())],
        }];
        let mut broker = TestBroker::start(dir.path(), &users).unwrap();
        let cfg = BrokerConfig::new(
            BrokerUrl::parse(&broker.url()).unwrap(),
            Some(Credentials::new("u", "p")),
        );
        let s = Session::start(&cfg, "restart-test", None).unwrap();
        s.wait_connected(Duration::from_secs(5), &mut |_| {})
            .unwrap();
        let port = broker.port;
        broker.restart(Duration::from_millis(100)).unwrap();
        assert_eq!(broker.port, port);
        let deadline = Instant::now() + Duration::from_secs(10);
        let (mut broke, mut back) = (false, false);
        while Instant::now() < deadline && !back {
            match s.events.recv_timeout(Duration::from_millis(100)) {
                Ok(Event::Error(_)) => broke = true,
                Ok(Event::Connected) => back = broke,
                _ => {}
            }
        }
        assert!(broke && back, "the session saw the restart and came back");
        assert!(broker.log_text().matches("mosquitto version").count() >= 2);
    }
}

/// A test CA and a broker certificate it signed, as PEM files.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    /// The CA's certificate: what clients trust (`--mqtt-ca`).
    pub ca: PathBuf,
    /// The broker's certificate, for `127.0.0.1` and `localhost`.
    pub cert: PathBuf,
    /// The broker's private key.
    pub key: PathBuf,
}

impl TlsFiles {
    /// Makes a CA named `name` and a broker certificate signed by it in `dir`, with the
    /// `openssl` command (P-256 keys, valid for two days).
    pub fn generate(dir: &Path, name: &str) -> Result<TlsFiles> {
        let Some(openssl) = find_program("openssl") else {
            bail!("openssl not found (Debian: apt-get install openssl)");
        };
        let f = |suffix: &str| dir.join(format!("{name}-{suffix}"));
        let (ca_key, ca, key, csr, cert, ext) = (
            f("ca.key"),
            f("ca.pem"),
            f("broker.key"),
            f("broker.csr"),
            f("broker.pem"),
            f("broker.ext"),
        );
        std::fs::write(
            &ext,
            "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n",
        )?;
        let run = |args: &[&str]| -> Result<()> {
            let out = Command::new(&openssl)
                .args(args)
                .output()
                .with_context(|| format!("{}: cannot run", openssl.display()))?;
            if !out.status.success() {
                bail!(
                    "openssl {}: {}",
                    args.first().unwrap_or(&""),
                    String::from_utf8_lossy(&out.stderr).trim()
                );
            }
            Ok(())
        };
        let [ca_key_s, ca_s, key_s, csr_s, cert_s, ext_s] =
            [&ca_key, &ca, &key, &csr, &cert, &ext].map(|x| x.display().to_string());
        let ec = [
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
        ];
        let subject = format!("/CN={name} test CA");
        let mut args = vec!["req", "-x509"];
        args.extend(ec);
        args.extend([
            "-keyout", &ca_key_s, "-out", &ca_s, "-days", "2", "-subj", &subject,
        ]);
        run(&args)?;
        let mut args = vec!["req"];
        args.extend(ec);
        args.extend(["-keyout", &key_s, "-out", &csr_s, "-subj", "/CN=127.0.0.1"]);
        run(&args)?;
        run(&[
            "x509",
            "-req",
            "-in",
            &csr_s,
            "-CA",
            &ca_s,
            "-CAkey",
            &ca_key_s,
            "-CAcreateserial",
            "-out",
            &cert_s,
            "-days",
            "2",
            "-extfile",
            &ext_s,
        ])?;
        Ok(TlsFiles { ca, cert, key })
    }
}
