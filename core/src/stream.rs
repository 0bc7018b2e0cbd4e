//! The line-buffered streaming kernel: the image-based algorithm of the paper (section 4.1,
//! equations 4 and 5) fed one camera line at a time, as a capture interface delivers them.
//!
//! A device never holds a whole image: each line is differenced against the same row of its
//! camera's background (in flash) as soon as it arrives, and every pixel that still sees the
//! floor marks the cell of its `L_I` entry free; then the camera's extra mappings whose pixel
//! is in the line (see "Extra mappings" in [`freespace_luts`], found by a binary search in the
//! camera's sorted extra list, so lines may come in any order) free their cells the same way.
//! Lines of different cameras may arrive interleaved in any order. The map is double
//! buffered: [`StreamKernel::finish_frame`] closes the map being built and publishes it
//! ([`StreamKernel::map`]) while the next frame is built in the other buffer.
//!
//! # Missing lines and cameras
//!
//! Every frame starts from "occupied where a camera could see, unknown elsewhere" (the paper's
//! model of occupied space), so free evidence is never carried over from an earlier frame. When
//! a camera misses lines or a whole frame, its missing pixels contribute no evidence at all:
//! at the end of such a frame every cell that is not free is set to occupied if a pixel of a
//! delivered line views it, or to unknown if none does. The result is the map of the pixels
//! that did arrive, exactly what [`crate::evidence`] fusion of the delivered lines gives.
//!
//! # Contract
//!
//! [`StreamKernel::new`] checks the LUT, the backgrounds and the map storage once. After that,
//! [`StreamKernel::push_line`] checks only the line's camera, row and length, and the inner
//! inner loop cannot panic or allocate: every index was proved in range by [`Lut::parse`]
//! (the 2-byte loop relies on that proof for its one unchecked store, see `free_line_u16`).
//! With every line of every camera delivered, the map equals [`crate::kernel::compute`]'s
//! (tested).

use crate::luts::{IndexWidth, Lut};
use crate::map::{Cell, MapError, OccupancyMap};

const FREE: u8 = Cell::Free as u8;
const OCCUPIED: u8 = Cell::Occupied as u8;
const UNKNOWN: u8 = Cell::Unknown as u8;

/// The tallest camera image the kernel tracks, in rows (its per-camera record of delivered
/// rows is a fixed bit set of this many bits).
pub const MAX_ROWS: usize = 2048;
const ROW_WORDS: usize = MAX_ROWS / 32;

/// Why a [`StreamKernel`] cannot be built for a LUT, backgrounds and map storage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StreamError {
    /// The LUT has more cameras than the kernel's capacity `N`.
    TooManyCameras {
        /// Cameras in the LUT.
        cameras: usize,
        /// The kernel's capacity.
        capacity: usize,
    },
    /// A camera is taller than [`MAX_ROWS`].
    TooManyRows {
        /// Camera index.
        camera: usize,
        /// Its height.
        rows: usize,
    },
    /// The number of backgrounds differs from the LUT's camera count.
    BackgroundCount {
        /// Cameras in the LUT.
        expected: usize,
        /// Backgrounds given.
        got: usize,
    },
    /// A background has the wrong number of pixels.
    BackgroundSize {
        /// Camera index.
        camera: usize,
        /// Pixels the LUT expects.
        expected: usize,
        /// Pixels given.
        got: usize,
    },
    /// A map buffer does not fit the LUT's map.
    Map(MapError),
}

