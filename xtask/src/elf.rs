//! What a device ELF costs and how it was compiled, read from the file.
//!
//! Flash is counted per section at its *load* address: on the Teensy,
//! imxrt-rt links `.text` to run from ITCM at 0 and `.data` from DTCM, but
//! both are stored in FlexSPI flash and copied at boot, so a section counts
//! where its bytes are stored (what `objcopy -O ihex` writes and
//! `teensy_loader_cli` reads), not where it runs. Berkeley `size` adds up
//! run addresses and even counts the reserved `.stack` as text.
//!
//! Static RAM is `.data + .bss + .uninit`: the program's own state. The
//! reserved `.stack` and `.heap` are reported apart, not counted: they are
//! sizes the runtime builder chose (teensy4-bsp: 16 KiB each), not state the
//! program grew, and the stack's sufficiency is the stack budget's job.

use std::ops::Range;

use anyhow::{Context, Result, bail};
use object::{
    Endianness,
    elf::{self, FileHeader32},
    read::elf::{FileHeader, ProgramHeader, SectionHeader},
};

/// The Teensy 4.0's FlexSPI flash: 2 MiB at 0x6000_0000.
pub const TEENSY_FLASH: Range<u64> = 0x6000_0000..0x6020_0000;

/// Bytes an image takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sizes {
    /// Bytes stored in flash.
    pub flash: u64,
    /// `.data + .bss + .uninit`.
    pub static_ram: u64,
    /// The reserved `.stack`, if the linker script makes one.
    pub stack_reserved: u64,
    /// The reserved `.heap`, if the linker script makes one.
    pub heap_reserved: u64,
}

/// Reads the sizes of the 32-bit little-endian ELF `data`, counting as
/// flash what is stored at a load address in `flash`.
pub fn sizes(data: &[u8], flash: Range<u64>) -> Result<Sizes> {
    let header = FileHeader32::<Endianness>::parse(data).context("not a 32-bit ELF file")?;
    let endian = header.endian().context("not a 32-bit ELF file")?;
    let segments = header
        .program_headers(endian, data)
        .context("bad program headers")?;
    let sections = header
        .sections(endian, data)
        .context("bad section headers")?;
    let mut sizes = Sizes::default();
    for section in sections.iter() {
        let name = sections
            .section_name(endian, section)
            .context("bad section name")?;
        let size = u64::from(section.sh_size(endian));
        let stored = section.sh_type(endian) != elf::SHT_NOBITS;
        let alloc = section.sh_flags(endian) & elf::SHF_ALLOC != 0;
        match name {
            b".data" | b".bss" | b".uninit" => sizes.static_ram += size,
            b".stack" => sizes.stack_reserved += size,
            b".heap" => sizes.heap_reserved += size,
            _ => {}
        }
        if !(alloc && stored && size > 0) {
            continue;
        }
        let offset = u64::from(section.sh_offset(endian));
        let load = segments.iter().find_map(|s| {
            let start = u64::from(s.p_offset(endian));
            let end = start + u64::from(s.p_filesz(endian));
            let inside =
                s.p_type(endian) == elf::PT_LOAD && start <= offset && offset + size <= end;
            inside.then(|| u64::from(s.p_paddr(endian)) + (offset - start))
        });
        if load.is_some_and(|address| flash.contains(&address)) {
            sizes.flash += size;
        }
    }
    Ok(sizes)
}

/// The processor an ELF was compiled for, from its `.ARM.attributes`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Cpu {
    /// `Tag_CPU_name`, e.g. `cortex-m7`; set by `-C target-cpu`.
    pub name: Option<String>,
    /// `Tag_FP_arch`; 8 is FPv5-D16, the M7's double-precision FPU.
    pub fp_arch: Option<u64>,
}

const TAG_FILE: u8 = 1;
const TAG_CPU_RAW_NAME: u64 = 4;
const TAG_CPU_NAME: u64 = 5;
const TAG_FP_ARCH: u64 = 10;
const TAG_COMPATIBILITY: u64 = 32;
const TAG_CONFORMANCE: u64 = 67;
/// `Tag_FP_arch` of FPv5-D16 (single and double precision).
pub const FP_ARCH_FPV5_D16: u64 = 8;

