//! Progress bars for the long routing stages (the heuristic's iterations, fleet sizing, HiGHS
//! solves), drawn on stderr with an ETA, and only when stderr is a terminal: in tests, pipes and
//! redirected runs a [`Progress`] is a no-op (nothing is drawn, nothing is written, no thread is
//! started). The numerics never read it back.

use std::io::{IsTerminal, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::mpsc::RecvTimeoutError;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::TrajectoryPoint;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar on stderr, or nothing when stderr is not a terminal.
#[derive(Debug)]
pub struct Progress(Option<ProgressBar>);

impl Progress {
    /// A bar of `len` steps with `prefix` in front (no-op unless stderr is a terminal and `enabled`).
    pub fn bar(enabled: bool, len: u64, prefix: &str) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return Progress(None);
        }
        let b = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr_with_hz(4));
        b.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} {elapsed} elapsed, ~{eta} left")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.set_prefix(prefix.to_string());
        Progress(Some(b))
    }

    /// A spinner (no known length) with `prefix`, redrawn every 250 ms with the elapsed time; the
    /// message carries what is known of the time left.
    pub fn spinner(enabled: bool, prefix: &str) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return Progress(None);
        }
        let b = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr_with_hz(4));
        b.set_style(
            ProgressStyle::with_template("{prefix} {spinner} {msg} ({elapsed} elapsed)")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.set_prefix(prefix.to_string());
        b.enable_steady_tick(Duration::from_millis(250));
        Progress(Some(b))
    }

    /// A bar that draws nothing.
    pub fn none() -> Self {
        Progress(None)
    }

    /// Whether anything is drawn.
    pub fn is_drawn(&self) -> bool {
        self.0.is_some()
    }

    pub fn inc(&self, k: u64) {
        if let Some(b) = &self.0 {
            b.inc(k);
        }
    }

    /// Sets the message; `f` is only called when a bar is drawn (no formatting cost otherwise).
    pub fn message(&self, f: impl FnOnce() -> String) {
        if let Some(b) = &self.0 {
            b.set_message(f());
        }
    }
}

impl Drop for Progress {
    /// Clears the bar from the terminal (results are printed on stdout or saved, never in the bar).
    fn drop(&mut self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

/// A spinner for one long HiGHS solve that follows its log file: after [`HIGHS_QUIET_S`] seconds
/// (short solves, like column generation's LPs, draw nothing), a thread reads the lines HiGHS
/// appends (it flushes after every line) every 250 ms and shows the last branch-and-bound row's
/// incumbent, bound and gap ([`highs_message`]), with the time left of the solve's limit. Nothing
/// at all (no thread, no file read) unless stderr is a terminal and `enabled`. Stops when dropped,
/// without waiting for the next poll.
#[derive(Debug)]
pub struct HighsWatch {
    stop: Option<std::sync::mpsc::Sender<()>>,
    handle: Option<JoinHandle<()>>,
}

/// Seconds a HiGHS solve runs before its spinner appears.
pub const HIGHS_QUIET_S: f64 = 2.0;

impl HighsWatch {
    /// Starts following `log` (HiGHS's `log_file`, being written) for a solve of at most
    /// `time_limit_s` seconds (infinite: no time left shown).
    pub fn start(enabled: bool, log: &Path, time_limit_s: f64, prefix: &str) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return HighsWatch { stop: None, handle: None };
        }
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let path: PathBuf = log.to_path_buf();
        let prefix = prefix.to_string();
        let t0 = Instant::now();
        let handle = std::thread::spawn(move || {
            // the sender is dropped when the solve ends: Disconnected, stop at once
            let stopped = |wait: Duration| !matches!(rx.recv_timeout(wait), Err(RecvTimeoutError::Timeout));
            if stopped(Duration::from_secs_f64(HIGHS_QUIET_S)) {
                return;
            }
            let bar = Progress::spinner(true, &prefix);
            let mut tail = LogTail::default();
            let mut last: Option<TrajectoryPoint> = None;
            loop {
                for line in tail.new_lines(&path) {
                    if let Some(p) = super::milp::parse_log_row(&line) {
                        last = Some(p);
                    }
                }
                let left = time_limit_s.is_finite().then(|| (time_limit_s - t0.elapsed().as_secs_f64()).max(0.0));
                bar.message(|| highs_message(last.as_ref(), left));
                if stopped(Duration::from_millis(250)) {
                    break;
                }
            }
        });
        HighsWatch { stop: Some(tx), handle: Some(handle) }
    }

    /// Whether a thread follows the log (stderr is a terminal and the watch is enabled).
    pub fn is_active(&self) -> bool {
        self.handle.is_some()
    }
}

