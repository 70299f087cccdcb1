//! Experiment manifests: figment layering (built-in defaults < manifest file < `GOALSPACE_*`
//! environment < `--set key.path=value`), validation with errors that name the key path and its
//! source, and `[sweep]` expansion.

use figment::providers::{Env, Format, Toml};
use figment::value::{Dict, Map, Value as FValue};
use figment::{Figment, Metadata, Profile, Provider};
use goalspace_core::registry::parse_config;
use goalspace_core::{Kind, PluginConfig, Registry};
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;
use std::fmt;
use std::path::{Path, PathBuf};

/// `[train]`: the schedule of a run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Env steps to train for.
    pub steps: u64,
    /// Seed of every random stream of the run (init, env, agent, goals, evaluation).
    pub seed: u64,
    /// Evaluate every this many env steps (and at the end).
    pub eval_every: u64,
    /// Episodes per evaluation goal (reference: 50).
    pub eval_episodes: usize,
    /// Checkpoint every this many env steps; 0 = only at the end.
    pub checkpoint_every: u64,
    /// One metrics row every this many env steps.
    pub log_every: u64,
}

impl PluginConfig for TrainConfig {
    fn validate(&self) -> Vec<(String, String)> {
        [
            ("steps", self.steps >= 1),
            ("eval_every", self.eval_every >= 1),
            ("eval_episodes", self.eval_episodes >= 1),
            ("log_every", self.log_every >= 1),
        ]
        .into_iter()
        .filter(|(_, ok)| !ok)
        .map(|(k, _)| (k.to_string(), "must be ≥ 1".to_string()))
        .chain((self.eval_episodes > 1_000_000).then(|| {
            (
                "eval_episodes".to_string(),
                format!("{} is over 10^6: every episode is a row the run keeps", self.eval_episodes),
            )
        }))
        .collect()
    }
}

impl PluginConfig for OutputConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        if self.dir.is_empty() {
            p.push(("dir".into(), "must not be empty".into()));
        }
        for (k, v) in [("experiment", &self.experiment), ("variant", &self.variant)] {
            if v.contains(['/', '\\']) || v == ".." {
                p.push((k.to_string(), format!("`{v}` must be a plain name, not a path")));
            }
        }
        p.extend(self.rerun.validate());
        p
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 1_000_000,
            seed: 0,
            eval_every: 50_000,
            eval_episodes: 50,
            checkpoint_every: 50_000,
            log_every: 1_000,
        }
    }
}

/// `[output]`: where results go: `dir/experiment/variant/seed-<seed>/`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Results go to dir/experiment/variant/seed-<seed>/ (`~/` is the home directory).
    pub dir: String,
    /// Empty = the manifest's file stem.
    pub experiment: String,
    /// Empty = `default`, or the sweep's settings for a sweep run.
    pub variant: String,
    /// `[output.rerun]`: the live Figure 2.
    pub rerun: crate::train::rerun::RerunConfig,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            dir: "runs".into(),
            experiment: String::new(),
            variant: String::new(),
            rerun: crate::train::rerun::RerunConfig::default(),
        }
    }
}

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

/// One problem: the key path, where its value came from, and what is wrong.
#[derive(Clone, Debug)]
pub struct Problem {
    pub path: String,
    pub source: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {} (from {})", self.path, self.message, self.source)
    }
}

/// Every problem found in a manifest.
#[derive(Debug)]
pub struct Problems(pub Vec<Problem>);

impl fmt::Display for Problems {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "the manifest has {} problem(s):", self.0.len())?;
        for p in &self.0 {
            writeln!(f, "  - {p}")?;
        }
        Ok(())
    }
}
impl std::error::Error for Problems {}

/// A `--set key.path=value` argument as a figment provider, so errors can name it.
struct SetArg {
    raw: String,
    key: String,
    value: FValue,
}

