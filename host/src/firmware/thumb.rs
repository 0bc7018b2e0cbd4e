//! A Thumb-2 decoder just wide enough to count a loop: instruction lengths, the targets of
//! `B`/`B<cond>` and which instructions are byte stores; the innermost loop of a function and
//! its instructions per pixel. [`super::budget`] runs it on the streaming kernel's inner loop.
//!
//! May use nothing else of the crate.

/// One decoded Thumb instruction: address, length in bytes, and its branch target when it is
/// a `B` or `B<cond>` (16- or 32-bit encoding).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Insn {
    /// Address.
    pub addr: u32,
    /// 2 or 4.
    pub len: u32,
    /// The branch target of a `B`/`B<cond>`.
    pub target: Option<u32>,
    /// Whether the branch is conditional.
    pub conditional: bool,
    /// Whether it is a byte store (`STRB`, any encoding): the map write, one per pixel.
    pub byte_store: bool,
}

fn sign_extend(v: u32, bits: u32) -> i32 {
    let shift = 32 - bits;
    ((v << shift) as i32) >> shift
}

/// Decodes Thumb-2 code starting at `addr`: instruction lengths and the targets of `B`
/// (encodings T1-T4). Other instructions are counted, not interpreted.
pub fn decode_thumb(code: &[u8], addr: u32) -> Vec<Insn> {
    let mut out = Vec::new();
    let mut i = 0usize;
    while i + 2 <= code.len() {
        let hw1 = u16::from_le_bytes([code[i], code[i + 1]]) as u32;
        let pc = addr + i as u32;
        let wide = matches!(hw1 >> 11, 0b11101..=0b11111);
        if wide {
            if i + 4 > code.len() {
                break;
            }
            let hw2 = u16::from_le_bytes([code[i + 2], code[i + 3]]) as u32;
            let mut insn = Insn {
                addr: pc,
                len: 4,
                target: None,
                conditional: false,
                // STRB.W (T2, imm12) and STRB (T3 imm8, T2 register).
                byte_store: hw1 & 0xfff0 == 0xf880 || hw1 & 0xfff0 == 0xf800,
            };
            if hw1 >> 11 == 0b11110 && hw2 & 0x8000 != 0 {
                let s = (hw1 >> 10) & 1;
                let j1 = (hw2 >> 13) & 1;
                let j2 = (hw2 >> 11) & 1;
                let imm11 = hw2 & 0x7ff;
                match hw2 & 0xd000 {
                    // B<cond>.W (T3).
                    0x8000 if (hw1 >> 6) & 0xf < 0b1110 => {
                        let imm6 = hw1 & 0x3f;
                        let v = (s << 20) | (j2 << 19) | (j1 << 18) | (imm6 << 12) | (imm11 << 1);
                        insn.target = Some((pc as i32 + 4 + sign_extend(v, 21)) as u32);
                        insn.conditional = true;
                    }
                    // B.W (T4).
                    0x9000 => {
                        let i1 = 1 ^ (j1 ^ s);
                        let i2 = 1 ^ (j2 ^ s);
                        let imm10 = hw1 & 0x3ff;
                        let v = (s << 24) | (i1 << 23) | (i2 << 22) | (imm10 << 12) | (imm11 << 1);
                        insn.target = Some((pc as i32 + 4 + sign_extend(v, 25)) as u32);
                    }
                    _ => {}
                }
            }
            out.push(insn);
            i += 4;
        } else {
            let mut insn = Insn {
                addr: pc,
                len: 2,
                target: None,
                conditional: false,
                // STRB (T1 immediate, T1 register).
                byte_store: hw1 & 0xf800 == 0x7000 || hw1 & 0xfe00 == 0x5400,
            };
            if hw1 >> 12 == 0b1101 && (hw1 >> 8) & 0xf < 0b1110 {
                // B<cond> (T1).
                insn.target = Some((pc as i32 + 4 + sign_extend((hw1 & 0xff) << 1, 9)) as u32);
                insn.conditional = true;
            } else if hw1 >> 11 == 0b11100 {
                // B (T2).
                insn.target = Some((pc as i32 + 4 + sign_extend((hw1 & 0x7ff) << 1, 12)) as u32);
            }
            out.push(insn);
            i += 2;
        }
    }
    out
}

