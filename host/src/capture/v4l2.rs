//! V4L2 capture of several cameras at once, behind the `v4l` feature.
//!
//! [`Camera::open`] opens a device by path, checks it can capture and stream, and negotiates
//! the requested size, one of the pixel formats of [`PixelFormat`] (in the caller's order of
//! preference) and the frame rate. Anything it cannot get is a [`CaptureError`] naming the
//! device and what it offers instead. [`Rig::start`] streams every camera (mmap buffers) on a
//! thread of its own and converts each frame to 8-bit luminance at once; frames reach the
//! caller as [`RigEvent`]s with the driver's timestamps, ready for [`crate::capture::grouping`].
//!
//! Timestamps: V4L2 drivers stamp buffers from `CLOCK_MONOTONIC` (vivid and uvcvideo do), one
//! clock for every camera of the machine, so frames of different cameras can be grouped by
//! time. A camera that fails mid-run (unplugged, `ENODEV`) sends [`RigEvent::Lost`] and its
//! thread ends; the others go on.
//!
//! May use [`crate::io::luma`], [`crate::capture::grouping`] and the `v4l` crate.

use crate::capture::grouping::TimedFrame;
use crate::io::luma::{to_luma, LumaError, PixelFormat};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use v4l::buffer::Type;
use v4l::capability::Flags as CapFlags;
use v4l::framesize::FrameSizeEnum;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, Format, FourCC};

/// What a camera of the site is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRequest {
    /// Device path, e.g. `/dev/video0`.
    pub path: PathBuf,
    /// Frame width in pixels (the site camera's `width`).
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Frames per second to ask for (drivers may round it).
    pub fps: u32,
    /// Acceptable pixel formats, most preferred first.
    pub formats: Vec<PixelFormat>,
}

/// Why a camera cannot be opened or streamed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// Nothing at the path.
    #[error("{}: no such camera (is it plugged in? `ls /dev/video*` lists the cameras)", .0.display())]
    NotFound(PathBuf),
    /// The device is in use by another program.
    #[error("{}: camera is busy (another program is using it)", .0.display())]
    Busy(PathBuf),
    /// Opening needs permissions the user lacks.
    #[error("{}: permission denied (add the user to the `video` group)", .0.display())]
    Permission(PathBuf),
    /// The device is not a streaming video capture device.
    #[error("{}: \"{card}\" is not a streaming video capture device", .path.display())]
    NotCapture {
        /// The device.
        path: PathBuf,
        /// The driver's name for it.
        card: String,
    },
    /// None of the acceptable pixel formats is offered.
    #[error("{}: cannot give {wanted}; it offers {offers}", .path.display())]
    Format {
        /// The device.
        path: PathBuf,
        /// The formats asked for, comma-separated.
        wanted: String,
        /// The formats it offers, comma-separated.
        offers: String,
    },
    /// The size is not offered in the chosen format.
    #[error("{}: cannot give {width}x{height} in {format}; it offers {offers}", .path.display())]
    Size {
        /// The device.
        path: PathBuf,
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// The negotiated format.
        format: PixelFormat,
        /// The sizes it offers in that format.
        offers: String,
    },
    /// The device went away while streaming (unplugged, `ENODEV`).
    #[error("{}: camera disconnected while streaming", .0.display())]
    Disconnected(PathBuf),
    /// A frame could not be converted to luminance.
    #[error("{}: cannot convert a frame to luminance", .path.display())]
    Luma {
        /// The device.
        path: PathBuf,
        /// The conversion error.
        source: LumaError,
    },
    /// Any other device error.
    #[error("{}: {what}", .path.display())]
    Io {
        /// The device.
        path: PathBuf,
        /// The step that failed.
        what: &'static str,
        /// The OS error.
        source: io::Error,
    },
}

impl CaptureError {
    fn io(path: &Path, what: &'static str, source: io::Error) -> CaptureError {
        // Linux errno values: ENOENT 2, ENXIO 6, EACCES 13, EBUSY 16, ENODEV 19.
        match source.raw_os_error() {
            Some(19) if what == "capture" => CaptureError::Disconnected(path.to_path_buf()),
            Some(2 | 6 | 19) => CaptureError::NotFound(path.to_path_buf()),
            Some(16) => CaptureError::Busy(path.to_path_buf()),
            Some(13) => CaptureError::Permission(path.to_path_buf()),
            _ => CaptureError::Io {
                path: path.to_path_buf(),
                what,
                source,
            },
        }
    }
}

/// An opened camera with its negotiated format.
pub struct Camera {
    dev: Device,
    path: PathBuf,
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: u32,
    fps: f64,
    card: String,
}

impl std::fmt::Debug for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

