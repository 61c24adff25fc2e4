//! Atomic results folders that never replace what sortie did not write.
//!
//! * Every committed folder holds a manifest, [`MANIFEST`] (`.sortie-manifest.json`): the
//!   tool, its version and the relative path of every entry sortie wrote (no command, no
//!   time: a merged fleet folder has the bytes of a one-machine run, manifest included).
//! * An existing target is replaced only if it is an empty folder, or a folder with a
//!   valid manifest in which every entry present is listed; anything else (a file, a
//!   symbolic link, a folder sortie did not write or to which something was added) is
//!   refused with [`ReportError::OutputRefused`], both when the [`OutputDir`] is created
//!   and again when it is committed.
//! * Each temporary folder holds a marker file ([`MARKER`]) from its creation and is
//!   registered in a process-wide list, so that a signal handler can remove the live ones
//!   ([`remove_temporaries_for_exit`]) and the next run into the same folder can remove
//!   those of a run that was killed (its process gone, the marker or manifest present).

use std::collections::BTreeSet;
use std::ffi::{OsStr, OsString};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use serde::{Deserialize, Serialize};

use crate::error::{Refusal, ReportError, Result};

/// The manifest's file name, at the top of every results folder sortie commits.
pub const MANIFEST: &str = ".sortie-manifest.json";

/// The marker file every temporary folder holds from its creation until its commit.
pub const MARKER: &str = ".sortie-temporary";

/// The manifest's `tool`.
pub(crate) const TOOL: &str = "sortie";

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The live temporary folders of this process (see [`remove_temporaries_for_exit`]).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// What `.sortie-manifest.json` holds.
#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    /// Always `"sortie"`.
    tool: String,
    /// The version that wrote the folder.
    version: String,
    /// Every entry written, relative to the folder, `/`-separated; folders end in `/`.
    /// The manifest itself is not listed.
    files: Vec<String>,
}

/// A results folder that is either complete or absent.
///
/// [`OutputDir::create`] makes a hidden temporary sibling of the final folder
/// (`.<name>.tmp-<pid>-<n>`); write everything into [`OutputDir::path`], then call
/// [`OutputDir::commit`] to write the manifest and rename the folder into place.
/// Dropping an uncommitted `OutputDir` (for example on an early `?` return) deletes
/// the temporary folder.
#[derive(Debug)]
pub struct OutputDir {
    tmp: PathBuf,
    final_path: PathBuf,
    committed: bool,
}

fn split(final_path: &Path) -> Result<(PathBuf, OsString)> {
    let name = final_path.file_name().ok_or_else(|| {
        ReportError::io(
            "choosing output folder",
            final_path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the path must end in a folder name (not `/`, `.` or `..`)",
            ),
        )
    })?;
    let parent = match final_path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name.to_os_string()))
}

fn sibling(parent: &Path, name: &OsStr, tag: &str) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut s = OsString::from(".");
    s.push(name);
    s.push(format!(".{tag}-{}-{n}", std::process::id()));
    parent.join(s)
}

/// What is at an output path that sortie may write.
enum Target {
    /// Nothing: the folder will be created.
    Absent,
    /// A folder that is empty or holds only what sortie wrote: it will be replaced.
    Replaceable,
}

fn refused(path: &Path, reason: Refusal) -> ReportError {
    ReportError::OutputRefused {
        path: path.to_path_buf(),
        reason,
    }
}

/// Checks that `final_path` is absent, an empty folder, or a results folder that sortie
/// wrote and to which nothing was added; the same test [`OutputDir::create`] and
/// [`OutputDir::commit`] make. Nothing is created or changed.
pub fn check_output_target(final_path: impl AsRef<Path>) -> Result<()> {
    let final_path = final_path.as_ref();
    split(final_path)?;
    inspect(final_path).map(|_| ())
}

fn inspect(path: &Path) -> Result<Target> {
    let meta = match fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Target::Absent),
        Err(e) => return Err(ReportError::io("inspecting", path, e)),
    };
    if meta.file_type().is_symlink() {
        return Err(refused(path, Refusal::SymbolicLink));
    }
    if !meta.is_dir() {
        return Err(refused(path, Refusal::NotAFolder));
    }
    ours(path).map_err(|reason| refused(path, reason))?;
    Ok(Target::Replaceable)
}

