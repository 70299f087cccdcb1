//! The plugin registry: named constructors, each with a serde config that has defaults.

use crate::agent::{Agent, AgentContext};
use crate::env::Env;
use crate::repr::{ReprContext, RepresentationLearner};
use crate::spec::EnvSpec;
use crate::{Error, Result};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// A plugin's settings: every field has a default; `validate` names impossible values.
pub trait PluginConfig: Serialize + DeserializeOwned + Default + schemars::JsonSchema + 'static {
    /// Problems as (key relative to the section, message).
    fn validate(&self) -> Vec<(String, String)> {
        Vec::new()
    }

    /// Settings whose default changed after runs were saved with the old behaviour: (key, the
    /// value a run's saved config.toml that does not name the key ran with). A saved config names
    /// every setting its binary had, so a key it lacks was added later, and the run behaved as
    /// this value says, not as today's default.
    fn saved_defaults() -> Vec<(&'static str, Value)> {
        Vec::new()
    }

    /// Settings that change how fast a run goes and never its numbers (a switch for a second
    /// thread): finished runs compare without them, a sweep of several runs at a time sets the
    /// boolean ones false, and a run trains on two threads where one is true.
    const EXECUTION: &'static [&'static str] = &[];

    /// Settings that pick a number format (`nn::Precision`, or `"auto"` following `precision`):
    /// each one's kernel path goes into provenance and checkpoints, and `--resume` refuses a
    /// change of them unless `--allow-precision-change`.
    const PRECISION: &'static [&'static str] = &[];
}

/// What the top crate may rely on about a plugin's settings, declared by its config
/// ([`PluginConfig::EXECUTION`], [`PluginConfig::PRECISION`]) instead of guessed from key names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Contract {
    pub execution: &'static [&'static str],
    pub precision: &'static [&'static str],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Env,
    Agent,
    Representation,
}

impl Kind {
    pub fn section(self) -> &'static str {
        match self {
            Kind::Env => "env",
            Kind::Agent => "agent",
            Kind::Representation => "representation",
        }
    }
}

type EnvBuild = Box<dyn Fn(Value) -> Result<Box<dyn Env>> + Send + Sync>;
type ReprBuild = Box<dyn Fn(Value, &mut ReprContext) -> Result<Box<dyn RepresentationLearner>> + Send + Sync>;
type AgentBuild = Box<dyn Fn(Value, &mut AgentContext) -> Result<Box<dyn Agent>> + Send + Sync>;
type Resolve = fn(&str, Value) -> std::result::Result<Value, Vec<Error>>;