fn list<T: ToString>(items: impl IntoIterator<Item = T>) -> String {
    let v: Vec<String> = items.into_iter().map(|i| i.to_string()).collect();
    if v.is_empty() {
        "nothing".into()
    } else {
        v.join(", ")
    }
}

impl Camera {
    /// Opens and configures the camera of `req`: size, the first offered format of
    /// `req.formats`, and the frame rate (best effort: a driver without `S_PARM` keeps its
    /// own rate, which [`Camera::fps`] reports).
    pub fn open(req: &CameraRequest) -> Result<Camera, CaptureError> {
        let path = req.path.as_path();
        if !path.exists() {
            return Err(CaptureError::NotFound(path.to_path_buf()));
        }
        let dev = Device::with_path(path).map_err(|e| CaptureError::io(path, "open", e))?;
        let caps = dev
            .query_caps()
            .map_err(|e| CaptureError::io(path, "query capabilities", e))?;
        if !caps.capabilities.contains(CapFlags::VIDEO_CAPTURE)
            || !caps.capabilities.contains(CapFlags::STREAMING)
        {
            return Err(CaptureError::NotCapture {
                path: path.to_path_buf(),
                card: caps.card,
            });
        }
        let offered: Vec<FourCC> = dev
            .enum_formats()
            .map_err(|e| CaptureError::io(path, "list formats", e))?
            .into_iter()
            .map(|d| d.fourcc)
            .collect();
        let format = req
            .formats
            .iter()
            .copied()
            .find(|f| offered.iter().any(|o| o.repr == f.fourcc()))
            .ok_or_else(|| CaptureError::Format {
                path: path.to_path_buf(),
                wanted: list(&req.formats),
                offers: list(
                    offered
                        .iter()
                        .map(|f| f.str().unwrap_or("????").to_string()),
                ),
            })?;
        let fourcc = FourCC::new(&format.fourcc());
        let size_error = |dev: &Device| CaptureError::Size {
            path: path.to_path_buf(),
            width: req.width,
            height: req.height,
            format,
            offers: list(sizes(dev, fourcc)),
        };
        let mut want = Format::new(req.width, req.height, fourcc);
        // The driver keeps a padded stride from an earlier, wider format unless told 0.
        want.stride = 0;
        let got = dev
            .set_format(&want)
            .map_err(|e| CaptureError::io(path, "set format", e))?;
        if got.width != req.width || got.height != req.height {
            return Err(size_error(&dev));
        }
        if got.fourcc != fourcc {
            return Err(CaptureError::Format {
                path: path.to_path_buf(),
                wanted: format.to_string(),
                offers: list(
                    offered
                        .iter()
                        .map(|f| f.str().unwrap_or("????").to_string()),
                ),
            });
        }
        let stride = got.stride.max(format.min_stride(req.width as usize) as u32);
        let fps = match dev.set_params(&v4l::video::capture::Parameters::with_fps(req.fps.max(1))) {
            Ok(p) if p.interval.numerator > 0 => {
                p.interval.denominator as f64 / p.interval.numerator as f64
            }
            _ => dev
                .params()
                .ok()
                .filter(|p| p.interval.numerator > 0)
                .map_or(0.0, |p| {
                    p.interval.denominator as f64 / p.interval.numerator as f64
                }),
        };
        Ok(Camera {
            dev,
            path: path.to_path_buf(),
            format,
            width: req.width,
            height: req.height,
            stride,
            fps,
            card: caps.card,
        })
    }

    /// One line for logs: path, driver name, size, format, rate.
    pub fn describe(&self) -> String {
        format!(
            "{}: \"{}\" {}x{} {} {:.1} fps",
            self.path.display(),
            self.card,
            self.width,
            self.height,
            self.format,
            self.fps
        )
    }

    /// The device path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The negotiated pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The negotiated frame rate (0 when the driver does not say).
    pub fn fps(&self) -> f64 {
        self.fps
    }
}

/// Sets the control named `name` (as the driver names it, any case) on the device at `path`,
/// opened separately so that it works while the camera streams: `Some(v)` for integer, menu
/// and boolean controls, `None` to press a button control. Returns false when the device has
/// no such control.
pub fn set_control(path: &Path, name: &str, value: Option<i64>) -> Result<bool, CaptureError> {
    let dev = Device::with_path(path).map_err(|e| CaptureError::io(path, "open", e))?;
    let controls = dev
        .query_controls()
        .map_err(|e| CaptureError::io(path, "list controls", e))?;
    let Some(c) = controls.iter().find(|c| c.name.eq_ignore_ascii_case(name)) else {
        return Ok(false);
    };
    let value = match (value, c.typ) {
        (None, _) => v4l::control::Value::None,
        (Some(v), v4l::control::Type::Boolean) => v4l::control::Value::Boolean(v != 0),
        (Some(v), _) => v4l::control::Value::Integer(v),
    };
    dev.set_control(v4l::control::Control { id: c.id, value })
        .map_err(|e| CaptureError::io(path, "set control", e))?;
    Ok(true)
}