impl core::fmt::Display for StreamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            StreamError::TooManyCameras { cameras, capacity } => write!(
                f,
                "the LUT has {cameras} cameras, the streaming kernel holds {capacity}"
            ),
            StreamError::TooManyRows { camera, rows } => write!(
                f,
                "camera {camera} has {rows} rows, the streaming kernel tracks {MAX_ROWS}"
            ),
            StreamError::BackgroundCount { expected, got } => {
                write!(f, "{got} backgrounds given, the LUT has {expected} cameras")
            }
            StreamError::BackgroundSize {
                camera,
                expected,
                got,
            } => write!(
                f,
                "camera {camera}: background has {got} pixels, the LUT expects {expected}"
            ),
            StreamError::Map(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for StreamError {}

impl From<MapError> for StreamError {
    fn from(e: MapError) -> Self {
        StreamError::Map(e)
    }
}

/// Why a line was rejected; a rejected line contributes nothing to the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LineError {
    /// No frame is open: [`StreamKernel::begin_frame`] was not called.
    NoFrame,
    /// The camera index is not one of the LUT's.
    Camera(usize),
    /// The row is past the camera's last row.
    Row {
        /// Camera index.
        camera: usize,
        /// The row given.
        row: usize,
    },
    /// The line does not have the camera's width.
    Length {
        /// Camera index.
        camera: usize,
        /// Pixels expected.
        expected: usize,
        /// Pixels given.
        got: usize,
    },
    /// The row was already delivered in this frame.
    Duplicate {
        /// Camera index.
        camera: usize,
        /// The row given twice.
        row: usize,
    },
}

impl core::fmt::Display for LineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            LineError::NoFrame => write!(f, "line outside a frame"),
            LineError::Camera(c) => write!(f, "line of unknown camera {c}"),
            LineError::Row { camera, row } => {
                write!(f, "camera {camera}: row {row} is past the image")
            }
            LineError::Length {
                camera,
                expected,
                got,
            } => write!(
                f,
                "camera {camera}: line of {got} pixels, the camera is {expected} wide"
            ),
            LineError::Duplicate { camera, row } => {
                write!(f, "camera {camera}: row {row} delivered twice")
            }
        }
    }
}

impl core::error::Error for LineError {}

/// What arrived in one frame, per camera: returned by [`StreamKernel::finish_frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameReport<const N: usize> {
    /// Number of cameras of the LUT (the first `cameras` entries below are meaningful).
    pub cameras: usize,
    /// Lines delivered per camera.
    pub lines: [u16; N],
    /// Lines expected per camera (its height).
    pub expected: [u16; N],
    /// Lines rejected in the frame (see [`LineError`]).
    pub rejected: u32,
}

impl<const N: usize> FrameReport<N> {
    /// Lines camera `c` missed in the frame (0 past the last camera).
    pub fn missing_lines(&self, c: usize) -> u16 {
        match (self.expected.get(c), self.lines.get(c)) {
            (Some(&e), Some(&l)) if c < self.cameras => e.saturating_sub(l),
            _ => 0,
        }
    }

    /// Whether camera `c` delivered no line at all.
    pub fn camera_missing(&self, c: usize) -> bool {
        c < self.cameras && self.lines.get(c) == Some(&0)
    }

    /// Whether every camera delivered every line.
    pub fn is_complete(&self) -> bool {
        (0..self.cameras).all(|c| self.missing_lines(c) == 0)
    }
}

#[derive(Debug, Clone, Copy)]
struct CameraState<'a> {
    table: &'a [u8],
    background: &'a [u8],
    width: usize,
    height: usize,
    threshold: u8,
    lines: u16,
    rows: [u32; ROW_WORDS],
}

impl CameraState<'_> {
    const EMPTY: CameraState<'static> = CameraState {
        table: &[],
        background: &[],
        width: 0,
        height: 0,
        threshold: 0,
        lines: 0,
        rows: [0; ROW_WORDS],
    };

    fn has_row(&self, row: usize) -> bool {
        self.rows
            .get(row / 32)
            .is_some_and(|w| w & (1 << (row % 32)) != 0)
    }
}

/// The streaming kernel for up to `N` cameras over two map buffers `S` (each `cells + 1`
/// bytes): one being built, one published (paper, section 4.1, fed line by line).
pub struct StreamKernel<'a, S, const N: usize> {
    lut: Lut<'a>,
    /// The compact `L_I`'s step per code on this LUT's map.
    steps: [u32; 256],
    cams: [CameraState<'a>; N],
    cameras: usize,
    build: OccupancyMap<S>,
    front: OccupancyMap<S>,
    open: bool,
    rejected: u32,
}

