//! The connection to the broker: its URL, the credentials, and a session whose rumqttc event
//! loop runs on a thread of its own and hands what arrives to the caller through a channel.
//!
//! Reconnecting is rumqttc's: after an error its event loop connects again when it is polled
//! next; the session only waits between polls (a back-off from 0.2 s doubling to 5 s, reset
//! on a connection) so that an unreachable broker is not hammered. Every error is passed on as
//! an [`Event`], so the node and the fuser can show it in their status.
//!
//! Credentials never have to be on the command line: the password comes from the
//! `FREESPACE_MQTT_PASSWORD` environment variable or from a file. `mqtts://` (TLS, rustls with
//! the ring provider, the broker's CA from a PEM file) is built with the host's `tls` feature.
//! Uses rumqttc (and rustls) and std.

use rumqttc::{Client, ConnectReturnCode, ConnectionError, LastWill, MqttOptions, Packet, QoS};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

/// The environment variable that holds the broker password.
pub const PASSWORD_ENV: &str = "FREESPACE_MQTT_PASSWORD";

/// The default MQTT port.
pub const DEFAULT_PORT: u16 = 1883;

/// Why a broker URL, credentials or a first connection are not usable.
#[derive(Debug, thiserror::Error)]
pub enum MqttError {
    /// The URL is not `mqtt://HOST[:PORT]`.
    #[error("{url}: not a broker URL (expected mqtt://HOST:PORT)")]
    Url {
        /// The URL given.
        url: String,
    },
    /// `mqtts://` in a build without TLS.
    #[error(
        "{url}: TLS (mqtts://) is not built into this freespace: rebuild with `--features tls`, \
         or use mqtt:// on a trusted network"
    )]
    NoTls {
        /// The URL given.
        url: String,
    },
    /// `mqtts://` without the broker's CA.
    #[error("{url}: mqtts:// needs the broker's CA certificate (--mqtt-ca FILE, PEM)")]
    NoCa {
        /// The URL given.
        url: String,
    },
    /// The CA file cannot be read.
    #[error("{}: cannot read the broker's CA certificate", path.display())]
    CaFile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The password file cannot be read.
    #[error("{}: cannot read the MQTT password file", path.display())]
    PasswordFile {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A user name without a password.
    #[error("MQTT user `{user}` has no password: set {PASSWORD_ENV} or give --mqtt-password-file")]
    NoPassword {
        /// The user.
        user: String,
    },
    /// The broker refused the connection (wrong password, not authorised).
    #[error("{url}: the broker refused the connection: {reason}")]
    Refused {
        /// The broker URL.
        url: String,
        /// The broker's reason, in words.
        reason: String,
    },
    /// No connection within the time allowed.
    #[error("{url}: cannot reach the broker within {seconds} s (last error: {last})")]
    Unreachable {
        /// The broker URL.
        url: String,
        /// The time allowed.
        seconds: u64,
        /// The last connection error.
        last: String,
    },
}

/// The default MQTT port over TLS.
pub const DEFAULT_TLS_PORT: u16 = 8883;

/// A broker address: `mqtt://HOST[:PORT]` or `mqtts://HOST[:PORT]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerUrl {
    /// The host name or address.
    pub host: String,
    /// The port.
    pub port: u16,
    /// Whether the connection is TLS (`mqtts://`).
    pub tls: bool,
    /// The URL as given, for messages.
    pub text: String,
}

