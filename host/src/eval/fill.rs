//! Filling the changed pixels of a camera before mapping, on bit rows.
//!
//! The change mask of one 1920 x 1080 camera is 2 MB as bytes, larger than a core's L2 cache,
//! and a dilation of half-width 3 passes over it eight times. As bits (one `u64` per 64
//! pixels) the same mask is 260 KB, and each pass is a shift and an `OR` per word: the
//! passes run in cache, and the only byte-wide work left is the difference itself and
//! writing the result out.

use super::verify::{ChangeBlocks, BLOCK};
use freespace_core::difference::{ChangeTest, Yuv};

/// Pixels per word of a bit row.
const BITS: usize = 64;

/// One camera's pixels of an instant and the test that says which changed.
#[derive(Debug, Clone, Copy)]
pub enum Pixels<'a> {
    /// Luma against the background's luma: changed where `|live - bg| > tau` (the paper's
    /// test, eq. 4).
    Luma {
        /// Live luma.
        live: &'a [u8],
        /// Background luma.
        bg: &'a [u8],
        /// The camera's threshold.
        tau: u8,
    },
    /// Y, U and V planes against the background's, by `test` ([`ChangeTest::changed`]).
    Yuv {
        /// Live Y, U and V planes.
        live: [&'a [u8]; 3],
        /// Background Y, U and V planes.
        bg: [&'a [u8]; 3],
        /// The change test.
        test: ChangeTest,
    },
}

impl Pixels<'_> {
    /// Row `y` of `width` pixels from column `x0`, at most 64: 1 where changed, else 0.
    fn flags(&self, width: usize, y: usize, x0: usize, flags: &mut [u8; BITS]) {
        let start = y * width + x0;
        let end = (start + BITS).min((y + 1) * width);
        let n = end.saturating_sub(start);
        match *self {
            Pixels::Luma { live, bg, tau } => {
                let (Some(l), Some(b)) = (live.get(start..end), bg.get(start..end)) else {
                    flags.fill(0);
                    return;
                };
                for ((f, &l), &b) in flags.iter_mut().zip(l).zip(b) {
                    *f = u8::from(l.abs_diff(b) > tau);
                }
                flags[n..].fill(0);
            }
            Pixels::Yuv { live, bg, test } => {
                flags.fill(0);
                let [ly, lu, lv] = live.map(|p| p.get(start..end).unwrap_or(&[]));
                let [by, bu, bv] = bg.map(|p| p.get(start..end).unwrap_or(&[]));
                let pairs = ly
                    .iter()
                    .zip(by)
                    .zip(lu.iter().zip(bu))
                    .zip(lv.iter().zip(bv));
                if let ChangeTest::Colour { tau, chroma_weight } = test {
                    // The colour test's measure (ChangeTest::distance) inline, so that it
                    // vectorises: the larger of the luma and the weighted chroma difference.
                    let w = u32::from(chroma_weight);
                    for (f, (((&ly, &by), (&lu, &bu)), (&lv, &bv))) in flags.iter_mut().zip(pairs) {
                        let dy = u32::from(ly.abs_diff(by));
                        let dc = (u32::from(lu.abs_diff(bu)) + u32::from(lv.abs_diff(bv))) * w / 16;
                        *f = u8::from(dy.max(dc) > u32::from(tau));
                    }
                } else {
                    for (f, (((&y, &yb), (&u, &ub)), (&v, &vb))) in flags.iter_mut().zip(pairs) {
                        let (l, b) = (
                            Yuv { y, u, v },
                            Yuv {
                                y: yb,
                                u: ub,
                                v: vb,
                            },
                        );
                        *f = u8::from(test.changed(l, b));
                    }
                }
            }
        }
    }
}

/// Reusable buffers for [`Fill::changes`]: the bit rows of one camera.
#[derive(Debug, Default)]
pub struct Fill {
    bits: Vec<u64>,
}