impl Provider for SetArg {
    fn metadata(&self) -> Metadata {
        Metadata::named(format!("--set {}", self.raw))
    }
    fn data(&self) -> Result<Map<Profile, Dict>, figment::Error> {
        let nested = figment::util::nest(&self.key, self.value.clone());
        let dict = nested.into_dict().ok_or_else(|| figment::Error::from("--set needs key.path=value"))?;
        Ok(Profile::Default.collect(dict))
    }
}

/// Parse `key.path=value`; the value is read as TOML (so `3`, `0.5`, `true`, `[1, 2]`, `"s"`), and
/// anything that is not TOML is taken as a string.
pub fn parse_set(raw: &str) -> Result<(String, toml::Value), String> {
    let (k, v) = raw
        .split_once('=')
        .ok_or_else(|| format!("--set {raw}: expected key.path=value, e.g. train.steps=1000"))?;
    let k = k.trim();
    if k.is_empty() || k.split('.').any(|p| p.is_empty()) {
        return Err(format!("--set {raw}: `{k}` is not a key path like train.steps"));
    }
    let v = v.trim();
    let value = toml::from_str::<toml::Table>(&format!("v = {v}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(v.to_string()));
    Ok((k.to_string(), value))
}

/// `--set` entries for `load_saved`: each plugin's saved default the file does not name.
fn saved_default_sets(reg: &Registry, path: &Path) -> Vec<String> {
    let Some(raw) = std::fs::read_to_string(path).ok().and_then(|t| t.parse::<toml::Table>().ok()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for kind in [Kind::Env, Kind::Agent, Kind::Representation] {
        let section = raw.get(kind.section()).and_then(|v| v.as_table());
        let Some(name) = section.and_then(|t| t.get("name")).and_then(|v| v.as_str()) else { continue };
        for (key, value) in reg.saved_defaults(kind, name) {
            if section.is_some_and(|t| t.contains_key(key)) {
                continue;
            }
            if let Ok(v) = toml::Value::try_from(&value) {
                out.push(format!("{}.{key}={v}", kind.section()));
            }
        }
    }
    out
}

fn to_fvalue(v: &toml::Value) -> FValue {
    FValue::serialize(v).expect("toml values serialize")
}

const SECTIONS: [&str; 7] = ["env", "agent", "representation", "train", "output", "sweep", "slurm"];

/// The `GOALSPACE_<SECTION>__<KEY>` variables as manifest settings. A variable without the `__`
/// separator (`GOALSPACE_FONT`, the figures' font) is not a setting and is left alone; one with
/// it names a section, and an unknown one is refused by name as a manifest's would be.
fn manifest_env() -> Env {
    Env::prefixed("GOALSPACE_").filter(|k| k.as_str().contains("__")).split("__")
}

/// A manifest as read, before sweep expansion.
pub struct Manifest {
    pub path: PathBuf,
    figment: Figment,
    /// One grid per `[sweep]` table (`[[sweep]]` gives several, run one after another).
    sweep: Vec<Vec<(String, Vec<toml::Value>)>>,
}

impl Manifest {
    /// A run's saved config.toml: a key that a plugin's `PluginConfig::saved_defaults` names and
    /// the file lacks reads as the value the run ran with, not as today's default (a saved
    /// config names every setting its binary had, so the key came later). `sets` apply after.
    pub fn load_saved(reg: &Registry, path: &Path, sets: &[String]) -> Result<Manifest, Problems> {
        let mut all = saved_default_sets(reg, path);
        all.extend_from_slice(sets);
        Manifest::load(path, &all)
    }

    /// `load`, or `load_saved` where the manifest is a run's own config.toml (a run directory's:
    /// provenance.json beside it), as `goalspace run RUN/config.toml --resume` gives it.
    pub fn load_any(reg: &Registry, path: &Path, sets: &[String]) -> Result<Manifest, Problems> {
        let is_run = path.file_name().is_some_and(|n| n == "config.toml")
            && path.parent().is_some_and(|d| d.join("provenance.json").is_file());
        if is_run { Manifest::load_saved(reg, path, sets) } else { Manifest::load(path, sets) }
    }

    /// Layer the manifest file, the `GOALSPACE_*` environment and `--set` arguments.
    pub fn load(path: &Path, sets: &[String]) -> Result<Manifest, Problems> {
        let file = path.display().to_string();
        let one = |path: &str, message: String| {
            Problems(vec![Problem { path: path.into(), source: file.clone(), message }])
        };
        if !path.is_file() {
            return Err(one("-", format!("manifest file `{file}` does not exist or is not a file")));
        }
        let mut figment = Figment::new().merge(Toml::file_exact(path)).merge(manifest_env());
        for raw in sets {
            let (key, value) = parse_set(raw).map_err(|m| {
                Problems(vec![Problem { path: raw.clone(), source: "command line".into(), message: m }])
            })?;
            figment = figment.merge(SetArg { raw: raw.clone(), key, value: to_fvalue(&value) });
        }
        let top: Dict = figment.extract().map_err(|e| figment_problems(e, &file))?;
        let mut problems = Vec::new();
        for k in top.keys() {
            if !SECTIONS.contains(&k.as_str()) {
                problems.push(Problem {
                    path: k.clone(),
                    source: source_of(&figment, k, &file),
                    message: format!("unknown section; allowed: {}", SECTIONS.join(", ")),
                });
            }
        }
        let mut sweep = Vec::new();
        // One grid from one sweep table; `at` is its key path for messages ("sweep", "sweep[1]").
        let grid = |d: &Dict, at: &str, problems: &mut Vec<Problem>| {
            let mut sweep: Vec<(String, Vec<toml::Value>)> = Vec::new();
            // `"train.seed" = [..]` in a file is one quoted key; `--set sweep.train.seed=[..]`
            // and GOALSPACE_SWEEP__… arrive as nested tables. Flatten those to key paths;
            // they win over the file's entry for the same path.
            let mut flat: Vec<(String, figment::value::Value)> = Vec::new();
            fn nested(
                prefix: &str,
                v: &figment::value::Value,
                out: &mut Vec<(String, figment::value::Value)>,
            ) {
                match v.as_dict() {
                    Some(d) => {
                        for (k, v) in d {
                            nested(&format!("{prefix}.{k}"), v, out);
                        }
                    }
                    None => out.push((prefix.to_string(), v.clone())),
                }
            }
            let mut from_nested = Vec::new();
            for (k, v) in d {
                if v.as_dict().is_some() {
                    nested(k, v, &mut from_nested);
                } else {
                    flat.push((k.clone(), v.clone()));
                }
            }
            for (k, v) in from_nested {
                flat.retain(|(f, _)| f != &k);
                flat.push((k, v));
            }
            for (k, v) in &flat {
                let key = format!("{at}.{k}");
                let src = source_of(&figment, &key, &file);
                let vals: Option<Vec<toml::Value>> = v
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.deserialize::<toml::Value>().ok()).collect());
                match vals {
                    Some(vs) if !vs.is_empty() => {
                        if k == "sweep" || !SECTIONS[..5].contains(&k.split('.').next().unwrap_or("")) {
                            problems.push(Problem {
                                        path: key,
                                        source: src,
                                        message: "a sweep key must be a quoted key path into env, agent, representation, train or output, e.g. \"train.seed\" = [0, 1, 2]".into(),
                                    });
                        } else {
                            sweep.push((k.clone(), vs));
                        }
                    }
                    _ => problems.push(Problem {
                        path: key,
                        source: src,
                        message: "must be a non-empty list of values".into(),
                    }),
                }
            }

            sweep
        };
        match top.get("sweep") {
            None => {}
            Some(s) if s.as_dict().is_some() => {
                let g = grid(s.as_dict().unwrap(), "sweep", &mut problems);
                sweep.push(g);
            }
            Some(s)
                if s.as_array().is_some_and(|a| !a.is_empty() && a.iter().all(|t| t.as_dict().is_some())) =>
            {
                for (i, t) in s.as_array().unwrap().iter().enumerate() {
                    let g = grid(t.as_dict().unwrap(), &format!("sweep[{i}]"), &mut problems);
                    sweep.push(g);
                }
            }
            Some(_) => problems.push(Problem {
                path: "sweep".into(),
                source: source_of(&figment, "sweep", &file),
                message: "must be a table of key path = [values], or an array of such tables ([[sweep]])"
                    .into(),
            }),
        }
        if !problems.is_empty() {
            return Err(Problems(problems));
        }
        Ok(Manifest { path: path.to_path_buf(), figment, sweep })
    }

    /// Every run of the manifest: one without a sweep, the cartesian product of the sweep's lists
    /// with one.
    pub fn runs(&self, registry: &Registry) -> Result<Vec<RunConfig>, Problems> {
        let mut combos: Vec<Vec<(String, toml::Value)>> = Vec::new();
        let no_grid = vec![vec![]];
        for grid in if self.sweep.is_empty() { &no_grid } else { &self.sweep } {
            let mut g: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
            for (k, vals) in grid {
                g = g
                    .into_iter()
                    .flat_map(|c| {
                        vals.iter().map(move |v| {
                            let mut c = c.clone();
                            c.push((k.clone(), v.clone()));
                            c
                        })
                    })
                    .collect();
            }
            combos.extend(g);
        }
        let mut out = Vec::new();
        let mut problems = Vec::new();
        for combo in combos {
            let mut fig = self.figment.clone();
            for (k, v) in &combo {
                fig = fig.merge(SetArg {
                    raw: format!("{k}={v} ([sweep])"),
                    key: k.clone(),
                    value: to_fvalue(v),
                });
            }
            match resolve(&fig, &self.path, registry, combo) {
                Ok(r) => out.push(r),
                Err(p) => {
                    for x in p.0 {
                        if !problems.iter().any(|q: &Problem| q.path == x.path && q.message == x.message) {
                            problems.push(x);
                        }
                    }
                }
            }
        }
        if problems.is_empty() { Ok(out) } else { Err(Problems(problems)) }
    }

    pub fn is_sweep(&self) -> bool {
        !self.sweep.is_empty()
    }

    /// The `[slurm]` section (with `--set slurm.KEY=…` and `GOALSPACE_SLURM__…` layered in),
    /// checked: every problem named with its key and where it came from.
    pub fn slurm(&self) -> Result<crate::sweep::slurm::SlurmConfig, Problems> {
        let file = self.path.display().to_string();
        let top: Dict = self.figment.extract().map_err(|e| figment_problems(e, &file))?;
        let v = top.get("slurm").map(|v| serde_json::to_value(v).expect("figment values are JSON"));
        parse_config::<crate::sweep::slurm::SlurmConfig>("slurm", v.unwrap_or(Json::Object(Default::default())))
            .map_err(|errs| {
                Problems(
                    errs.into_iter()
                        .map(|e| {
                            let (path, message) = match e {
                                goalspace_core::Error::Config { path, message } => (path, message),
                                other => ("slurm".into(), other.to_string()),
                            };
                            let path = refine_path(path, &message);
                            Problem { source: source_of(&self.figment, &path, &file), path, message }
                        })
                        .collect(),
                )
            })
    }
}

fn source_of(fig: &Figment, key: &str, file: &str) -> String {
    // The value's own provider if it has one, else the nearest parent's, else the file.
    let mut k = key.to_string();
    loop {
        if let Some(md) = fig.find_metadata(&k) {
            return describe_source(md);
        }
        match k.rfind('.') {
            Some(i) => k.truncate(i),
            None => return format!("TOML file `{file}`"),
        }
    }
}

/// "TOML file `path`", "`GOALSPACE_` environment variable(s)", "--set k=v".
fn describe_source(md: &Metadata) -> String {
    match &md.source {
        Some(figment::Source::File(p)) => format!("{} `{}`", md.name, p.display()),
        _ => md.name.to_string(),
    }
}

fn figment_problems(e: figment::Error, file: &str) -> Problems {
    Problems(
        e.into_iter()
            .map(|e| Problem {
                path: if e.path.is_empty() { "-".into() } else { e.path.join(".") },
                source: e.metadata.as_ref().map(describe_source).unwrap_or_else(|| file.into()),
                message: e.kind.to_string(),
            })
            .collect(),
    )
}

/// `unknown field `x`` errors carry the parent's path: add the field so the path names the key.
fn refine_path(path: String, message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field `")
        && let Some(end) = rest.find('`')
        && !path.ends_with(&format!(".{}", &rest[..end]))
    {
        return format!("{path}.{}", &rest[..end]);
    }
    path
}

fn default_plugin(kind: Kind) -> Option<&'static str> {
    match kind {
        Kind::Env => None,
        Kind::Agent => Some("hiro"),
        Kind::Representation => Some("xy"),
    }
}

