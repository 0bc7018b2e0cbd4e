//! The firmware's budget from its ELF: flash and static RAM per section, the LUT and
//! background bytes per camera, and the instructions of the streaming kernel's inner loop per
//! pixel, counted in the disassembly (QEMU is not cycle-accurate, so no timings).
//!
//! `freespace budget firmware/target/thumbv7em-none-eabihf/release/freespace-firmware
//! --data firmware/data` prints the report. The ELF is read here (32-bit little-endian ELF,
//! section headers and symbol table), and the inner loop is found without external tools: the
//! function `freespace_core::stream::free_line_u16` (paper, section 4.1) is decoded as Thumb-2,
//! its innermost backward branch closes the loop, and the instructions between the branch
//! target and the branch are the loop body. When `llvm-objdump` is on the `PATH`, the loop's
//! disassembly is printed too.

use anyhow::{bail, Context, Result};
use freespace_luts::Lut;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Options of `freespace budget`.
#[derive(Debug, Clone, clap::Args)]
pub struct BudgetArgs {
    /// The firmware ELF.
    pub elf: PathBuf,
    /// The firmware's data folder (`small.lut`, `backgrounds.bin`).
    #[arg(long, default_value = "firmware/data")]
    pub data: PathBuf,
    /// The symbol of the inner loop's function (a substring of its mangled name).
    #[arg(long, default_value = "free_line_u16")]
    pub symbol: String,
}

/// Start of RAM on the target (mps2-an386): sections at or above it are RAM.
pub const RAM_START: u32 = 0x2000_0000;

const SHF_ALLOC: u32 = 2;
const SHT_NOBITS: u32 = 8;
const SHT_SYMTAB: u32 = 2;

/// One section of the ELF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Section {
    /// Section name.
    pub name: String,
    /// Section type (`SHT_*`).
    pub kind: u32,
    /// Flags (`SHF_*`).
    pub flags: u32,
    /// Run-time address.
    pub addr: u32,
    /// Offset in the file.
    pub offset: u32,
    /// Size in bytes.
    pub size: u32,
}

/// One symbol of the ELF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Symbol {
    /// Mangled name.
    pub name: String,
    /// Value (address; Thumb functions have bit 0 set).
    pub value: u32,
    /// Size in bytes.
    pub size: u32,
}

/// A parsed 32-bit little-endian ELF: its sections and symbols.
#[derive(Debug, Clone)]
pub struct Elf {
    /// Sections in file order.
    pub sections: Vec<Section>,
    /// Symbols of `.symtab`.
    pub symbols: Vec<Symbol>,
    bytes: Vec<u8>,
}

fn u16_at(b: &[u8], off: usize) -> Result<u16> {
    let s = b.get(off..off + 2).context("ELF truncated")?;
    Ok(u16::from_le_bytes([s[0], s[1]]))
}

