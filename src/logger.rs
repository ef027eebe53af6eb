//! The `log` facade's sink for the libraries' messages: stderr, one line each, prefixed with
//! the level. Warnings and errors always; debug messages (the optimiser's trace) with
//! `--debug`.
use std::io::Write;

struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::max_level()
    }

    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            // Not eprintln!: it panics if stderr is closed.
            let level = record.level().as_str().to_lowercase();
            let _ = writeln!(std::io::stderr(), "{level}: {}", record.args());
        }
    }

    fn flush(&self) {
        let _ = std::io::stderr().flush();
    }
}

static LOGGER: StderrLogger = StderrLogger;

/// Installs the stderr logger: level debug when `debug`, else warnings and errors.
pub fn install(debug: bool) {
    // Only fails when a logger is already set (a second call): the first one stays.
    let _ = log::set_logger(&LOGGER);
    log::set_max_level(if debug {
        log::LevelFilter::Debug
    } else {
        log::LevelFilter::Warn
    });
}
