//! The firmware's budget from its ELF: flash and static RAM per section, the LUT and
//! background bytes per camera, and the instructions of the streaming kernel's inner loop per
//! pixel, counted in the disassembly (QEMU is not cycle-accurate, so no timings).
//!
//! `freespace budget firmware/target/thumbv7em-none-eabihf/release/freespace-firmware
//! --data firmware/data` prints the report ([`Budget`]; `--json` for the same as JSON). The
//! ELF's sections and symbols are read with the `object` crate and the symbols' names
//! demangled with `rustc-demangle`; the inner loop is found without external tools: the
//! function `freespace_core::stream::free_coded`, over the coded blocks of the compact `L_I`
//! (the paper's section 4.1: A. Hoover and B. D. Olsen, "A real-time occupancy map from
//! multiple video streams"), is decoded as Thumb-2 ([`super::thumb`]), and its kernel loop
//! found: of its innermost loops closed by a conditional backward branch over a store, the
//! one with the most stores a pass (the four-pixel main loop, not the remainder loop for the
//! last pixels of a block); the instructions between the branch target and the branch are
//! the loop body. When `llvm-objdump` is on the
//! `PATH`, the loop's disassembly is added.
//!
//! May use [`super::thumb`], [`freespace_luts`], the ELF crates and the table names of
//! [`crate::setup::lutgen`]; nothing else of the crate.

use super::thumb::{decode_thumb, innermost_loop, per_pixel};
use freespace_luts::{Lut, LutError};
use object::elf::{SHF_ALLOC, SHT_NOBITS};
use object::read::elf::{ElfFile32, ElfSection32};
use object::{LittleEndian, Object, ObjectSection, ObjectSymbol, SectionFlags};
use serde::Serialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Start of RAM on the target (mps2-an386): sections at or above it are RAM.
pub const RAM_START: u32 = 0x2000_0000;

/// Why the budget cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum BudgetError {
    /// A file cannot be read.
    #[error("{}: cannot read", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The firmware file is not a 32-bit little-endian ELF.
    #[error("{}: not a 32-bit little-endian ELF", path.display())]
    Elf {
        /// The file.
        path: PathBuf,
        /// What the ELF reader found.
        #[source]
        source: object::read::Error,
    },
    /// The LUT does not parse.
    #[error("{}", path.display())]
    Lut {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: LutError,
    },
    /// No Thumb function's name contains the symbol.
    #[error("no Thumb function matching `{0}` in the ELF")]
    NoSymbol(String),
    /// The function's bytes are in no section with contents.
    #[error("function bytes not in the ELF")]
    NoCode,
    /// The function has no backward branch.
    #[error("no loop found in the inner-loop function")]
    NoLoop,
}

/// One section of the ELF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Section {
    /// Section name.
    pub name: String,
    /// Run-time address.
    pub addr: u32,
    /// Size in bytes.
    pub size: u32,
    /// Whether it occupies memory at run time (`SHF_ALLOC`).
    pub alloc: bool,
    /// Whether its contents are in the file (not `SHT_NOBITS`, as `.bss` is).
    pub in_file: bool,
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

/// A 32-bit little-endian ELF, read with the `object` crate.
pub struct Elf<'data> {
    file: ElfFile32<'data, LittleEndian>,
}