/// `Ok` if the folder `dir` is empty, or holds a valid manifest listing every entry in
/// it; otherwise why not.
fn ours(dir: &Path) -> std::result::Result<(), Refusal> {
    let manifest_path = dir.join(MANIFEST);
    let listed: BTreeSet<String> = match fs::symlink_metadata(&manifest_path) {
        Ok(m) if m.is_file() => {
            let text = fs::read_to_string(&manifest_path).map_err(Refusal::ManifestUnreadable)?;
            let m: Manifest = serde_json::from_str(&text).map_err(Refusal::ManifestForeign)?;
            if m.tool != TOOL {
                return Err(Refusal::ManifestOtherTool { tool: m.tool });
            }
            m.files.into_iter().collect()
        }
        Ok(_) => return Err(Refusal::ManifestNotAFile),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return match first_entry(dir)? {
                None => Ok(()),
                Some(first) => Err(Refusal::NotEmpty { first }),
            }
        }
        Err(e) => return Err(Refusal::ManifestUnreadable(e)),
    };
    let mut present = Vec::new();
    walk(dir, "", &mut present).map_err(Refusal::Unlistable)?;
    match present
        .iter()
        .find(|p| p.as_str() != MANIFEST && !listed.contains(p.as_str()))
    {
        None => Ok(()),
        Some(foreign) => Err(Refusal::Unlisted {
            entry: foreign.clone(),
        }),
    }
}

/// The first entry of `dir` in name order, if any.
fn first_entry(dir: &Path) -> std::result::Result<Option<String>, Refusal> {
    let mut names: Vec<OsString> = fs::read_dir(dir)
        .and_then(|rd| rd.map(|e| e.map(|e| e.file_name())).collect())
        .map_err(Refusal::Unlistable)?;
    names.sort();
    Ok(names.first().map(|n| n.to_string_lossy().into_owned()))
}

/// Every entry under `dir` (never following symbolic links), relative, `/`-separated,
/// folders with a trailing `/`, in name order.
fn walk(dir: &Path, prefix: &str, out: &mut Vec<String>) -> std::io::Result<()> {
    let mut entries: Vec<(OsString, fs::FileType)> = fs::read_dir(dir)?
        .map(|e| e.and_then(|e| Ok((e.file_name(), e.file_type()?))))
        .collect::<std::io::Result<_>>()?;
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, ty) in entries {
        let rel = format!("{prefix}{}", name.to_string_lossy());
        if ty.is_dir() {
            out.push(format!("{rel}/"));
            walk(&dir.join(&name), &format!("{rel}/"), out)?;
        } else {
            out.push(rel);
        }
    }
    Ok(())
}

/// The PID of a sibling `.<name>.<tag>-<pid>-<n>` of the folder `name`, or `None` if
/// `entry` is not one.
fn leftover_pid(entry: &OsStr, name: &OsStr, tag: &str) -> Option<u32> {
    let entry = entry.to_str()?;
    let rest = entry
        .strip_prefix('.')?
        .strip_prefix(name.to_str()?)?
        .strip_prefix(&format!(".{tag}-"))?;
    let (pid, n) = rest.split_once('-')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !(digits(pid) && digits(n)) {
        return None;
    }
    pid.parse().ok()
}

/// Whether a process with this PID exists (a process of another user counts).
#[cfg(unix)]
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return true;
    };
    if pid <= 0 {
        return true;
    }
    // SAFETY: signal 0 sends nothing; it only asks whether the process exists.
    if unsafe { libc::kill(pid, 0) } == 0 {
        return true;
    }
    std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

#[cfg(not(unix))]
fn process_alive(_pid: u32) -> bool {
    true // never remove what may belong to a running process
}

/// Removes the temporary (`.<name>.tmp-<pid>-<n>`, with sortie's marker or manifest) and
/// moved-aside (`.<name>.old-<pid>-<n>`, sortie's results) siblings of the folder `name`
/// in `parent` whose process no longer exists. Best effort: what cannot be removed stays.
fn remove_leftovers(parent: &Path, name: &OsStr) {
    let Ok(entries) = fs::read_dir(parent) else {
        return;
    };
    let me = std::process::id();
    for e in entries.flatten() {
        let entry = e.file_name();
        let (pid, tmp) = match (
            leftover_pid(&entry, name, "tmp"),
            leftover_pid(&entry, name, "old"),
        ) {
            (Some(pid), _) => (pid, true),
            (None, Some(pid)) => (pid, false),
            (None, None) => continue,
        };
        if pid == me || process_alive(pid) {
            continue;
        }
        let path = parent.join(&entry);
        let is_dir = fs::symlink_metadata(&path).is_ok_and(|m| m.is_dir());
        if !is_dir {
            continue;
        }
        let marked = fs::symlink_metadata(path.join(MARKER)).is_ok_and(|m| m.is_file());
        let has_manifest = fs::symlink_metadata(path.join(MANIFEST)).is_ok_and(|m| m.is_file());
        let sorties = if tmp {
            marked || (has_manifest && ours(&path).is_ok())
        } else {
            has_manifest && ours(&path).is_ok()
        };
        if sorties {
            let _ = fs::remove_dir_all(&path);
        }
    }
}

/// Removes every live temporary folder of this process (each only if it still holds
/// sortie's marker) and returns a guard; while the guard is held, no [`OutputDir`] can be
/// created, committed or dropped (those calls wait). For a signal handler: call it, then
/// exit the process while holding the guard, so that no results folder appears half way.
pub fn remove_temporaries_for_exit() -> TemporariesRemoved {
    let mut guard = live();
    for tmp in guard.drain(..) {
        if fs::symlink_metadata(tmp.join(MARKER)).is_ok_and(|m| m.is_file()) {
            // Another thread may still be writing into it: retry a few times.
            for _ in 0..10 {
                match fs::remove_dir_all(&tmp) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => continue,
                    _ => break,
                }
            }
        }
    }
    TemporariesRemoved { _guard: guard }
}