/// Reads the `aeabi` file attributes of the ELF `data`.
pub fn cpu(data: &[u8]) -> Result<Cpu> {
    let header = FileHeader32::<Endianness>::parse(data).context("not a 32-bit ELF file")?;
    let endian = header.endian().context("not a 32-bit ELF file")?;
    let sections = header
        .sections(endian, data)
        .context("bad section headers")?;
    let Some(section) = sections
        .iter()
        .find(|s| s.sh_type(endian) == elf::SHT_ARM_ATTRIBUTES)
    else {
        bail!("no .ARM.attributes section");
    };
    let attributes = section
        .attributes(endian, data)
        .context("bad .ARM.attributes")?;
    let mut cpu = Cpu::default();
    for subsection in attributes.subsections()? {
        let subsection = subsection?;
        if subsection.vendor() != b"aeabi" {
            continue;
        }
        for sub in subsection.subsubsections() {
            let sub = sub?;
            if sub.tag() != TAG_FILE {
                continue;
            }
            let mut reader = sub.attributes();
            while let Some(tag) = reader.read_tag()? {
                // The aeabi rule: these tags, and odd tags above 32, are
                // strings; Tag_compatibility is a number then a string.
                let string = |tag| {
                    matches!(tag, TAG_CPU_RAW_NAME | TAG_CPU_NAME | TAG_CONFORMANCE)
                        || (tag > 32 && tag % 2 == 1)
                };
                if tag == TAG_COMPATIBILITY {
                    reader.read_integer()?;
                    reader.read_string()?;
                } else if string(tag) {
                    let value = reader.read_string()?;
                    if tag == TAG_CPU_NAME {
                        cpu.name = Some(String::from_utf8_lossy(value).into_owned());
                    }
                } else {
                    let value = reader.read_integer()?;
                    if tag == TAG_FP_ARCH {
                        cpu.fp_arch = Some(value);
                    }
                }
            }
        }
    }
    Ok(cpu)
}

