//! Measuring one configuration: maps per second of every kernel variant on one core against
//! the memory limit, and of every parallel decomposition on every core; LUT generation time.
//!
//! May use the benchmark's other files, [`crate::setup`] and [`crate::progress`].

use super::config::{generate_lut, make_site, Config};
use super::frames::{frame_sets, make_frames, views};
use super::memory::{read_bytes, touched, Reads};
use super::numpy::NumpyFigure;
use super::team::{merge_s, speedup_of, Decomposition};
use super::timing::time_interleaved;
use crate::progress::Progress;
use anyhow::{Context, Result};
use freespace_core::kernel::{compute, FrameSet, Tally, Variant};
use freespace_core::map::{Cell, OccupancyMap};
use freespace_luts::Lut;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Figures of one configuration.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConfigResult {
    /// The configuration.
    pub config: Config,
    /// LUT size in bytes and its `L_I` index width.
    pub lut_bytes: usize,
    /// Bytes per `L_I` entry.
    pub index_bytes: usize,
    /// Maps per second, one core, per variant name.
    pub maps_per_second: Vec<(String, f64)>,
    /// Bytes the paper's loop reads per map (live + background + `L_I`, every pixel).
    pub bytes_full: usize,
    /// Bytes the fast kernel reads per map (the same, inside the row spans only).
    pub bytes_fast: usize,
    /// Seconds for a plain read of `bytes_full`.
    pub read_full_s: f64,
    /// Seconds for a plain read of `bytes_fast`.
    pub read_fast_s: f64,
    /// Bytes of the live frames of one map: the floor of any kernel's reads.
    pub bytes_live: usize,
    /// Seconds for a plain read of the live frames alone.
    pub read_live_s: f64,
    /// Maps per second of the fast kernel on the compact `L_I` (the same mappings in a LUT
    /// holding only the compact table, as a device's), measured in the same run.
    pub fast_compact_maps_per_second: f64,
    /// Pixels whose centre maps to a cell (`L_I` entries that are not the sentinel).
    pub mapped_pixels: usize,
    /// Extra mappings of the LUT (cells in a camera's view that no pixel centre of it maps
    /// to, see [`crate::setup::lutgen`]).
    pub extra_mappings: usize,
    /// Extra mappings left when only cells that no camera's pixel centre falls in keep them.
    pub fallback_extra_mappings: usize,
    /// Maps per second of the fast kernel on the same LUT without its extra mappings (the
    /// paper's LUT: each pixel its centre's cell only), measured in the same run.
    pub fast_centres_maps_per_second: f64,
    /// Maps per second of the fast kernel with only the fallback extra mappings.
    pub fast_fallback_maps_per_second: f64,
    /// Stores per map of an image-based kernel on the LUT: one per mapping.
    pub stores: usize,
    /// Maps per second of those stores alone (one byte each, from a list of the cells): the
    /// floor of every kernel that stores once per mapping, measured in the same run.
    pub store_floor_maps_per_second: f64,
    /// Runs of one cell along the image rows of the LUT's `L_I`: maximal sequences of
    /// neighbouring pixels of a row that view the same cell.
    pub cell_runs: usize,
    /// Stores per map on the paper's LUT (without the extras).
    pub centres_stores: usize,
    /// Maps per second of those stores alone.
    pub store_floor_centres_maps_per_second: f64,
    /// Maps per second of the change-driven kernel ([`Tally`]) on the LUT, one core, measured
    /// in the same run.
    pub changes_maps_per_second: f64,
    /// The same on the LUT without extra mappings (the paper's LUT).
    pub changes_centres_maps_per_second: f64,
    /// The same on frames equal to their backgrounds (an empty floor: no pixel differs).
    pub changes_empty_maps_per_second: f64,
    /// The fast kernel on those frames and that LUT.
    pub fast_empty_maps_per_second: f64,
    /// Bytes the change-driven kernel reads of every pixel on the paper's LUT (live and
    /// background inside the spans).
    pub changes_bytes: usize,
    /// Its time on the paper's LUT over a plain read of those bytes.
    pub changes_vs_read: f64,
    /// Share of the paper's LUT's mappings whose pixel differs, over the frame sets: the
    /// change-driven kernel's work.
    pub differing_share: f64,
    /// Frame sets (of both LUTs) on which the change-driven kernel's map equals fast's, and
    /// how many were compared.
    pub changes_agree: (usize, usize),
    /// The numpy + OpenCV way on the LUT without extras, or why it was not measured.
    pub numpy: Result<NumpyResult, String>,
    /// The fast kernel's time over the read of the live frames alone.
    pub fast_vs_live_read: f64,
    /// Fast kernel time over the literal loop's (speedup of the fast kernel).
    pub fast_vs_literal: f64,
    /// Fast kernel time over the plain read of the bytes it touches (target <= 1.3).
    pub fast_vs_read: f64,
    /// Literal loop time over the plain read of the bytes it touches.
    pub literal_vs_read: f64,
    /// Worker threads of the parallel runs.
    pub threads: usize,
    /// Seconds of folding one worker's map into the output ([`freespace_core::kernel::merge`]
    /// of a map of this size, the worker's map last written by another thread): the step of
    /// image- and pixel-level that one worker does for the others, once per other worker.
    pub merge_s: f64,
    /// Maps per second of each decomposition on all cores.
    pub parallel_maps_per_second: Vec<(String, f64)>,
    /// Speedup of each decomposition over its sequential kernel (fast for image- and
    /// pixel-level, map-based for map-level).
    pub parallel_speedup: Vec<(String, f64)>,
    /// Frames in the live pool, and its size in bytes.
    pub pool_frames: usize,
    /// Bytes of the live pool.
    pub pool_bytes: usize,
}

