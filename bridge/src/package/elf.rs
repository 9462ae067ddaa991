//! What a built shared library asks of the system, read from its ELF dynamic section and
//! version-needs table (what `readelf -d` and `readelf -V` print): the libraries it needs and
//! the symbol versions it references in them, hence the oldest glibc it loads on.

use std::cmp::Ordering;
use std::fmt;

const SHT_DYNAMIC: u32 = 6;
const SHT_GNU_VERNEED: u32 = 0x6fff_fffe;
const DT_NULL: u64 = 0;
const DT_NEEDED: u64 = 1;

/// A glibc version, `2.2.5` or `2.14`, ordered numerically.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct GlibcVersion(pub Vec<u32>);

impl GlibcVersion {
    /// `"2.17"` → 2.17; `None` for anything that is not dot-separated numbers.
    pub fn parse(s: &str) -> Option<GlibcVersion> {
        let parts: Option<Vec<u32>> = s.split('.').map(|p| p.parse().ok()).collect();
        parts.filter(|p| !p.is_empty()).map(GlibcVersion)
    }

    /// The version of a symbol-version name: `GLIBC_2.14` → 2.14; `GLIBC_PRIVATE`, `GCC_3.0` →
    /// `None`.
    pub fn of_symbol_version(name: &str) -> Option<GlibcVersion> {
        name.strip_prefix("GLIBC_").and_then(GlibcVersion::parse)
    }
}

impl fmt::Display for GlibcVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.0.iter().map(u32::to_string).collect();
        f.write_str(&parts.join("."))
    }
}

/// The dynamic-linking needs of an ELF shared library.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Needs {
    /// `DT_NEEDED`: the shared libraries, in the binary's order.
    pub libraries: Vec<String>,
    /// `.gnu.version_r`: (library, symbol version), e.g. ("libc.so.6", "GLIBC_2.14").
    pub versions: Vec<(String, String)>,
}

impl Needs {
    /// The newest `GLIBC_x.y` version referenced: the oldest glibc the binary loads on (`None`
    /// if it references none).
    pub fn newest_glibc(&self) -> Option<GlibcVersion> {
        self.versions
            .iter()
            .filter_map(|(_, v)| GlibcVersion::of_symbol_version(v))
            .max()
    }

    /// The referenced `GLIBC_x.y` versions newer than `limit`, sorted, without duplicates.
    pub fn glibc_newer_than(&self, limit: &GlibcVersion) -> Vec<String> {
        let mut newer: Vec<(GlibcVersion, String)> = self
            .versions
            .iter()
            .filter_map(|(_, v)| GlibcVersion::of_symbol_version(v).map(|g| (g, v.clone())))
            .filter(|(g, _)| g.cmp(limit) == Ordering::Greater)
            .collect();
        newer.sort();
        newer.dedup();
        newer.into_iter().map(|(_, v)| v).collect()
    }
}

struct Elf<'a> {
    data: &'a [u8],
}

impl Elf<'_> {
    fn bytes(&self, at: u64, len: u64) -> Result<&[u8], String> {
        let start = usize::try_from(at).map_err(|_| "offset out of range".to_string())?;
        let len = usize::try_from(len).map_err(|_| "length out of range".to_string())?;
        start
            .checked_add(len)
            .and_then(|end| self.data.get(start..end))
            .ok_or_else(|| format!("truncated ELF: {len} bytes at {start}"))
    }
    fn u16(&self, at: u64) -> Result<u16, String> {
        Ok(u16::from_le_bytes(self.bytes(at, 2)?.try_into().unwrap()))
    }
    fn u32(&self, at: u64) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.bytes(at, 4)?.try_into().unwrap()))
    }
    fn u64(&self, at: u64) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.bytes(at, 8)?.try_into().unwrap()))
    }
    /// The NUL-terminated string at `offset` in the string-table section `table`.
    fn string(&self, table: &Section, offset: u64) -> Result<String, String> {
        if offset >= table.size {
            return Err(format!("string offset {offset} outside its table"));
        }
        let bytes = self.bytes(table.offset + offset, table.size - offset)?;
        let end = bytes
            .iter()
            .position(|b| *b == 0)
            .ok_or("unterminated string")?;
        Ok(String::from_utf8_lossy(&bytes[..end]).into_owned())
    }
}

#[derive(Clone, Copy)]
struct Section {
    kind: u32,
    offset: u64,
    size: u64,
    link: u32,
    info: u32,
}

