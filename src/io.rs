//! The bottom floor: atomic file writes, JSON in and out, and output folders that never lose a
//! user's data.
//!
//! An output folder is written as a hidden sibling staging folder and renamed into place only
//! when the whole run succeeded ([`Staging`]). The rule is that **nothing terraplan did not write
//! is ever deleted or renamed**:
//! - a file in the way of the output folder is refused;
//! - an existing folder is replaced only when it is a terraplan result: it holds the marker
//!   [`MARKER`] that lists every file terraplan wrote into it (with its size and hash), and
//!   nothing else; any other file in it, any file changed since terraplan wrote it, and any empty
//!   folder the marker does not list, is named in the refusal (a folder without the marker is
//!   never replaced, whatever its files are called);
//! - an existing empty folder is filled in place;
//! - two runs into one folder exclude each other with a lock file (`.NAME.lock`, flock,
//!   removed when the run ends);
//! - staging (`.NAME.partial-PID`) and swap (`.NAME.old-PID`) folders left by a killed run are
//!   recognised by their own marker and the dead PID: a staging folder is removed, and a swap
//!   folder whose result never came back is restored into place.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Writes `value` as pretty JSON to `path`, atomically (see [`write_atomic`]).
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::parse(path, e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

/// Writes `value` as one line of JSON, atomically: for the large arrays of numbers (the flown
/// paths), which pretty-printing writes one number per line at three times the size.
pub fn write_json_compact<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string(value).map_err(|e| Error::parse(path, e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

/// Reads JSON from `path`; errors name the file.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        // Python's json writes NaN and Infinity, which JSON has not
        let hint = if ["NaN", "Infinity"].iter().any(|w| text.contains(w)) {
            " (JSON has no NaN or Infinity, which Python's json module writes: give a number, or null where allowed)"
        } else {
            ""
        };
        Error::parse(path, format!("{e}{hint}"))
    })
}

/// `create_dir_all` of an output folder, with the file in the way named as such under `key`
/// (the OS says only "File exists" or "Not a directory" of the whole path).
pub fn create_folders(dir: &Path, key: &str) -> Result<()> {
    if let Some(file) = dir.ancestors().find(|a| !a.as_os_str().is_empty() && a.exists()).filter(|a| !a.is_dir()) {
        let msg = if file == dir {
            format!("{} is a file, not a folder; choose another path", dir.display())
        } else {
            format!("{}: {} is a file, not a folder; choose a path under a folder", dir.display(), file.display())
        };
        return Err(Error::input(key, msg));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so a
/// reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| Error::io(dir, e))?;
    tmp.write_all(bytes).map_err(|e| Error::io(path, e))?;
    // Temporary files are created 0600; results are meant to be read by others.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// The marker file in every result folder: the list of the paths (relative, one per line) that
/// terraplan wrote there.
pub const MARKER: &str = ".terraplan-result";
/// The marker of a staging or swap folder, holding the PID of the process that made it.
const STAGING_MARKER: &str = ".terraplan-staging";

/// A file's size and 64-bit FNV-1a hash (what the result marker and the export record keep of
/// each file terraplan wrote, so that one changed since is not replaced).
pub(crate) fn file_fnv1a64(path: &Path) -> Result<(u64, u64)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in &bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok((bytes.len() as u64, h))
}

/// Every file under `dir`, relative, sorted.
fn list_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let abs = dir.join(&rel);
        for e in std::fs::read_dir(&abs).map_err(|e| Error::io(&abs, e))? {
            let e = e.map_err(|e| Error::io(&abs, e))?;
            let r = rel.join(e.file_name());
            let ft = e.file_type().map_err(|e| Error::io(dir.join(&r), e))?;
            if ft.is_dir() { stack.push(r) } else { out.push(r) }
        }
    }
    out.sort();
    Ok(out)
}

/// Every empty folder under `dir` (not `dir` itself), relative, each with a trailing `/` (how
/// the marker lists them), sorted.
fn list_empty_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let abs = dir.join(&rel);
        let mut entries = 0usize;
        for e in std::fs::read_dir(&abs).map_err(|e| Error::io(&abs, e))? {
            let e = e.map_err(|e| Error::io(&abs, e))?;
            entries += 1;
            if e.file_type().map_err(|err| Error::io(e.path(), err))?.is_dir() {
                stack.push(rel.join(e.file_name()));
            }
        }
        if entries == 0 && !rel.as_os_str().is_empty() {
            out.push(PathBuf::from(format!("{}/", rel.display())));
        }
    }
    out.sort();
    Ok(out)
}

