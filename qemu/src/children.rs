//! Child processes that end with the process that started them.
//!
//! A `magloc` that is interrupted (Ctrl-C, `kill`, a CI timeout's SIGTERM)
//! must not leave a firmware build or a QEMU run behind it. Every child this
//! crate and the host tool start is held here while it runs; the host tool's
//! signal handler calls [`end_all`], which kills and reaps them, before it
//! exits. (SIGKILL cannot be caught: a child outlives a `kill -9` of its
//! parent.)

use std::io::Read as _;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static RUNNING: Mutex<Vec<(u64, Child)>> = Mutex::new(Vec::new());
static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A running child held in the registry.
#[derive(Debug)]
pub struct Held(u64);

impl Held {
    /// Registers `child`, which [`end_all`] then ends.
    pub fn new(child: Child) -> Held {
        let id = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        lock().push((id, child));
        Held(id)
    }

    /// Its exit status once it has exited (and it leaves the registry);
    /// None while it runs. A child [`end_all`] took is reported as killed.
    ///
    /// # Errors
    /// The OS's, waiting for it.
    pub fn try_wait(&self) -> std::io::Result<Option<ExitStatus>> {
        let mut all = lock();
        let Some(i) = all.iter().position(|(id, _)| *id == self.0) else {
            return Err(std::io::Error::other(
                "the child was ended by a signal to magloc",
            ));
        };
        let status = all[i].1.try_wait()?;
        if status.is_some() {
            all.remove(i);
        }
        Ok(status)
    }

