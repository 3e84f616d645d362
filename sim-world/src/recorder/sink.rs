//! The MCAP file and its channels: one JSON channel per [`Topic`], each with its JSON Schema.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use serde::Serialize;
use serde_json::Value;

use super::RecorderError;
use super::live::LiveView;
use super::schema;

/// The recording's channels.
#[derive(Clone, Copy)]
pub(super) enum Topic {
    Localization,
    Controls,
    Link,
    Errors,
    Events,
    Scene,
}

impl Topic {
    pub(super) const ALL: [Topic; 6] = [
        Topic::Localization,
        Topic::Controls,
        Topic::Link,
        Topic::Errors,
        Topic::Events,
        Topic::Scene,
    ];

    pub(super) fn name(self) -> &'static str {
        match self {
            Topic::Localization => "/localization",
            Topic::Controls => "/controls",
            Topic::Link => "/link",
            Topic::Errors => "/errors",
            Topic::Events => "/events",
            Topic::Scene => "/scene",
        }
    }

    pub(super) fn schema_name(self) -> &'static str {
        match self {
            Topic::Localization => "corral.Localization",
            Topic::Controls => "corral.Controls",
            Topic::Link => "corral.Link",
            Topic::Errors => "corral.Errors",
            Topic::Events => "corral.Event",
            Topic::Scene => "foxglove.SceneUpdate",
        }
    }

    pub(super) fn schema(self) -> Value {
        match self {
            Topic::Localization => schema::localization(),
            Topic::Controls => schema::controls(),
            Topic::Link => schema::link(),
            Topic::Errors => schema::errors(),
            Topic::Events => schema::event(),
            Topic::Scene => schema::scene_update(),
        }
    }
}

/// The MCAP writer with one channel per [`Topic`]: serializes a message to JSON and writes it,
/// and logs the same bytes on the live view's channel of that topic if there is one.
pub(super) struct Sink<W: Write + Seek> {
    mcap: Writer<W>,
    live: Option<LiveView>,
    channels: [u16; Topic::ALL.len()],
    sequences: [u32; Topic::ALL.len()],
    buf: Vec<u8>,
    last_log_time: u64,
}

impl<W: Write + Seek> Sink<W> {
    pub(super) fn open(writer: W, live: Option<LiveView>) -> Result<Self, RecorderError> {
        // Compress on the calling thread: the cores belong to the robots' processes.
        let mut mcap = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .create(writer)
            .map_err(RecorderError::Open)?;
        let mut channels = [0; Topic::ALL.len()];
        for topic in Topic::ALL {
            channels[topic as usize] = register(&mut mcap, topic)?;
        }
        Ok(Sink {
            mcap,
            live,
            channels,
            sequences: [0; Topic::ALL.len()],
            buf: Vec::new(),
            last_log_time: 0,
        })
    }

    /// The log time of simulated time `t` (s) in nanoseconds, raised to the latest so far so
    /// that log times never decrease.
    pub(super) fn log_time(&mut self, t: f64) -> u64 {
        // `as` saturates: a negative time gives 0 and NaN gives 0, both then raised.
        let nanos = (t * 1e9).round() as u64;
        self.last_log_time = self.last_log_time.max(nanos);
        self.last_log_time
    }

    pub(super) fn write(
        &mut self,
        topic: Topic,
        log_time: u64,
        message: &impl Serialize,
    ) -> Result<(), RecorderError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|source| RecorderError::Encode {
            topic: topic.name(),
            source,
        })?;
        let sequence = &mut self.sequences[topic as usize];
        let header = MessageHeader {
            channel_id: self.channels[topic as usize],
            sequence: *sequence,
            log_time,
            publish_time: log_time,
        };
        *sequence = sequence.wrapping_add(1);
        if let Some(live) = &mut self.live {
            live.log(topic, &self.buf, log_time);
        }
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| RecorderError::Write {
                topic: topic.name(),
                source,
            })
    }

    /// The live view, if the run is served live.
    pub(super) fn live(&self) -> Option<&LiveView> {
        self.live.as_ref()
    }

    /// Writes the summary and footer, flushes and returns the writer.
    pub(super) fn finish(self) -> Result<W, RecorderError> {
        let mut mcap = self.mcap;
        mcap.finish().map_err(RecorderError::Finish)?;
        let mut writer = mcap.into_inner();
        writer.flush().map_err(RecorderError::Flush)?;
        Ok(writer)
    }
}

fn register<W: Write + Seek>(mcap: &mut Writer<W>, topic: Topic) -> Result<u16, RecorderError> {
    let schema = serde_json::to_vec(&topic.schema()).map_err(|source| RecorderError::Encode {
        topic: topic.name(),
        source,
    })?;
    let failed = |source| RecorderError::Register {
        topic: topic.name(),
        source,
    };
    let schema_id = mcap
        .add_schema(topic.schema_name(), "jsonschema", &schema)
        .map_err(failed)?;
    mcap.add_channel(schema_id, topic.name(), "json", &BTreeMap::new())
        .map_err(failed)
}