impl<'data> Elf<'data> {
    /// Reads the file's headers; sections and symbols are read when asked for.
    pub fn parse(bytes: &'data [u8]) -> Result<Elf<'data>, object::read::Error> {
        Ok(Elf {
            file: ElfFile32::parse(bytes)?,
        })
    }

    /// Every section in file order.
    pub fn sections(&self) -> Vec<Section> {
        self.file
            .sections()
            .map(|s| {
                let (kind, flags) = match s.flags() {
                    SectionFlags::Elf { sh_type, sh_flags } => (sh_type, sh_flags),
                    _ => Default::default(),
                };
                Section {
                    name: s.name().unwrap_or("").to_string(),
                    addr: s.address() as u32,
                    size: s.size() as u32,
                    alloc: flags.contains(SHF_ALLOC),
                    in_file: kind != SHT_NOBITS,
                }
            })
            .collect()
    }

    /// The symbols of the symbol table (`.symtab`), names as in the file.
    pub fn symbols(&self) -> Vec<Symbol> {
        self.file
            .symbols()
            .map(|y| Symbol {
                name: String::from_utf8_lossy(y.name_bytes().unwrap_or(b"")).into_owned(),
                value: y.address() as u32,
                size: y.size() as u32,
            })
            .collect()
    }

    /// The allocated sections: `(flash, ram)`. `.data` occupies both (its initial values are
    /// in flash).
    pub fn memory(&self) -> (Vec<Section>, Vec<Section>) {
        let mut flash = Vec::new();
        let mut ram = Vec::new();
        for s in self
            .sections()
            .into_iter()
            .filter(|s| s.alloc && s.size > 0)
        {
            if s.addr >= RAM_START {
                if s.in_file {
                    flash.push(s.clone());
                }
                ram.push(s);
            } else {
                flash.push(s);
            }
        }
        (flash, ram)
    }

    /// The bytes at run-time address `addr`, `len` long, from the section holding them.
    pub fn code(&self, addr: u32, len: u32) -> Option<&'data [u8]> {
        self.file
            .sections()
            .find_map(|s: ElfSection32<'data, '_, LittleEndian>| {
                s.data_range(addr as u64, len as u64).ok().flatten()
            })
    }
}

/// An allocated section's size.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SectionSize {
    /// Section name.
    pub name: String,
    /// Bytes.
    pub size: u64,
}

/// A large static RAM symbol.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SymbolSize {
    /// Demangled name, without the hash.
    pub name: String,
    /// Bytes.
    pub size: u64,
}

/// One camera's bytes in flash.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraBytes {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Bytes of its image-to-map table `L_I`: the plain one, or the compact one's row
    /// offsets and blocks in a device LUT.
    pub lut_bytes: u64,
    /// Bytes of `L_I` per pixel of the image.
    pub lut_bytes_per_pixel: f64,
    /// Bytes of its background (its share of `backgrounds.bin`).
    pub background_bytes: u64,
}

/// The inner loop and its instructions per pixel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InnerLoop {
    /// The function, demangled.
    pub function: String,
    /// The function's size in bytes.
    pub function_bytes: u32,
    /// The function's address.
    pub address: u32,
    /// The loop's first instruction's address.
    pub loop_start: u32,
    /// The address after the loop's last instruction.
    pub loop_end: u32,
    /// Instructions in one pass of the loop.
    pub instructions: usize,
    /// Pixels one pass handles (its map stores).
    pub pixels: usize,
    /// Instructions per pixel, an upper bound (NaN, `null` in JSON, without map stores).
    pub instructions_per_pixel: f64,
    /// The loop's lines of `llvm-objdump -d`, when it is on the `PATH`.
    pub disassembly: Option<Vec<String>>,
}

/// The firmware's budget.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Budget {
    /// The firmware ELF.
    pub elf: PathBuf,
    /// Flash bytes: every allocated section with contents.
    pub flash_bytes: u64,
    /// The sections in flash.
    pub flash: Vec<SectionSize>,
    /// Static RAM bytes (the stack not included).
    pub ram_bytes: u64,
    /// The sections in RAM.
    pub ram: Vec<SectionSize>,
    /// The largest static RAM symbols (256 bytes or more), largest first, at most six.
    pub ram_symbols: Vec<SymbolSize>,
    /// Bytes of the LUT.
    pub lut_bytes: u64,
    /// Bytes of `backgrounds.bin` (0 when missing).
    pub background_bytes: u64,
    /// Per camera, its bytes.
    pub cameras: Vec<CameraBytes>,
    /// LUT bytes no camera owns: header, coverage, `L_M` and spill.
    pub shared_bytes: u64,
    /// The tables the LUT holds.
    pub tables: String,
    /// Cells of the map (the coverage table's entries).
    pub cells: usize,
    /// The inner loop.
    pub inner_loop: InnerLoop,
}

