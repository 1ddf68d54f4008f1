//! The initramfs archive: cpio in the "new ASCII" (`newc`) format the
//! kernel unpacks (`Documentation/driver-api/early-userspace/buffer-format.rst`):
//! per entry a 110-byte header (`070701` and 13 fields of 8 hex digits), the
//! NUL-terminated name padded to 4 bytes, the data padded to 4 bytes; a
//! `TRAILER!!!` entry ends it. Written here (std only) so the archive can
//! hold a `/dev/console` node without `mknod` on the host.

/// What an entry is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// A directory.
    Dir,
    /// A regular file with these bytes.
    File(Vec<u8>),
    /// A character device (major, minor).
    CharDev(u32, u32),
}

/// An archive being built.
#[derive(Debug, Default)]
pub struct Archive {
    bytes: Vec<u8>,
    ino: u32,
}

const S_IFDIR: u32 = 0o040000;
const S_IFREG: u32 = 0o100000;
const S_IFCHR: u32 = 0o020000;

impl Archive {
    /// An empty archive.
    pub fn new() -> Self {
        Self::default()
    }

    fn header(&mut self, name: &str, mode: u32, size: usize, rdev: (u32, u32), nlink: u32) {
        self.ino += 1;
        let fields = [
            self.ino,
            mode,
            0, // uid
            0, // gid
            nlink,
            0, // mtime: reproducible archives
            size as u32,
            0,
            0, // devmajor, devminor
            rdev.0,
            rdev.1,
            name.len() as u32 + 1,
            0, // check
        ];
        self.bytes.extend_from_slice(b"070701");
        for f in fields {
            self.bytes.extend_from_slice(format!("{f:08X}").as_bytes());
        }
        self.bytes.extend_from_slice(name.as_bytes());
        self.bytes.push(0);
        self.pad();
    }

    fn pad(&mut self) {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
    }

    /// Add `name` (a path without the leading `/`) with permission bits `perm`.
    pub fn add(&mut self, name: &str, perm: u32, kind: &Kind) {
        match kind {
            Kind::Dir => self.header(name, S_IFDIR | perm, 0, (0, 0), 2),
            Kind::CharDev(major, minor) => {
                self.header(name, S_IFCHR | perm, 0, (*major, *minor), 1)
            }
            Kind::File(data) => {
                self.header(name, S_IFREG | perm, data.len(), (0, 0), 1);
                self.bytes.extend_from_slice(data);
                self.pad();
            }
        }
    }

    /// The finished archive (with its trailer).
    pub fn finish(mut self) -> Vec<u8> {
        self.header("TRAILER!!!", 0, 0, (0, 0), 1);
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parse a newc archive back: (name, mode, rdev major, data).
    fn parse(mut b: &[u8]) -> Vec<(String, u32, u32, Vec<u8>)> {
        let field = |h: &[u8], i: usize| {
            u32::from_str_radix(std::str::from_utf8(&h[6 + 8 * i..14 + 8 * i]).unwrap(), 16)
                .unwrap()
        };
        let mut out = Vec::new();
        let start = b.as_ptr() as usize;
        loop {
            assert_eq!(&b[..6], b"070701");
            let (mode, size, rmaj, namesize) =
                (field(b, 1), field(b, 6), field(b, 9), field(b, 11));
            let name = std::str::from_utf8(&b[110..110 + namesize as usize - 1])
                .unwrap()
                .to_string();
            assert_eq!(b[110 + namesize as usize - 1], 0, "NUL-terminated name");
            let data_at = (110 + namesize as usize).next_multiple_of(4);
            let data = b[data_at..data_at + size as usize].to_vec();
            let next = (data_at + size as usize).next_multiple_of(4);
            assert_eq!((b.as_ptr() as usize - start + next) % 4, 0);
            if name == "TRAILER!!!" {
                assert_eq!(next, b.len(), "nothing after the trailer");
                return out;
            }
            out.push((name, mode, rmaj, data));
            b = &b[next..];
        }
    }

    #[test]
    fn entries_read_back_with_their_kind_and_bytes() {
        let mut a = Archive::new();
        a.add("dev", 0o755, &Kind::Dir);
        a.add("dev/console", 0o600, &Kind::CharDev(5, 1));
        a.add("init", 0o755, &Kind::File(b"#!/bin/sh\n".to_vec()));
        a.add("odd", 0o644, &Kind::File(vec![1, 2, 3, 4, 5]));
        let bytes = a.finish();
        assert_eq!(bytes.len() % 4, 0);
        let got = parse(&bytes);
        assert_eq!(got.len(), 4);
        assert_eq!(got[0], ("dev".into(), 0o040755, 0, vec![]));
        assert_eq!(got[1], ("dev/console".into(), 0o020600, 5, vec![]));
        assert_eq!(got[2].1, 0o100755);
        assert_eq!(got[2].3, b"#!/bin/sh\n");
        assert_eq!(got[3].3, vec![1, 2, 3, 4, 5]);
    }
}