/// One-core figures of a configuration, measured interleaved.
struct OneCore {
    /// Seconds per map of each variant of [`Variant::ALL`].
    secs: Vec<f64>,
    /// Seconds for a plain read of every pixel's bytes.
    read_full_s: f64,
    /// Seconds for a plain read of the bytes inside the row spans.
    read_fast_s: f64,
    /// Bytes per map of every pixel.
    bytes_full: usize,
    /// Bytes per map inside the row spans.
    bytes_fast: usize,
    /// Seconds for a plain read of the live frames alone.
    read_live_s: f64,
    /// Bytes of the live frames of one map.
    bytes_live: usize,
    /// Seconds of [`super::memory::store_each`] on the mappings of `lut`, then of each LUT of
    /// `fast_on`.
    store_s: Vec<f64>,
    /// Stores of each of those.
    stores: Vec<usize>,
    /// Seconds of the fast kernel on each LUT of `fast_on` (the compact one, the one without
    /// extras, the one with fallback extras only).
    fast_on_s: Vec<f64>,
    /// Seconds of the change-driven kernel on `lut`, on the LUT without extras, and on that
    /// LUT with frames equal to their backgrounds.
    tally_s: [f64; 3],
    /// Seconds of the fast kernel on the LUT without extras on those frames.
    empty_fast_s: f64,
    /// Seconds for a plain read of what the change-driven kernel reads of every pixel on the
    /// LUT without extras.
    read_images_s: f64,
    /// The bytes of that read.
    bytes_images: usize,
}