impl fmt::Display for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "firmware {}", self.elf.display())?;
        writeln!(
            f,
            "flash: {} bytes ({:.2} MiB of 4 MiB)",
            self.flash_bytes,
            self.flash_bytes as f64 / 1048576.0
        )?;
        for x in &self.flash {
            writeln!(f, "  {:<16} {:>9}", x.name, x.size)?;
        }
        writeln!(
            f,
            "static RAM: {} bytes ({:.1} KiB; target <= 64 KiB; stack not included)",
            self.ram_bytes,
            self.ram_bytes as f64 / 1024.0
        )?;
        for x in &self.ram {
            writeln!(f, "  {:<16} {:>9}", x.name, x.size)?;
        }
        for y in &self.ram_symbols {
            writeln!(f, "    {:>7}  {}", y.size, y.name)?;
        }
        writeln!(
            f,
            "LUT {} bytes, backgrounds {} bytes (in flash); per camera:",
            self.lut_bytes, self.background_bytes
        )?;
        for (c, cam) in self.cameras.iter().enumerate() {
            writeln!(
                f,
                "  camera {c}: {}x{}: L_I {} bytes ({:.3} per pixel), background {} bytes",
                cam.width, cam.height, cam.lut_bytes, cam.lut_bytes_per_pixel, cam.background_bytes
            )?;
        }
        writeln!(
            f,
            "  shared: {} bytes (header, spans, coverage {}, extra mappings{}); tables: {}",
            self.shared_bytes,
            self.cells,
            if self.tables.contains("L_M") {
                ", L_M and spill for the map-based variant"
            } else {
                ""
            },
            self.tables
        )?;
        let l = &self.inner_loop;
        writeln!(
            f,
            "inner loop: {} ({} bytes at {:#x}); loop {:#x}..{:#x}",
            l.function, l.function_bytes, l.address, l.loop_start, l.loop_end
        )?;
        writeln!(
            f,
            "  {} instructions per pass, {} pixels per pass (map stores): {:.2} instructions per pixel (target <= 10)",
            l.instructions, l.pixels, l.instructions_per_pixel
        )?;
        if let Some(lines) = &l.disassembly {
            writeln!(f, "  disassembly (llvm-objdump):\n{}", lines.join("\n"))?;
        }
        Ok(())
    }
}

/// The budget of the firmware ELF at `elf_path` with its data folder `data` (`small.lut`,
/// `backgrounds.bin`); `symbol` is a substring of the inner loop's function's mangled name.
pub fn budget(elf_path: &Path, data: &Path, symbol: &str) -> Result<Budget, BudgetError> {
    let read = |p: &Path| {
        std::fs::read(p).map_err(|source| BudgetError::Read {
            path: p.to_path_buf(),
            source,
        })
    };
    let bytes = read(elf_path)?;
    let elf = Elf::parse(&bytes).map_err(|source| BudgetError::Elf {
        path: elf_path.to_path_buf(),
        source,
    })?;
    let (flash, ram) = elf.memory();
    let sizes = |v: &[Section]| -> Vec<SectionSize> {
        v.iter()
            .map(|s| SectionSize {
                name: s.name.clone(),
                size: s.size as u64,
            })
            .collect()
    };
    let symbols = elf.symbols();
    let mut big: Vec<&Symbol> = symbols
        .iter()
        .filter(|y| y.value >= RAM_START && y.size >= 256)
        .collect();
    big.sort_by_key(|y| std::cmp::Reverse(y.size));

    let lut_path = data.join("small.lut");
    let lut_bytes = read(&lut_path)?;
    let lut = Lut::parse(&lut_bytes).map_err(|source| BudgetError::Lut {
        path: lut_path.clone(),
        source,
    })?;
    let bg_len = std::fs::metadata(data.join("backgrounds.bin"))
        .map(|m| m.len())
        .unwrap_or(0);
    let pixels: u64 = lut.cameras().map(|c| c.pixel_count() as u64).sum();
    let cw = lut.cell_index_width().bytes() as u64;
    let cameras: Vec<CameraBytes> = lut
        .cameras()
        .enumerate()
        .map(|(c, cam)| {
            let n = cam.pixel_count() as u64;
            let table = if lut.tables().image {
                n * cw
            } else {
                (0..cam.height)
                    .filter_map(|y| lut.compact_row(c, y))
                    .map(|r| 4 + r.byte_len() as u64)
                    .sum()
            };
            CameraBytes {
                width: cam.width,
                height: cam.height,
                lut_bytes: table,
                lut_bytes_per_pixel: table as f64 / n.max(1) as f64,
                background_bytes: (bg_len * n).checked_div(pixels).unwrap_or(0),
            }
        })
        .collect();
    let tables_bytes: u64 = cameras.iter().map(|c| c.lut_bytes).sum();
    Ok(Budget {
        elf: elf_path.to_path_buf(),
        flash_bytes: flash.iter().map(|x| x.size as u64).sum(),
        flash: sizes(&flash),
        ram_bytes: ram.iter().map(|x| x.size as u64).sum(),
        ram: sizes(&ram),
        ram_symbols: big
            .iter()
            .take(6)
            .map(|y| SymbolSize {
                name: short_name(&y.name),
                size: y.size as u64,
            })
            .collect(),
        lut_bytes: lut_bytes.len() as u64,
        background_bytes: bg_len,
        cameras,
        shared_bytes: lut_bytes.len() as u64 - tables_bytes,
        tables: crate::setup::lutgen::table_names(lut.tables()),
        cells: lut.cell_count(),
        inner_loop: inner_loop(&elf, &symbols, elf_path, symbol)?,
    })
}

