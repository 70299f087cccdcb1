//! `[output.rerun]`: where a run's Rerun recording goes.

use serde::{Deserialize, Serialize};

/// Where the recording goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// `embeddings.rrd` in the run directory, written as the run goes.
    #[default]
    File,
    /// Stream to a running viewer or gRPC server at `url`.
    Connect,
    /// Start a viewer (`rerun` on PATH) and stream to it.
    Spawn,
    Off,
}

/// `[output.rerun]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RerunConfig {
    pub mode: Mode,
    /// For `connect`: the viewer's gRPC proxy address.
    pub url: String,
}

impl Default for RerunConfig {
    fn default() -> Self {
        Self { mode: Mode::File, url: "rerun+http://127.0.0.1:9876/proxy".into() }
    }
}

impl RerunConfig {
    pub fn validate(&self) -> Vec<(String, String)> {
        if self.mode == Mode::Connect && !self.url.starts_with("rerun+http") {
            return vec![(
                "rerun.url".into(),
                format!("`{}` is not a Rerun gRPC address (rerun+http://HOST:PORT/proxy)", self.url),
            )];
        }
        Vec::new()
    }
}