/// Why `dir` may not be replaced: the files and empty folders in it terraplan did not write
/// (none when it may). An empty folder is the user's unless the marker lists it: replacing the
/// result would delete it too.
fn foreign_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let files = list_files(dir)?;
    let empty = list_empty_dirs(dir)?;
    let marker = dir.join(MARKER);
    if marker.is_file() {
        let text = std::fs::read_to_string(&marker).map_err(|e| Error::io(&marker, e))?;
        // `path<TAB>bytes<TAB>fnv1a64` per file (a marker from before the sizes and hashes: the
        // path alone), `path/` per empty folder
        let mut ours: std::collections::BTreeMap<PathBuf, Option<(u64, u64)>> = std::collections::BTreeMap::new();
        for line in text.lines() {
            let parts: Vec<&str> = line.split('\t').collect();
            let mark = match parts.as_slice() {
                [_, b, h] => b.parse().ok().zip(u64::from_str_radix(h, 16).ok()),
                _ => None,
            };
            ours.insert(PathBuf::from(parts[0]), mark);
        }
        let mut out = Vec::new();
        for f in files.into_iter().filter(|f| f.as_os_str() != MARKER).chain(empty) {
            match ours.get(&f) {
                None => out.push(f),
                Some(Some((bytes, hash))) => {
                    // a file terraplan wrote that was changed since is the user's now
                    let path = dir.join(&f);
                    let len = std::fs::symlink_metadata(&path).map_err(|e| Error::io(&path, e))?.len();
                    if len != *bytes || file_fnv1a64(&path)?.1 != *hash {
                        out.push(PathBuf::from(format!("{} (changed since terraplan wrote it)", f.display())));
                    }
                }
                Some(None) => {}
            }
        }
        return Ok(out);
    }
    // No marker: nothing in it is known to be terraplan's. (A `summary.json` and names like
    // terraplan's were once taken as a result from before the marker: a user's folder of that
    // shape was deleted.)
    Ok(files.into_iter().chain(empty).collect())
}

/// Whether process `pid` is running: a zombie (killed, not yet reaped: in a container whose
/// init does not reap, for ever) is not.
fn pid_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // the state follows the command name's closing parenthesis
        Ok(stat) => stat.rsplit_once(')').is_none_or(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => Path::new(&format!("/proc/{pid}")).exists(),
    }
}

/// A folder of one of our staging or swap names without its staging marker that is ours all
/// the same: empty (made, not yet marked) or a whole result (every file in its list).
fn unmarked_leftover(p: &Path) -> bool {
    let empty = std::fs::read_dir(p).is_ok_and(|mut d| d.next().is_none());
    empty || (p.join(MARKER).is_file() && foreign_files(p).is_ok_and(|v| v.is_empty()))
}