fn u32_at(b: &[u8], off: usize) -> Result<u32> {
    let s = b.get(off..off + 4).context("ELF truncated")?;
    Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn c_str(b: &[u8], off: usize) -> String {
    let s = b.get(off..).unwrap_or(&[]);
    let n = s.iter().position(|&c| c == 0).unwrap_or(s.len());
    String::from_utf8_lossy(&s[..n]).into_owned()
}

impl Elf {
    /// Parses the section headers and the symbol table.
    pub fn parse(bytes: Vec<u8>) -> Result<Elf> {
        if bytes.get(..4) != Some(b"\x7fELF")
            || bytes.get(4) != Some(&1)
            || bytes.get(5) != Some(&1)
        {
            bail!("not a 32-bit little-endian ELF");
        }
        let shoff = u32_at(&bytes, 0x20)? as usize;
        let shentsize = u16_at(&bytes, 0x2e)? as usize;
        let shnum = u16_at(&bytes, 0x30)? as usize;
        let shstrndx = u16_at(&bytes, 0x32)? as usize;
        let mut raw = Vec::new();
        for i in 0..shnum {
            let h = shoff + i * shentsize;
            raw.push((
                u32_at(&bytes, h)?,
                Section {
                    name: String::new(),
                    kind: u32_at(&bytes, h + 4)?,
                    flags: u32_at(&bytes, h + 8)?,
                    addr: u32_at(&bytes, h + 12)?,
                    offset: u32_at(&bytes, h + 16)?,
                    size: u32_at(&bytes, h + 20)?,
                },
                u32_at(&bytes, h + 24)?,
            ));
        }
        let strtab_off = raw.get(shstrndx).map_or(0, |s| s.1.offset as usize);
        for (name, s, _) in raw.iter_mut() {
            s.name = c_str(&bytes, strtab_off + *name as usize);
        }
        let mut symbols = Vec::new();
        for (_, s, link) in raw.iter().filter(|r| r.1.kind == SHT_SYMTAB) {
            let names = raw.get(*link as usize).map_or(0, |r| r.1.offset as usize);
            for e in (0..s.size as usize / 16).map(|i| s.offset as usize + i * 16) {
                symbols.push(Symbol {
                    name: c_str(&bytes, names + u32_at(&bytes, e)? as usize),
                    value: u32_at(&bytes, e + 4)?,
                    size: u32_at(&bytes, e + 8)?,
                });
            }
        }
        Ok(Elf {
            sections: raw.into_iter().map(|r| r.1).collect(),
            symbols,
            bytes,
        })
    }

    /// The allocated sections: `(flash, ram)`. `.data` occupies both (its initial values are
    /// in flash).
    pub fn memory(&self) -> (Vec<&Section>, Vec<&Section>) {
        let alloc = self
            .sections
            .iter()
            .filter(|s| s.flags & SHF_ALLOC != 0 && s.size > 0);
        let mut flash = Vec::new();
        let mut ram = Vec::new();
        for s in alloc {
            if s.addr >= RAM_START {
                ram.push(s);
                if s.kind != SHT_NOBITS {
                    flash.push(s);
                }
            } else {
                flash.push(s);
            }
        }
        (flash, ram)
    }

    /// The bytes at run-time address `addr`, `len` long, from the section holding them.
    pub fn code(&self, addr: u32, len: u32) -> Option<&[u8]> {
        let s = self.sections.iter().find(|s| {
            s.kind != SHT_NOBITS && s.addr <= addr && addr + len <= s.addr + s.size && s.size > 0
        })?;
        let off = (s.offset + addr - s.addr) as usize;
        self.bytes.get(off..off + len as usize)
    }
}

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

/// The innermost loop of decoded code: the loop head is the target of the backward branch
/// with the shortest span, the loop ends at the last backward branch to that head (an
/// unrolled or rotated loop has several). Returns the loop's instructions, inclusive.
pub fn innermost_loop(insns: &[Insn]) -> Option<&[Insn]> {
    let back: Vec<(usize, usize)> = insns
        .iter()
        .enumerate()
        .filter_map(|(k, i)| {
            let t = i.target?;
            if t > i.addr {
                return None;
            }
            Some((insns.iter().position(|j| j.addr == t)?, k))
        })
        .collect();
    let head = back.iter().min_by_key(|&&(s, e)| e - s)?.0;
    let end = back.iter().filter(|b| b.0 == head).map(|b| b.1).max()?;
    insns.get(head..=end)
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

/// The budget report.
pub fn report(elf_path: &Path, data: &Path, symbol: &str) -> Result<String> {
    let bytes =
        std::fs::read(elf_path).with_context(|| format!("{}: cannot read", elf_path.display()))?;
    let elf = Elf::parse(bytes).with_context(|| format!("{}", elf_path.display()))?;
    let mut s = String::new();
    let (flash, ram) = elf.memory();
    let flash_total: u64 = flash.iter().map(|x| x.size as u64).sum();
    let ram_total: u64 = ram.iter().map(|x| x.size as u64).sum();
    writeln!(s, "firmware {}", elf_path.display())?;
    writeln!(
        s,
        "flash: {flash_total} bytes ({:.2} MiB of 4 MiB)",
        flash_total as f64 / 1048576.0
    )?;
    for x in &flash {
        writeln!(s, "  {:<16} {:>9}", x.name, x.size)?;
    }
    writeln!(
        s,
        "static RAM: {ram_total} bytes ({:.1} KiB; target <= 64 KiB; stack not included)",
        ram_total as f64 / 1024.0
    )?;
    for x in &ram {
        writeln!(s, "  {:<16} {:>9}", x.name, x.size)?;
    }
    let mut syms: Vec<&Symbol> = elf
        .symbols
        .iter()
        .filter(|y| y.value >= RAM_START && y.size >= 256)
        .collect();
    syms.sort_by_key(|y| std::cmp::Reverse(y.size));
    for y in syms.iter().take(6) {
        writeln!(s, "    {:>7}  {}", y.size, short_name(&y.name))?;
    }

    let lut_path = data.join("small.lut");
    let lut_bytes =
        std::fs::read(&lut_path).with_context(|| format!("{}: cannot read", lut_path.display()))?;
    let lut = Lut::parse(&lut_bytes).with_context(|| format!("{}", lut_path.display()))?;
    let bg_len = std::fs::metadata(data.join("backgrounds.bin"))
        .map(|m| m.len())
        .unwrap_or(0);
    let pixels: u64 = lut.cameras().map(|c| c.pixel_count() as u64).sum();
    writeln!(
        s,
        "LUT {} bytes, backgrounds {bg_len} bytes (in flash); per camera:",
        lut_bytes.len()
    )?;
    let cw = lut.cell_index_width().bytes() as u64;
    for (c, cam) in lut.cameras().enumerate() {
        let n = cam.pixel_count() as u64;
        writeln!(
            s,
            "  camera {c}: {}x{}: L_I {} bytes ({cw} per pixel), background {} bytes",
            cam.width,
            cam.height,
            n * cw,
            (bg_len * n).checked_div(pixels).unwrap_or(0)
        )?;
    }
    let shared = lut_bytes.len() as u64 - pixels * cw;
    writeln!(
        s,
        "  shared: {shared} bytes (header, coverage {}, L_M and spill for the map-based variant)",
        lut.cell_count()
    )?;

    let sym = elf
        .symbols
        .iter()
        .filter(|y| y.name.contains(symbol) && y.size > 0 && y.value & 1 == 1)
        .min_by_key(|y| y.size)
        .with_context(|| format!("no Thumb function matching `{symbol}` in the ELF"))?;
    let start = sym.value & !1;
    let code = elf
        .code(start, sym.size)
        .context("function bytes not in the ELF")?;
    let insns = decode_thumb(code, start);
    let body = innermost_loop(&insns).context("no loop found in the inner-loop function")?;
    let (all, pixels, ratio) = per_pixel(body);
    let (lo, hi) = (
        body[0].addr,
        body[body.len() - 1].addr + body[body.len() - 1].len,
    );
    writeln!(
        s,
        "inner loop: {} ({} bytes at {start:#x}); loop {lo:#x}..{hi:#x}",
        short_name(&sym.name),
        sym.size
    )?;
    writeln!(
        s,
        "  {all} instructions per pass, {pixels} pixels per pass (map stores): {ratio:.2} instructions per pixel (target <= 10)"
    )?;
    if let Some(text) = objdump(elf_path, lo, hi) {
        s += &text;
    }
    Ok(s)
}

/// The readable part of a mangled Rust symbol (`_ZN...` legacy form), else the name.
fn short_name(name: &str) -> String {
    let Some(mut rest) = name.strip_prefix("_ZN") else {
        return name.to_string();
    };
    let mut parts = Vec::new();
    while let Some(d) = rest.find(|c: char| !c.is_ascii_digit()) {
        let Ok(n) = rest[..d].parse::<usize>() else {
            break;
        };
        let Some(p) = rest.get(d..d + n) else { break };
        if !p.starts_with('h') || p.len() != 17 {
            parts.push(p);
        }
        rest = &rest[d + n..];
    }
    parts.join("::")
}

fn objdump(elf: &Path, lo: u32, hi: u32) -> Option<String> {
    let out = std::process::Command::new("llvm-objdump")
        .args([
            "-d",
            "--no-show-raw-insn",
            &format!("--start-address={lo:#x}"),
            &format!("--stop-address={hi:#x}"),
        ])
        .arg(elf)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_hexdigit()) && l.contains(':'))
        .filter(|l| l.contains('\t'))
        .collect();
    Some(format!(
        "  disassembly (llvm-objdump):\n{}\n",
        lines.join("\n")
    ))
}

