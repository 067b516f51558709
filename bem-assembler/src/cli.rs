//! What both command-line programs and the job service share: errors for users, progress on
//! stderr, the thread count.

/// An error for a user: each cause of the chain once (our error types already show their
/// source in their message), on one line, without a backtrace.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// [`error_chain`] of a program's error. The programs print it after `error: `.
pub fn user_message(e: &anyhow::Error) -> String {
    error_chain(e.as_ref())
}

/// Progress of long work on stderr, for the programs: a bar on a terminal; elsewhere (the log
/// of a batch job) one line every few seconds.
#[derive(Debug)]
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    what: &'static str,
    start: std::time::Instant,
    last: std::sync::Mutex<std::time::Instant>,
}

/// Seconds between two progress lines when stderr is not a terminal.
const LOG_EVERY: f64 = 5.0;

impl Progress {
    /// Progress counted in `what` ("step", "frequency").
    pub fn new(what: &'static str) -> Self {
        use std::io::IsTerminal;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(0);
            let template = format!("{{elapsed_precise}} [{{bar:40}}] {what} {{pos}}/{{len}} ({{eta}} left)");
            if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
                bar.set_style(style);
            }
            bar
        });
        let now = std::time::Instant::now();
        Self { bar, what, start: now, last: std::sync::Mutex::new(now) }
    }

    /// `done` of `total`.
    pub fn report(&self, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            return;
        }
        let mut last = self.last.lock().expect("progress lock");
        if last.elapsed().as_secs_f64() >= LOG_EVERY {
            *last = std::time::Instant::now();
            let pct = 100.0 * done as f64 / total.max(1) as f64;
            eprintln!(
                "{} {done}/{total} ({pct:.0} %), {:.0} s",
                self.what,
                self.start.elapsed().as_secs_f64()
            );
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// Lets a closed standard output end this process quietly, as it ends any Unix filter
/// (`dem-runner bench-history | head`): Rust ignores SIGPIPE, so the next `println!` would
/// panic. For the commands that print tables; not for a server, whose sockets must see a
/// closed peer as an error.
pub fn end_quietly_on_broken_pipe() {
    // SAFETY: sets the default disposition of one signal, before any other thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Sets the number of worker threads of this process (`--threads`; 0 or none: all cores).
pub fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads.filter(|&n| n > 0) {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global()?;
    }
    Ok(())
}