/// Removes a folder of ours with its staging marker (if any) last, so that a kill half way
/// leaves a folder still marked, which the next run tidies.
fn remove_ours(p: &Path) -> Result<()> {
    for e in std::fs::read_dir(p).map_err(|e| Error::io(p, e))?.flatten() {
        if e.file_name() == STAGING_MARKER {
            continue;
        }
        let path = e.path();
        let r = if e.file_type().is_ok_and(|t| t.is_dir()) {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        r.map_err(|err| Error::io(&path, err))?;
    }
    std::fs::remove_dir_all(p).map_err(|e| Error::io(p, e))
}

/// The PID in a staging/swap folder's marker, if it is one of ours.
fn staging_pid(dir: &Path) -> Option<u32> {
    std::fs::read_to_string(dir.join(STAGING_MARKER)).ok()?.trim().parse().ok()
}

/// A sibling staging folder `.<name>.partial-<pid>` that replaces the output folder on
/// [`Staging::commit`] and is removed if dropped uncommitted, so a failed run leaves nothing
/// half-written (and an earlier complete result stays in place). See the module docs for what
/// it refuses.
pub struct Staging {
    tmp: PathBuf,
    target: PathBuf,
    done: bool,
    lock: std::fs::File,
    lock_path: PathBuf,
}

impl Staging {
    /// Checks `target`, takes its lock, tidies what killed runs left, and makes the staging folder.
    pub fn new(target: &Path) -> Result<Self> {
        let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = match target.file_name() {
            Some(n) if n != ".." => n.to_string_lossy().into_owned(),
            _ => {
                return Err(Error::input(
                    "--out",
                    format!("{}: give a folder name (not `.`, `..` or `/`)", target.display()),
                ));
            }
        };
        create_folders(parent, "--out")?;
        Self::refuse_unless_replaceable(target)?;
        let lock_path = parent.join(format!(".{name}.lock"));
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| Error::io(&lock_path, e))?;
        let busy = || {
            Error::input(
                "--out",
                format!("{}: another terraplan run is writing there (lock {})", target.display(), lock_path.display()),
            )
        };
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => return Err(busy()),
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&lock_path, e)),
        }
        // The lock file is removed when a run ends; a run that opened it just before that holds
        // a lock on a file no longer at the path, which is no lock at all.
        {
            use std::os::unix::fs::MetadataExt;
            let held = lock.metadata().map_err(|e| Error::io(&lock_path, e))?;
            match std::fs::metadata(&lock_path) {
                Ok(now) if now.ino() == held.ino() && now.dev() == held.dev() => {}
                _ => return Err(busy()),
            }
        }
        // From here the lock is ours: an error removes the lock file with it.
        let made = (|| {
            Self::tidy(parent, &name, target)?;
            let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
            // Ours by marker, or (we hold the lock: no run of ours is writing it) a leftover of a
            // process that had our PID (a container's PID 1), empty or a whole result.
            if tmp.exists() && (staging_pid(&tmp) == Some(std::process::id()) || unmarked_leftover(&tmp)) {
                remove_ours(&tmp)?;
            } else if tmp.exists() {
                return Err(Error::input(
                    "--out",
                    format!("{} exists and is not terraplan's staging folder", tmp.display()),
                ));
            }
            std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
            std::fs::write(tmp.join(STAGING_MARKER), std::process::id().to_string()).map_err(|e| Error::io(&tmp, e))?;
            Ok(tmp)
        })();
        match made {
            Ok(tmp) => Ok(Staging { tmp, target: target.to_path_buf(), done: false, lock, lock_path }),
            Err(e) => {
                let _ = std::fs::remove_file(&lock_path);
                let _ = lock.unlock();
                Err(e)
            }
        }
    }

    /// Errors unless `target` is absent, an empty folder, or a terraplan result with nothing else in it.
    fn refuse_unless_replaceable(target: &Path) -> Result<()> {
        let Ok(meta) = std::fs::symlink_metadata(target) else { return Ok(()) };
        if meta.file_type().is_symlink() {
            return Err(Error::input(
                "--out",
                format!(
                    "{} is a symbolic link: terraplan will not replace it or what it points to; give the path of \
                     a new folder, or of an earlier result itself",
                    target.display()
                ),
            ));
        }
        if !meta.is_dir() {
            return Err(Error::input(
                "--out",
                format!(
                    "{} is a file, not a folder: terraplan will not replace it; choose another --out",
                    target.display()
                ),
            ));
        }
        let foreign = foreign_files(target)?;
        if !foreign.is_empty() {
            let shown: Vec<String> = foreign.iter().take(5).map(|p| p.display().to_string()).collect();
            return Err(Error::input(
                "--out",
                format!(
                    "{} holds {} file(s) or empty folder(s) terraplan did not write ({}{}): it replaces only its own \
                     result folders; choose a new or empty folder",
                    target.display(),
                    foreign.len(),
                    shown.join(", "),
                    if foreign.len() > 5 { ", …" } else { "" }
                ),
            ));
        }
        Ok(())
    }

    /// Removes staging folders of dead runs and restores a swapped-out result whose replacement
    /// never arrived (a run killed between its two renames).
    fn tidy(parent: &Path, name: &str, target: &Path) -> Result<()> {
        let Ok(rd) = std::fs::read_dir(parent) else { return Ok(()) };
        let (partial, old) = (format!(".{name}.partial-"), format!(".{name}.old-"));
        for e in rd.flatten() {
            let f = e.file_name().to_string_lossy().into_owned();
            let p = e.path();
            // the name's suffix is exactly the PID (`.a.old-x.partial-7` is `a.old-x`'s, not `a`'s)
            let named = [&partial, &old]
                .iter()
                .find_map(|pre| f.strip_prefix(pre.as_str()).and_then(|n| n.parse::<u32>().ok()));
            let pid = match staging_pid(&p) {
                Some(pid) if named == Some(pid) => pid,
                Some(_) => continue,
                None => {
                    // One of our names without its staging marker: a run killed between making
                    // the folder and marking it (empty), or in its commit (a whole result, every
                    // file in its list). Anything else under such a name is left alone.
                    let Some(pid) = named else { continue };
                    if !e.file_type().is_ok_and(|t| t.is_dir()) {
                        continue;
                    }
                    if !unmarked_leftover(&p) || pid == std::process::id() || pid_alive(pid) {
                        continue;
                    }
                    let whole = p.join(MARKER).is_file();
                    if f.starts_with(&old) && whole && !target.exists() {
                        std::fs::rename(&p, target).map_err(|e| Error::io(target, e))?;
                    } else {
                        remove_ours(&p)?;
                    }
                    continue;
                }
            };
            if pid == std::process::id() || pid_alive(pid) {
                continue;
            }
            if f.starts_with(&partial) {
                remove_ours(&p)?;
            } else if f.starts_with(&old) {
                if target.exists() {
                    remove_ours(&p)?;
                } else {
                    std::fs::remove_file(p.join(STAGING_MARKER)).map_err(|e| Error::io(&p, e))?;
                    std::fs::rename(&p, target).map_err(|e| Error::io(target, e))?;
                }
            }
        }
        Ok(())
    }

    /// The staging folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Writes the marker listing every staged file, then moves the staged folder into place,
    /// replacing an older terraplan result (checked again: it may have changed since).
    pub fn commit(mut self) -> Result<()> {
        // the list first, then the staging marker out: at every instant the folder holds one of
        // the two, so a run killed here leaves a folder the next one knows as its own
        // checked first (the target may have changed since `new`): refused, the staging folder
        // is still marked, and dropped whole
        Self::refuse_unless_replaceable(&self.target)?;
        let files: Vec<PathBuf> =
            list_files(&self.tmp)?.into_iter().filter(|f| f.as_os_str() != STAGING_MARKER).collect();
        let mut list = String::new();
        for f in &files {
            let (bytes, hash) = file_fnv1a64(&self.tmp.join(f))?;
            list.push_str(&format!("{}\t{bytes}\t{hash:016x}\n", f.display()));
        }
        for d in list_empty_dirs(&self.tmp)? {
            list.push_str(&format!("{}\n", d.display()));
        }
        write_atomic(&self.tmp.join(MARKER), list.as_bytes())?;
        std::fs::remove_file(self.tmp.join(STAGING_MARKER)).map_err(|e| Error::io(&self.tmp, e))?;
        if self.target.is_dir()
            && std::fs::read_dir(&self.target).map_err(|e| Error::io(&self.target, e))?.next().is_none()
        {
            std::fs::remove_dir(&self.target).map_err(|e| Error::io(&self.target, e))?;
        }
        if self.target.exists() {
            let name = self.target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let old = self.tmp.with_file_name(format!(".{name}.old-{}", std::process::id()));
            std::fs::rename(&self.target, &old).map_err(|e| Error::io(&self.target, e))?;
            std::fs::write(old.join(STAGING_MARKER), std::process::id().to_string()).map_err(|e| Error::io(&old, e))?;
            std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, e))?;
            remove_ours(&old)?;
        } else {
            std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, e))?;
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        // the staging folder is ours whatever its markers say (made by `new`, never renamed
        // unless done)
        if !self.done && self.tmp.is_dir() {
            let _ = remove_ours(&self.tmp);
        }
        // Removed while still held (see `new`), then released.
        let _ = std::fs::remove_file(&self.lock_path);
        let _ = self.lock.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage(target: &Path, files: &[&str]) -> Result<()> {
        let s = Staging::new(target)?;
        for f in files {
            write_atomic(&s.path().join(f), b"x")?;
        }
        s.commit()
    }

    #[test]
    fn a_users_folder_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim");
        std::fs::create_dir(&victim).unwrap();
        std::fs::write(victim.join("thesis.txt"), b"years of work").unwrap();
        let e = stage(&victim, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("thesis.txt") && e.contains("did not write"), "{e}");
        assert_eq!(std::fs::read(victim.join("thesis.txt")).unwrap(), b"years of work");
        // nothing left beside it
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, ["victim"]);
    }

    #[test]
    fn a_file_in_the_way_is_refused_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("out");
        std::fs::write(&f, b"mine").unwrap();
        let e = stage(&f, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("is a file"), "{e}");
        assert_eq!(std::fs::read(&f).unwrap(), b"mine");
    }

    /// A file of a result that a user changed since terraplan wrote it is theirs now: a run into
    /// the folder is refused, naming it, and the file is kept (a re-run replaced an edited routes
    /// CSV without a word). A marker from before the sizes and hashes still lets its result go.
    #[test]
    fn a_result_whose_file_was_edited_is_not_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        stage(&out, &["summary.json", "routes_a.csv"]).unwrap();
        let marker = std::fs::read_to_string(out.join(MARKER)).unwrap();
        assert!(marker.lines().any(|l| l.starts_with("routes_a.csv\t")), "{marker}");
        stage(&out, &["summary.json", "routes_a.csv"]).unwrap();
        std::fs::write(out.join("routes_a.csv"), b"my edit").unwrap();
        let e = stage(&out, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("routes_a.csv (changed since terraplan wrote it)"), "{e}");
        assert_eq!(std::fs::read(out.join("routes_a.csv")).unwrap(), b"my edit");
        // the same size, other bytes: the hash tells
        let len = std::fs::metadata(out.join("summary.json")).unwrap().len() as usize;
        std::fs::write(out.join("routes_a.csv"), b"x").unwrap();
        std::fs::write(out.join(MARKER), "summary.json\nroutes_a.csv\n").unwrap();
        stage(&out, &["summary.json"]).unwrap();
        assert!(!out.join("routes_a.csv").exists());
        std::fs::write(out.join("summary.json"), vec![b'z'; len]).unwrap();
        let e = stage(&out, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("summary.json (changed"), "{e}");
    }

    #[test]
    fn a_result_is_replaced_but_not_one_a_user_added_to() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        stage(&out, &["summary.json", "plots/a.png"]).unwrap();
        assert!(out.join(MARKER).is_file());
        stage(&out, &["summary.json", "routes_x.json"]).unwrap();
        assert!(out.join("routes_x.json").is_file() && !out.join("plots/a.png").exists());
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        let e = stage(&out, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("notes.txt"), "{e}");
        assert!(out.join("notes.txt").is_file() && out.join("routes_x.json").is_file());
        // an empty folder a user made in a result (top level, or inside one of terraplan's
        // folders) is theirs: refused, kept
        let res2 = dir.path().join("res2");
        stage(&res2, &["summary.json", "plots/a.png"]).unwrap();
        for sub in ["photos/raw", "plots/mine", ".git/objects"] {
            std::fs::create_dir_all(res2.join(sub)).unwrap();
            let e = stage(&res2, &["summary.json"]).unwrap_err().to_string();
            assert!(e.contains(&format!("{sub}/")), "{sub}: {e}");
            assert!(res2.join(sub).is_dir() && res2.join("plots/a.png").is_file(), "{sub}");
            std::fs::remove_dir(res2.join(sub)).unwrap();
        }
        // without the marker, a folder of terraplan's names is not replaced (a user's project
        // with a summary.json, a README.md and plots/ was)
        std::fs::remove_file(res2.join(MARKER)).unwrap();
        std::fs::write(res2.join("README.md"), b"# my project").unwrap();
        let e = stage(&res2, &["summary.json"]).unwrap_err().to_string();
        assert!(e.contains("summary.json") && e.contains("README.md") && e.contains("plots/a.png"), "{e}");
        assert_eq!(std::fs::read(res2.join("README.md")).unwrap(), b"# my project");
        assert!(res2.join("summary.json").is_file() && res2.join("plots/a.png").is_file());
        // a folder terraplan staged empty is listed and replaced like its files
        let res3 = dir.path().join("res3");
        let s3 = Staging::new(&res3).unwrap();
        write_atomic(&s3.path().join("summary.json"), b"x").unwrap();
        std::fs::create_dir_all(s3.path().join("export")).unwrap();
        s3.commit().unwrap();
        assert!(res3.join("export").is_dir());
        stage(&res3, &["summary.json"]).unwrap();
        assert!(!res3.join("export").exists());
        // an empty folder is filled
        let empty = dir.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        stage(&empty, &["summary.json"]).unwrap();
        assert!(empty.join("summary.json").is_file());
    }

    #[test]
    fn leftovers_of_a_killed_run_are_tidied_and_a_swapped_result_restored() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        stage(&out, &["summary.json"]).unwrap();
        // a dead run's staging folder, and a dead run killed between its renames (PID 0 is never a process here)
        let dead = dir.path().join(".res.partial-999999999");
        std::fs::create_dir(&dead).unwrap();
        std::fs::write(dead.join(STAGING_MARKER), "999999999").unwrap();
        std::fs::rename(&out, dir.path().join(".res.old-999999998")).unwrap();
        std::fs::write(dir.path().join(".res.old-999999998").join(STAGING_MARKER), "999999998").unwrap();
        // a user's folder that merely looks like one is left alone
        let lookalike = dir.path().join(".res.partial-123");
        std::fs::create_dir(&lookalike).unwrap();
        std::fs::write(lookalike.join("keep.txt"), b"mine").unwrap();
        let s = Staging::new(&out).unwrap();
        assert!(!dead.exists());
        assert!(out.join("summary.json").is_file(), "the swapped-out result is back");
        assert!(lookalike.join("keep.txt").is_file());
        drop(s);
    }

    /// A run killed between making its staging folder and marking it leaves it empty; one killed
    /// in its commit leaves a whole result without the staging marker, as staging or swap folder.
    /// The next run tidies the first two and restores the third; a lookalike with a user's file
    /// in it, or one whose files the list does not name, stays.
    #[test]
    fn leftovers_of_a_run_killed_between_its_steps_are_tidied() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        stage(&out, &["summary.json", "plots/a.png"]).unwrap();
        let empty = dir.path().join(".res.partial-999999997");
        std::fs::create_dir(&empty).unwrap();
        let whole = dir.path().join(".res.partial-999999996");
        stage(&whole, &["summary.json"]).unwrap();
        std::fs::rename(&out, dir.path().join(".res.old-999999995")).unwrap();
        let added = dir.path().join(".res.partial-999999994");
        stage(&added, &["summary.json"]).unwrap();
        std::fs::write(added.join("notes.txt"), b"mine").unwrap();
        let s = Staging::new(&out).unwrap();
        assert!(!empty.exists() && !whole.exists());
        assert!(out.join("plots/a.png").is_file(), "the swapped-out result is back");
        assert!(!dir.path().join(".res.old-999999995").exists());
        assert!(added.join("notes.txt").is_file(), "a folder holding a file not in its list stays");
        drop(s);
    }

    /// A run whose target changed before its commit is refused there and leaves nothing: its
    /// staging folder and lock go (the folder was kept when the refusal came after the staging
    /// marker was removed). A leftover under the run's own PID (a container's PID 1 before it)
    /// that is empty or a whole result does not block the run.
    #[test]
    fn a_refused_commit_and_an_own_pid_leftover_leave_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        stage(&out, &["summary.json"]).unwrap();
        let s = Staging::new(&out).unwrap();
        write_atomic(&s.path().join("summary.json"), b"x").unwrap();
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        let e = s.commit().unwrap_err().to_string();
        assert!(e.contains("notes.txt"), "{e}");
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["res"], "the staging folder and the lock went");
        assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
        std::fs::remove_file(out.join("notes.txt")).unwrap();
        for whole in [false, true] {
            let own = dir.path().join(format!(".res.partial-{}", std::process::id()));
            if whole {
                stage(&own, &["summary.json"]).unwrap();
            } else {
                std::fs::create_dir(&own).unwrap();
            }
            stage(&out, &["summary.json"]).unwrap();
            assert!(!own.exists(), "whole {whole}");
        }
        // a refusal after the lock is taken leaves no lock file: a lookalike of our own staging
        // name holding a user's file is refused and kept
        let f = dir.path().join(format!(".res2.partial-{}", std::process::id()));
        std::fs::create_dir(&f).unwrap();
        std::fs::write(f.join("keep.txt"), b"mine").unwrap();
        let e = Staging::new(&dir.path().join("res2")).err().expect("refused").to_string();
        assert!(e.contains("not terraplan's staging folder"), "{e}");
        assert!(!dir.path().join(".res2.lock").exists());
        assert!(f.join("keep.txt").is_file());
    }

    #[test]
    fn two_runs_into_one_folder_exclude_each_other() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("res");
        let a = Staging::new(&out).unwrap();
        let e = Staging::new(&out).err().expect("second run refused").to_string();
        assert!(e.contains("another terraplan run"), "{e}");
        drop(a);
        assert!(!dir.path().join(".res.lock").exists(), "the lock file goes with the run");
        assert!(Staging::new(&out).is_ok());
    }
}
