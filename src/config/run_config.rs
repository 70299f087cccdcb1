//! One run's resolved config: its plugin sections, train, output, transfer; its directory and what it is called.

#[allow(unused_imports)]
use super::*;

/// A plugin section: its registered name, its settings with every default filled in, and what
/// its config declares of them (which settings only change speed, which pick a number format).
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub name: String,
    pub settings: Json,
    pub contract: goalspace_core::Contract,
}

impl Section {
    /// The section as the registry resolves it.
    pub fn new(
        reg: &goalspace_core::Registry,
        kind: goalspace_core::Kind,
        name: &str,
        settings: Json,
    ) -> Self {
        Self { name: name.into(), settings, contract: reg.contract(kind, name) }
    }

    /// The settings less those that only change speed (its declared execution settings).
    pub fn numbers_only(&self) -> Json {
        let mut v = self.settings.clone();
        if let Some(o) = v.as_object_mut() {
            for k in self.contract.execution {
                o.remove(*k);
            }
        }
        v
    }

    /// Each declared execution switch set false: one thread.
    pub fn single_threaded(&mut self) {
        for k in self.contract.execution {
            if let Some(p) = self.settings.get_mut(*k).filter(|p| p.is_boolean()) {
                *p = Json::Bool(false);
            }
        }
    }
}

/// A fully resolved run.
#[derive(Clone, Debug)]
pub struct RunConfig {
    pub env: Section,
    pub agent: Section,
    pub representation: Section,
    /// `[representation] from_run`, `trainable`: f taken from another run (any learner).
    pub transfer: Transfer,
    pub train: TrainConfig,
    pub output: OutputConfig,
    /// The sweep settings that made this run (key path → value), empty outside sweeps.
    pub overrides: Vec<(String, toml::Value)>,
}

/// Start f from another run's checkpoint (`from_run`, a run directory) and hold it fixed
/// (`trainable = false`): the paper's transfer experiment (Appendix "Generalization Capability").
/// Settings of the `[representation]` section that every learner takes; written to config.toml
/// only when set.
#[derive(Clone, Debug, PartialEq)]
pub struct Transfer {
    pub from_run: String,
    pub trainable: bool,
}

impl Default for Transfer {
    fn default() -> Self {
        Self { from_run: String::new(), trainable: true }
    }
}

impl RunConfig {
    /// The resolved manifest as a TOML table (what `check` prints and `config.toml` holds).
    pub fn to_toml(&self) -> toml::Table {
        let mut t = toml::Table::new();
        for (k, s) in [("env", &self.env), ("agent", &self.agent), ("representation", &self.representation)] {
            let mut tab = toml::Table::new();
            tab.insert("name".into(), toml::Value::String(s.name.clone()));
            if let toml::Value::Table(rest) = json_to_toml(&s.settings) {
                tab.extend(rest);
            }
            if k == "representation" && self.transfer != Transfer::default() {
                tab.insert("from_run".into(), toml::Value::String(self.transfer.from_run.clone()));
                tab.insert("trainable".into(), toml::Value::Boolean(self.transfer.trainable));
            }
            t.insert(k.into(), toml::Value::Table(tab));
        }
        t.insert("train".into(), json_to_toml(&serde_json::to_value(&self.train).unwrap()));
        t.insert("output".into(), json_to_toml(&serde_json::to_value(&self.output).unwrap()));
        t
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(&self.to_toml()).expect("resolved manifest prints")
    }

    /// Threads the run trains on: 2 if a declared execution switch of the agent or the learner
    /// is on.
    pub fn threads(&self) -> usize {
        let on = |s: &Section| {
            s.contract.execution.iter().any(|k| s.settings.get(*k).and_then(|v| v.as_bool()).unwrap_or(false))
        };
        if on(&self.agent) || on(&self.representation) { 2 } else { 1 }
    }

    /// The kernel path of every precision setting of the agent and the learner (`agent.precision`
    /// → `f32`, `amx-bf16` or `f32-fallback`; a `relabel_precision` of `"auto"` follows the
    /// agent's): what the numbers of this process come from.
    pub fn kernel_paths(&self) -> std::collections::BTreeMap<String, String> {
        use goalspace_core::nn::Precision;
        let read = |v: Option<&serde_json::Value>| {
            v.and_then(|v| serde_json::from_value::<Precision>(v.clone()).ok())
        };
        let mut out = std::collections::BTreeMap::new();
        for (section, s) in [("agent", &self.agent), ("representation", &self.representation)] {
            // An `"auto"` one follows the first (`precision`).
            let base = s.contract.precision.first().and_then(|k| read(s.settings.get(*k)));
            for key in s.contract.precision {
                if let Some(p) = read(s.settings.get(*key)).or(base) {
                    out.insert(format!("{section}.{key}"), p.kernel_path().to_string());
                }
            }
        }
        out
    }

    /// `dir/experiment/variant/seed-<seed>`.
    pub fn run_dir(&self) -> PathBuf {
        Path::new(&self.output.dir)
            .join(&self.output.experiment)
            .join(&self.output.variant)
            .join(format!("seed-{}", self.train.seed))
    }
}

/// Sweep keys and their values, for printing.
pub fn describe_overrides(o: &[(String, toml::Value)]) -> String {
    if o.is_empty() {
        return "(no sweep)".into();
    }
    o.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
}