impl<'a, S: AsRef<[u8]> + AsMut<[u8]>, const N: usize> StreamKernel<'a, S, N> {
    /// Builds the kernel for `lut` with one background per camera (row-major, the camera's
    /// size) and two map buffers of `cells + 1` bytes. Both maps start all unknown.
    pub fn new(
        lut: &Lut<'a>,
        backgrounds: &[&'a [u8]],
        build: S,
        front: S,
    ) -> Result<Self, StreamError> {
        let cameras = lut.camera_count();
        if cameras > N {
            return Err(StreamError::TooManyCameras {
                cameras,
                capacity: N,
            });
        }
        if backgrounds.len() != cameras {
            return Err(StreamError::BackgroundCount {
                expected: cameras,
                got: backgrounds.len(),
            });
        }
        let mut cams = [CameraState::EMPTY; N];
        for (c, (state, info)) in cams.iter_mut().zip(lut.cameras()).enumerate() {
            let (width, height) = (info.width as usize, info.height as usize);
            if height > MAX_ROWS {
                return Err(StreamError::TooManyRows {
                    camera: c,
                    rows: height,
                });
            }
            let background = backgrounds.get(c).copied().unwrap_or(&[]);
            if background.len() != info.pixel_count() {
                return Err(StreamError::BackgroundSize {
                    camera: c,
                    expected: info.pixel_count(),
                    got: background.len(),
                });
            }
            *state = CameraState {
                table: lut.image_table(c).map_or(&[], |t| t.as_bytes()),
                background,
                width,
                height,
                threshold: info.threshold,
                lines: 0,
                rows: [0; ROW_WORDS],
            };
        }
        Ok(StreamKernel {
            lut: *lut,
            steps: crate::luts::compact::steps(lut.cols()),
            cams,
            cameras,
            build: OccupancyMap::new(lut.cols(), lut.rows(), build)?,
            front: OccupancyMap::new(lut.cols(), lut.rows(), front)?,
            open: false,
            rejected: 0,
        })
    }

    /// The LUT the kernel reads.
    pub fn lut(&self) -> &Lut<'a> {
        &self.lut
    }

    /// Opens a frame (the frame-sync edge): the build map starts occupied wherever some camera
    /// could see and unknown elsewhere, and no line is delivered yet. A frame still open is
    /// abandoned; the published map stays the last finished one.
    pub fn begin_frame(&mut self) {
        let store = self.build.storage_mut();
        for (m, &cov) in store.iter_mut().zip(self.lut.coverage()) {
            *m = if cov > 0 { OCCUPIED } else { UNKNOWN };
        }
        for cam in self.cams.iter_mut() {
            cam.lines = 0;
            cam.rows = [0; ROW_WORDS];
        }
        self.open = true;
        self.rejected = 0;
    }

    /// Whether a frame is open.
    pub fn frame_open(&self) -> bool {
        self.open
    }

    /// Whether every camera has delivered every line of the open frame.
    pub fn frame_complete(&self) -> bool {
        self.open
            && self
                .cams
                .iter()
                .take(self.cameras)
                .all(|c| c.lines as usize == c.height)
    }