impl Drop for HighsWatch {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The complete lines appended to a file since the last call (a partial last line waits for the
/// next call). Read errors read as no new lines: the file may not exist yet.
#[derive(Debug, Default)]
pub struct LogTail {
    offset: u64,
    pending: Vec<u8>,
}

impl LogTail {
    pub fn new_lines(&mut self, path: &Path) -> Vec<String> {
        let Ok(mut f) = std::fs::File::open(path) else { return Vec::new() };
        if f.seek(SeekFrom::Start(self.offset)).is_err() {
            return Vec::new();
        }
        let mut buf = Vec::new();
        if let Ok(k) = f.read_to_end(&mut buf) {
            self.offset += k as u64;
        }
        self.pending.extend_from_slice(&buf);
        let Some(end) = self.pending.iter().rposition(|&b| b == b'\n') else { return Vec::new() };
        let done: Vec<u8> = self.pending.drain(..=end).collect();
        String::from_utf8_lossy(&done).lines().map(str::to_string).collect()
    }
}

/// The spinner's message for the last branch-and-bound row seen (`None`: HiGHS is still in
/// presolve or the root LP) and the seconds left of the limit: e.g. `incumbent 10506.3 m, bound
/// 9959.6 m, gap 5.20 %, ≤ 23 s left`. The gap is |incumbent − bound| / |incumbent|, as HiGHS's.
pub fn highs_message(last: Option<&TrajectoryPoint>, left_s: Option<f64>) -> String {
    let left = left_s.map_or(String::new(), |s| format!(", ≤ {s:.0} s left"));
    let Some(p) = last else { return format!("presolve / root LP{left}") };
    let f = |v: Option<f64>| v.map_or("none".to_string(), |v| format!("{v:.1} m"));
    let gap = match (p.incumbent, p.bound) {
        (Some(i), Some(b)) if i.abs() > 0.0 => format!("{:.2} %", 100.0 * (i - b).abs() / i.abs()),
        _ => "unknown".to_string(),
    };
    format!("incumbent {}, bound {}, gap {gap}{left}", f(p.incumbent), f(p.bound))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_drawn_when_disabled_or_stderr_is_not_a_terminal() {
        assert!(!Progress::bar(false, 10, "x").is_drawn());
        assert!(!Progress::spinner(false, "x").is_drawn());
        // under `cargo test` stderr is captured or piped, never this process's terminal
        let drawn = Progress::bar(true, 10, "x").is_drawn();
        assert_eq!(drawn, std::io::stderr().is_terminal());
    }

    #[test]
    fn highs_watch_is_inactive_off_a_terminal() {
        let dir = tempfile::tempdir().unwrap();
        let w = HighsWatch::start(true, &dir.path().join("h.log"), 10.0, "HiGHS");
        assert_eq!(w.is_active(), std::io::stderr().is_terminal());
        assert!(!HighsWatch::start(false, &dir.path().join("h.log"), 10.0, "HiGHS").is_active());
    }

    #[test]
    fn log_tail_returns_each_complete_line_once() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.log");
        let mut tail = LogTail::default();
        assert!(tail.new_lines(&p).is_empty(), "no file yet");
        std::fs::write(&p, "first\nsec").unwrap();
        assert_eq!(tail.new_lines(&p), vec!["first".to_string()]);
        assert!(tail.new_lines(&p).is_empty(), "the partial line waits");
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        std::io::Write::write_all(&mut f, b"ond\nthird\n").unwrap();
        assert_eq!(tail.new_lines(&p), vec!["second".to_string(), "third".to_string()]);
        assert!(tail.new_lines(&p).is_empty());
    }

    #[test]
    fn highs_message_shows_incumbent_bound_gap_and_time_left() {
        let p = TrajectoryPoint { t_s: 3.0, incumbent: Some(10506.3), bound: Some(9959.6) };
        assert_eq!(highs_message(Some(&p), Some(23.4)), "incumbent 10506.3 m, bound 9959.6 m, gap 5.20 %, ≤ 23 s left");
        let none = TrajectoryPoint { t_s: 3.0, incumbent: None, bound: Some(9959.6) };
        assert_eq!(highs_message(Some(&none), None), "incumbent none, bound 9959.6 m, gap unknown");
        assert_eq!(highs_message(None, Some(5.0)), "presolve / root LP, ≤ 5 s left");
    }

    /// Lines of a real HiGHS 1.16.0 log (two-index min-sum, 28 random waypoints, no warm start,
    /// `terraplan solve --formulation two-index --warm-start none --log …`), table rows and others.
    const HIGHS_LOG: &str = "\
Solving MIP model with:
        Nodes      |    B&B Tree     |            Objective Bounds              |  Dynamic Constraints |       Work      
Src  Proc. InQueue |  Leaves   Expl. | BestBound       BestSol              Gap |   Cuts   InLp Confl. | LpIters     Time

         0       0         0   0.00%   0               inf                  inf        0      0      0         0     0.2s
 R       0       0         0   0.00%   8746.863408     10132.162752      13.67%     1169     75    155      2933     4.0s
81.5% inactive integer columns, restarting
        40       0        20 100.00%   8901.399589     8902.018172        0.01%      244     28    933     27796    11.0s

Solving report
  Gap               0.00695% (tolerance: 0.01%)
";

    #[test]
    fn real_highs_log_lines_give_the_spinner_message() {
        let lines: Vec<&str> = HIGHS_LOG.lines().collect();
        let rows: Vec<(usize, TrajectoryPoint)> = lines
            .iter()
            .enumerate()
            .filter_map(|(i, l)| super::super::milp::parse_log_row(l).map(|p| (i, p)))
            .collect();
        assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), vec![4, 5, 7], "only the table rows parse");
        let msg: Vec<String> = rows.iter().map(|(_, p)| highs_message(Some(p), None)).collect();
        assert_eq!(msg[0], "incumbent none, bound 0.0 m, gap unknown");
        assert_eq!(msg[1], "incumbent 10132.2 m, bound 8746.9 m, gap 13.67 %");
        assert_eq!(msg[2], "incumbent 8902.0 m, bound 8901.4 m, gap 0.01 %");
        assert_eq!(rows[2].1.t_s, 11.0);
        // the same through the file follower, as the spinner's thread reads it
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.log");
        std::fs::write(&path, HIGHS_LOG).unwrap();
        let last =
            LogTail::default().new_lines(&path).iter().filter_map(|l| super::super::milp::parse_log_row(l)).last();
        assert_eq!(last, Some(rows[2].1));
    }
}
