//! One run's resolved config: its plugin sections, train, output, transfer; its directory and what it is called.

#[allow(unused_imports)]
use super::*;

/// A plugin section: its registered name and its settings with every default filled in.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub name: String,
    pub settings: Json,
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

    /// Threads the run trains on: 2 if the agent's or the learner's `parallel` is on.
    pub fn threads(&self) -> usize {
        let parallel = |s: &Section| s.settings.get("parallel").and_then(|v| v.as_bool()).unwrap_or(false);
        if parallel(&self.agent) || parallel(&self.representation) { 2 } else { 1 }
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
            let base = read(s.settings.get("precision"));
            for (key, v) in s.settings.as_object().into_iter().flatten() {
                if is_precision_key(key)
                    && let Some(p) = read(Some(v)).or(base)
                {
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

/// A plugin setting that picks a number format (`precision`, `relabel_precision`, …): what
/// `kernel_paths` reports and `--allow-precision-change` lets differ.
pub fn is_precision_key(key: &str) -> bool {
    key == "precision" || key.ends_with("_precision")
}

/// Sweep keys and their values, for printing.
pub fn describe_overrides(o: &[(String, toml::Value)]) -> String {
    if o.is_empty() {
        return "(no sweep)".into();
    }
    o.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
}