    /// Consumes row `row` of camera `camera` against its background row and `L_I` row
    /// (equations 4 and 5). A rejected line changes nothing and is counted in the report.
    pub fn push_line(&mut self, camera: usize, row: usize, pixels: &[u8]) -> Result<(), LineError> {
        let r = self.check_line(camera, row, pixels.len());
        if r.is_err() {
            self.rejected = self.rejected.saturating_add(1);
        }
        r?;
        let width_bytes = self.lut.cell_index_width();
        let lut = self.lut;
        let store = self.build.storage_mut();
        let Some(cam) = self.cams.get_mut(camera) else {
            return Err(LineError::Camera(camera));
        };
        let start = row * cam.width;
        let end = start + cam.width;
        let bg = cam.background.get(start..end).unwrap_or(&[]);
        let w = width_bytes.bytes();
        let table = cam.table.get(start * w..end * w).unwrap_or(&[]);
        // The plain `L_I` where the LUT holds it, else (a device's LUT) the compact one.
        let compact = if cam.table.is_empty() {
            lut.compact_row(camera, row as u32)
        } else {
            None
        };
        match (compact, width_bytes) {
            (Some(line), _) => {
                let sentinel = self.lut.cell_sentinel() as usize;
                // SAFETY: `line` is a row of the parsed LUT's compact `L_I`, every cell of
                // which `Lut::parse` decoded and proved below the sentinel (or the sentinel,
                // in a raw block); `store` is the map storage, `sentinel + 1` bytes.
                #[allow(unsafe_code)]
                unsafe {
                    free_line_compact(
                        &line,
                        &self.steps,
                        pixels,
                        bg,
                        cam.threshold,
                        store,
                        sentinel,
                    )
                };
            }
            (None, IndexWidth::U16) => {
                let sentinel = self.lut.cell_sentinel() as usize;
                // SAFETY: `table` is a row of the parsed LUT's `L_I`, whose entries
                // `Lut::parse` proved at most the sentinel; `store` is the map storage,
                // `cells + 1 = sentinel + 1` bytes (checked by `OccupancyMap::new`).
                #[allow(unsafe_code)]
                unsafe {
                    free_line_u16(table, pixels, bg, cam.threshold, store, sentinel)
                };
            }
            (None, IndexWidth::U32) => free_line_u32(table, pixels, bg, cam.threshold, store),
        }
        if let Some(extras) = lut.extras(camera) {
            let tau = cam.threshold as u32;
            for (p, cell) in extras.pixels(start as u32, end as u32).iter() {
                let x = (p as usize).wrapping_sub(start);
                if let (Some(&l), Some(&b)) = (pixels.get(x), bg.get(x)) {
                    if abs_diff(l, b) <= tau {
                        if let Some(m) = store.get_mut(cell as usize) {
                            *m = FREE;
                        }
                    }
                }
            }
        }
        if let Some(word) = cam.rows.get_mut(row / 32) {
            *word |= 1 << (row % 32);
        }
        cam.lines = cam.lines.saturating_add(1);
        Ok(())
    }

    fn check_line(&self, camera: usize, row: usize, len: usize) -> Result<(), LineError> {
        if !self.open {
            return Err(LineError::NoFrame);
        }
        let cam = match self.cams.get(camera) {
            Some(c) if camera < self.cameras => c,
            _ => return Err(LineError::Camera(camera)),
        };
        if row >= cam.height {
            return Err(LineError::Row { camera, row });
        }
        if len != cam.width {
            return Err(LineError::Length {
                camera,
                expected: cam.width,
                got: len,
            });
        }
        if cam.has_row(row) {
            return Err(LineError::Duplicate { camera, row });
        }
        Ok(())
    }

    /// Closes the open frame and publishes its map (the buffers swap). If a camera missed
    /// lines, every cell that is not free becomes occupied when a delivered pixel views it and
    /// unknown otherwise. Without an open frame, publishes nothing and reports no lines.
    pub fn finish_frame(&mut self) -> FrameReport<N> {
        let mut report = FrameReport {
            cameras: self.cameras,
            lines: [0; N],
            expected: [0; N],
            rejected: self.rejected,
        };
        for (c, cam) in self.cams.iter().enumerate().take(self.cameras) {
            if let (Some(l), Some(e)) = (report.lines.get_mut(c), report.expected.get_mut(c)) {
                *l = cam.lines;
                *e = cam.height.min(u16::MAX as usize) as u16;
            }
        }
        if !self.open {
            return report;
        }
        if !report.is_complete() {
            self.fall_back();
        }
        core::mem::swap(&mut self.build, &mut self.front);
        self.open = false;
        report
    }