    /// Kills it and waits for it (a timeout).
    pub fn kill(&self) {
        let mut all = lock();
        if let Some(i) = all.iter().position(|(id, _)| *id == self.0) {
            let (_, mut c) = all.remove(i);
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Waits for it to exit, polling every 20 ms, or kills it after
    /// `timeout` (None then).
    ///
    /// # Errors
    /// The OS's, waiting for it.
    pub fn wait_for(&self, timeout: Option<Duration>) -> std::io::Result<Option<ExitStatus>> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.try_wait()? {
                return Ok(Some(s));
            }
            if timeout.is_some_and(|t| start.elapsed() > t) {
                self.kill();
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        // A child whose waiter is gone (an error path) is not left running.
        self.kill();
    }
}

fn lock() -> std::sync::MutexGuard<'static, Vec<(u64, Child)>> {
    RUNNING.lock().unwrap_or_else(|p| p.into_inner())
}

/// Kills and reaps every child still held (the signal handler's job).
pub fn end_all() {
    for (_, mut c) in lock().drain(..) {
        let _ = c.kill();
        let _ = c.wait();
    }
}

/// `cmd`'s output as [`Command::output`] gives it, with stdout captured and
/// stderr passed through to ours line by line (so that cargo's progress
/// shows), the child held while it runs. While the child is quiet for
/// [`QUIET`] or longer, a line says so every [`QUIET`]: how long, and the
/// last thing cargo said it was compiling (cargo names a crate when it
/// starts it, and is silent while a crate or the firmware's link takes long).
///
/// # Errors
/// The OS's, starting or waiting for it.
pub fn output_showing_stderr(cmd: &mut Command) -> std::io::Result<Output> {
    output_with_quiet_notes(cmd, QUIET, &mut std::io::stderr())
}

/// How long a child may be quiet before [`output_showing_stderr`] says so.
pub const QUIET: Duration = Duration::from_secs(10);

/// What the child last printed, and when, shared with the thread that
/// passes its stderr through.
struct Heard {
    at: Instant,
    compiling: Option<String>,
}

/// [`output_showing_stderr`], with the quiet interval and where the lines go.
fn output_with_quiet_notes(
    cmd: &mut Command,
    quiet: Duration,
    out: &mut (dyn std::io::Write + Send),
) -> std::io::Result<Output> {
    use std::io::BufRead as _;
    use std::sync::Arc;
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let reader = child.stdout.take().map(|mut o| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = o.read_to_end(&mut buf);
            buf
        })
    });
    let start = Instant::now();
    let heard = Arc::new(Mutex::new(Heard {
        at: start,
        compiling: None,
    }));
    let (lines_tx, lines_rx) = std::sync::mpsc::channel::<String>();
    let passer = child.stderr.take().map(|e| {
        let heard = Arc::clone(&heard);
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(e).lines() {
                let Ok(line) = line else { break };
                {
                    let mut h = heard.lock().unwrap_or_else(|p| p.into_inner());
                    h.at = Instant::now();
                    if let Some(rest) = line.trim_start().strip_prefix("Compiling ") {
                        h.compiling = Some(rest.to_string());
                    }
                }
                if lines_tx.send(line).is_err() {
                    break;
                }
            }
        })
    });
    let held = Held::new(child);
    let mut noted = start;
    let status = loop {
        // The child's lines are written here, on this thread, between the notes.
        for line in lines_rx.try_iter() {
            let _ = writeln!(out, "{line}");
        }
        if let Some(s) = held.try_wait()? {
            break s;
        }
        // The note is made under the lock and written after it.
        let note = {
            let h = heard.lock().unwrap_or_else(|p| p.into_inner());
            (h.at.max(noted).elapsed() >= quiet).then(|| {
                format!(
                    "  ... {:.0} s in, quiet for {:.0} s; still at: {}",
                    start.elapsed().as_secs_f64(),
                    h.at.elapsed().as_secs_f64(),
                    h.compiling
                        .as_deref()
                        .map_or("(nothing said yet)".to_string(), |c| format!(
                            "Compiling {c}"
                        )),
                )
            })
        };
        if let Some(note) = note {
            let _ = writeln!(out, "{note}");
            noted = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if let Some(t) = passer {
        let _ = t.join();
    }
    for line in lines_rx.try_iter() {
        let _ = writeln!(out, "{line}");
    }
    let stdout = reader.and_then(|t| t.join().ok()).unwrap_or_default();
    Ok(Output {
        status,
        stdout,
        stderr: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    // One test: end_all is global, and tests run in parallel.
    #[test]
    fn output_captures_stdout_and_end_all_kills_what_is_held() {
        let o = output_showing_stderr(Command::new("sh").args(["-c", "echo out; exit 3"])).unwrap();
        assert_eq!(o.stdout, b"out\n");
        assert_eq!(o.status.code(), Some(3));
        // A quiet child: its lines passed through in order, and notes of
        // the quiet between them naming what it last said it compiled.
        let mut said = Vec::new();
        let o = output_with_quiet_notes(
            Command::new("sh").args([
                "-c",
                "echo '   Compiling foo v1.0' >&2; sleep 0.6; echo done >&2; echo out",
            ]),
            Duration::from_millis(100),
            &mut said,
        )
        .unwrap();
        assert_eq!(o.stdout, b"out\n");
        let said = String::from_utf8(said).unwrap();
        let lines: Vec<&str> = said.lines().collect();
        assert_eq!(lines.first(), Some(&"   Compiling foo v1.0"), "{said}");
        assert_eq!(lines.last(), Some(&"done"), "{said}");
        let notes = &lines[1..lines.len() - 1];
        assert!(notes.len() >= 2, "{said}");
        assert!(
            notes
                .iter()
                .all(|l| l.starts_with("  ... ") && l.ends_with("still at: Compiling foo v1.0")),
            "{said}"
        );
        let child = Command::new("sleep").arg("30").spawn().unwrap();
        let pid = child.id();
        let held = Held::new(child);
        assert!(held.try_wait().unwrap().is_none());
        end_all();
        // Gone from the registry, and reaped: its waiter is told so, and
        // no process of that id is left.
        assert!(held.try_wait().is_err());
        assert!(!std::path::Path::new(&format!("/proc/{pid}")).exists());
    }
}
