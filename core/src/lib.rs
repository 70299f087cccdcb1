//! goalspace-core: the contracts every goalspace plugin implements, and the shared building
//! blocks (specs, replay buffers, networks, the registry). It depends on no plugin.

pub mod agent;
pub mod amx;
pub mod budget;
pub mod dpbf16;
pub mod env;
pub mod error;
pub mod fidelity;
pub mod fsx;
pub mod gradcheck;
pub mod nn;
pub mod par;
pub mod profile;
pub mod registry;
pub mod replay;
pub mod repr;
pub mod simd;
pub mod spec;

pub use agent::{Agent, AgentContext, Mode, StepRecord, UpdateParts};
pub use env::Env;
pub use error::{Error, Result};
pub use registry::{Contract, Kind, PluginConfig, Registry};
pub use repr::{
    AgentHints, EndToEnd, Frozen, MetaInput, ReprContext, RepresentationLearner, SegmentReward,
    goal_transition, meta_input, negative_distance_reward,
};
pub use spec::{BoxSpace, EnvSpec, GridMap, ObsSpec, Rect, Scene, SuccessRule, TaskSpec};

pub use rand_chacha::ChaCha8Rng as Rng;

/// Where plugins report training numbers (losses, rewards). The runner averages each name over
/// its logging window; nothing is allocated per call.
pub trait MetricSink {
    fn record(&mut self, name: &'static str, value: f64);
}

/// A setting that is either `"auto"` (chosen by something else: the representation's hints, a
/// variant) or a value.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum Auto<T> {
    Auto(AutoTag),
    Value(T),
}

/// `"auto"` or a value of `T`.
impl<T: schemars::JsonSchema> schemars::JsonSchema for Auto<T> {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        format!("Auto_{}", T::schema_name()).into()
    }
    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({ "anyOf": [{ "const": "auto" }, generator.subschema_for::<T>()] })
    }
}

/// By hand rather than `untagged`, whose error ("data did not match any variant of untagged
/// enum Auto") names neither the value nor what is allowed: `"auto"`, or what `T` accepts (for
/// an enum, serde's own list of its variants).
impl<'de, T: serde::de::DeserializeOwned> serde::Deserialize<'de> for Auto<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error as _;
        let v = serde_json::Value::deserialize(d)?;
        if let Some(s) = v.as_str()
            && (s == "auto" || s.is_empty())
        {
            return Ok(Auto::Auto(AutoTag::Auto));
        }
        T::deserialize(v.clone())
            .map(Auto::Value)
            .map_err(|e| D::Error::custom(format!("expected \"auto\" or a value ({e}), got {v}")))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoTag {
    /// `""` too: older config.toml files held unset settings as "".
    #[serde(alias = "")]
    Auto,
}

impl<T: Copy> Auto<T> {
    pub const AUTO: Self = Auto::Auto(AutoTag::Auto);
    pub fn or(self, default: T) -> T {
        match self {
            Auto::Auto(_) => default,
            Auto::Value(v) => v,
        }
    }
}

pub use par::{both, flush_denormals};

/// A sink that drops everything (benchmarks, tests).
pub struct NoMetrics;
impl MetricSink for NoMetrics {
    fn record(&mut self, _: &'static str, _: f64) {}
}

/// A named, independent random stream derived from a run's seed, so that adding a consumer of
/// randomness in one place does not shift the numbers drawn anywhere else.
pub fn rng_stream(seed: u64, stream: u64) -> Rng {
    use rand::SeedableRng;
    let mut r = Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Serialize plugin state for checkpoints.
pub fn to_bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    bincode::serialize(v).expect("state serializes")
}

pub fn from_bytes<T: serde::de::DeserializeOwned>(b: &[u8], what: &str) -> Result<T> {
    bincode::deserialize(b).map_err(|e| Error::Checkpoint(format!("{what}: {e}")))
}

/// Draw N(0, 1) (Box–Muller free: rand_distr's ziggurat).
pub fn normal(rng: &mut Rng) -> f32 {
    use rand::Rng as _;
    rng.sample::<f32, _>(rand_distr::StandardNormal)
}

#[cfg(test)]
mod auto_tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Pick {
        Batch,
        Memory,
    }

    #[test]
    fn auto_reads_auto_values_and_names_what_is_allowed() {
        let f: Auto<f32> = serde_json::from_str("2.5").unwrap();
        assert_eq!(f, Auto::Value(2.5));
        let a: Auto<f32> = serde_json::from_str("\"auto\"").unwrap();
        assert_eq!(a, Auto::AUTO);
        let e: Auto<Pick> = serde_json::from_str("\"memory\"").unwrap();
        assert_eq!(e, Auto::Value(Pick::Memory));
        let err = serde_json::from_str::<Auto<Pick>>("\"bach\"").unwrap_err().to_string();
        assert!(
            err.contains("\"auto\"")
                && err.contains("batch")
                && err.contains("memory")
                && err.contains("bach"),
            "{err}"
        );
        let err = serde_json::from_str::<Auto<f32>>("\"fast\"").unwrap_err().to_string();
        assert!(err.contains("\"auto\"") && err.contains("f32") && err.contains("fast"), "{err}");
    }
}