impl Fill {
    /// Writes into `out` a change image: 255 where a pixel within `fill` pixels (a square
    /// window, clipped at the borders) changed by the test of `pixels`, 0 elsewhere. The
    /// images hold `width * height` pixels, row-major (missing pixels count as unchanged);
    /// `out` is resized to `width * height`, its allocation kept from call to call.
    ///
    /// Mapped against a zero background it gives the kernel's rule on the filled changes. Real
    /// silhouettes have holes where a person's colour matches the floor's luma; one floor-like
    /// pixel inside a silhouette frees its cell by the paper's rule (eq. 5), and filling closes
    /// those holes at the price of widening every silhouette by `fill` pixels.
    ///
    /// `blocks` gets the changed pixels before filling counted per block, as
    /// [`ChangeBlocks::count`] counts them, from the same bit rows.
    pub fn changes(
        &mut self,
        pixels: Pixels<'_>,
        width: usize,
        height: usize,
        fill: u32,
        out: &mut Vec<u8>,
        blocks: &mut ChangeBlocks,
    ) {
        out.clear();
        out.resize(width * height, 0);
        if width == 0 {
            return;
        }
        let words = width.div_ceil(BITS);
        let bits = &mut self.bits;
        bits.clear();
        bits.resize(words * height, 0);
        for (y, row) in bits.chunks_exact_mut(words).enumerate() {
            pack_changes(&pixels, width, y, row);
        }
        count_blocks(bits, words, width, height, blocks);
        let r = fill as usize;
        for row in bits.chunks_exact_mut(words) {
            for s in steps(r.min(width - 1), BITS - 1) {
                or_ahead(row, s);
            }
            for s in steps(r.min(width - 1), BITS - 1) {
                or_behind(row, s);
            }
            if let Some(last) = row.last_mut() {
                *last &= tail_mask(width);
            }
        }
        for s in steps(r.min(height.saturating_sub(1)), usize::MAX) {
            // Row y takes row y + s, in increasing y: row y + s is still unchanged by this step.
            for y in 0..height - s {
                let (head, tail) = bits.split_at_mut((y + 1) * words);
                let src = &tail[(s - 1) * words..s * words];
                for (d, &v) in head[y * words..].iter_mut().zip(src) {
                    *d |= v;
                }
            }
        }
        for s in steps(r.min(height.saturating_sub(1)), usize::MAX) {
            // Row y takes row y - s, in decreasing y.
            for y in (s..height).rev() {
                let (head, tail) = bits.split_at_mut(y * words);
                let src = &head[(y - s) * words..(y - s + 1) * words];
                for (d, &v) in tail[..words].iter_mut().zip(src) {
                    *d |= v;
                }
            }
        }
        for (dst, row) in out.chunks_exact_mut(width).zip(bits.chunks_exact(words)) {
            unpack(row, dst);
        }
    }
}

/// The set bits of `bits` (`height` rows of `words` words) per block of `BLOCK x BLOCK`
/// pixels: per nibble a population count (SWAR), even and odd nibbles summed over a block's
/// rows in separate bytes (at most 16 each).
fn count_blocks(
    bits: &[u64],
    words: usize,
    width: usize,
    height: usize,
    blocks: &mut ChangeBlocks,
) {
    const _: () = assert!(BLOCK == 4, "the nibble counts assume blocks of 4 pixels");
    blocks.cols = width.div_ceil(BLOCK);
    blocks.rows = height.div_ceil(BLOCK);
    blocks.counts.clear();
    blocks.counts.resize(blocks.cols * blocks.rows, 0);
    let nibbles = |x: u64| {
        let x = x - ((x >> 1) & 0x5555_5555_5555_5555);
        (x & 0x3333_3333_3333_3333) + ((x >> 2) & 0x3333_3333_3333_3333)
    };
    for (by, group) in bits.chunks(words * BLOCK).enumerate() {
        let row = &mut blocks.counts[by * blocks.cols..(by + 1) * blocks.cols];
        for i in 0..words {
            let (mut even, mut odd) = (0u64, 0u64);
            for r in group.chunks_exact(words) {
                let n = nibbles(r[i]);
                even += n & 0x0f0f_0f0f_0f0f_0f0f;
                odd += (n >> 4) & 0x0f0f_0f0f_0f0f_0f0f;
            }
            for k in 0..8 {
                for (j, v) in [(2 * k, even), (2 * k + 1, odd)] {
                    if let Some(c) = row.get_mut(i * (BITS / BLOCK) + j) {
                        *c = (v >> (8 * k)) as u8;
                    }
                }
            }
        }
    }
}

