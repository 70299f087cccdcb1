//! A run directory's saved config against the manifest's: what differs, what is missing (runs saved by older binaries).

#[allow(unused_imports)]
use super::*;

/// A run's saved config.toml resolved again through the registry: settings added to goalspace
/// since it was written take their defaults (it ran with them by construction) and old spellings
/// read as today's (an unset choice once written as "" is "auto"), so it compares with a fresh
/// resolution of the manifest.
pub(crate) fn resolve_saved(reg: &Registry, path: &Path) -> anyhow::Result<toml::Table> {
    let m = crate::config::Manifest::load_saved(reg, path, &[]).map_err(|p| anyhow::anyhow!("{p}"))?;
    Ok(m.runs(reg).map_err(|p| anyhow::anyhow!("{p}"))?.remove(0).to_toml())
}

/// `key: saved → now` for every setting that differs between two resolved configs.
pub(crate) fn table_diffs(prefix: &str, was: &toml::Table, now: &toml::Table, out: &mut Vec<String>) {
    let mut keys: Vec<&String> = was.keys().chain(now.keys()).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match (was.get(k), now.get(k)) {
            (Some(toml::Value::Table(a)), Some(toml::Value::Table(b))) => table_diffs(&path, a, b, out),
            (a, b) if a != b => {
                let show = |v: Option<&toml::Value>| v.map_or("(unset)".to_string(), |v| v.to_string());
                out.push(format!("{path}: saved {} → now {}", show(a), show(b)));
            }
            _ => {}
        }
    }
}

/// Settings `now` has that the saved file does not spell out: added to the code since the run
/// started, so a resume takes their defaults (which may not be what the run did before).
pub(crate) fn missing_keys(prefix: &str, saved: &toml::Table, now: &toml::Table, out: &mut Vec<String>) {
    for (k, v) in now {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match (saved.get(k), v) {
            (None, v) => out.push(format!("{path} = {v}")),
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => missing_keys(&path, a, b, out),
            _ => {}
        }
    }
}

/// The resolved config without `train.steps`, which a resume may raise to train longer.
pub(crate) fn comparable(t: &toml::Table, ignore_precision: bool, cfg: &RunConfig) -> toml::Table {
    let mut t = t.clone();
    let sections = [("agent", &cfg.agent.contract), ("representation", &cfg.representation.contract)];
    if ignore_precision {
        for (section, c) in sections {
            if let Some(toml::Value::Table(s)) = t.get_mut(section) {
                s.retain(|k, _| !c.precision.contains(&k));
            }
        }
    }
    if let Some(toml::Value::Table(tr)) = t.get_mut("train") {
        tr.remove("steps");
    }
    // Where the run lives is not what it is (a moved or copied run directory resumes).
    if let Some(toml::Value::Table(o)) = t.get_mut("output") {
        o.remove("dir");
    }
    // Threading changes no number (tests: det-serial, norl's parallel_changes_no_number).
    for (section, c) in sections {
        if let Some(toml::Value::Table(s)) = t.get_mut(section) {
            for k in c.execution {
                s.remove(*k);
            }
        }
    }
    t
}

/// A run directory's saved config.toml against the configuration asked for now.
pub struct Saved {
    /// The saved config resolved again through the registry.
    pub resolved: toml::Table,
    /// `key: saved → now` for every setting that differs (but train.steps, output.dir and the
    /// thread switches), or None when they agree.
    pub differences: Option<String>,
    /// `key = value` for every setting the saved file does not name (added to goalspace since).
    pub added: Vec<String>,
    /// Settings differ, and the saved file names none of them: the run was made by a goalspace
    /// without them, so they differ by a default changed since, not by the manifest.
    pub differences_unnamed: bool,
}

/// `ignore_precision`: precision settings may differ (`--allow-precision-change`).
pub fn compare_saved(reg: &Registry, cfg: &RunConfig, ignore_precision: bool) -> anyhow::Result<Saved> {
    let path = cfg.run_dir().join("config.toml");
    let resolved = resolve_saved(reg, &path).with_context(|| format!("reading {}", path.display()))?;
    let (was, now) =
        (comparable(&resolved, ignore_precision, cfg), comparable(&cfg.to_toml(), ignore_precision, cfg));
    let mut diffs = Vec::new();
    table_diffs("", &was, &now, &mut diffs);
    let differences = (was != now).then(|| diffs.join(", "));
    let raw: toml::Table = toml::from_str(&std::fs::read_to_string(&path)?)?;
    let mut added = Vec::new();
    missing_keys("", &raw, &now, &mut added);
    // A difference is unnamed where its key (or a table above it) is one of `added`'s.
    let unnamed = |key: &str| {
        added
            .iter()
            .filter_map(|a| a.split_once(" = "))
            .any(|(k, _)| key == k || key.strip_prefix(k).is_some_and(|rest| rest.starts_with('.')))
    };
    let differences_unnamed =
        differences.is_some() && diffs.iter().all(|d| d.split_once(':').is_some_and(|(key, _)| unnamed(key)));
    Ok(Saved { resolved, differences, added, differences_unnamed })
}