    /// Recomputes "seen" from the delivered lines only (the degraded path, once per frame).
    fn fall_back(&mut self) {
        let w = self.lut.cell_index_width();
        let lut = self.lut;
        let store = self.build.storage_mut();
        for m in store.iter_mut() {
            if *m != FREE {
                *m = UNKNOWN;
            }
        }
        for (c, cam) in self.cams.iter().enumerate().take(self.cameras) {
            if cam.width == 0 {
                continue;
            }
            for (p, cell) in lut.extras(c).into_iter().flat_map(|x| x.iter()) {
                if !cam.has_row(p as usize / cam.width) {
                    continue;
                }
                if let Some(m) = store.get_mut(cell as usize) {
                    if *m == UNKNOWN {
                        *m = OCCUPIED;
                    }
                }
            }
            let row_bytes = cam.width * w.bytes();
            let mut seen = |cell: usize| {
                if let Some(m) = store.get_mut(cell) {
                    if *m == UNKNOWN {
                        *m = OCCUPIED;
                    }
                }
            };
            if cam.table.is_empty() {
                // A LUT with the compact `L_I` only: each delivered row's span, decoded.
                for row in (0..cam.height).filter(|&r| cam.has_row(r)) {
                    let cells = lut.compact_row(c, row as u32).map(|r| r.cells());
                    cells.into_iter().flatten().for_each(|x| seen(x as usize));
                }
                continue;
            }
            for (row, entries) in cam.table.chunks_exact(row_bytes).enumerate() {
                if !cam.has_row(row) {
                    continue;
                }
                for cell in entries.chunks_exact(w.bytes()).map(|e| match *e {
                    [a, b] => u16::from_le_bytes([a, b]) as usize,
                    [a, b, c, d] => u32::from_le_bytes([a, b, c, d]) as usize,
                    _ => usize::MAX,
                }) {
                    seen(cell);
                }
            }
        }
        // The sentinel byte is scratch; keep it from reading as a cell state.
        if let Some(s) = store.last_mut() {
            *s = UNKNOWN;
        }
    }

    /// The published map: the last finished frame (all unknown before the first).
    pub fn map(&self) -> &OccupancyMap<S> {
        &self.front
    }
}

/// `|l - b|` (eq. 4) in one instruction on a Cortex-M with the DSP extension: USAD8 sums the
/// absolute differences of four byte lanes, and the three upper lanes are zero here.
#[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
#[inline(always)]
fn abs_diff(l: u8, b: u8) -> u32 {
    let d: u32;
    // SAFETY: USAD8 reads two registers and writes one; it touches no memory, stack or flags.
    // The firmware's map frames, computed with it, must equal the host's (computed with the
    // portable definition) byte for byte: `tests/run.sh` checks that in QEMU.
    #[allow(unsafe_code)]
    unsafe {
        core::arch::asm!(
            "usad8 {d}, {l}, {b}",
            d = lateout(reg) d,
            l = in(reg) l as u32,
            b = in(reg) b as u32,
            options(pure, nomem, nostack, preserves_flags)
        );
    }
    d
}

/// `|l - b|` (eq. 4), portable.
#[cfg(not(all(target_arch = "arm", feature = "arm-dsp")))]
#[inline(always)]
fn abs_diff(l: u8, b: u8) -> u32 {
    l.abs_diff(b) as u32
}

/// Eq. 4 for four pixels at once, a byte lane each (`l` live, `b` background, `tau4` the
/// threshold in every lane): a lane is zero exactly where `|l - b| <= tau`. On a Cortex-M with
/// the DSP extension four instructions: the two saturating differences `l - b` and `b - l`
/// (one of them is zero), their OR `|l - b|`, and `|l - b| - tau`, saturating at zero.
#[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
#[inline(always)]
fn far4(l: u32, b: u32, tau4: u32) -> u32 {
    let d: u32;
    // SAFETY: UQSUB8 and ORR read and write registers only; they touch no memory or stack and
    // leave the flags as they are. The scratch register is an output distinct from the
    // inputs, and `l`'s register, which becomes `d`, is written only after its last read. The firmware's map frames, computed with it, must equal the host's (computed
    // with the portable definition) byte for byte, and the on-target tests compare both on
    // every lane value: `tests/run.sh` runs them in QEMU.
    #[allow(unsafe_code)]
    unsafe {
        core::arch::asm!(
            "uqsub8 {t}, {l}, {b}",
            "uqsub8 {l}, {b}, {l}",
            "orr {l}, {l}, {t}",
            "uqsub8 {l}, {l}, {tau}",
            l = inout(reg) l => d,
            b = in(reg) b,
            tau = in(reg) tau4,
            t = out(reg) _,
            options(pure, nomem, nostack, preserves_flags)
        );
    }
    d
}