/// Bit `x % 64` of `row[x / 64]` set where pixel `x` of row `y` changed.
fn pack_changes(pixels: &Pixels<'_>, width: usize, y: usize, row: &mut [u64]) {
    let mut flags = [0u8; BITS];
    for (i, w) in row.iter_mut().enumerate() {
        pixels.flags(width, y, i * BITS, &mut flags);
        *w = flags
            .chunks_exact(8)
            .enumerate()
            .fold(0, |acc, (k, eight)| acc | (gather(eight) << (8 * k)));
    }
}

/// Eight 0/1 bytes as the bits of one byte, the first byte's in bit 0: the multiply moves
/// byte `k`'s low bit to bit `56 + k`, and no two partial products meet below bit 56.
#[inline(always)]
fn gather(eight: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(eight);
    (u64::from_le_bytes(b).wrapping_mul(0x0102_0408_1020_4080)) >> 56
}

/// The bytes of one bit row: 255 for a set bit, 0 for a clear one.
fn unpack(row: &[u64], dst: &mut [u8]) {
    let full = dst.len() / BITS;
    let mut chunks = dst.chunks_exact_mut(BITS);
    for (chunk, &w) in (&mut chunks).zip(row) {
        for (k, eight) in chunk.chunks_exact_mut(8).enumerate() {
            let byte = (w >> (8 * k)) as u8;
            eight.copy_from_slice(&SPREAD[byte as usize].to_le_bytes());
        }
    }
    let rest = chunks.into_remainder();
    if let Some(&w) = row.get(full) {
        for (k, d) in rest.iter_mut().enumerate() {
            *d = if w >> k & 1 != 0 { 255 } else { 0 };
        }
    }
}

/// Each byte value's eight bits as eight bytes of 255 or 0, bit 0 first.
static SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut v = 0;
    while v < 256 {
        let mut k = 0;
        while k < 8 {
            if v & (1 << k) != 0 {
                t[v] |= 0xff << (8 * k);
            }
            k += 1;
        }
        v += 1;
    }
    t
};

/// The valid bits of a row's last word (`width > 0`).
fn tail_mask(width: usize) -> u64 {
    match width % BITS {
        0 => u64::MAX,
        n => (1u64 << n) - 1,
    }
}

/// Step sizes that grow a covered span from 0 to `r`, each at most one more than what is
/// covered already (so nothing is skipped) and at most `max`, the last ending exactly at `r`.
fn steps(r: usize, max: usize) -> impl Iterator<Item = usize> {
    let mut covered = 0;
    core::iter::from_fn(move || {
        if covered >= r {
            return None;
        }
        let s = (covered + 1).min(r - covered).min(max);
        covered += s;
        Some(s)
    })
}

/// Pixel `x` takes pixel `x + s` (`0 < s < 64`), with the values of before the pass.
fn or_ahead(row: &mut [u64], s: usize) {
    let n = row.len();
    for i in 0..n {
        let next = row.get(i + 1).copied().unwrap_or(0);
        row[i] |= (row[i] >> s) | (next << (BITS - s));
    }
}