/// Finds the smallest Thumb function whose mangled name contains `symbol`, decodes it and
/// counts its innermost loop.
fn inner_loop(
    elf: &Elf<'_>,
    symbols: &[Symbol],
    elf_path: &Path,
    symbol: &str,
) -> Result<InnerLoop, BudgetError> {
    let sym = symbols
        .iter()
        .filter(|y| y.name.contains(symbol) && y.size > 0 && y.value & 1 == 1)
        .min_by_key(|y| y.size)
        .ok_or_else(|| BudgetError::NoSymbol(symbol.to_string()))?;
    let start = sym.value & !1;
    let code = elf.code(start, sym.size).ok_or(BudgetError::NoCode)?;
    let insns = decode_thumb(code, start);
    let body = innermost_loop(&insns).ok_or(BudgetError::NoLoop)?;
    let (instructions, pixels, ratio) = per_pixel(body);
    let last = body[body.len() - 1];
    let (lo, hi) = (body[0].addr, last.addr + last.len);
    Ok(InnerLoop {
        function: short_name(&sym.name),
        function_bytes: sym.size,
        address: start,
        loop_start: lo,
        loop_end: hi,
        instructions,
        pixels,
        instructions_per_pixel: ratio,
        disassembly: objdump(elf_path, lo, hi),
    })
}

/// The readable name of a mangled Rust symbol, without its hash; other names as they are.
fn short_name(name: &str) -> String {
    format!("{:#}", rustc_demangle::demangle(name))
}

