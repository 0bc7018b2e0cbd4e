//! The live page on loopback: what it shows ([`Status`], also written as `status.json`), the
//! HTTP server that serves it (`/`, `/status.json`, `/map.png`, `/camera/<n>.png`), and the page
//! itself, `page.html`, filled with the current status so that it is complete without script,
//! then kept current by its script polling `/status.json`.
//!
//! `page.html` is a template: `{{name}}` stands for a value (`site`, `source`, `frame`,
//! `running`, `rate`, `free`, `occupied`, `unknown`, `skipped`, and the camera table's `rows`
//! and the camera `views`), inserted HTML-escaped where it is text.
//!
//! The server is [`super::http`] (one client cannot stall another; only GET and HEAD).
//!
//! The fuser serves the same page for its fused map (`freespace fuse --page-port`), one row
//! per node instead of per camera and without camera views ([`Status::for_nodes`]).
//!
//! May use [`crate::setup::site`] and [`super::http`]; nothing else of the crate.

use super::http::{Handler, HttpServer, Limits, Reply};
use crate::setup::site::Site;
use anyhow::{Context, Result};
use image::{imageops, GrayImage, ImageFormat};
use serde::Serialize;
use std::io::Cursor;
use std::net::{SocketAddr, TcpListener};
use std::sync::{Arc, Mutex};

/// The page's template (see the module documentation).
const TEMPLATE: &str = include_str!("page.html");

/// One camera's state on the page.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct CameraStatus {
    /// The camera's name in the site.
    pub name: String,
    /// "waiting", "ok", "missed" (not in the last group) or "lost".
    pub state: String,
    /// Why it is missed or lost.
    pub detail: String,
    /// Groups it was in.
    pub frames: u64,
    /// Groups it missed.
    pub missed: u64,
}

/// What the page shows; shared between the loop and the server.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Status {
    /// The site's name.
    pub site: String,
    /// The frame source, described.
    pub source: String,
    /// The latest map frame's number.
    pub frame: u64,
    /// Map frames per second over the run.
    pub maps_per_second: f64,
    /// Free cells in the latest map.
    pub free: usize,
    /// Occupied cells in the latest map.
    pub occupied: usize,
    /// Unknown cells in the latest map.
    pub unknown: usize,
    /// Whether the source still delivers.
    pub running: bool,
    /// Groups skipped to keep the map current.
    pub skipped: u64,
    /// Every camera, in site order.
    pub cameras: Vec<CameraStatus>,
    /// The run's warnings: the last [`super::MAX_WARNINGS`].
    pub warnings: Vec<String>,
    /// Older warnings dropped to keep the list bounded.
    pub warnings_dropped: u64,
    /// Writes of map files or `status.json` that failed.
    pub write_failures: u64,
    /// The latest map as PNG.
    #[serde(skip)]
    pub map_png: Arc<Vec<u8>>,
    /// The latest view of every camera as PNG (empty until the first); none on the fuser's
    /// page.
    #[serde(skip)]
    pub view_png: Vec<Arc<Vec<u8>>>,
    /// What a row of the table is: `camera`, or `node` on the fuser's page.
    #[serde(skip)]
    pub unit: &'static str,
}

impl Status {
    /// Before the first map: every camera waiting, every one of `cells` cells unknown.
    pub fn new(site: &Site, source: String, cells: usize) -> Status {
        Status {
            site: site.name.clone(),
            source,
            frame: 0,
            maps_per_second: 0.0,
            free: 0,
            occupied: 0,
            unknown: cells,
            running: true,
            skipped: 0,
            warnings: Vec::new(),
            warnings_dropped: 0,
            write_failures: 0,
            cameras: site
                .cameras
                .iter()
                .map(|c| CameraStatus {
                    name: c.name.clone(),
                    state: "waiting".into(),
                    detail: String::new(),
                    frames: 0,
                    missed: 0,
                })
                .collect(),
            map_png: Arc::new(Vec::new()),
            view_png: site.cameras.iter().map(|_| Arc::new(Vec::new())).collect(),
            unit: "camera",
        }
    }