/// Pixel `x` takes pixel `x - s` (`0 < s < 64`), with the values of before the pass.
fn or_behind(row: &mut [u64], s: usize) {
    for i in (0..row.len()).rev() {
        let prev = if i > 0 { row[i - 1] } else { 0 };
        row[i] |= (row[i] << s) | (prev >> (BITS - s));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `n` bytes of a xorshift generator seeded by `seed`.
    fn noise(seed: u64, n: usize) -> Vec<u8> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 56) as u8
            })
            .collect()
    }

    /// The plain rule: 255 where any pixel of the clipped window differs by more than `tau`.
    fn plain(live: &[u8], bg: &[u8], w: usize, h: usize, tau: u8, r: usize) -> Vec<u8> {
        let mut out = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let any = (y.saturating_sub(r)..=(y + r).min(h - 1)).any(|yy| {
                    (x.saturating_sub(r)..=(x + r).min(w - 1))
                        .any(|xx| live[yy * w + xx].abs_diff(bg[yy * w + xx]) > tau)
                });
                out[y * w + x] = if any { 255 } else { 0 };
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The bit-row fill equals the plain window, for rows of one and of several words
        /// (widths around 64 and 128 included), fills past a word, and sparse changes; its
        /// block counts equal the plain count's.
        #[test]
        fn fill_equals_a_plain_window(
            w in prop_oneof![1usize..8, 60usize..70, 120usize..140],
            h in 1usize..12,
            dense in any::<bool>(),
            fill in prop_oneof![0u32..5, 60u32..70],
            seed in any::<u64>(),
        ) {
            let (live, bg) = (noise(seed, w * h), noise(!seed, w * h));
            let tau = if dense { 100 } else { 240 };
            let mut got = Vec::new();
            let mut blocks = ChangeBlocks::default();
            Fill::default().changes(Pixels::Luma { live: &live, bg: &bg, tau }, w, h, fill, &mut got, &mut blocks);
            prop_assert_eq!(got, plain(&live, &bg, w, h, tau, fill as usize));
            let mut plain_blocks = ChangeBlocks::default();
            plain_blocks.count(&live, &bg, w, h, tau);
            prop_assert_eq!(
                (blocks.cols, blocks.rows, blocks.counts),
                (plain_blocks.cols, plain_blocks.rows, plain_blocks.counts)
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// The colour and shadow tests on planes, unfilled, say changed exactly where the
        /// core's [`ChangeTest::changed`] does, pixel by pixel.
        #[test]
        fn yuv_changes_are_the_change_tests(
            w in 1usize..150,
            h in 1usize..6,
            weight in 0u8..64,
            colour in any::<bool>(),
            seed in any::<u64>(),
        ) {
            let n = w * h;
            let (live, bg) = (noise(seed, 3 * n), noise(!seed, 3 * n));
            let tau = 60;
            let test = if colour {
                ChangeTest::Colour { tau, chroma_weight: weight }
            } else {
                ChangeTest::Shadow { tau, band: crate::change::SHADOW_BAND }
            };
            fn planes(f: &[u8], n: usize) -> [&[u8]; 3] {
                [&f[..n], &f[n..2 * n], &f[2 * n..]]
            }
            let mut got = Vec::new();
            Fill::default().changes(
                Pixels::Yuv { live: planes(&live, n), bg: planes(&bg, n), test },
                w,
                h,
                0,
                &mut got,
                &mut ChangeBlocks::default(),
            );
            let px = |f: &[u8], i: usize| Yuv { y: f[i], u: f[n + i], v: f[2 * n + i] };
            let want: Vec<u8> = (0..n)
                .map(|i| if test.changed(px(&live, i), px(&bg, i)) { 255 } else { 0 })
                .collect();
            prop_assert_eq!(got, want);
        }
    }

    /// One changed pixel in the middle of a 1920-pixel row grows to a square of side
    /// `2 * fill + 1`, across the word boundary at pixel 1024.
    #[test]
    fn one_change_grows_to_a_square() {
        let (w, h) = (1920, 9);
        let bg = vec![100u8; w * h];
        let mut live = bg.clone();
        live[4 * w + 1024] = 200;
        let mut got = Vec::new();
        Fill::default().changes(
            Pixels::Luma {
                live: &live,
                bg: &bg,
                tau: 20,
            },
            w,
            h,
            3,
            &mut got,
            &mut ChangeBlocks::default(),
        );
        for y in 0..h {
            for x in 0..w {
                let inside = (1..=7).contains(&y) && (1021..=1027).contains(&x);
                assert_eq!(got[y * w + x] == 255, inside, "at {x},{y}");
            }
        }
    }
}
