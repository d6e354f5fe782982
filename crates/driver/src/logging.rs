//! Log set-up shared by the binaries: tracing to stderr, one line per event.
//!
//! What is logged follows tracing-subscriber's `EnvFilter` directives, read
//! from the conventional `RUST_LOG` (e.g. `warn`, `debug`,
//! `info,pointwise_driver=debug`); `POINTWISE_LOG` is an alias that is read
//! when `RUST_LOG` is unset. Without either the level is `info`; a directive
//! that does not parse is reported once on stderr and `info` is used.

/// The environment variables read for the filter, in order of precedence.
pub const LOG_ENV_VARS: [&str; 2] = ["RUST_LOG", "POINTWISE_LOG"];

/// The filter directives in effect: the first of [`LOG_ENV_VARS`] that is
/// set and not empty, else `info`.
pub fn filter_directives() -> String {
    LOG_ENV_VARS
        .iter()
        .filter_map(|name| std::env::var(name).ok())
        .find(|v| !v.trim().is_empty())
        .unwrap_or_else(|| "info".to_string())
}

/// Installs the stderr subscriber once; later calls do nothing.
pub fn init() {
    use tracing_subscriber::EnvFilter;
    let directives = filter_directives();
    let filter = EnvFilter::builder().parse(&directives).unwrap_or_else(|e| {
        eprintln!("ignoring the log filter {directives:?} ({e}); logging at info");
        EnvFilter::new("info")
    });
    // iceoryx2 logs on its own; keep it to errors (it warns that no iceoryx2
    // config file exists, which is the normal case here).
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(filter)
        .with_target(false)
        .try_init();
}