/// [`far4`], portable: lane by lane.
#[cfg(not(all(target_arch = "arm", feature = "arm-dsp")))]
#[inline(always)]
fn far4(l: u32, b: u32, tau4: u32) -> u32 {
    let (l, b, t) = (l.to_le_bytes(), b.to_le_bytes(), tau4.to_le_bytes());
    let lane = |i: usize| l[i].abs_diff(b[i]).saturating_sub(t[i]);
    u32::from_le_bytes([lane(0), lane(1), lane(2), lane(3)])
}

/// [`far4`] as the firmware's on-target tests call it (the DSP instructions there, the
/// portable lanes elsewhere).
#[doc(hidden)]
pub fn far4_for_tests(l: u32, b: u32, tau4: u32) -> u32 {
    far4(l, b, tau4)
}

/// The inner loop for a LUT with 2-byte cell indices (paper, section 4.1, sentinel
/// addressing): for each pixel of one line, `|live - background| <= tau` (eq. 4) marks the
/// cell of its `L_I` entry free (eq. 5). Pixels that view no cell point at the sentinel byte
/// after the map. `table` holds the line's little-endian entries; the shortest of the three
/// inputs bounds the loop.
///
/// The difference is one instruction on the target ([`abs_diff`], USAD8) and one compare.
///
/// # Safety
///
/// Every entry of `table` must be at most `sentinel`, and `map` longer than `sentinel`: both
/// hold for a row of [`Lut::image_table`] (checked by [`Lut::parse`]) and an
/// [`OccupancyMap`]'s storage (checked by [`OccupancyMap::new`]). The store is then in bounds
/// without a check, which keeps the loop within the instruction budget of the firmware.
#[inline(never)]
#[allow(unsafe_code)]
unsafe fn free_line_u16(
    table: &[u8],
    live: &[u8],
    background: &[u8],
    tau: u8,
    map: &mut [u8],
    sentinel: usize,
) {
    if map.len() <= sentinel {
        return;
    }
    let tau = tau as u32;
    let (entries, _) = table.as_chunks::<2>();
    for ((e, &l), &b) in entries.iter().zip(live).zip(background) {
        if abs_diff(l, b) <= tau {
            let cell = u16::from_le_bytes(*e) as usize;
            debug_assert!(cell < map.len(), "cell {cell} out of range");
            // SAFETY: `cell <= sentinel < map.len()` by the caller's contract and the check
            // above. Debug builds check it; the stream tests run it over random LUTs.
            unsafe { *map.get_unchecked_mut(cell) = FREE };
        }
    }
}

/// The inner loop over a line's compact `L_I` (see [`crate::luts::compact`]): only the
/// pixels of the row's span are read; per coded block the running cell advances by each
/// pixel's step, and a pixel with `|live - background| <= tau` (eq. 4) marks it free (eq. 5);
/// a raw block is read by [`free_line_u16`] (or [`free_line_u32`]), as a row of `L_I`.
///
/// # Safety
///
/// `line` must be a row of a LUT checked by [`Lut::parse`] (which decoded every block and
/// proved each cell inside the span below the sentinel, each raw entry at most the sentinel)
/// with `steps` the [`crate::luts::compact::steps`] of its columns, and `map` longer than
/// `sentinel`. The store is then in bounds without a check.
#[inline(never)]
#[allow(unsafe_code)]
unsafe fn free_line_compact(
    line: &crate::luts::CompactRow<'_>,
    steps: &[u32; 256],
    live: &[u8],
    background: &[u8],
    tau: u8,
    map: &mut [u8],
    sentinel: usize,
) {
    use crate::luts::compact::BLOCK;
    use crate::luts::Block;
    if map.len() <= sentinel {
        return;
    }
    let tau_byte = tau;
    let tau = tau as u32;
    let span = line.start as usize..line.end as usize;
    let (Some(live), Some(background)) = (live.get(span.clone()), background.get(span)) else {
        return;
    };
    let lanes = live.chunks(BLOCK).zip(background.chunks(BLOCK));
    for (block, (live, background)) in line.blocks().zip(lanes) {
        match block {
            Block::Coded { start, codes } => {
                // SAFETY: as this function's, passed on.
                unsafe { free_coded(start, codes, live, background, steps, tau, map) }
            }
            Block::Raw(t) => match t.width() {
                // SAFETY: `Lut::parse` proved every raw entry at most the sentinel, and
                // `map.len() > sentinel` was checked above: `free_line_u16`'s contract.
                IndexWidth::U16 => unsafe {
                    free_line_u16(t.as_bytes(), live, background, tau_byte, map, sentinel)
                },
                IndexWidth::U32 => free_line_u32(t.as_bytes(), live, background, tau_byte, map),
            },
        }
    }
}