/// One registered plugin.
pub struct Plugin<B> {
    pub name: &'static str,
    pub summary: &'static str,
    resolve: Resolve,
    /// The settings' JSON Schema: each one's type, default and doc comment.
    schema: fn() -> Value,
    /// `PluginConfig::saved_defaults`.
    saved_defaults: fn() -> Vec<(&'static str, Value)>,
    contract: Contract,
    build: B,
}

/// What `Registry::meta` gives of a plugin: every part but its build function.
struct Meta {
    summary: &'static str,
    resolve: Resolve,
    schema: fn() -> Value,
    saved_defaults: fn() -> Vec<(&'static str, Value)>,
}

fn schema_of<C: PluginConfig>() -> Value {
    serde_json::to_value(schemars::schema_for!(C)).expect("a schema serializes")
}

/// Every plugin the binary knows, by kind.
#[derive(Default)]
pub struct Registry {
    envs: Vec<Plugin<EnvBuild>>,
    reprs: Vec<Plugin<ReprBuild>>,
    agents: Vec<Plugin<AgentBuild>>,
}

/// Deserialize a section's table (without `name`) into `C`, collecting every problem with its key
/// path (`section.key`).
/// Keys of `value` that `C` has no setting for, named with what is allowed. From the settings'
/// schema rather than serde's `deny_unknown_fields`, which a config with a flattened part (norl
/// and cpc share one) cannot use.
fn unknown_keys<C: PluginConfig>(section: &str, value: &Value) -> Vec<Error> {
    let (Some(given), schema) = (value.as_object(), schema_of::<C>()) else {
        return Vec::new();
    };
    let Some(known) = schema.get("properties").and_then(|p| p.as_object()) else {
        return Vec::new();
    };
    let allowed: Vec<String> = known.keys().map(|k| format!("`{k}`")).collect();
    given
        .keys()
        .filter(|k| !known.contains_key(*k))
        .map(|k| {
            Error::config(
                format!("{section}.{k}"),
                format!("unknown field `{k}`, expected one of {}", allowed.join(", ")),
            )
        })
        .collect()
}

/// The keys of `value` that fail to deserialize on their own (every other setting at its
/// default), each with its error.
fn each_key_alone<C: PluginConfig>(section: &str, value: &Value) -> Vec<Error> {
    let Some(given) = value.as_object() else { return Vec::new() };
    given
        .iter()
        .filter_map(|(k, v)| {
            let one = Value::Object([(k.clone(), v.clone())].into_iter().collect());
            let e = serde_path_to_error::deserialize::<_, C>(one).err()?;
            let p = e.path().to_string();
            let path = if p == "." || p.is_empty() || p == *k {
                format!("{section}.{k}")
            } else {
                format!("{section}.{p}")
            };
            Some(Error::config(path, e.into_inner().to_string()))
        })
        .collect()
}

pub fn parse_config<C: PluginConfig>(section: &str, value: Value) -> std::result::Result<C, Vec<Error>> {
    let unknown = unknown_keys::<C>(section, &value);
    if !unknown.is_empty() {
        return Err(unknown);
    }
    let cfg: C = serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let p = e.path().to_string();
        if p == "." || p.is_empty() {
            // A flattened struct (norl's and cpc's shared predictor settings) loses the path:
            // serde buffers its fields before reading them. Each key alone over the defaults
            // finds the ones at fault.
            let culprits = each_key_alone::<C>(section, &value);
            if !culprits.is_empty() {
                return culprits;
            }
        }
        let path = if p == "." || p.is_empty() { section.to_string() } else { format!("{section}.{p}") };
        vec![Error::config(path, e.into_inner().to_string())]
    })?;
    let mut problems = cfg.validate();
    // Sizes the plugin's build would allocate from, before it does (`budget`).
    if let Ok(v) = serde_json::to_value(&cfg) {
        for (k, m) in crate::budget::check_settings(&v) {
            if !problems.iter().any(|(pk, _)| *pk == k) {
                problems.push((k, m));
            }
        }
    }
    if problems.is_empty() {
        Ok(cfg)
    } else {
        Err(problems.into_iter().map(|(k, m)| Error::config(format!("{section}.{k}"), m)).collect())
    }
}

fn resolve<C: PluginConfig>(section: &str, v: Value) -> std::result::Result<Value, Vec<Error>> {
    let c: C = parse_config(section, v)?;
    Ok(serde_json::to_value(&c).expect("config serializes"))
}