impl BrokerUrl {
    /// Parses `mqtt://HOST[:PORT]` or `mqtts://HOST[:PORT]` (a trailing `/` is allowed).
    pub fn parse(url: &str) -> Result<BrokerUrl, MqttError> {
        let bad = || MqttError::Url {
            url: url.to_string(),
        };
        let (tls, rest, default_port) = match url.strip_prefix("mqtts://") {
            Some(rest) => (true, rest, DEFAULT_TLS_PORT),
            None => (
                false,
                url.strip_prefix("mqtt://").ok_or_else(bad)?,
                DEFAULT_PORT,
            ),
        };
        if tls && !cfg!(feature = "tls") {
            return Err(MqttError::NoTls {
                url: url.to_string(),
            });
        }
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        if rest.contains('/') || rest.contains('@') {
            return Err(bad());
        }
        let (host, port) = match rest.rsplit_once(':') {
            Some((h, p)) if !h.contains(':') || h.starts_with('[') => {
                (h, p.parse::<u16>().map_err(|_| bad())?)
            }
            _ => (rest, default_port),
        };
        let host = host.trim_start_matches('[').trim_end_matches(']');
        if host.is_empty() || port == 0 {
            return Err(bad());
        }
        Ok(BrokerUrl {
            host: host.to_string(),
            port,
            tls,
            text: url.to_string(),
        })
    }
}

/// A user name and its password.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    /// The user name.
    pub user: String,
    password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .finish_non_exhaustive()
    }
}

impl Credentials {
    /// Credentials from a user name and a password.
    pub fn new(user: &str, password: &str) -> Credentials {
        Credentials {
            user: user.to_string(),
            password: password.to_string(),
        }
    }

    /// The credentials for `user`: the password from `password_file` (its first line), or
    /// else from [`PASSWORD_ENV`] (`env` is its value). No user: no credentials.
    pub fn resolve(
        user: Option<&str>,
        password_file: Option<&Path>,
        env: Option<String>,
    ) -> Result<Option<Credentials>, MqttError> {
        let Some(user) = user else { return Ok(None) };
        let password = match password_file {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|source| MqttError::PasswordFile {
                        path: path.to_path_buf(),
                        source,
                    })?;
                text.lines().next().unwrap_or("").to_string()
            }
            None => env.ok_or_else(|| MqttError::NoPassword {
                user: user.to_string(),
            })?,
        };
        Ok(Some(Credentials::new(user, &password)))
    }
}

/// How to reach the broker.
#[derive(Debug, Clone)]
pub struct BrokerConfig {
    /// Its address.
    pub url: BrokerUrl,
    /// The credentials, when the broker asks for them.
    pub credentials: Option<Credentials>,
    /// The broker's CA certificate (PEM), for `mqtts://`.
    pub ca: Option<PathBuf>,
}

impl BrokerConfig {
    /// A configuration without TLS CA.
    pub fn new(url: BrokerUrl, credentials: Option<Credentials>) -> BrokerConfig {
        BrokerConfig {
            url,
            credentials,
            ca: None,
        }
    }

    /// Checks that a TLS URL has its CA and that the file is readable; returns its bytes.
    pub fn tls_ca(&self) -> Result<Option<Vec<u8>>, MqttError> {
        if !self.url.tls {
            return Ok(None);
        }
        let Some(path) = &self.ca else {
            return Err(MqttError::NoCa {
                url: self.url.text.clone(),
            });
        };
        std::fs::read(path)
            .map(Some)
            .map_err(|source| MqttError::CaFile {
                path: path.clone(),
                source,
            })
    }
}

/// Sets up TLS on `opts` with the CA `ca` (PEM), rustls over the ring provider.
#[cfg(feature = "tls")]
fn use_tls(opts: &mut MqttOptions, ca: Vec<u8>) {
    // rumqttc builds its rustls configuration with the process's default provider. ring is
    // chosen over aws-lc for a small build without a C library of its own; rustls marks it
    // deprecated because it has no post-quantum key exchange.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    opts.set_transport(rumqttc::Transport::tls_with_config(
        rumqttc::TlsConfiguration::Simple {
            ca,
            alpn: None,
            client_auth: None,
        },
    ));
}

#[cfg(not(feature = "tls"))]
fn use_tls(_: &mut MqttOptions, _: Vec<u8>) {}

/// A retained message the broker publishes for the client when it goes away uncleanly.
#[derive(Debug, Clone)]
pub struct Will {
    /// The topic.
    pub topic: String,
    /// The payload.
    pub payload: Vec<u8>,
}

