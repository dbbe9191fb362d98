//! Progress of an experiment's runs and stability tasks on stderr.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Progress on stderr: a bar on a terminal, plain lines otherwise.
pub struct TaskProgress {
    bar: Option<indicatif::ProgressBar>,
    done: AtomicUsize,
    total: usize,
    what: &'static str,
    lock: Mutex<()>,
}

impl TaskProgress {
    /// Progress over `total` items.
    pub fn new(total: usize, what: &'static str, quiet: bool) -> Self {
        let bar = if !quiet && std::io::stderr().is_terminal() && total > 0 {
            let b = indicatif::ProgressBar::new(total as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{prefix:>10} [{bar:40}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_prefix(what);
            Some(b)
        } else {
            None
        };
        TaskProgress {
            bar,
            done: AtomicUsize::new(0),
            total,
            what,
            lock: Mutex::new(()),
        }
    }
    /// One item finished.
    pub fn tick(&self, msg: &str, quiet: bool) {
        let k = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        if let Some(b) = &self.bar {
            b.set_message(msg.to_string());
            b.inc(1);
        } else if !quiet {
            let step = (self.total / 100).max(1);
            if k.is_multiple_of(step) || k == self.total {
                let _g = self.lock.lock();
                eprintln!("{} {k}/{}: {msg}", self.what, self.total);
            }
        }
    }
    /// Ends the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
