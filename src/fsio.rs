//! Writing files so that a reader never sees half of one: write a temp file in the same
//! directory, sync it, then rename it over the target. Reading files from outside with a
//! bound: a regular file of at most so many bytes, never a device or a pipe that never ends.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The directory a file `path` names lies in: its parent, or `.` for a bare name.
pub fn dir_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    check_replaceable(path)?;
    let dir = dir_of(path);
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    remove_stale_temps(dir, &name);
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        // `create_new`: never through a link planted at the temp's (predictable) name; one
        // there is removed (the link, not what it points to) and the temp made afresh.
        let create = || {
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
        };
        let mut f = match create() {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                std::fs::remove_file(&tmp)?;
                create()?
            }
            other => other?,
        };
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Refuses to rename over anything but a regular file: a rename would put a file in place of
/// a device (`-o /dev/null --force` as root replaced the device), a link (the file it points
/// to kept its old content, the link was gone) or a directory.
pub fn check_replaceable(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if !m.is_file() => Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "is {}; only a regular file is replaced",
                if m.is_dir() {
                    "a directory"
                } else if m.file_type().is_symlink() {
                    "a symbolic link"
                } else {
                    "not a regular file (a device, pipe or socket)"
                }
            ),
        )),
        _ => Ok(()),
    }
}

/// Removes the temp files an earlier, killed save of `name` left in `dir`
/// (`.NAME.PID.tmp` whose process is gone), so that a kill during a save of a 16 MB
/// checkpoint does not leave 16 MB behind for good. A live process's temp file is left alone.
fn remove_stale_temps(dir: &Path, name: &str) {
    remove_stale(dir, &format!(".{name}."), ".tmp");
}

/// Removes the files `PREFIX PID SUFFIX` in `dir` whose process PID is gone (not this one):
/// the temp files of saves that were killed.
pub fn remove_stale(dir: &Path, prefix: &str, suffix: &str) {
    // Without /proc there is no telling a dead writer from a live one: leave them.
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file
            .to_str()
            .and_then(|f| f.strip_prefix(prefix))
            .and_then(|f| f.strip_suffix(suffix))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Size limits of the files navtui reads (README, "Limits").
pub const MAP_LIMIT: u64 = 16 << 20;
pub const CONFIG_LIMIT: u64 = 1 << 20;
pub const POLICY_META_LIMIT: u64 = 1 << 20;
pub const POLICY_LIMIT: u64 = 1 << 30;
pub const CHECKPOINT_LIMIT: u64 = 4 << 30;
pub const LOG_LIMIT: u64 = 1 << 30;

/// The whole of `path`, which must be a regular file of at most `limit` bytes; `what` names
/// the kind of file in the error (`"a map"`). The read itself stops at the limit too, so a
/// file that grows while it is read cannot run away with memory.
pub fn read_limited(path: &Path, limit: u64, what: &str) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind};
    let meta = std::fs::metadata(path)?;
    if meta.is_dir() {
        return Err(Error::new(ErrorKind::InvalidInput, "is a directory"));
    }
    if !meta.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            "not a regular file (a device, pipe or socket)",
        ));
    }
    let too_big = |n: u64| {
        Error::new(
            ErrorKind::InvalidData,
            format!("{n} bytes, over the {limit}-byte limit for {what}"),
        )
    };
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    let mut buf = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)?
        .take(limit + 1)
        .read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        return Err(too_big(buf.len() as u64));
    }
    Ok(buf)
}

/// `read_limited` as UTF-8 text.
pub fn read_text_limited(path: &Path, limit: u64, what: &str) -> std::io::Result<String> {
    String::from_utf8(read_limited(path, limit, what)?)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

/// `stem` with `suffix` appended to its file name (`policies/a` + `.csv` → `policies/a.csv`),
/// keeping any dots the stem already has.
pub fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::FileTypeExt;

    #[test]
    fn replaces_whole_files_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("navtui-fsio-{}", std::process::id()));
        let p = dir.join("x.bin");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            with_suffix(Path::new("p/a.b"), ".csv"),
            PathBuf::from("p/a.b.csv")
        );
    }

    #[test]
    fn only_a_regular_file_is_replaced_never_a_link_a_directory_or_a_device() {
        let dir = std::env::temp_dir().join(format!("navtui-fsio-kind-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        let target = dir.join("target.toml");
        std::fs::write(&target, b"kept").unwrap();
        let link = dir.join("link.toml");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        // A socket stands in for a device (a test must not risk /dev/null).
        let _socket = std::os::unix::net::UnixListener::bind(dir.join("sock")).unwrap();
        for (p, says) in [
            (link.as_path(), "is a symbolic link"),
            (&dir.join("sub"), "is a directory"),
            (&dir.join("sock"), "not a regular file"),
        ] {
            let e = write_atomic(p, b"new").unwrap_err().to_string();
            assert!(e.contains(says), "{}: {e}", p.display());
        }
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"kept");
        assert!(
            std::fs::symlink_metadata(dir.join("sock"))
                .unwrap()
                .file_type()
                .is_socket()
        );
        // No temp file is left behind either.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_dead_writers_temp_file_goes_at_the_next_save_a_live_ones_stays() {
        let dir = std::env::temp_dir().join(format!("navtui-fsio-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // No process has pid 4294967295; pid 1 is always alive.
        let dead = dir.join(".x.bin.4294967295.tmp");
        let live = dir.join(".x.bin.1.tmp");
        let other = dir.join(".y.bin.4294967295.tmp");
        for p in [&dead, &live, &other] {
            std::fs::write(p, b"partial").unwrap();
        }
        write_atomic(&dir.join("x.bin"), b"whole").unwrap();
        assert!(!dead.exists() && live.exists() && other.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bounded_reads_refuse_directories_devices_and_oversized_files() {
        let dir = std::env::temp_dir().join(format!("navtui-fsio-lim-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f");
        std::fs::write(&p, b"12345").unwrap();
        assert_eq!(read_limited(&p, 5, "x").unwrap(), b"12345");
        let e = read_limited(&p, 4, "a map").unwrap_err().to_string();
        assert_eq!(e, "5 bytes, over the 4-byte limit for a map");
        assert_eq!(
            read_limited(&dir, 9, "x").unwrap_err().to_string(),
            "is a directory"
        );
        let e = read_limited(Path::new("/dev/zero"), 9, "x").unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        std::fs::write(&p, [0xff, 0xfe]).unwrap();
        assert_eq!(
            read_text_limited(&p, 9, "x").unwrap_err().to_string(),
            "not UTF-8 text"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