impl Cpu {
    /// Fails unless compiled as the firmware is: `-C target-cpu=cortex-m7`,
    /// with its double-precision FPU.
    pub fn require_cortex_m7(&self) -> Result<()> {
        let m7 = self
            .name
            .as_deref()
            .is_some_and(|n| n.eq_ignore_ascii_case("cortex-m7"));
        if !m7 || self.fp_arch != Some(FP_ARCH_FPV5_D16) {
            bail!(
                "compiled for CPU {:?} with FP architecture {:?}, not cortex-m7 with FPv5-D16 ({FP_ARCH_FPV5_D16}): \
                 the device target's rustflags in .cargo/config.toml were not applied (RUSTFLAGS set?)",
                self.name,
                self.fp_arch
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use object::write::elf::{
        AttributesWriter, FileHeader as WriteHeader, ProgramHeader as WriteSegment,
        SectionHeader as WriteSection, Writer,
    };

    use super::*;

    /// A section of the fixture: name, type, run address, load address, size.
    struct Part {
        name: &'static [u8],
        kind: u32,
        vma: u64,
        lma: u64,
        size: u64,
    }

    /// An ELF laid out like teensy4-bsp's: boot header and read-only data
    /// stored and run in flash, `.text` run from ITCM at 0 and `.data` from
    /// DTCM, both stored in flash; `.bss`, `.uninit`, `.stack`, `.heap`
    /// reserved in RAM; and an attributes section.
    fn fixture(parts: &[Part], attributes: &[u8]) -> Vec<u8> {
        let mut buf = Vec::new();
        let mut w = Writer::new(Endianness::Little, false, &mut buf);
        w.reserve_file_header();
        w.reserve_program_headers(parts.len() as u32);
        let offsets: Vec<usize> = parts
            .iter()
            .map(|p| match p.kind {
                elf::SHT_NOBITS => w.reserved_len(),
                _ => w.reserve(p.size as usize, 4),
            })
            .collect();
        let attributes_offset = w.reserve(attributes.len(), 1);
        let names: Vec<_> = parts.iter().map(|p| w.add_section_name(p.name)).collect();
        let attributes_name = w.add_section_name(b".ARM.attributes");
        w.reserve_null_section_index();
        for _ in parts {
            w.reserve_section_index();
        }
        w.reserve_section_index();
        w.reserve_shstrtab_section_index();
        w.reserve_shstrtab();
        w.reserve_section_headers();

        w.write_file_header(&WriteHeader {
            os_abi: 0,
            abi_version: 0,
            e_type: elf::ET_EXEC,
            e_machine: elf::EM_ARM,
            e_entry: 0,
            e_flags: 0,
        })
        .unwrap();
        for (p, &offset) in parts.iter().zip(&offsets) {
            let stored = if p.kind == elf::SHT_NOBITS { 0 } else { p.size };
            w.write_program_header(&WriteSegment {
                p_type: elf::PT_LOAD,
                p_flags: elf::PF_R,
                p_offset: offset as u64,
                p_vaddr: p.vma,
                p_paddr: p.lma,
                p_filesz: stored,
                p_memsz: p.size,
                p_align: 4,
            });
        }
        for p in parts.iter().filter(|p| p.kind != elf::SHT_NOBITS) {
            w.write_align(4);
            w.write(&vec![0xA5; p.size as usize]);
        }
        w.write(attributes);
        w.write_shstrtab();
        w.write_null_section_header();
        for ((p, &offset), &name) in parts.iter().zip(&offsets).zip(&names) {
            w.write_section_header(&WriteSection {
                name: Some(name),
                sh_type: p.kind,
                sh_flags: u64::from(elf::SHF_ALLOC),
                sh_addr: p.vma,
                sh_offset: offset as u64,
                sh_size: p.size,
                sh_link: 0,
                sh_info: 0,
                sh_addralign: 4,
                sh_entsize: 0,
            });
        }
        w.write_section_header(&WriteSection {
            name: Some(attributes_name),
            sh_type: elf::SHT_ARM_ATTRIBUTES,
            sh_flags: 0,
            sh_addr: 0,
            sh_offset: attributes_offset as u64,
            sh_size: attributes.len() as u64,
            sh_link: 0,
            sh_info: 0,
            sh_addralign: 1,
            sh_entsize: 0,
        });
        w.write_shstrtab_section_header();
        buf
    }

    fn attributes(cpu: &[u8], fp_arch: u64) -> Vec<u8> {
        let mut a = AttributesWriter::new(Endianness::Little);
        a.start_subsection(b"aeabi");
        a.start_subsubsection(TAG_FILE);
        a.write_attribute_tag(67);
        a.write_attribute_string(b"2.09");
        a.write_attribute_tag(TAG_CPU_NAME);
        a.write_attribute_string(cpu);
        a.write_attribute_tag(6);
        a.write_attribute_integer(13);
        a.write_attribute_tag(TAG_FP_ARCH);
        a.write_attribute_integer(fp_arch);
        a.write_attribute_tag(TAG_COMPATIBILITY);
        a.write_attribute_integer(1);
        a.write_attribute_string(b"gnu");
        a.end_subsubsection();
        a.end_subsection();
        a.data()
    }

    fn teensy_like() -> Vec<Part> {
        let part = |name, kind, vma, lma, size| Part {
            name,
            kind,
            vma,
            lma,
            size,
        };
        vec![
            part(
                b".boot",
                elf::SHT_PROGBITS,
                0x6000_0000,
                0x6000_0000,
                0x2000,
            ),
            part(
                b".vector_table",
                elf::SHT_PROGBITS,
                0x2000_0000,
                0x6000_2000,
                0x400,
            ),
            part(
                b".text",
                elf::SHT_PROGBITS,
                0x0000_0000,
                0x6000_2400,
                0x7A10,
            ),
            part(
                b".rodata",
                elf::SHT_PROGBITS,
                0x2020_0000,
                0x6000_9E10,
                0x1234,
            ),
            part(b".data", elf::SHT_PROGBITS, 0x2000_0400, 0x6000_B044, 0x48),
            part(b".bss", elf::SHT_NOBITS, 0x2000_0448, 0x2000_0448, 0x2F0),
            part(b".uninit", elf::SHT_NOBITS, 0x2020_1234, 0x2020_1234, 0x1C),
            part(b".stack", elf::SHT_NOBITS, 0x2000_1000, 0x2000_1000, 0x4000),
            part(b".heap", elf::SHT_NOBITS, 0x2020_2000, 0x2020_2000, 0x4000),
        ]
    }

    #[test]
    fn flash_counts_load_addresses_and_ram_only_program_state() {
        let elf = fixture(&teensy_like(), &attributes(b"cortex-m7", 8));
        let sizes = sizes(&elf, TEENSY_FLASH).unwrap();
        assert_eq!(
            sizes,
            Sizes {
                flash: 0x2000 + 0x400 + 0x7A10 + 0x1234 + 0x48,
                static_ram: 0x48 + 0x2F0 + 0x1C,
                stack_reserved: 0x4000,
                heap_reserved: 0x4000,
            }
        );
    }

    #[test]
    fn sections_stored_outside_the_flash_range_are_not_flash() {
        let mut parts = teensy_like();
        // A section linked and loaded straight into RAM (as a debugger
        // would load it) is not in the flash image.
        parts[3].lma = parts[3].vma;
        let elf = fixture(&parts, &attributes(b"cortex-m7", 8));
        let sizes = sizes(&elf, TEENSY_FLASH).unwrap();
        assert_eq!(sizes.flash, 0x2000 + 0x400 + 0x7A10 + 0x48);
        // Against another flash range (mps2-an500's code memory), nothing is flash.
        assert_eq!(super::sizes(&elf, 0..0x40_0000).unwrap().flash, 0);
    }

    #[test]
    fn reads_cpu_and_fpu_from_attributes() {
        let elf = fixture(&teensy_like(), &attributes(b"cortex-m7", 8));
        let cpu = cpu(&elf).unwrap();
        assert_eq!(cpu.name.as_deref(), Some("cortex-m7"));
        assert_eq!(cpu.fp_arch, Some(8));
        cpu.require_cortex_m7().unwrap();
    }

    #[test]
    fn refuses_single_precision_or_another_cpu() {
        // thumbv7em-none-eabihf without -C target-cpu: FPv4-SP-D16 (6).
        let elf = fixture(&teensy_like(), &attributes(b"cortex-m7", 6));
        assert!(cpu(&elf).unwrap().require_cortex_m7().is_err());
        let elf = fixture(&teensy_like(), &attributes(b"cortex-m4", 8));
        assert!(cpu(&elf).unwrap().require_cortex_m7().is_err());
    }

    #[test]
    fn not_an_elf_is_an_error_not_a_panic() {
        assert!(sizes(b"not an elf", TEENSY_FLASH).is_err());
        assert!(cpu(&[0x7f, b'E', b'L', b'F', 1, 1, 1]).is_err());
    }
}