fn first(errs: Vec<Error>) -> Error {
    errs.into_iter().next().unwrap_or_else(|| Error::config("?", "invalid settings"))
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add_env<C: PluginConfig>(
        &mut self,
        name: &'static str,
        summary: &'static str,
        build: impl Fn(C) -> Result<Box<dyn Env>> + Send + Sync + 'static,
    ) {
        self.envs.push(Plugin {
            name,
            summary,
            resolve: resolve::<C>,
            schema: schema_of::<C>,
            saved_defaults: C::saved_defaults,
            contract: Contract { execution: C::EXECUTION, precision: C::PRECISION },
            build: Box::new(move |v| build(parse_config::<C>("env", v).map_err(first)?)),
        });
    }

    pub fn add_representation<C: PluginConfig>(
        &mut self,
        name: &'static str,
        summary: &'static str,
        build: impl Fn(C, &mut ReprContext) -> Result<Box<dyn RepresentationLearner>> + Send + Sync + 'static,
    ) {
        self.reprs.push(Plugin {
            name,
            summary,
            resolve: resolve::<C>,
            schema: schema_of::<C>,
            saved_defaults: C::saved_defaults,
            contract: Contract { execution: C::EXECUTION, precision: C::PRECISION },
            build: Box::new(move |v, ctx| build(parse_config::<C>("representation", v).map_err(first)?, ctx)),
        });
    }

    pub fn add_agent<C: PluginConfig>(
        &mut self,
        name: &'static str,
        summary: &'static str,
        build: impl Fn(C, &mut AgentContext) -> Result<Box<dyn Agent>> + Send + Sync + 'static,
    ) {
        self.agents.push(Plugin {
            name,
            summary,
            resolve: resolve::<C>,
            schema: schema_of::<C>,
            saved_defaults: C::saved_defaults,
            contract: Contract { execution: C::EXECUTION, precision: C::PRECISION },
            build: Box::new(move |v, ctx| build(parse_config::<C>("agent", v).map_err(first)?, ctx)),
        });
    }

    /// (kind, name, summary) of every plugin, in registration order.
    /// A registered plugin's declared contract (empty for an unknown name).
    pub fn contract(&self, kind: Kind, name: &str) -> Contract {
        fn of<B>(ps: &[Plugin<B>], name: &str) -> Contract {
            ps.iter().find(|p| p.name == name).map(|p| p.contract).unwrap_or_default()
        }
        match kind {
            Kind::Env => of(&self.envs, name),
            Kind::Agent => of(&self.agents, name),
            Kind::Representation => of(&self.reprs, name),
        }
    }

    pub fn list(&self) -> Vec<(Kind, &'static str, &'static str)> {
        let mut v: Vec<_> = self.envs.iter().map(|p| (Kind::Env, p.name, p.summary)).collect();
        v.extend(self.agents.iter().map(|p| (Kind::Agent, p.name, p.summary)));
        v.extend(self.reprs.iter().map(|p| (Kind::Representation, p.name, p.summary)));
        v
    }

    pub fn names(&self, kind: Kind) -> Vec<&'static str> {
        match kind {
            Kind::Env => self.envs.iter().map(|p| p.name).collect(),
            Kind::Agent => self.agents.iter().map(|p| p.name).collect(),
            Kind::Representation => self.reprs.iter().map(|p| p.name).collect(),
        }
    }

    fn unknown(&self, kind: Kind, name: &str) -> Error {
        Error::config(
            format!("{}.name", kind.section()),
            format!(
                "unknown {} plugin `{name}`; registered: {}",
                kind.section(),
                self.names(kind).join(", ")
            ),
        )
    }

    /// The named plugin's build-independent parts, whatever its kind.
    fn meta(&self, kind: Kind, name: &str) -> Option<Meta> {
        fn of<B>(ps: &[Plugin<B>], name: &str) -> Option<Meta> {
            ps.iter().find(|p| p.name == name).map(|p| Meta {
                summary: p.summary,
                resolve: p.resolve,
                schema: p.schema,
                saved_defaults: p.saved_defaults,
            })
        }
        match kind {
            Kind::Env => of(&self.envs, name),
            Kind::Agent => of(&self.agents, name),
            Kind::Representation => of(&self.reprs, name),
        }
    }

    /// The plugin's settings with every default filled in, or every problem found.
    /// A plugin's summary and its settings' JSON Schema (type, default and doc of each).
    pub fn settings_schema(&self, kind: Kind, name: &str) -> Result<(&'static str, Value)> {
        self.meta(kind, name).map(|m| (m.summary, (m.schema)())).ok_or_else(|| self.unknown(kind, name))
    }

    /// The plugin's `PluginConfig::saved_defaults` (empty for an unknown name).
    pub fn saved_defaults(&self, kind: Kind, name: &str) -> Vec<(&'static str, Value)> {
        self.meta(kind, name).map_or_else(Vec::new, |m| (m.saved_defaults)())
    }

    pub fn resolve(&self, kind: Kind, name: &str, settings: Value) -> std::result::Result<Value, Vec<Error>> {
        match self.meta(kind, name) {
            Some(m) => (m.resolve)(kind.section(), settings),
            None => Err(vec![self.unknown(kind, name)]),
        }
    }

    pub fn build_env(&self, name: &str, settings: Value) -> Result<Box<dyn Env>> {
        let p = self.envs.iter().find(|p| p.name == name).ok_or_else(|| self.unknown(Kind::Env, name))?;
        (p.build)(settings)
    }

    /// A learner, built knowing the env and the agent's meta period (`agent_settings`'
    /// `meta_period`, the one place c is declared).
    pub fn build_representation(
        &self,
        name: &str,
        settings: Value,
        env: &EnvSpec,
        agent_settings: &Value,
        rng: &mut ChaCha8Rng,
    ) -> Result<Box<dyn RepresentationLearner>> {
        let p = self
            .reprs
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| self.unknown(Kind::Representation, name))?;
        let meta_period = meta_period(agent_settings);
        (p.build)(settings, &mut ReprContext { env, meta_period, rng })
    }

    pub fn build_agent(
        &self,
        name: &str,
        settings: Value,
        env: &EnvSpec,
        repr: &mut dyn RepresentationLearner,
        rng: &mut ChaCha8Rng,
    ) -> Result<Box<dyn Agent>> {
        let p = self.agents.iter().find(|p| p.name == name).ok_or_else(|| self.unknown(Kind::Agent, name))?;
        (p.build)(settings, &mut AgentContext { env, repr, rng })
    }
}

/// The meta period c an agent's settings declare (`meta_period`), if any.
pub fn meta_period(agent_settings: &Value) -> Option<usize> {
    agent_settings.get("meta_period").and_then(|v| v.as_u64()).map(|c| c as usize)
}