/// Runs `freespace budget`.
pub fn run(args: &BudgetArgs) -> Result<()> {
    print!("{}", report(&args.elf, &args.data, &args.symbol)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hw(v: &[u16]) -> Vec<u8> {
        v.iter().flat_map(|h| h.to_le_bytes()).collect()
    }

    #[test]
    fn thumb_branches_decode() {
        // 0x100: adds r0, #1 ; 0x102: cmp r0, r1 ; 0x104: bne 0x100 (T1, offset -8)
        // 0x106: b.w 0x100 (T4) ; 0x10a: beq.w 0x110 (T3) ; 0x10e: nop ; 0x110: b 0x100 (T2)
        let code = hw(&[
            0x3001, 0x4288, 0xd1fc, 0xf7ff, 0xbffb, 0xf000, 0x8001, 0xbf00, 0xe7f6,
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
        // Two pixels a pass: 0: ldrb ; 2: cmp ; 4: bhi 0x8 ; 6: strb r1,[r3] (T1) ;
        // 8: strb.w r1,[r3,#1] (T2) ; c: subs ; e: bne 0 ; 10: strb r0,[r1,r2] (T1 reg, after)
        let code = hw(&[
            0x7808, 0x4290, 0xd800, 0x7019, 0xf883, 0x1001, 0x3a01, 0xd1f7, 0x5488,
        ]);
        let insns = decode_thumb(&code, 0);
        assert_eq!(insns.iter().filter(|i| i.byte_store).count(), 3);
        let body = innermost_loop(&insns).unwrap();
        assert_eq!(per_pixel(body), (7, 2, 3.5));
    }

    #[test]
    fn symbol_names_shorten() {
        assert_eq!(
            short_name("_ZN14freespace_core6stream13free_line_u1617h0123456789abcdefE"),
            "freespace_core::stream::free_line_u16"
        );
        assert_eq!(short_name("main"), "main");
    }
}
