//! The `freespace` command line as a user sees it: `--help` of every subcommand and the main
//! error messages, compared with expected files in `tests/expected/`, and the exit codes
//! (0 success, 1 a check that ran and failed, 2 an error).
//!
//! After a deliberate change of a help text or message, regenerate the expected files with
//! `FREESPACE_BLESS=1 cargo test -p freespace-host --test help` and review the diff.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn freespace(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freespace"))
        .args(args)
        // Help is wrapped to the terminal's width: fix it so that the files do not depend on it.
        .env("COLUMNS", "100")
        .env_remove("FREESPACE_SHARED")
        .output()
        .expect("run freespace")
}

fn expected_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/expected")
}

/// Compares `actual` with the expected file `name`, or writes it when blessing. Returns a
/// description of the difference.
fn compare(name: &str, actual: &str) -> Option<String> {
    let path = expected_dir().join(name);
    if std::env::var_os("FREESPACE_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, actual).unwrap();
        return None;
    }
    let want = match std::fs::read_to_string(&path) {
        Ok(s) => s,
        Err(e) => return Some(format!("{}: {e}", path.display())),
    };
    if want == actual {
        return None;
    }
    let first = want
        .lines()
        .zip(actual.lines())
        .position(|(a, b)| a != b)
        .unwrap_or_else(|| want.lines().count().min(actual.lines().count()));
    Some(format!(
        "{} differs from the output at line {}:\n--- expected\n{}\n--- actual\n{}",
        path.display(),
        first + 1,
        want.lines().nth(first).unwrap_or("<end>"),
        actual.lines().nth(first).unwrap_or("<end>")
    ))
}

/// Subcommand names as `freespace --help` lists them (two-space indented lines before
/// "Options:"), `help` excepted.
fn subcommands() -> Vec<String> {
    let o = freespace(&["--help"]);
    let s = String::from_utf8(o.stdout).unwrap();
    s.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|&c| c != "help")
        .map(str::to_string)
        .collect()
}