fn resolve(
    fig: &Figment,
    path: &Path,
    registry: &Registry,
    overrides: Vec<(String, toml::Value)>,
) -> Result<RunConfig, Problems> {
    let file = path.display().to_string();
    let top: Dict = fig.extract().map_err(|e| figment_problems(e, &file))?;
    let mut problems = Vec::new();
    let mut push = |path: String, message: String| {
        let path = refine_path(path, &message);
        let source = source_of(fig, &path, &file);
        problems.push(Problem { path, source, message });
    };
    let mut sections = Vec::new();
    let mut transfer = Transfer::default();
    let mut agent_settings: Option<Json> = None;
    for kind in [Kind::Env, Kind::Agent, Kind::Representation] {
        let s = kind.section();
        let mut table: serde_json::Map<String, Json> = match top.get(s) {
            None => serde_json::Map::new(),
            Some(v) => match serde_json::to_value(v) {
                Ok(Json::Object(m)) => m,
                _ => {
                    push(s.into(), "must be a table".into());
                    continue;
                }
            },
        };
        if kind == Kind::Representation {
            // The meta period is declared once, by the agent; a learner's own `meta_period` (as
            // config.toml files of norl, cpc and e2c runs once held it) is read only to check
            // that it agrees.
            if let Some(v) = table.remove("meta_period") {
                let agent_c = agent_settings.as_ref().and_then(goalspace_core::registry::meta_period);
                if agent_c.is_some() && v.as_u64().map(|c| c as usize) != agent_c {
                    push(
                        "representation.meta_period".into(),
                        format!(
                            "is {v} but agent.meta_period is {}: the meta period is the agent's alone (the \
                             learner takes it from there); remove it from [representation]",
                            agent_c.unwrap_or(0)
                        ),
                    );
                }
            }
            match table.remove("from_run") {
                None => {}
                Some(Json::String(d)) => transfer.from_run = expand_home(&d),
                Some(other) => push(
                    "representation.from_run".into(),
                    format!("must be a run directory (a string), got {other}"),
                ),
            }
            match table.remove("trainable") {
                None => {}
                Some(Json::Bool(b)) => transfer.trainable = b,
                Some(other) => {
                    push("representation.trainable".into(), format!("must be true or false, got {other}"))
                }
            }
        }
        let name = match table.remove("name") {
            Some(Json::String(n)) => n,
            Some(other) => {
                push(format!("{s}.name"), format!("must be a string, got {other}"));
                continue;
            }
            None => match default_plugin(kind) {
                Some(n) => n.to_string(),
                None => {
                    push(
                        format!("{s}.name"),
                        format!("missing; registered: {}", registry.names(kind).join(", ")),
                    );
                    continue;
                }
            },
        };
        match registry.resolve(kind, &name, Json::Object(table)) {
            Ok(settings) => {
                if kind == Kind::Agent {
                    agent_settings = Some(settings.clone());
                }
                sections.push(Section { name, settings })
            }
            Err(errs) => {
                for e in errs {
                    match e {
                        goalspace_core::Error::Config { path, message } => push(path, message),
                        other => push(s.into(), other.to_string()),
                    }
                }
            }
        }
    }
    // [train] and [output] go through the same typed parsing as the plugin sections.
    let section = |key: &str| -> Json {
        top.get(key)
            .map(|v| serde_json::to_value(v).expect("figment values are JSON"))
            .unwrap_or(Json::Object(Default::default()))
    };
    let (train_v, output_v) = (section("train"), section("output"));
    let mut typed = |errs: Vec<goalspace_core::Error>| {
        for e in errs {
            match e {
                goalspace_core::Error::Config { path, message } => push(path, message),
                other => push("-".into(), other.to_string()),
            }
        }
    };
    let train = parse_config::<TrainConfig>("train", train_v).map_err(&mut typed).ok();
    let output = parse_config::<OutputConfig>("output", output_v).map_err(&mut typed).ok();
    if !problems.is_empty() {
        return Err(Problems(problems));
    }
    let (env, agent, representation) = {
        let mut it = sections.into_iter();
        (it.next().unwrap(), it.next().unwrap(), it.next().unwrap())
    };
    let mut output = output.unwrap();
    if output.experiment.is_empty() {
        output.experiment =
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or("experiment".into());
    }
    output.dir = expand_home(&output.dir);
    if output.variant.is_empty() {
        // The seed has its own directory level, and how long a run trains is not what it is (a
        // run resumed with more steps keeps its directory).
        let parts: Vec<String> = overrides
            .iter()
            .filter(|(k, _)| k != "train.seed" && k != "train.steps")
            .map(|(k, v)| format!("{k}={}", plain(v)))
            .collect();
        output.variant = if parts.is_empty() { "default".into() } else { sanitize(&parts.join(",")) };
    }
    Ok(RunConfig { env, agent, representation, transfer, train: train.unwrap(), output, overrides })
}