/// What the session's event loop saw.
#[derive(Debug, Clone)]
pub enum Event {
    /// Connected (again).
    Connected,
    /// A message on a subscribed topic.
    Message {
        /// Its topic.
        topic: String,
        /// Its payload.
        payload: Vec<u8>,
        /// Whether the broker kept it for new subscribers (a retained message sent on
        /// subscribing).
        retained: bool,
    },
    /// The broker refused the connection; the reason in words.
    Refused(String),
    /// The connection failed or broke; the loop tries again after a pause.
    Error(String),
}

/// A client and the thread running its event loop.
pub struct Session {
    /// The client: publish and subscribe through it.
    pub client: Client,
    /// Everything the event loop saw, in order.
    pub events: mpsc::Receiver<Event>,
    /// The broker's URL, for messages.
    pub url: String,
}

/// The reason of a refused connection, in words.
fn refused_reason(code: ConnectReturnCode) -> String {
    match code {
        ConnectReturnCode::BadUserNamePassword => "wrong user name or password".into(),
        ConnectReturnCode::NotAuthorized => "not authorised (wrong password or user)".into(),
        ConnectReturnCode::BadClientId => "client id rejected".into(),
        ConnectReturnCode::ServiceUnavailable => "service unavailable".into(),
        ConnectReturnCode::RefusedProtocolVersion => "protocol version refused".into(),
        ConnectReturnCode::Success => "success".into(),
    }
}

/// The largest message a session sends or takes: a 1 MB map frame is a map of 4 million cells.
pub const MAX_PACKET: usize = 1 << 20;