/// Every variant and both plain reads, timed interleaved round after round, so that a change
/// in the machine's load hits both sides of a ratio alike.
fn one_core(
    lut: &Lut<'_>,
    sets: &[Vec<&[u8]>],
    bg: &[&[u8]],
    frame_sets: &[FrameSet<'_>],
    fast_on: &[&[FrameSet<'_>]],
    map: &OccupancyMap<Vec<u8>>,
    budget: Duration,
) -> OneCore {
    let full: Vec<Vec<&[u8]>> = sets
        .iter()
        .map(|l| touched(lut, l, bg, Reads::Every))
        .collect();
    let fast: Vec<Vec<&[u8]>> = sets
        .iter()
        .map(|l| touched(lut, l, bg, Reads::InSpans))
        .collect();
    let live: Vec<Vec<&[u8]>> = sets.iter().map(|l| super::memory::live_only(l)).collect();
    let bytes = |t: &Vec<&[u8]>| t.iter().map(|s| s.len()).sum::<usize>();
    let n_sets = frame_sets.len();
    let mut maps: Vec<OccupancyMap<Vec<u8>>> = Variant::ALL.iter().map(|_| map.clone()).collect();
    let mut other_maps: Vec<OccupancyMap<Vec<u8>>> = fast_on.iter().map(|_| map.clone()).collect();
    // The store floor of `lut`, then of each LUT of `fast_on`.
    let store_cells: Vec<Vec<u32>> = std::iter::once(lut)
        .chain(fast_on.iter().filter_map(|f| f.first().map(FrameSet::lut)))
        .map(super::memory::mapped_cells)
        .collect();
    let mut store_maps: Vec<Vec<u8>> = store_cells
        .iter()
        .map(|_| map.as_bytes().to_vec())
        .collect();
    // The change-driven kernel on `lut`, on the LUT without extras, and on the latter with
    // frames equal to their backgrounds (an empty floor); and a plain read of what it reads of
    // every pixel of the LUT without extras.
    let centres: &[FrameSet<'_>] = fast_on.get(1).copied().unwrap_or(&[]);
    let empty: Vec<FrameSet<'_>> = centres
        .first()
        .and_then(|f| FrameSet::new(f.lut(), bg, bg).ok())
        .into_iter()
        .collect();
    let tally_on: [&[FrameSet<'_>]; 3] = [frame_sets, centres, &empty];
    let mut empty_fast_map = map.clone();
    let mut tallies: Vec<_> = tally_on
        .iter()
        .filter_map(|on| {
            let l = on.first()?.lut();
            let t = Tally::new(l, vec![0u8; Tally::<Vec<u8>>::storage_len(l)]).ok()?;
            Some((t, map.clone()))
        })
        .collect::<Vec<(Tally<Vec<u8>>, _)>>();
    let images: Vec<Vec<&[u8]>> = match tally_on[1].first() {
        Some(f) => sets
            .iter()
            .map(|l| touched(f.lut(), l, bg, Reads::ImagesInSpans))
            .collect(),
        None => Vec::new(),
    };
    let n_tallies = tallies.len();
    let mut jobs: Vec<Box<dyn FnMut() + '_>> = Vec::new();
    for (v, m) in Variant::ALL.into_iter().zip(maps.iter_mut()) {
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            compute(&frame_sets[i % n_sets], v, m).ok();
            i += 1;
            black_box(&*m);
        }));
    }
    for slices in [&full, &fast, &live] {
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            black_box(read_bytes(&slices[i % slices.len()]));
            i += 1;
        }));
    }
    for (&on, m) in fast_on.iter().zip(other_maps.iter_mut()) {
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            compute(&on[i % on.len()], Variant::Fast, m).ok();
            i += 1;
            black_box(&*m);
        }));
    }
    for (cells, m) in store_cells.iter().zip(store_maps.iter_mut()) {
        jobs.push(Box::new(move || {
            super::memory::store_each(cells, m);
            black_box(&*m);
        }));
    }
    for (&on, (tally, m)) in tally_on.iter().zip(tallies.iter_mut()) {
        let mut i = 0usize;
        jobs.push(Box::new(move || {
            tally.compute(&on[i % on.len()], m).ok();
            i += 1;
            black_box(&*m);
        }));
    }
    {
        let mut i = 0usize;
        let images = &images;
        jobs.push(Box::new(move || {
            if let Some(s) = images.get(i % images.len().max(1)) {
                black_box(read_bytes(s));
            }
            i += 1;
        }));
    }
    {
        let (empty, m) = (&empty, &mut empty_fast_map);
        jobs.push(Box::new(move || {
            if let Some(f) = empty.first() {
                compute(f, Variant::Fast, m).ok();
            }
            black_box(&*m);
        }));
    }
    let mut t = time_interleaved(budget * 3, &mut jobs);
    drop(jobs);
    let empty_fast_s = t.pop().unwrap_or(f64::NAN);
    let read_images_s = t.pop().unwrap_or(f64::NAN);
    let tally_t: Vec<f64> = t.split_off(t.len() - n_tallies);
    let tally_s = [0, 1, 2].map(|k| tally_t.get(k).copied().unwrap_or(f64::NAN));
    let n = Variant::ALL.len();
    let n_fast_on = fast_on.len();
    OneCore {
        secs: t[..n].to_vec(),
        read_full_s: t[n],
        read_fast_s: t[n + 1],
        read_live_s: t[n + 2],
        fast_on_s: t[n + 3..n + 3 + n_fast_on].to_vec(),
        store_s: t[n + 3 + n_fast_on..].to_vec(),
        stores: store_cells.iter().map(Vec::len).collect(),
        bytes_full: bytes(&full[0]),
        bytes_fast: bytes(&fast[0]),
        bytes_live: bytes(&live[0]),
        tally_s,
        empty_fast_s,
        read_images_s,
        bytes_images: images.first().map_or(0, bytes),
    }
}