/// The kernel loop of decoded code. A loop's head is the target of a conditional backward
/// branch over at least one byte store (the map write), and the loop ends at the last
/// backward branch to that head (an unrolled or rotated loop has several). An unconditional
/// backward branch, or one over no store, is a jump into shared code (an epilogue), not a
/// kernel loop. Of the innermost such loops (no other inside), the one with the most stores
/// per pass: an unrolled main loop, not the remainder loop after it that takes the last few
/// pixels; of equals, the shortest. Returns the loop's instructions, inclusive.
pub fn innermost_loop(insns: &[Insn]) -> Option<&[Insn]> {
    // Every backward branch: (head index, branch index, whether it can close a kernel loop).
    let back: Vec<(usize, usize, bool)> = insns
        .iter()
        .enumerate()
        .filter_map(|(k, i)| {
            let t = i.target?;
            if t > i.addr {
                return None;
            }
            let head = insns.iter().position(|j| j.addr == t)?;
            // A loop of the kernel writes the map; a branch back over no store jumps into
            // shared code.
            let store = insns.get(head..=k)?.iter().any(|j| j.byte_store);
            Some((head, k, i.conditional && store))
        })
        .collect();
    // Each kernel loop as (head, end).
    let mut loops: Vec<(usize, usize)> = Vec::new();
    for &(head, _, _) in back.iter().filter(|b| b.2) {
        if loops.iter().all(|l| l.0 != head) {
            let end = back.iter().filter(|b| b.0 == head).map(|b| b.1).max()?;
            loops.push((head, end));
        }
    }
    let stores = |&(h, e): &(usize, usize)| {
        insns
            .get(h..=e)
            .map_or(0, |b| b.iter().filter(|i| i.byte_store).count())
    };
    let (head, end) = loops
        .iter()
        .filter(|&&(h, e)| {
            !loops
                .iter()
                .any(|&(h2, e2)| (h2, e2) != (h, e) && h <= h2 && e2 <= e)
        })
        .max_by_key(|l| (stores(l), std::cmp::Reverse(l.1 - l.0)))?;
    insns.get(*head..=*end)
}

/// Instructions of a loop body per pixel: the body's length, the pixels one pass handles
/// (its byte stores: the map write, one per pixel, predicated or branched around), and their
/// ratio, an upper bound (every instruction of the body counted, as when every pixel sees the
/// floor).
pub fn per_pixel(body: &[Insn]) -> (usize, usize, f64) {
    let pixels = body.iter().filter(|i| i.byte_store).count();
    let n = body.len();
    (
        n,
        pixels,
        if pixels > 0 {
            n as f64 / pixels as f64
        } else {
            f64::NAN
        },
    )
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Little-endian bytes of Thumb halfwords.
    pub(in crate::firmware) fn hw(v: &[u16]) -> Vec<u8> {
        v.iter().flat_map(|h| h.to_le_bytes()).collect()
    }

    #[test]
    fn thumb_branches_decode() {
        // 0x100: strb r0, [r1, r2] ; 0x102: cmp r0, r1 ; 0x104: bne 0x100 (T1, offset -8)
        // 0x106: b.w 0x100 (T4) ; 0x10a: beq.w 0x110 (T3) ; 0x10e: nop ; 0x110: b 0x100 (T2)
        let code = hw(&[
            0x5488, 0x4288, 0xd1fc, 0xf7ff, 0xbffb, 0xf000, 0x8001, 0xbf00, 0xe7f6,
        ]);
        let insns = decode_thumb(&code, 0x100);
        let lens: Vec<u32> = insns.iter().map(|i| i.len).collect();
        assert_eq!(lens, [2, 2, 2, 4, 4, 2, 2]);
        let targets: Vec<Option<u32>> = insns.iter().map(|i| i.target).collect();
        assert_eq!(
            targets,
            [
                None,
                None,
                Some(0x100),
                Some(0x100),
                Some(0x110),
                None,
                Some(0x100)
            ]
        );
        // The head is 0x100 (shortest span); the loop ends at the last branch back to it.
        let body = innermost_loop(&insns).unwrap();
        assert_eq!((body[0].addr, body.len()), (0x100, 7));
        // Without a store in it the same code is no kernel loop: an unconditional branch
        // back, or one over no store, jumps into shared code (an epilogue).
        let mut no_store = insns.clone();
        no_store[0].byte_store = false;
        assert!(innermost_loop(&no_store).is_none());
        // Two pixels a pass: 0: ldrb ; 2: cmp ; 4: bhi 0x8 ; 6: strb r1,[r3] (T1) ;
        // 8: strb.w r1,[r3,#1] (T2) ; c: subs ; e: bne 0 ; 10: strb r0,[r1,r2] (T1 reg, after)
        let code = hw(&[
            0x7808, 0x4290, 0xd800, 0x7019, 0xf883, 0x1001, 0x3a01, 0xd1f7, 0x5488,
        ]);
        let insns = decode_thumb(&code, 0);
        assert_eq!(insns.iter().filter(|i| i.byte_store).count(), 3);
        let body = innermost_loop(&insns).unwrap();
        assert_eq!(per_pixel(body), (7, 2, 3.5));
        // The same main loop and after it a remainder loop of one pixel a pass, shorter:
        // 12: ldrb ; 14: strb r0,[r1,r2] ; 16: subs ; 18: bne 0x12. The main loop is the
        // kernel's (two stores a pass), not the shortest.
        let mut code = code;
        code.extend(hw(&[0x7808, 0x5488, 0x3a01, 0xd1fb]));
        let insns = decode_thumb(&code, 0);
        assert_eq!(insns.last().and_then(|i| i.target), Some(0x12));
        let body = innermost_loop(&insns).unwrap();
        assert_eq!((body[0].addr, per_pixel(body)), (0, (7, 2, 3.5)));
    }
}
