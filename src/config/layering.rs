//! The figment layers: defaults < manifest < GOALSPACE_SECTION__KEY < --set, and where each value came from.

#[allow(unused_imports)]
use super::*;

/// A `--set key.path=value` argument as a figment provider, so errors can name it.
pub(crate) struct SetArg {
    pub(crate) raw: String,
    pub(crate) key: String,
    pub(crate) value: FValue,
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
pub(crate) fn saved_default_sets(reg: &Registry, path: &Path) -> Vec<String> {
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

pub(crate) fn to_fvalue(v: &toml::Value) -> FValue {
    FValue::serialize(v).expect("toml values serialize")
}

pub(crate) const SECTIONS: [&str; 7] =
    ["env", "agent", "representation", "train", "output", "sweep", "slurm"];

/// The `GOALSPACE_<SECTION>__<KEY>` variables as manifest settings. A variable without the `__`
/// separator (`GOALSPACE_FONT`, the figures' font) is not a setting and is left alone; one with
/// it names a section, and an unknown one is refused by name as a manifest's would be.
pub(crate) fn manifest_env() -> Env {
    Env::prefixed("GOALSPACE_").filter(|k| k.as_str().contains("__")).split("__")
}

pub(crate) fn source_of(fig: &Figment, key: &str, file: &str) -> String {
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
pub(crate) fn describe_source(md: &Metadata) -> String {
    match &md.source {
        Some(figment::Source::File(p)) => format!("{} `{}`", md.name, p.display()),
        _ => md.name.to_string(),
    }
}

pub(crate) fn figment_problems(e: figment::Error, file: &str) -> Problems {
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
pub(crate) fn refine_path(path: String, message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field `")
        && let Some(end) = rest.find('`')
        && !path.ends_with(&format!(".{}", &rest[..end]))
    {
        return format!("{path}.{}", &rest[..end]);
    }
    path
}
