//! `replay`: re-publishes a recording to Foxglove over the SDK's WebSocket
//! server, each channel with its own schema, each message at its log time
//! (the original Unix-epoch stamps), paced by the log times scaled by a rate.
//! The arm's model (`/pointwise/<robot>/model`, written once) goes out at its
//! place in the file and, after that, to each viewer that subscribes to it,
//! as the live recorder does.

use crate::sink::{start_live_with, ModelRequests, Topics};
use foxglove::{Context, FoxgloveError, PartialMetadata, RawChannel, Schema};
use mcap::MessageStream;
use std::collections::BTreeMap;
use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Pause between the first client's arrival and the first message, for it
/// to subscribe to the advertised channels.
pub const SUBSCRIBE_GRACE: Duration = Duration::from_millis(300);

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recording.
    pub file: PathBuf,
    /// Playback speed: 1 = as recorded, 2 = twice as fast (finite, > 0).
    pub rate: f64,
    /// Where to serve it.
    pub live: SocketAddr,
    /// Start at once instead of waiting for the first client.
    pub no_wait: bool,
}

/// What a replay published.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayStats {
    /// Messages published (count).
    pub messages: u64,
    /// Log time from the first to the last message (s).
    pub span_s: f64,
    /// Wall time the replay took (s).
    pub wall_s: f64,
}

/// A replay failure.
#[derive(Debug)]
pub enum ReplayError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP recording.
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
    /// A channel could not be re-created.
    Channel {
        /// Its topic.
        topic: String,
        /// The cause.
        source: FoxgloveError,
    },
    /// The live server did not start.
    Live(crate::RecordError),
    /// `--rate` is not a finite number above 0.
    Rate(f64),
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Self::Mcap { path, source } => {
                write!(
                    f,
                    "{} is not a readable MCAP file: {source}",
                    path.display()
                )
            }
            Self::Channel { topic, source } => {
                write!(f, "cannot re-create channel {topic}: {source}")
            }
            Self::Live(e) => write!(f, "{e}"),
            Self::Rate(r) => write!(f, "--rate must be a finite number above 0, not {r}"),
        }
    }
}

impl std::error::Error for ReplayError {}

/// Replays `options.file` until its end or SIGINT/SIGTERM.
pub fn run(options: &ReplayOptions) -> Result<ReplayStats, ReplayError> {
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return Err(ReplayError::Rate(options.rate));
    }
    let bytes = std::fs::read(&options.file).map_err(|source| ReplayError::Io {
        path: options.file.clone(),
        source,
    })?;
    let mcap_err = |source| ReplayError::Mcap {
        path: options.file.clone(),
        source,
    };
    // Every channel first, so a client sees (and can subscribe to) all of
    // them before the first message goes out.
    let ctx = Context::new();
    let mut channels: BTreeMap<u16, Arc<RawChannel>> = BTreeMap::new();
    for message in MessageStream::new(&bytes).map_err(mcap_err)? {
        let message = message.map_err(mcap_err)?;
        let c = &message.channel;
        if channels.contains_key(&c.id) {
            continue;
        }
        let mut builder = ctx
            .channel_builder(&c.topic)
            .message_encoding(&c.message_encoding)
            .metadata(c.metadata.clone());
        if let Some(s) = &c.schema {
            builder = builder.schema(Schema::new(
                &s.name,
                &s.encoding,
                s.data.clone().into_owned(),
            ));
        }
        let raw = builder.build_raw().map_err(|source| ReplayError::Channel {
            topic: c.topic.clone(),
            source,
        })?;
        channels.insert(c.id, raw);
    }
    let model_topic = channels
        .values()
        .map(|c| c.topic())
        .find(|t| Topics::is_model(t))
        .map(str::to_owned);
    let model_requests = Arc::new(ModelRequests::new(model_topic.unwrap_or_default()));
    let server = start_live_with(&ctx, options.live, Some(model_requests.clone()))
        .map_err(ReplayError::Live)?;
    eprintln!(
        "replay: serving {} ({} channels) on ws://{}:{} (Foxglove: Open connection, Foxglove WebSocket)",
        options.file.display(),
        channels.len(),
        options.live.ip(),
        server.port()
    );
    if !options.no_wait {
        eprintln!("replay: waiting for a client");
        while server.client_count() == 0 {
            if pointwise_driver::signals::stop_requested() {
                return Ok(ReplayStats::default());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // Time for the client to subscribe to what it was advertised.
        std::thread::sleep(SUBSCRIBE_GRACE);
    }
    let mut stats = ReplayStats::default();
    let started = Instant::now();
    let mut first_log_ns: Option<u64> = None;
    // The model message once it has gone out: (channel, data, log time).
    let mut model: Option<(Arc<RawChannel>, Vec<u8>, u64)> = None;
    for message in MessageStream::new(&bytes).map_err(mcap_err)? {
        if pointwise_driver::signals::stop_requested() {
            break;
        }
        let message = message.map_err(mcap_err)?;
        let Some(channel) = channels.get(&message.channel.id) else {
            continue;
        };
        let first = *first_log_ns.get_or_insert(message.log_time);
        let due = Duration::from_secs_f64(
            message.log_time.saturating_sub(first) as f64 * 1e-9 / options.rate,
        );
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
        let meta = PartialMetadata {
            log_time: Some(message.log_time),
        };
        channel.log_with_meta(&message.data, meta);
        if model.is_none() && Topics::is_model(&message.channel.topic) {
            // Every viewer subscribed now has it.
            model_requests.take();
            model = Some((channel.clone(), message.data.to_vec(), message.log_time));
        }
        if let Some((channel, data, log_time)) = &model {
            for sink in model_requests.take() {
                let meta = PartialMetadata {
                    log_time: Some(*log_time),
                };
                channel.log_with_meta_to_sink(data, meta, Some(sink));
            }
        }
        stats.messages += 1;
        stats.span_s = message.log_time.saturating_sub(first) as f64 * 1e-9;
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    server.stop().wait_blocking();
    Ok(stats)
}