/// The instruction lines of `llvm-objdump -d` from `lo` to `hi`; `None` without the tool.
fn objdump(elf: &Path, lo: u32, hi: u32) -> Option<Vec<String>> {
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
    Some(
        text.lines()
            .filter(|l| {
                l.trim_start().starts_with(|c: char| c.is_ascii_hexdigit()) && l.contains(':')
            })
            .filter(|l| l.contains('\t'))
            .map(str::to_string)
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::firmware::thumb::tests::hw;

    /// A little 32-bit Arm ELF: `.text` (8 bytes at 0x100, a Thumb function `f` in it),
    /// `.data` (4 bytes at `RAM_START`), `.bss` (64 bytes after it), symbol and string tables.
    fn tiny_elf() -> Vec<u8> {
        let shstr = b"\0.text\0.data\0.bss\0.symtab\0.strtab\0.shstrtab\0";
        let name = |n: &[u8]| shstr.windows(n.len()).position(|w| w == n).unwrap() as u32;
        let strtab = b"\0f\0";
        let text = hw(&[0x5488, 0x4288, 0xd1fc, 0xbf00]); // strb r0, [r1, r2] ; cmp ; bne ; nop
        let data = [1u8, 2, 3, 4];
        let mut symtab = vec![0u8; 16];
        for v in [1u32, 0x101, 6] {
            symtab.extend_from_slice(&v.to_le_bytes());
        }
        symtab.extend_from_slice(&[0x12, 0, 1, 0]); // global function, section 1
        let mut b = vec![0u8; 52];
        let place = |b: &mut Vec<u8>, bytes: &[u8]| {
            b.resize(b.len().next_multiple_of(4), 0);
            let off = b.len() as u32;
            b.extend_from_slice(bytes);
            off
        };
        let offs = [
            place(&mut b, &text),
            place(&mut b, &data),
            place(&mut b, &symtab),
            place(&mut b, strtab),
            place(&mut b, shstr),
        ];
        b.resize(b.len().next_multiple_of(4), 0);
        let shoff = b.len() as u32;
        // name, type, flags, addr, offset, size, link, info, align, entsize
        let headers: [[u32; 10]; 7] = [
            [0; 10],
            [name(b".text"), 1, 6, 0x100, offs[0], 8, 0, 0, 2, 0],
            [name(b".data"), 1, 3, RAM_START, offs[1], 4, 0, 0, 4, 0],
            [
                name(b".bss"),
                8,
                3,
                RAM_START + 4,
                offs[1] + 4,
                64,
                0,
                0,
                4,
                0,
            ],
            [name(b".symtab"), 2, 0, 0, offs[2], 32, 5, 1, 4, 16],
            [
                name(b".strtab"),
                3,
                0,
                0,
                offs[3],
                strtab.len() as u32,
                0,
                0,
                1,
                0,
            ],
            [
                name(b".shstrtab"),
                3,
                0,
                0,
                offs[4],
                shstr.len() as u32,
                0,
                0,
                1,
                0,
            ],
        ];
        for h in headers {
            for v in h {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        let mut head = vec![0x7f, b'E', b'L', b'F', 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        head.extend_from_slice(&2u16.to_le_bytes()); // executable
        head.extend_from_slice(&40u16.to_le_bytes()); // Arm
        for v in [1u32, 0x101, 0, shoff, 0x0500_0400] {
            head.extend_from_slice(&v.to_le_bytes());
        }
        for v in [52u16, 0, 0, 40, 7, 6] {
            head.extend_from_slice(&v.to_le_bytes());
        }
        b[..52].copy_from_slice(&head);
        b
    }

    #[test]
    fn elf_sections_symbols_and_code_are_read() {
        let bytes = tiny_elf();
        let elf = Elf::parse(&bytes).unwrap();
        let names: Vec<String> = elf.sections().into_iter().map(|s| s.name).collect();
        assert_eq!(
            names,
            [".text", ".data", ".bss", ".symtab", ".strtab", ".shstrtab"]
        );
        let (flash, ram) = elf.memory();
        let sizes = |v: &[Section]| -> Vec<(String, u32)> {
            v.iter().map(|s| (s.name.clone(), s.size)).collect()
        };
        // `.data` is in both: its initial values are in flash.
        assert_eq!(
            sizes(&flash),
            [(".text".to_string(), 8), (".data".to_string(), 4)]
        );
        assert_eq!(
            sizes(&ram),
            [(".data".to_string(), 4), (".bss".to_string(), 64)]
        );
        let f = elf.symbols().into_iter().find(|y| y.name == "f").unwrap();
        assert_eq!((f.value, f.size), (0x101, 6));
        let code = elf.code(0x100, 6).unwrap();
        assert_eq!(code, &bytes[52..58]);
        let insns = decode_thumb(code, 0x100);
        assert_eq!(innermost_loop(&insns).unwrap().len(), 3);
        assert_eq!(
            elf.code(RAM_START + 8, 4),
            None,
            ".bss has no bytes in the file"
        );
        assert_eq!(elf.code(0x106, 4), None, "past the end of .text");
        assert!(Elf::parse(b"\x7fELF\x02\x01\x01").is_err());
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
