//! `mqtts://` end to end on a real mosquitto with a TLS listener on loopback (built with the
//! host's `tls` feature: `cargo test -p freespace-host --features tls --test mqtts`): a
//! client that trusts the broker's CA and knows its password gets a message through; one that
//! trusts another CA, one that speaks plain MQTT to the TLS port, and one with a wrong
//! password get nowhere, each with a message that says why.
#![cfg(feature = "tls")]

use freespace_host::fleet::broker::{Access, TestBroker, TlsFiles, User};
use freespace_host::fleet::mqtt::{BrokerConfig, BrokerUrl, Credentials, Event, Session};
use rumqttc::QoS;
use std::time::{Duration, Instant};

fn users() -> Vec<User> {
    vec![User {
        name: "node1".into(),
        password: "s3cret".into(),
        acl: vec![
            (Access::Write, "freespace/tls/node/node1/#".into()),
            (Access::Read, "freespace/tls/node/node1/#".into()),
        ],
    }]
}

fn config(url: &str, password: &str, ca: Option<&std::path::Path>) -> BrokerConfig {
    let mut cfg = BrokerConfig::new(
        BrokerUrl::parse(url).expect("a broker URL"),
        Some(Credentials::new("node1", password)),
    );
    cfg.ca = ca.map(|p| p.to_path_buf());
    cfg
}

/// Whether mosquitto and openssl are here; the test says why it is skipped otherwise.
fn tools() -> bool {
    for tool in ["mosquitto", "openssl"] {
        let found = std::process::Command::new("sh")
            .args([
                "-c",
                &format!("command -v {tool} || test -x /usr/sbin/{tool}"),
            ])
            .output()
            .is_ok_and(|o| o.status.success());
        if !found {
            eprintln!("skipped: {tool} is not installed (tests/run.sh installs it)");
            return false;
        }
    }
    true
}

#[test]
fn tls_with_the_brokers_ca_only() {
    if !tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let good = TlsFiles::generate(dir.path(), "site").unwrap();
    let other = TlsFiles::generate(dir.path(), "other").unwrap();
    let broker = TestBroker::start_tls(dir.path(), &users(), &good).unwrap();
    let port = broker.port();
    let tls_url = format!("mqtts://127.0.0.1:{port}");
    let mut log = |l: &str| eprintln!("{l}");

    // The broker's CA and the right password: a round trip through the broker.
    let s = Session::start(&config(&tls_url, "s3cret", Some(&good.ca)), "ok", None).unwrap();
    s.wait_connected(Duration::from_secs(10), &mut log)
        .expect("connects over TLS with the broker's CA");
    s.client
        .subscribe("freespace/tls/node/node1/status", QoS::AtLeastOnce)
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    s.client
        .publish(
            "freespace/tls/node/node1/status",
            QoS::AtLeastOnce,
            false,
            "over tls",
        )
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut got = None;
    while got.is_none() && Instant::now() < deadline {
        if let Ok(Event::Message { payload, .. }) =
            s.events.recv_timeout(Duration::from_millis(200))
        {
            got = Some(payload);
        }
    }
    assert_eq!(
        got.as_deref(),
        Some(&b"over tls"[..]),
        "the message came back"
    );
    s.close();

    // Another CA: the certificate is refused, the session never connects.
    let s = Session::start(&config(&tls_url, "s3cret", Some(&other.ca)), "bad-ca", None).unwrap();
    let e = s
        .wait_connected(Duration::from_secs(4), &mut log)
        .expect_err("a certificate of another CA is refused")
        .to_string();
    assert!(
        e.to_lowercase().contains("certificate") || e.contains("UnknownIssuer"),
        "the error names the certificate: {e}"
    );

    // Plain MQTT to the TLS port: no connection.
    let plain = format!("mqtt://127.0.0.1:{port}");
    let s = Session::start(&config(&plain, "s3cret", None), "plain", None).unwrap();
    assert!(
        s.wait_connected(Duration::from_secs(4), &mut log).is_err(),
        "plain MQTT on the TLS port connects"
    );

    // TLS with the right CA and a wrong password: refused by the broker, at once.
    let s = Session::start(&config(&tls_url, "wrong", Some(&good.ca)), "bad-pw", None).unwrap();
    let e = s
        .wait_connected(Duration::from_secs(10), &mut log)
        .expect_err("a wrong password is refused")
        .to_string();
    assert!(e.contains("refused") || e.contains("not authorised"), "{e}");

    // A TLS URL without a CA file is an error before any connection.
    let e = Session::start(&config(&tls_url, "s3cret", None), "no-ca", None)
        .err()
        .expect("mqtts:// without a CA is refused")
        .to_string();
    assert!(e.contains("--mqtt-ca"), "{e}");
}