/// `~/…` is the user's home (campaign outputs and the runs a transfer reads live outside any
/// checkout).
fn expand_home(p: &str) -> String {
    match (p.strip_prefix("~/"), std::env::var_os("HOME")) {
        (Some(rest), Some(home)) => Path::new(&home).join(rest).display().to_string(),
        _ => p.to_string(),
    }
}

fn plain(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn sanitize(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || "=,._-".contains(c) { c } else { '_' }).collect()
}

/// JSON → TOML as the resolved manifest prints it, f32 settings at their shortest (0.1, not 0.10000000149011612).
pub fn json_to_toml(v: &Json) -> toml::Value {
    match v {
        Json::Null => toml::Value::String(String::new()),
        Json::Bool(b) => toml::Value::Boolean(*b),
        Json::Number(n) => {
            if let Some(i) = n.as_i64() {
                toml::Value::Integer(i)
            } else if let Some(u) = n.as_u64() {
                toml::Value::Integer(u as i64)
            } else {
                let f = n.as_f64().unwrap_or(f64::NAN);
                let short = (f as f32) as f64 == f;
                toml::Value::Float(if short { format!("{}", f as f32).parse().unwrap_or(f) } else { f })
            }
        }
        Json::String(s) => toml::Value::String(s.clone()),
        Json::Array(a) => toml::Value::Array(a.iter().map(json_to_toml).collect()),
        // TOML has no null: an unset optional setting is left out (it reads back as unset).
        Json::Object(o) => toml::Value::Table(
            o.iter().filter(|(_, v)| !v.is_null()).map(|(k, v)| (k.clone(), json_to_toml(v))).collect(),
        ),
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
