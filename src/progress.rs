//! Where a long job reports how far it is: the library calls a
//! [`Progress`], the command line shows it as a [`Bar`] on stderr.

/// Where a long job reports how far it is. The pipeline calls it from
/// several threads at once.
pub trait Progress: Sync {
    /// A stage starts, with `total` units of work (frames), 0 if unknown.
    fn start(&self, stage: &str, total: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// What the stage is on now (a run's id, say).
    fn message(&self, _message: &str) {}
}

/// Progress that goes nowhere (tests, benchmarks).
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _: &str, _: u64) {}
    fn advance(&self, _: u64) {}
}

/// [`Progress`] on stderr: a bar per stage (indicatif) on a terminal, one
/// plain line per stage when stderr is a file or a pipe.
pub enum Bar {
    /// stderr is a terminal.
    Tty(indicatif::ProgressBar),
    /// stderr is a file or a pipe.
    Plain,
}

impl Bar {
    /// A bar on stderr, or plain lines if stderr is no terminal.
    pub fn new() -> Self {
        use std::io::IsTerminal;
        if std::io::stderr().is_terminal() {
            Bar::Tty(indicatif::ProgressBar::new(0))
        } else {
            Bar::Plain
        }
    }

    /// The last stage is over.
    pub fn finish(&self) {
        if let Bar::Tty(bar) = self {
            bar.finish_and_clear();
        }
    }
}

impl Default for Bar {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress for Bar {
    fn start(&self, stage: &str, total: u64) {
        match self {
            Bar::Tty(bar) => {
                let template = if total > 0 {
                    "{msg:>16} [{bar:40}] {pos}/{len} frames, {eta} left"
                } else {
                    "{msg:>16} {spinner} {elapsed}"
                };
                bar.set_style(
                    indicatif::ProgressStyle::with_template(template).expect("valid template"),
                );
                bar.set_length(total);
                bar.set_position(0);
                bar.set_message(stage.to_string());
                if total == 0 {
                    bar.enable_steady_tick(std::time::Duration::from_millis(120));
                }
            }
            Bar::Plain if total > 0 => eprintln!("{stage}: {total} frames"),
            Bar::Plain => eprintln!("{stage}"),
        }
    }
    fn advance(&self, n: u64) {
        if let Bar::Tty(bar) = self {
            bar.inc(n);
        }
    }
    fn message(&self, message: &str) {
        if let Bar::Tty(bar) = self {
            bar.set_message(message.to_string());
        }
    }
}