/// One coded block of [`free_line_compact`]: the running cell from `start` by each pixel's
/// step, a store of `Free` where the pixel shows no difference; the shortest of the three
/// inputs bounds the loop. Four pixels per pass: their differences in one word ([`far4`]),
/// and the loop's own two instructions counted once for the four.
///
/// # Safety
///
/// Every cell the codes decode to from `start` (for the pixels the loop reaches) must be
/// below `map.len()`: [`free_line_compact`]'s contract.
#[inline(never)]
#[allow(unsafe_code)]
unsafe fn free_coded(
    start: u32,
    codes: &[u8],
    live: &[u8],
    background: &[u8],
    steps: &[u32; 256],
    tau: u32,
    map: &mut [u8],
) {
    let n = codes.len().min(live.len()).min(background.len());
    let (codes, live, background) = (&codes[..n], &live[..n], &background[..n]);
    let len = map.len();
    let base = map.as_mut_ptr();
    // The running cell as a pointer into the map (one register less than a base and an
    // index, which keeps the loop's values in registers): `at = base + cell`.
    let mut cell = start;
    let mut at = base.wrapping_add(start as usize);
    let mut one = |step: u32, free: bool| {
        cell = cell.wrapping_add(step);
        // A step is a signed cell difference (`freespace_luts::compact::step`).
        at = at.wrapping_offset(step as i32 as isize);
        if free {
            debug_assert!((cell as usize) < len, "cell {cell} out of range");
            // SAFETY: `at` is `base + cell` and the decoded cell is below `map.len()` by the
            // caller's contract, so the byte is inside `map`, which this function borrows
            // mutably. Debug builds check it; the stream tests run it over random LUTs.
            unsafe { *at = FREE };
        }
    };
    let tau4 = tau.min(255) * 0x0101_0101;
    let (quads, rest) = codes.as_chunks::<4>();
    let (lq, l_rest) = live.as_chunks::<4>();
    let (bq, b_rest) = background.as_chunks::<4>();
    for ((c, l), b) in quads.iter().zip(lq).zip(bq) {
        let far = far4(u32::from_le_bytes(*l), u32::from_le_bytes(*b), tau4);
        one(steps[c[0] as usize], far & 0xff == 0);
        one(steps[c[1] as usize], far & 0xff00 == 0);
        one(steps[c[2] as usize], far & 0x00ff_0000 == 0);
        one(steps[c[3] as usize], far & 0xff00_0000 == 0);
    }
    for ((&c, &l), &b) in rest.iter().zip(l_rest).zip(b_rest) {
        one(steps[c as usize], abs_diff(l, b) <= tau);
    }
}

/// [`free_line_u16`] for a LUT with 4-byte cell indices (bounds-checked: such maps are
/// beyond the small node).
#[inline(never)]
fn free_line_u32(table: &[u8], live: &[u8], background: &[u8], tau: u8, map: &mut [u8]) {
    let tau = tau as u32;
    let span = 2 * tau;
    for ((e, &l), &b) in table.chunks_exact(4).zip(live).zip(background) {
        if (l as u32).wrapping_sub(b as u32).wrapping_add(tau) <= span {
            let cell = u32::from_le_bytes([e[0], e[1], e[2], e[3]]) as usize;
            if let Some(m) = map.get_mut(cell) {
                *m = FREE;
            }
        }
    }
}

#[cfg(test)]
mod tests;