#[test]
fn help_of_every_subcommand_matches_its_expected_file() {
    let mut failures = Vec::new();
    let top = freespace(&["--help"]);
    assert!(top.status.success());
    let mut texts = vec![("help/freespace.txt".to_string(), top.stdout)];
    let subs = subcommands();
    assert!(subs.len() >= 10, "too few subcommands parsed: {subs:?}");
    for sub in &subs {
        let o = freespace(&[sub, "--help"]);
        assert!(o.status.success(), "{sub} --help failed");
        texts.push((format!("help/{sub}.txt"), o.stdout));
    }
    // Nested subcommands of `calibrate`.
    for sub in ["points", "checkerboard", "check"] {
        let o = freespace(&["calibrate", sub, "--help"]);
        assert!(o.status.success(), "calibrate {sub} --help failed");
        texts.push((format!("help/calibrate-{sub}.txt"), o.stdout));
    }
    for (name, bytes) in &texts {
        let text = String::from_utf8_lossy(bytes);
        // Users' words: no reference to how the project is organised.
        for word in ["issue", "Issue", "TODO", "FIXME"] {
            if text.contains(word) {
                failures.push(format!("{name}: the help says `{word}`"));
            }
        }
        failures.extend(compare(name, &text));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn subcommands_are_listed_in_workflow_order() {
    let subs = subcommands();
    let pos = |c: &str| {
        subs.iter()
            .position(|s| s == c)
            .unwrap_or_else(|| panic!("{c} missing from {subs:?}"))
    };
    let order = [
        "demo",
        "calibrate",
        "lutgen",
        "map",
        "live",
        "longterm",
        "bench",
        "budget",
    ];
    for w in order.windows(2) {
        assert!(
            pos(w[0]) < pos(w[1]),
            "{} listed after {}: {subs:?}",
            w[0],
            w[1]
        );
    }
}

/// Main error messages: each is one line, says its cause once, and exits with 2.
#[test]
fn error_messages_match_their_expected_files_and_exit_with_2() {
    let dir = tempfile::tempdir().unwrap();
    let bad_toml = dir.path().join("bad.toml");
    std::fs::write(&bad_toml, "name = \"x\"\n[grid\n").unwrap();
    let not_a_lut = dir.path().join("not.lut");
    std::fs::write(&not_a_lut, b"not a LUT at all").unwrap();
    let site = Path::new(env!("CARGO_MANIFEST_DIR")).join("../luts/demo/site.toml");
    let cases: Vec<(&str, Vec<String>)> = vec![
        (
            "lutgen-missing-site",
            vec!["lutgen".into(), "/nope.toml".into()],
        ),
        (
            "lutgen-bad-toml",
            vec!["lutgen".into(), bad_toml.display().to_string()],
        ),
        (
            "map-bad-lut",
            vec![
                "map".into(),
                site.display().to_string(),
                "--frames".into(),
                dir.path().display().to_string(),
                "--lut".into(),
                not_a_lut.display().to_string(),
            ],
        ),
        (
            "change-eval-missing-data",
            vec!["change-eval".into(), "--data".into(), "/nope/cdnet".into()],
        ),
        (
            "check-frames-missing",
            vec![
                "check-frames".into(),
                "/nope/expected.bin".into(),
                "/nope/device.bin".into(),
            ],
        ),
    ];
    let mut failures = Vec::new();
    let tmp = dir.path().display().to_string();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .canonicalize()
        .unwrap()
        .display()
        .to_string();
    for (name, args) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = freespace(&args);
        let err = String::from_utf8_lossy(&o.stderr)
            .replace(&tmp, "<tmp>")
            .replace(&root, "<repo>");
        if o.status.code() != Some(2) {
            failures.push(format!("{name}: exit {:?}, want 2\n{err}", o.status.code()));
        }
        if err.trim().lines().count() != 1 {
            failures.push(format!("{name}: not one line:\n{err}"));
        }
        // A cause said twice (`a: b: b`) is the typical doubled chain.
        let parts: Vec<&str> = err.trim().split(": ").collect();
        if parts.windows(2).any(|w| w[0] == w[1]) {
            failures.push(format!("{name}: a cause is said twice: {err}"));
        }
        failures.extend(compare(&format!("errors/{name}.txt"), &err));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn usage_errors_exit_with_2_and_success_with_0() {
    let o = freespace(&["no-such-command"]);
    assert_eq!(o.status.code(), Some(2));
    let o = freespace(&["map", "--variant", "nope"]);
    assert_eq!(o.status.code(), Some(2));
    let o = freespace(&["--version"]);
    assert_eq!(o.status.code(), Some(0));
}

#[test]
fn frames_that_differ_are_a_failed_check_with_exit_1() {
    // Two valid, different map frame streams from the wire encoder.
    use freespace_core::map::{Cell, OccupancyMap};
    use freespace_core::wire;
    let dir = tempfile::tempdir().unwrap();
    let mut streams = Vec::new();
    for cell in [Cell::Free, Cell::Occupied] {
        let mut map = OccupancyMap::new(4, 3, vec![0u8; 13]).unwrap();
        map.cells_mut()[5] = cell as u8;
        let meta = wire::FrameMeta {
            site_id: 7,
            seq: 0,
            timestamp_us: 0,
        };
        let mut frame = vec![0u8; wire::max_frame_len(12)];
        let n = wire::encode_frame(&meta, &map, &mut frame).unwrap();
        frame.truncate(n);
        streams.push(frame);
    }
    let a = dir.path().join("a.bin");
    let b = dir.path().join("b.bin");
    std::fs::write(&a, &streams[0]).unwrap();
    std::fs::write(&b, &streams[1]).unwrap();
    let o = freespace(&["check-frames", a.to_str().unwrap(), a.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = freespace(&["check-frames", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The README's table of the host crate names every source file in its folder's row, and
/// names no file that is not there.
#[test]
fn readme_layout_table_matches_the_host_sources() {
    let host = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(host.join("../README.md")).unwrap();
    let mut rows = std::collections::BTreeMap::new();
    for line in readme.lines() {
        if let Some(rest) = line.strip_prefix("| `host/src/") {
            let (dir, rest) = rest.split_once("` | ").unwrap();
            let files = rest.split(" | ").next().unwrap();
            let names: Vec<String> = files
                .split_whitespace()
                .map(|f| f.trim_matches('`').to_string())
                .collect();
            rows.insert(dir.trim_end_matches('/').to_string(), names);
        }
    }
    let mut on_disk = std::collections::BTreeMap::<String, Vec<String>>::new();
    let mut stack = vec![host.join("src")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if matches!(p.extension().and_then(|x| x.to_str()), Some("rs" | "html")) {
                let rel = p.parent().unwrap().strip_prefix(host.join("src")).unwrap();
                on_disk
                    .entry(rel.display().to_string())
                    .or_default()
                    .push(p.file_name().unwrap().to_string_lossy().into_owned());
            }
        }
    }
    for names in on_disk.values_mut().chain(rows.values_mut()) {
        names.sort();
    }
    assert_eq!(
        rows, on_disk,
        "README layout table (left) against host/src (right)"
    );
}