    /// The fuser's page before the first fused map: one row per node of `nodes`, waiting,
    /// no camera views, every one of `cells` cells unknown.
    pub fn for_nodes(site: &Site, source: String, cells: usize, nodes: &[String]) -> Status {
        let mut st = Status::new(site, source, cells);
        st.cameras = nodes
            .iter()
            .map(|n| CameraStatus {
                name: n.clone(),
                state: "waiting".into(),
                detail: String::new(),
                frames: 0,
                missed: 0,
            })
            .collect();
        st.view_png.clear();
        st.unit = "node";
        st
    }

    /// The page, filled with this status.
    pub fn page(&self) -> String {
        let rows: String = self
            .cameras
            .iter()
            .enumerate()
            .map(|(c, cam)| {
                format!(
                    "<tr id=\"cam-{c}\" data-state=\"{state}\"><td>{name}</td><td class=\"state\">{state}</td>\
                     <td class=\"frames\">{frames}</td><td class=\"missed\">{missed}</td><td class=\"detail\">{detail}</td></tr>",
                    name = esc(&cam.name),
                    state = esc(&cam.state),
                    frames = cam.frames,
                    missed = cam.missed,
                    detail = esc(&cam.detail)
                )
            })
            .collect();
        let views: String = self
            .cameras
            .iter()
            .take(self.view_png.len())
            .enumerate()
            .map(|(c, cam)| {
                format!(
                    "<figure><img class=\"view\" id=\"view-{c}\" src=\"/camera/{c}.png?frame={f}\" alt=\"{n}\">\
                     <figcaption>{n}</figcaption></figure>",
                    f = self.frame,
                    n = esc(&cam.name)
                )
            })
            .collect();
        fill(TEMPLATE, |key| match key {
            "site" => Some(esc(&self.site)),
            "source" => Some(esc(&self.source)),
            "frame" => Some(self.frame.to_string()),
            "running" => Some(self.running.to_string()),
            "rate" => Some(format!("{:.1}", self.maps_per_second)),
            "occupied" => Some(self.occupied.to_string()),
            "free" => Some(self.free.to_string()),
            "unknown" => Some(self.unknown.to_string()),
            "skipped" => Some(self.skipped.to_string()),
            "unit" => Some(self.unit.to_string()),
            "rows" => Some(rows.clone()),
            "views" => Some(views.clone()),
            _ => None,
        })
    }
}