/// Reads the needs of an ELF64 little-endian (x86-64) shared library.
pub fn needs(binary: &[u8]) -> Result<Needs, String> {
    let elf = Elf { data: binary };
    if elf.bytes(0, 4)? != b"\x7fELF" {
        return Err("not an ELF file".into());
    }
    if elf.bytes(4, 2)? != [2, 1] {
        return Err("not a 64-bit little-endian ELF file".into());
    }
    let shoff = elf.u64(0x28)?;
    let shentsize = u64::from(elf.u16(0x3a)?);
    let shnum = u64::from(elf.u16(0x3c)?);
    if shentsize < 64 {
        return Err(format!("section header size {shentsize}"));
    }
    let sections = (0..shnum)
        .map(|i| {
            let at = shoff + i * shentsize;
            Ok(Section {
                kind: elf.u32(at + 4)?,
                offset: elf.u64(at + 24)?,
                size: elf.u64(at + 32)?,
                link: elf.u32(at + 40)?,
                info: elf.u32(at + 44)?,
            })
        })
        .collect::<Result<Vec<Section>, String>>()?;
    let linked = |s: &Section| {
        sections
            .get(s.link as usize)
            .copied()
            .ok_or_else(|| format!("section link {} out of range", s.link))
    };
    let mut out = Needs::default();
    for s in sections.iter().filter(|s| s.kind == SHT_DYNAMIC) {
        let strtab = linked(s)?;
        for i in 0..s.size / 16 {
            let tag = elf.u64(s.offset + i * 16)?;
            if tag == DT_NULL {
                break;
            }
            if tag == DT_NEEDED {
                let name = elf.u64(s.offset + i * 16 + 8)?;
                out.libraries.push(elf.string(&strtab, name)?);
            }
        }
    }
    for s in sections.iter().filter(|s| s.kind == SHT_GNU_VERNEED) {
        let strtab = linked(s)?;
        // Elf64_Verneed: vn_version u16, vn_cnt u16, vn_file u32, vn_aux u32, vn_next u32;
        // Elf64_Vernaux: vna_hash u32, vna_flags u16, vna_other u16, vna_name u32, vna_next u32.
        let mut at = s.offset;
        for _ in 0..s.info {
            let count = elf.u16(at + 2)?;
            let file = elf.string(&strtab, u64::from(elf.u32(at + 4)?))?;
            let mut aux = at + u64::from(elf.u32(at + 8)?);
            for _ in 0..count {
                let name = elf.string(&strtab, u64::from(elf.u32(aux + 8)?))?;
                out.versions.push((file.clone(), name));
                let next = elf.u32(aux + 12)?;
                if next == 0 {
                    break;
                }
                aux += u64::from(next);
            }
            let next = elf.u32(at + 12)?;
            if next == 0 {
                break;
            }
            at += u64::from(next);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal ELF64 with a string table, a dynamic section and a version-needs table of
    /// `(file, [versions])`.
    fn synthetic_elf(libraries: &[&str], needs: &[(&str, &[&str])]) -> Vec<u8> {
        let mut strtab = vec![0u8];
        let mut add = |s: &str| {
            let at = strtab.len() as u32;
            strtab.extend_from_slice(s.as_bytes());
            strtab.push(0);
            at
        };
        let mut dynamic = Vec::new();
        for l in libraries {
            dynamic.extend_from_slice(&DT_NEEDED.to_le_bytes());
            dynamic.extend_from_slice(&u64::from(add(l)).to_le_bytes());
        }
        dynamic.extend_from_slice(&[0u8; 16]);
        let mut verneed = Vec::new();
        for (k, (file, versions)) in needs.iter().enumerate() {
            let last = k + 1 == needs.len();
            verneed.extend_from_slice(&1u16.to_le_bytes());
            verneed.extend_from_slice(&(versions.len() as u16).to_le_bytes());
            verneed.extend_from_slice(&add(file).to_le_bytes());
            verneed.extend_from_slice(&16u32.to_le_bytes());
            let next = if last {
                0
            } else {
                16 + 16 * versions.len() as u32
            };
            verneed.extend_from_slice(&next.to_le_bytes());
            for (j, v) in versions.iter().enumerate() {
                verneed.extend_from_slice(&0u32.to_le_bytes());
                verneed.extend_from_slice(&[0u8; 4]);
                verneed.extend_from_slice(&add(v).to_le_bytes());
                let next: u32 = if j + 1 == versions.len() { 0 } else { 16 };
                verneed.extend_from_slice(&next.to_le_bytes());
            }
        }
        let mut elf = vec![0u8; 64];
        elf[..6].copy_from_slice(b"\x7fELF\x02\x01");
        let place = |elf: &mut Vec<u8>, data: &[u8]| {
            let at = elf.len() as u64;
            elf.extend_from_slice(data);
            at
        };
        let str_at = place(&mut elf, &strtab);
        let dyn_at = place(&mut elf, &dynamic);
        let vn_at = place(&mut elf, &verneed);
        let shoff = elf.len() as u64;
        // Sections: 0 null, 1 strtab, 2 dynamic, 3 verneed.
        let headers: [(u32, u64, u64, u32, u32); 4] = [
            (0, 0, 0, 0, 0),
            (3, str_at, strtab.len() as u64, 0, 0),
            (SHT_DYNAMIC, dyn_at, dynamic.len() as u64, 1, 0),
            (
                SHT_GNU_VERNEED,
                vn_at,
                verneed.len() as u64,
                1,
                needs.len() as u32,
            ),
        ];
        for (kind, offset, size, link, info) in headers {
            let mut h = [0u8; 64];
            h[4..8].copy_from_slice(&kind.to_le_bytes());
            h[24..32].copy_from_slice(&offset.to_le_bytes());
            h[32..40].copy_from_slice(&size.to_le_bytes());
            h[40..44].copy_from_slice(&link.to_le_bytes());
            h[44..48].copy_from_slice(&info.to_le_bytes());
            elf.extend_from_slice(&h);
        }
        elf[0x28..0x30].copy_from_slice(&shoff.to_le_bytes());
        elf[0x3a..0x3c].copy_from_slice(&64u16.to_le_bytes());
        elf[0x3c..0x3e].copy_from_slice(&4u16.to_le_bytes());
        elf
    }

    #[test]
    fn versions_order_numerically() {
        let v = |s| GlibcVersion::parse(s).unwrap();
        assert!(v("2.2.5") < v("2.3"));
        assert!(v("2.3.4") < v("2.14"));
        assert!(v("2.14") < v("2.17"));
        assert!(v("2.17") < v("2.35"));
        assert_eq!(v("2.2.5").to_string(), "2.2.5");
        assert_eq!(
            GlibcVersion::of_symbol_version("GLIBC_2.34"),
            Some(v("2.34"))
        );
        assert_eq!(GlibcVersion::of_symbol_version("GLIBC_PRIVATE"), None);
        assert_eq!(GlibcVersion::of_symbol_version("GCC_3.0"), None);
        assert_eq!(GlibcVersion::parse("2."), None);
    }

    #[test]
    fn reads_libraries_and_symbol_versions() {
        let elf = synthetic_elf(
            &["libm.so.6", "libc.so.6"],
            &[
                ("libm.so.6", &["GLIBC_2.2.5", "GLIBC_2.29"]),
                ("libc.so.6", &["GLIBC_2.14", "GLIBC_PRIVATE", "GLIBC_2.3.4"]),
                ("libgcc_s.so.1", &["GCC_4.2.0"]),
            ],
        );
        let n = needs(&elf).unwrap();
        assert_eq!(n.libraries, ["libm.so.6", "libc.so.6"]);
        assert_eq!(n.versions.len(), 6);
        assert!(n
            .versions
            .contains(&("libc.so.6".to_string(), "GLIBC_2.3.4".to_string())));
        assert_eq!(n.newest_glibc(), GlibcVersion::parse("2.29"));
        let limit = GlibcVersion::parse("2.17").unwrap();
        assert_eq!(n.glibc_newer_than(&limit), ["GLIBC_2.29"]);
        let portable = synthetic_elf(&["libc.so.6"], &[("libc.so.6", &["GLIBC_2.14"])]);
        assert!(needs(&portable)
            .unwrap()
            .glibc_newer_than(&limit)
            .is_empty());
    }

    #[test]
    fn a_binary_without_glibc_versions_has_no_requirement() {
        let n = needs(&synthetic_elf(&[], &[])).unwrap();
        assert_eq!(n, Needs::default());
        assert_eq!(n.newest_glibc(), None);
    }

    #[test]
    fn malformed_input_is_an_error_not_a_panic() {
        assert!(needs(b"").is_err());
        assert!(needs(b"MZ\x90\x00").is_err());
        let elf = synthetic_elf(&["libc.so.6"], &[("libc.so.6", &["GLIBC_2.14"])]);
        // The last header's sh_info ends 16 bytes before the end.
        for cut in [8, 0x30, 0x40, elf.len() - 100, elf.len() - 17] {
            assert!(
                needs(&elf[..cut]).is_err(),
                "cut at {cut} of {}: {:?}",
                elf.len(),
                needs(&elf[..cut])
            );
        }
        let mut bad = elf.clone();
        bad[5] = 2; // big-endian
        assert!(needs(&bad).is_err());
    }

    /// The test executable itself, against `readelf -V` where binutils is installed.
    #[test]
    fn agrees_with_readelf_on_a_real_binary() {
        let exe = std::env::current_exe().unwrap();
        let n = needs(&std::fs::read(&exe).unwrap()).unwrap();
        assert!(n.libraries.iter().any(|l| l == "libc.so.6"), "{n:?}");
        let Ok(out) = std::process::Command::new("readelf")
            .arg("-V")
            .arg(&exe)
            .output()
        else {
            return;
        };
        let text = String::from_utf8_lossy(&out.stdout);
        // "File: libc.so.6  Cnt: 4" lines, each followed by its "Name: GLIBC_2.14  Flags: …".
        let mut theirs = Vec::new();
        let mut file = String::new();
        for line in text
            .split("Version needs section")
            .nth(1)
            .unwrap_or("")
            .lines()
        {
            let words: Vec<&str> = line.split_whitespace().collect();
            for w in words.windows(2) {
                match w[0] {
                    "File:" => file = w[1].to_string(),
                    "Name:" => theirs.push((file.clone(), w[1].to_string())),
                    _ => {}
                }
            }
        }
        let mut ours = n.versions.clone();
        ours.sort();
        theirs.sort();
        assert_eq!(ours, theirs);
    }
}