/// Returned by [`remove_temporaries_for_exit`]: holds the registry of temporary folders
/// locked until dropped.
#[must_use = "hold it until the process exits"]
pub struct TemporariesRemoved {
    _guard: MutexGuard<'static, Vec<PathBuf>>,
}

impl std::fmt::Debug for TemporariesRemoved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TemporariesRemoved")
    }
}

impl OutputDir {
    /// Checks that `final_path` may be written (see the module docs; refused with
    /// [`ReportError::OutputRefused`] otherwise), removes the leftovers of killed runs
    /// into the same folder, and creates the temporary folder next to it (creating
    /// missing parents).
    pub fn create(final_path: impl AsRef<Path>) -> Result<OutputDir> {
        let final_path = final_path.as_ref().to_path_buf();
        let (parent, name) = split(&final_path)?;
        inspect(&final_path)?;
        fs::create_dir_all(&parent).map_err(|e| ReportError::io("creating folder", &parent, e))?;
        let mut live = live();
        remove_leftovers(&parent, &name);
        loop {
            let tmp = sibling(&parent, &name, "tmp");
            match fs::create_dir(&tmp) {
                Ok(()) => {
                    let marker = tmp.join(MARKER);
                    let text = format!(
                        "temporary results folder of sortie (process {}); removed when the run ends\n",
                        std::process::id()
                    );
                    if let Err(e) = fs::write(&marker, text) {
                        let _ = fs::remove_dir_all(&tmp);
                        return Err(ReportError::io("writing", marker, e));
                    }
                    live.push(tmp.clone());
                    return Ok(OutputDir {
                        tmp,
                        final_path,
                        committed: false,
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(ReportError::io("creating folder", &tmp, e)),
            }
        }
    }

    /// The temporary folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// `self.path().join(name)`.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.tmp.join(name)
    }

    /// Where the folder will appear on [`OutputDir::commit`].
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Writes the manifest, renames the temporary folder to the final path and returns
    /// that path.
    ///
    /// The final path is checked again (it may have changed during the run): an existing
    /// folder is replaced only if it is empty or sortie's own results (moved aside, the
    /// new folder renamed into place, the old one deleted); anything else is refused with
    /// [`ReportError::OutputRefused`] and left as it is (the temporary folder is then
    /// removed).
    pub fn commit(mut self) -> Result<PathBuf> {
        let (parent, name) = split(&self.final_path)?;
        let mut live = live();
        let target = inspect(&self.final_path)?;
        self.write_manifest()?;
        let old = match target {
            Target::Absent => None,
            Target::Replaceable => {
                let aside = sibling(&parent, &name, "old");
                fs::rename(&self.final_path, &aside).map_err(|e| {
                    ReportError::io(
                        "moving aside the previous results folder",
                        &self.final_path,
                        e,
                    )
                })?;
                // Checked once more now that nothing can write into it by its name.
                if let Err(reason) = ours(&aside) {
                    let _ = fs::rename(&aside, &self.final_path);
                    return Err(refused(&self.final_path, reason));
                }
                Some(aside)
            }
        };
        if let Err(e) = fs::rename(&self.tmp, &self.final_path) {
            if let Some(aside) = &old {
                // Best effort: put the previous results back.
                let _ = fs::rename(aside, &self.final_path);
            }
            return Err(ReportError::io(
                "renaming results folder into",
                &self.final_path,
                e,
            ));
        }
        self.committed = true;
        live.retain(|p| p != &self.tmp);
        if let Some(aside) = old {
            fs::remove_dir_all(&aside)
                .map_err(|e| ReportError::io("deleting the previous results folder", &aside, e))?;
        }
        Ok(self.final_path.clone())
    }

    /// Writes `.sortie-manifest.json` listing everything in the temporary folder, then
    /// removes the marker (a folder with a manifest is recognised as sortie's too).
    fn write_manifest(&self) -> Result<()> {
        let mut files = Vec::new();
        walk(&self.tmp, "", &mut files).map_err(|e| ReportError::io("listing", &self.tmp, e))?;
        files.retain(|f| f != MARKER && f != MANIFEST);
        let manifest = Manifest {
            tool: TOOL.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            files,
        };
        let path = self.tmp.join(MANIFEST);
        crate::write_json(&path, &manifest)?;
        let marker = self.tmp.join(MARKER);
        fs::remove_file(&marker).map_err(|e| ReportError::io("removing", marker, e))
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let mut live = live();
            let _ = fs::remove_dir_all(&self.tmp);
            live.retain(|p| p != &self.tmp);
        }
    }
}
