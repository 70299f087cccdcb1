//! Resolving a manifest's sections against the registry: each plugin's settings parsed, checked and filled with defaults.

#[allow(unused_imports)]
use super::*;

pub(crate) fn default_plugin(kind: Kind) -> Option<&'static str> {
    match kind {
        Kind::Env => None,
        Kind::Agent => Some("hiro"),
        Kind::Representation => Some("xy"),
    }
}

pub(crate) fn resolve(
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
                let contract = registry.contract(kind, &name);
                sections.push(Section { name, settings, contract })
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
pub(crate) fn expand_home(p: &str) -> String {
    match (p.strip_prefix("~/"), std::env::var_os("HOME")) {
        (Some(rest), Some(home)) => Path::new(&home).join(rest).display().to_string(),
        _ => p.to_string(),
    }
}

pub(crate) fn plain(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

pub(crate) fn sanitize(s: &str) -> String {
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