/// Replaces every `{{key}}` of `template` by `value(key)` in one pass (a value is never
/// scanned again); a key without a value stays as it is.
fn fill(template: &str, value: impl Fn(&str) -> Option<String>) -> String {
    let mut out = String::with_capacity(template.len() * 2);
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        match after
            .find("}}")
            .and_then(|end| Some((end, value(&after[..end])?)))
        {
            Some((end, v)) => {
                out.push_str(&v);
                rest = &after[end + 2..];
            }
            None => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// Text made safe inside HTML elements and quoted attributes.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A gray image as PNG, scaled down to at most `max_w` pixels wide (empty if the size is
/// wrong).
pub(crate) fn png_gray(pixels: &[u8], w: u32, h: u32, max_w: u32) -> Vec<u8> {
    let Some(img) = GrayImage::from_raw(w, h, pixels.to_vec()) else {
        return Vec::new();
    };
    let img = if w > max_w {
        imageops::resize(
            &img,
            max_w,
            (h * max_w / w).max(1),
            imageops::FilterType::Triangle,
        )
    } else {
        img
    };
    let mut buf = Cursor::new(Vec::new());
    let _ = img.write_to(&mut buf, ImageFormat::Png);
    buf.into_inner()
}

/// The page's server on loopback until [`Server::stop`]: [`super::http`] with its default
/// limits, answering [`route`].
pub(crate) struct Server {
    http: HttpServer,
}

impl Server {
    /// Serves the page for `status` on `127.0.0.1:port` (0: any free port).
    pub fn start(port: u16, status: Arc<Mutex<Status>>) -> Result<Server> {
        let listener = TcpListener::bind(("127.0.0.1", port))
            .with_context(|| format!("cannot serve on 127.0.0.1:{port}"))?;
        let handler: Arc<Handler> = Arc::new(move |path: &str| {
            let st = status.lock().unwrap_or_else(|e| e.into_inner()).clone();
            route(&st, path)
        });
        let http = HttpServer::start(listener, Limits::default(), handler)
            .with_context(|| format!("cannot serve on 127.0.0.1:{port}"))?;
        Ok(Server { http })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.http.addr()
    }

    /// Stops serving and waits for the accepting thread.
    pub fn stop(self) {
        self.http.stop();
    }
}

/// What a path answers: the page, the status, the map or a camera view.
fn route(st: &Status, path: &str) -> Reply {
    let (body, kind, code): (Vec<u8>, &'static str, u16) = match path {
        "/" | "/index.html" => (st.page().into_bytes(), "text/html; charset=utf-8", 200),
        "/status.json" => (
            serde_json::to_vec(st).unwrap_or_default(),
            "application/json",
            200,
        ),
        "/map.png" => (st.map_png.to_vec(), "image/png", 200),
        u => match u
            .strip_prefix("/camera/")
            .and_then(|s| s.strip_suffix(".png"))
            .and_then(|s| s.parse::<usize>().ok())
            .and_then(|c| st.view_png.get(c))
        {
            Some(png) => (png.to_vec(), "image/png", 200),
            None => (b"not found".to_vec(), "text/plain", 404),
        },
    };
    Reply { code, kind, body }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_replaces_known_keys_once_and_keeps_the_rest() {
        let v = |k: &str| match k {
            "a" => Some("{{b}}".to_string()),
            "b" => Some("B".to_string()),
            _ => None,
        };
        assert_eq!(fill("x{{a}}y{{b}}z{{c}}{{", v), "x{{b}}yBz{{c}}{{");
    }

    #[test]
    fn the_page_is_filled_and_escaped() {
        let st = Status {
            site: "demo <&>".into(),
            source: "replay of \"x\"".into(),
            frame: 42,
            maps_per_second: 12.345,
            free: 10,
            occupied: 20,
            unknown: 30,
            running: true,
            skipped: 3,
            warnings: vec![],
            warnings_dropped: 0,
            write_failures: 0,
            cameras: vec![CameraStatus {
                name: "c<1>".into(),
                state: "lost".into(),
                detail: "gone & away".into(),
                frames: 2,
                missed: 1,
            }],
            map_png: Arc::new(Vec::new()),
            view_png: vec![Arc::new(Vec::new())],
            unit: "camera",
        };
        let page = st.page();
        assert!(page.contains("<th>camera</th>"));
        assert!(!page.contains("{{"), "{page}");
        assert!(page.contains("<title>freespace live: demo &lt;&amp;&gt;</title>"));
        assert!(page.contains("<body data-frame=\"42\" data-running=\"true\">"));
        assert!(page.contains("<span id=\"rate\">12.3</span>"));
        assert!(page.contains("<p id=\"source\">replay of &quot;x&quot;</p>"));
        assert!(page.contains("<tr id=\"cam-0\" data-state=\"lost\"><td>c&lt;1&gt;</td>"));
        assert!(page.contains("<td class=\"detail\">gone &amp; away</td>"));
        assert!(page.contains("src=\"/camera/0.png?frame=42\""));
        assert!(page.contains("let shown = 42;"));
    }

    #[test]
    fn the_fusers_page_has_a_row_per_node_and_no_views() {
        let site = Site {
            name: "s".into(),
            path: "site.toml".into(),
            grid: freespace_core::map::Grid {
                origin_x: 0.0,
                origin_y: 0.0,
                cell_size: 50.0,
                cols: 4,
                rows: 3,
            },
            cameras: vec![],
            zones: vec![],
        };
        let mut st = Status::for_nodes(&site, "fused".into(), 12, &["n1".into(), "n2".into()]);
        assert_eq!(st.cameras[0].state, "waiting");
        for c in &mut st.cameras {
            c.state = "online".into();
        }
        let page = st.page();
        assert!(page.contains("<th>node</th>"), "{page}");
        assert!(page.contains("<td>n1</td>") && page.contains("<td>n2</td>"));
        assert!(!page.contains("class=\"view\""), "no camera views: {page}");
    }
}