/// The discrete sizes a device offers in `fourcc` (stepwise ranges as `WxH..WxH`).
fn sizes(dev: &Device, fourcc: FourCC) -> Vec<String> {
    dev.enum_framesizes(fourcc)
        .unwrap_or_default()
        .into_iter()
        .map(|s| match s.size {
            FrameSizeEnum::Discrete(d) => format!("{}x{}", d.width, d.height),
            FrameSizeEnum::Stepwise(s) => format!(
                "{}x{}..{}x{}",
                s.min_width, s.min_height, s.max_width, s.max_height
            ),
        })
        .collect()
}

/// What the capture threads report.
#[derive(Debug)]
pub enum RigEvent {
    /// A frame in luminance, stamped with the driver's monotonic time in microseconds.
    Frame(TimedFrame<Vec<u8>>),
    /// A camera stopped delivering (unplugged or failed); its thread has ended.
    Lost {
        /// Camera index.
        camera: usize,
        /// Why, one line naming the device.
        reason: String,
    },
}

/// Cameras streaming on threads of their own; dropping it stops them.
pub struct Rig {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    events: Receiver<RigEvent>,
    described: Vec<String>,
}

/// Frames a camera thread may have queued before it waits for the consumer.
const QUEUE: usize = 64;

impl Rig {
    /// Starts streaming `cameras` (index = position, the site's camera order).
    pub fn start(cameras: Vec<Camera>) -> Rig {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, events) = mpsc::sync_channel(QUEUE);
        let described = cameras.iter().map(Camera::describe).collect();
        let threads = cameras
            .into_iter()
            .enumerate()
            .map(|(index, cam)| {
                let stop = stop.clone();
                let tx = tx.clone();
                std::thread::spawn(move || {
                    if let Err(e) = stream(index, &cam, &stop, &tx) {
                        let _ = tx.send(RigEvent::Lost {
                            camera: index,
                            reason: crate::error_chain(&e),
                        });
                    }
                })
            })
            .collect();
        Rig {
            stop,
            threads,
            events,
            described,
        }
    }

    /// The next event, or `None` after `timeout` without one (or when every camera ended).
    pub fn next(&self, timeout: Duration) -> Option<RigEvent> {
        self.events.recv_timeout(timeout).ok()
    }

    /// The next event if one is waiting, without blocking.
    pub fn try_next(&self) -> Option<RigEvent> {
        self.events.try_recv().ok()
    }

    /// One line per camera from [`Camera::describe`].
    pub fn described(&self) -> &[String] {
        &self.described
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Unblock threads waiting on a full queue.
        while self.events.try_recv().is_ok() {}
        for t in self.threads.drain(..) {
            while !t.is_finished() {
                while self.events.try_recv().is_ok() {}
                std::thread::sleep(Duration::from_millis(2));
            }
            let _ = t.join();
        }
    }
}

/// One camera's capture loop: mmap streaming until `stop` or an error.
fn stream(
    index: usize,
    cam: &Camera,
    stop: &AtomicBool,
    tx: &SyncSender<RigEvent>,
) -> Result<(), CaptureError> {
    let path = cam.path.as_path();
    let mut s = v4l::io::mmap::Stream::with_buffers(&cam.dev, Type::VideoCapture, 4)
        .map_err(|e| CaptureError::io(path, "allocate buffers", e))?;
    s.set_timeout(Duration::from_millis(2000));
    let (w, h) = (cam.width as usize, cam.height as usize);
    while !stop.load(Ordering::Relaxed) {
        let (bytes, meta) = s.next().map_err(|e| CaptureError::io(path, "capture", e))?;
        let used = (meta.bytesused as usize).min(bytes.len());
        let mut luma = vec![0u8; w * h];
        to_luma(
            cam.format,
            w,
            h,
            cam.stride as usize,
            &bytes[..used],
            &mut luma,
        )
        .map_err(|source| CaptureError::Luma {
            path: path.to_path_buf(),
            source,
        })?;
        let ts = meta.timestamp;
        let timestamp_us =
            u64::try_from(ts.sec).unwrap_or(0) * 1_000_000 + u64::try_from(ts.usec).unwrap_or(0);
        let frame = TimedFrame {
            camera: index,
            timestamp_us,
            frame: luma,
        };
        if tx.send(RigEvent::Frame(frame)).is_err() {
            break;
        }
    }
    Ok(())
}
