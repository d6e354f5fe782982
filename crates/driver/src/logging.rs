//! Log set-up shared by the binaries: tracing to stderr, one line per event.
//! The level is `info` unless `POINTWISE_LOG` names another (`error`, `warn`,
//! `info`, `debug`, `trace`).

/// Installs the stderr subscriber once; later calls do nothing.
pub fn init() {
    let level = match std::env::var("POINTWISE_LOG").as_deref() {
        Ok("error") => tracing::Level::ERROR,
        Ok("warn") => tracing::Level::WARN,
        Ok("debug") => tracing::Level::DEBUG,
        Ok("trace") => tracing::Level::TRACE,
        _ => tracing::Level::INFO,
    };
    // iceoryx2 logs on its own; keep it to errors (it warns that no iceoryx2
    // config file exists, which is the normal case here).
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_max_level(level)
        .with_target(false)
        .try_init();
}