impl Session {
    /// Starts a session as `client_id`, with `will` registered at the broker. Returns at once;
    /// [`Session::wait_connected`] waits for the first connection. Fails only when a TLS URL
    /// has no readable CA.
    pub fn start(
        cfg: &BrokerConfig,
        client_id: &str,
        will: Option<Will>,
    ) -> Result<Session, MqttError> {
        let mut opts = MqttOptions::new(client_id, cfg.url.host.clone(), cfg.url.port);
        if let Some(ca) = cfg.tls_ca()? {
            use_tls(&mut opts, ca);
        }
        opts.set_keep_alive(Duration::from_secs(5));
        opts.set_max_packet_size(MAX_PACKET, MAX_PACKET);
        opts.set_clean_session(true);
        if let Some(c) = &cfg.credentials {
            opts.set_credentials(c.user.clone(), c.password.clone());
        }
        if let Some(w) = will {
            opts.set_last_will(LastWill::new(w.topic, w.payload, QoS::AtLeastOnce, true));
        }
        let (client, mut connection) = Client::new(opts, 256);
        // One map frame is one small write: without this, Nagle's algorithm holds it back
        // until the previous one is acknowledged (tens of milliseconds per frame).
        let mut net = connection.eventloop.network_options();
        net.set_tcp_nodelay(true);
        connection.eventloop.set_network_options(net);
        let (tx, events) = mpsc::channel();
        std::thread::spawn(move || {
            let mut pause = Duration::from_millis(200);
            // `recv` ends (Err) once every client handle is dropped.
            while let Ok(ev) = connection.recv() {
                let out = match ev {
                    Ok(rumqttc::Event::Incoming(Packet::ConnAck(_))) => {
                        pause = Duration::from_millis(200);
                        Some(Event::Connected)
                    }
                    Ok(rumqttc::Event::Incoming(Packet::Publish(p))) => Some(Event::Message {
                        topic: p.topic,
                        payload: p.payload.to_vec(),
                        retained: p.retain,
                    }),
                    Ok(_) => None,
                    Err(ConnectionError::ConnectionRefused(code)) => {
                        Some(Event::Refused(refused_reason(code)))
                    }
                    Err(e) => Some(Event::Error(e.to_string())),
                };
                let failed = matches!(out, Some(Event::Refused(_) | Event::Error(_)));
                if let Some(out) = out {
                    if tx.send(out).is_err() {
                        break;
                    }
                }
                if failed {
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_secs(5));
                }
            }
        });
        Ok(Session {
            client,
            events,
            url: cfg.url.text.clone(),
        })
    }

    /// Disconnects cleanly (no last will) once what is queued before is sent, waiting at most
    /// two seconds for the event loop to get there.
    pub fn close(self) {
        let _ = self.client.disconnect();
        let deadline = std::time::Instant::now() + Duration::from_secs(2);
        while std::time::Instant::now() < deadline {
            match self.events.recv_timeout(Duration::from_millis(100)) {
                Err(mpsc::RecvTimeoutError::Disconnected) | Ok(Event::Error(_)) => break,
                _ => {}
            }
        }
    }

    /// Waits for the first connection. A refusal is an error at once (a wrong password does
    /// not get better by trying again); network errors are retried until `timeout`, each
    /// passed to `log`.
    pub fn wait_connected(
        &self,
        timeout: Duration,
        log: &mut dyn FnMut(&str),
    ) -> Result<(), MqttError> {
        let deadline = std::time::Instant::now() + timeout;
        let mut last = String::from("no answer");
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(MqttError::Unreachable {
                    url: self.url.clone(),
                    seconds: timeout.as_secs(),
                    last,
                });
            }
            match self.events.recv_timeout(left) {
                Ok(Event::Connected) => return Ok(()),
                Ok(Event::Refused(reason)) => {
                    return Err(MqttError::Refused {
                        url: self.url.clone(),
                        reason,
                    })
                }
                Ok(Event::Error(e)) => {
                    log(&format!("{}: cannot connect ({e}); retrying", self.url));
                    last = e;
                }
                Ok(Event::Message { .. }) | Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(MqttError::Unreachable {
                        url: self.url.clone(),
                        seconds: timeout.as_secs(),
                        last,
                    })
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broker_urls() {
        let u = BrokerUrl::parse("mqtt://127.0.0.1:18830").unwrap();
        assert_eq!((u.host.as_str(), u.port), ("127.0.0.1", 18830));
        let u = BrokerUrl::parse("mqtt://broker.local/").unwrap();
        assert_eq!((u.host.as_str(), u.port), ("broker.local", DEFAULT_PORT));
        let u = BrokerUrl::parse("mqtt://[::1]:1884").unwrap();
        assert_eq!((u.host.as_str(), u.port), ("::1", 1884));
        for bad in [
            "http://x",
            "mqtt://",
            "mqtt://h:0",
            "mqtt://h:99999",
            "mqtt://u:p@h",
        ] {
            assert!(
                matches!(BrokerUrl::parse(bad), Err(MqttError::Url { .. })),
                "{bad}"
            );
        }
        match BrokerUrl::parse("mqtts://h") {
            Ok(u) => {
                assert!(cfg!(feature = "tls") && u.tls && u.port == DEFAULT_TLS_PORT);
                let cfg = BrokerConfig::new(u, None);
                assert!(matches!(cfg.tls_ca(), Err(MqttError::NoCa { .. })));
            }
            Err(e) => assert!(!cfg!(feature = "tls") && matches!(e, MqttError::NoTls { .. })),
        }
    }

    #[test]
    fn passwords_come_from_a_file_or_the_environment() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("pw");
        std::fs::write(&f, "secret\n").unwrap();
        let c = Credentials::resolve(Some("n1"), Some(&f), Some("env".into()))
            .unwrap()
            .unwrap();
        assert_eq!((c.user.as_str(), c.password.as_str()), ("n1", "secret"));
        let c = Credentials::resolve(Some("n1"), None, Some("env".into()))
            .unwrap()
            .unwrap();
        assert_eq!(c.password, "env");
        assert!(!format!("{c:?}").contains("env"), "Debug shows no password");
        assert!(matches!(
            Credentials::resolve(Some("n1"), None, None),
            Err(MqttError::NoPassword { .. })
        ));
        assert!(Credentials::resolve(None, None, None).unwrap().is_none());
        let e = Credentials::resolve(Some("n1"), Some(&dir.path().join("no")), None).unwrap_err();
        assert!(e
            .to_string()
            .ends_with("cannot read the MQTT password file"));
    }
}