/// The fast kernel's seconds per map in `one`.
fn fast_s_of(one: &OneCore) -> f64 {
    one.secs[Variant::ALL
        .iter()
        .position(|&w| w == Variant::Fast)
        .unwrap_or(0)]
}

/// Measures one configuration; `progress` sees each step's name.
pub fn run_config(
    cfg: &Config,
    budget: Duration,
    threads: usize,
    progress: &dyn Progress,
) -> Result<ConfigResult> {
    let dir = tempfile::tempdir()?;
    let (site, scene) = make_site(cfg, dir.path())?;
    progress.set_message(&format!("({}) LUTs", cfg.name));
    let (enc, _) = generate_lut(&site)?;
    let lut = Lut::parse(&enc.bytes)?;
    let (compact_enc, _) = crate::setup::lutgen::generate_tables(
        &site,
        None,
        freespace_luts::Tables::DEVICE,
        <dyn Progress>::none(),
    )?;
    let compact_lut = Lut::parse(&compact_enc.bytes)?;
    let centres_enc = crate::setup::lutgen::centres_only_record(&lut)?;
    let centres_lut = Lut::parse(&centres_enc.bytes)?;
    let fallback_enc = crate::setup::lutgen::fallback_record(&lut)?;
    let fallback_lut = Lut::parse(&fallback_enc.bytes)?;
    progress.set_message(&format!("({}) frames", cfg.name));
    let distinct = if cfg.cameras > 4 { 2 } else { 4 };
    let fr = make_frames(cfg, &site, &scene, distinct);
    let (bg, sets) = views(&fr);
    let compact_sets = frame_sets(&compact_lut, &sets, &bg)?;
    let centres_sets = frame_sets(&centres_lut, &sets, &bg)?;
    let fallback_sets = frame_sets(&fallback_lut, &sets, &bg)?;
    let frame_sets = frame_sets(&lut, &sets, &bg)?;
    let mut map = OccupancyMap::new(lut.cols(), lut.rows(), vec![0u8; lut.cell_count() + 1])?;

    progress.set_message(&format!("({}) variants and memory limit", cfg.name));
    let fast_on: [&[FrameSet<'_>]; 3] = [&compact_sets, &centres_sets, &fallback_sets];
    let one = one_core(&lut, &sets, &bg, &frame_sets, &fast_on, &map, budget);
    progress.set_message(&format!("({}) numpy + OpenCV", cfg.name));
    let numpy = numpy_figure(&centres_sets, &sets, &bg, budget * 3, &mut map);
    let secs_of = |v: Variant| one.secs[Variant::ALL.iter().position(|&w| w == v).unwrap_or(0)];
    let mps = Variant::ALL
        .iter()
        .zip(&one.secs)
        .map(|(v, &ti)| (v.name().to_string(), 1.0 / ti))
        .collect();

    let mut pmps = Vec::new();
    let mut speedup = Vec::new();
    for d in Decomposition::ALL {
        progress.set_message(&format!("({}) {}", cfg.name, d.name()));
        let seq_variant = match d {
            Decomposition::MapLevel => Variant::MapBased,
            _ => Variant::Fast,
        };
        let (par_s, ratio) = speedup_of(budget, threads, &frame_sets, seq_variant, d, &mut map);
        pmps.push((d.name().to_string(), 1.0 / par_s));
        speedup.push((d.name().to_string(), ratio));
    }
    let fast_s = secs_of(Variant::Fast);
    let literal_s = secs_of(Variant::ImageSentinel);
    Ok(ConfigResult {
        config: cfg.clone(),
        lut_bytes: enc.bytes.len(),
        index_bytes: lut.cell_index_width().bytes(),
        maps_per_second: mps,
        bytes_full: one.bytes_full,
        bytes_fast: one.bytes_fast,
        read_full_s: one.read_full_s,
        read_fast_s: one.read_fast_s,
        bytes_live: one.bytes_live,
        read_live_s: one.read_live_s,
        fast_compact_maps_per_second: 1.0 / one.fast_on_s[0],
        mapped_pixels: mapped_pixels(&lut),
        extra_mappings: extra_mappings(&lut),
        fallback_extra_mappings: extra_mappings(&fallback_lut),
        fast_centres_maps_per_second: 1.0 / one.fast_on_s[1],
        fast_fallback_maps_per_second: 1.0 / one.fast_on_s[2],
        stores: one.stores[0],
        cell_runs: super::memory::cell_runs(&lut),
        store_floor_maps_per_second: 1.0 / one.store_s[0],
        // The floors of `lut`, then of `fast_on`'s: the one without extras is its second.
        centres_stores: one.stores[2],
        store_floor_centres_maps_per_second: 1.0 / one.store_s[2],
        changes_maps_per_second: 1.0 / one.tally_s[0],
        changes_centres_maps_per_second: 1.0 / one.tally_s[1],
        changes_empty_maps_per_second: 1.0 / one.tally_s[2],
        fast_empty_maps_per_second: 1.0 / one.empty_fast_s,
        changes_bytes: one.bytes_images,
        changes_vs_read: one.tally_s[1] / one.read_images_s,
        differing_share: differing_share(&centres_lut, &sets, &bg),
        changes_agree: changes_agree(&[&frame_sets, &centres_sets], &map),
        numpy: numpy.map_err(|e| format!("{e:#}")),
        fast_vs_live_read: fast_s_of(&one) / one.read_live_s,
        fast_vs_literal: literal_s / fast_s,
        fast_vs_read: fast_s / one.read_fast_s,
        literal_vs_read: literal_s / one.read_full_s,
        threads,
        merge_s: merge_s(lut.cell_count()),
        parallel_maps_per_second: pmps,
        parallel_speedup: speedup,
        pool_frames: fr.live.len(),
        pool_bytes: fr.live.iter().flatten().map(|x| x.len()).sum(),
    })
}

impl ConfigResult {
    /// The figures as text.
    pub fn to_text(&self) -> String {
        let c = &self.config;
        let mut s = format!("({}) {}\n", c.name, c.title);
        s += &format!(
            "    LUT {:.1} MB, L_I entries {} bytes; live pool {} frame sets ({:.0} MB)\n",
            self.lut_bytes as f64 / 1e6,
            self.index_bytes,
            self.pool_frames,
            self.pool_bytes as f64 / 1e6
        );
        for (v, m) in &self.maps_per_second {
            s += &format!("    {v:<15} {m:>9.0} maps/s (one core)\n");
        }
        s += &format!(
            "    memory limit: plain read of {:.2} MB (every pixel) {:.0}/s, of {:.2} MB (inside spans, what fast reads) {:.0}/s\n",
            self.bytes_full as f64 / 1e6,
            1.0 / self.read_full_s,
            self.bytes_fast as f64 / 1e6,
            1.0 / self.read_fast_s
        );
        s += &format!(
            "    floor of any kernel: plain read of the live frames alone, {:.2} MB, {:.0}/s; fast takes {:.2}x it\n",
            self.bytes_live as f64 / 1e6,
            1.0 / self.read_live_s,
            self.fast_vs_live_read
        );
        let fast = self
            .maps_per_second
            .iter()
            .find(|(v, _)| v == "fast")
            .map_or(0.0, |x| x.1);
        s += &format!(
            "    fast on the plain L_I {:.0} maps/s, on the compact L_I {:.0} maps/s ({:.2}x; the host's LUT holds both and fast reads the plain one)\n",
            fast,
            self.fast_compact_maps_per_second,
            self.fast_compact_maps_per_second / fast
        );
        s += &format!(
            "    floor of a kernel that stores once per mapping (the stores alone, their cells read from a list): {} stores {:.0} maps/s, fast takes {:.2}x it; on the paper's LUT {} stores {:.0} maps/s, fast without the extras takes {:.2}x it; {:.2} mapped pixels per run of one cell along a row\n",
            self.stores,
            self.store_floor_maps_per_second,
            self.store_floor_maps_per_second / fast.max(1e-9),
            self.centres_stores,
            self.store_floor_centres_maps_per_second,
            self.store_floor_centres_maps_per_second / self.fast_centres_maps_per_second.max(1e-9),
            self.mapped_pixels as f64 / self.cell_runs.max(1) as f64
        );
        s += &format!(
            "    fast's work: {} pixels map by their centre, and {} extra mappings; fast without the extras (the paper's LUT) {:.0} maps/s, with the {} extras of cells no pixel centre falls in {:.0} maps/s\n",
            self.mapped_pixels,
            self.extra_mappings,
            self.fast_centres_maps_per_second,
            self.fallback_extra_mappings,
            self.fast_fallback_maps_per_second
        );
        s += &format!(
            "    change-driven (counts the mappings whose pixel differs: {:.1}% of the paper's LUT's here): {:.0} maps/s ({:.2}x fast); on the paper's LUT {:.0} maps/s ({:.2}x fast without the extras), on an empty floor {:.0} maps/s ({:.2}x fast's {:.0}); {:.2}x the plain read of the {:.2} MB it reads of every pixel; the same map as fast in {} of {} frame sets\n",
            100.0 * self.differing_share,
            self.changes_maps_per_second,
            self.changes_maps_per_second / fast.max(1e-9),
            self.changes_centres_maps_per_second,
            self.changes_centres_maps_per_second / self.fast_centres_maps_per_second.max(1e-9),
            self.changes_empty_maps_per_second,
            self.changes_empty_maps_per_second / self.fast_empty_maps_per_second.max(1e-9),
            self.fast_empty_maps_per_second,
            self.changes_vs_read,
            self.changes_bytes as f64 / 1e6,
            self.changes_agree.0,
            self.changes_agree.1
        );
        match &self.numpy {
            Ok(n) => {
                s += &format!(
                    "    numpy + OpenCV ({}) on the LUT without extras: {:.3} ms a map, {:.0} maps/s; fast on that LUT is {:.1}x it, change-driven {:.1}x (target >= 25); {}\n",
                    n.figure.versions,
                    n.figure.seconds_per_map * 1e3,
                    1.0 / n.figure.seconds_per_map,
                    self.fast_centres_maps_per_second * n.figure.seconds_per_map,
                    self.changes_centres_maps_per_second * n.figure.seconds_per_map,
                    if n.same_free_cells == n.frame_sets {
                        format!("the same free cells in all {} frame sets", n.frame_sets)
                    } else {
                        format!(
                            "DIFFERENT free cells in {} of {} frame sets",
                            n.frame_sets - n.same_free_cells,
                            n.frame_sets
                        )
                    }
                );
            }
            Err(why) => s += &format!("    numpy + OpenCV: not measured ({why})\n"),
        }
        s += &format!(
            "    ratios: fast is {:.2}x the literal loop; fast takes {:.2}x the read of its bytes (target <= 1.3); literal takes {:.2}x the read of its bytes\n",
            self.fast_vs_literal, self.fast_vs_read, self.literal_vs_read
        );
        for ((d, m), (_, sp)) in self
            .parallel_maps_per_second
            .iter()
            .zip(&self.parallel_speedup)
        {
            s += &format!(
                "    {d:<15} {m:>9.0} maps/s on {} threads, speedup {sp:.2}x\n",
                self.threads
            );
        }
        if let Some((d, sp)) = self
            .parallel_speedup
            .iter()
            .zip(&self.parallel_maps_per_second)
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .map(|(s, _)| s)
        {
            s += &format!("    fastest decomposition: {d} (speedup {sp:.2}x)\n");
            if let Some((_, m)) = self.parallel_maps_per_second.iter().find(|(n, _)| n == d) {
                if d != "map-level" && self.threads > 1 {
                    let serial = (self.threads - 1) as f64 * self.merge_s;
                    s += &format!(
                        "    its merge of the other workers' maps, done by one worker: {:.1} us a map, {:.1}% of its {:.0} us\n",
                        serial * 1e6,
                        100.0 * serial * m,
                        1e6 / m
                    );
                }
            }
        }
        s
    }
}

/// LUT generation for configuration `cfg` on one core: seconds (the best of three).
pub fn lutgen_seconds(cfg: &Config) -> Result<f64> {
    let dir = tempfile::tempdir()?;
    let (site, _) = make_site(cfg, dir.path())?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        let r = pool.install(|| generate_lut(&site));
        r?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// The share of `lut`'s mappings (pixels that view a cell, and extra mappings) whose pixel
/// differs from its background (eq. 4), over all frame sets `sets`.
fn differing_share(lut: &Lut<'_>, sets: &[Vec<&[u8]>], bg: &[&[u8]]) -> f64 {
    let sentinel = lut.cell_sentinel();
    let (mut mappings, mut differ) = (0usize, 0usize);
    for live in sets {
        for (c, cam) in lut.cameras().enumerate() {
            let (Some(l), Some(b)) = (live.get(c), bg.get(c)) else {
                continue;
            };
            let differs = |p: usize| match (l.get(p), b.get(p)) {
                (Some(&l), Some(&b)) => l.abs_diff(b) > cam.threshold,
                _ => false,
            };
            let centres = lut.image_cells(c).into_iter().flatten().enumerate();
            let extras = lut.extras(c).into_iter().flat_map(|x| x.iter());
            for p in centres
                .filter(|&(_, cell)| cell != sentinel)
                .map(|(p, _)| p)
                .chain(extras.map(|(p, _)| p as usize))
            {
                mappings += 1;
                differ += usize::from(differs(p));
            }
        }
    }
    differ as f64 / mappings.max(1) as f64
}

/// On how many frame sets of the LUTs `on` the change-driven kernel's map equals fast's, and of
/// how many.
fn changes_agree(on: &[&[FrameSet<'_>]], map: &OccupancyMap<Vec<u8>>) -> (usize, usize) {
    let (mut same, mut all) = (0, 0);
    for sets in on {
        let Some(lut) = sets.first().map(FrameSet::lut) else {
            continue;
        };
        let Ok(mut tally) = Tally::new(lut, vec![0u8; Tally::<Vec<u8>>::storage_len(lut)]) else {
            continue;
        };
        for f in sets.iter() {
            let (mut a, mut b) = (map.clone(), map.clone());
            let ok = compute(f, Variant::Fast, &mut a).is_ok() && tally.compute(f, &mut b).is_ok();
            all += 1;
            same += usize::from(ok && a.as_bytes() == b.as_bytes());
        }
    }
    (same, all)
}

/// The numpy + OpenCV figure, and whether its free cells are the fast kernel's.
#[derive(Debug, Clone, serde::Serialize)]
pub struct NumpyResult {
    /// What the script measured.
    #[serde(flatten)]
    pub figure: NumpyFigure,
    /// Frame sets compared.
    pub frame_sets: usize,
    /// Frame sets whose free cells equal the fast kernel's on the same LUT.
    pub same_free_cells: usize,
}

/// Runs [`super::numpy::measure`] on the LUT of `sets` (the one without extras) and compares
/// its free cells with the fast kernel's, set by set; `map` is scratch.
fn numpy_figure(
    sets: &[FrameSet<'_>],
    live: &[Vec<&[u8]>],
    bg: &[&[u8]],
    budget: Duration,
    map: &mut OccupancyMap<Vec<u8>>,
) -> Result<NumpyResult> {
    let lut = sets.first().context("no frame set")?.lut();
    let figure = super::numpy::measure(lut, live, bg, budget)?;
    let mut same = 0;
    for (set, theirs) in sets.iter().zip(&figure.free) {
        compute(set, Variant::Fast, map)?;
        let ours: Vec<u32> = map
            .cells()
            .enumerate()
            .filter(|(_, c)| *c == Cell::Free)
            .map(|(i, _)| i as u32)
            .collect();
        same += usize::from(&ours == theirs);
    }
    Ok(NumpyResult {
        figure,
        frame_sets: sets.len(),
        same_free_cells: same,
    })
}

/// `L_I` entries of `lut` that name a cell.
fn mapped_pixels(lut: &Lut<'_>) -> usize {
    let sentinel = lut.cell_sentinel();
    (0..lut.camera_count())
        .filter_map(|c| lut.image_cells(c))
        .map(|cells| cells.filter(|&v| v != sentinel).count())
        .sum()
}

/// Extra mappings of every camera of `lut`.
fn extra_mappings(lut: &Lut<'_>) -> usize {
    (0..lut.camera_count())
        .filter_map(|c| lut.extras(c))
        .map(|x| x.len())
        .sum()
}
