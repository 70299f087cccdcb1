//! Finding an experiment's runs and reading what each was: its scoring, headline goal, commits, kernel path.

use goalspace_analysis::aggregate::{self, RunMeta};
use std::path::{Path, PathBuf};

/// What a run's config says about how it was scored (written on the figure).
#[derive(Clone, Debug, Default)]
pub(crate) struct Scoring {
    pub(crate) rule: String,
    pub(crate) threshold: f64,
    pub(crate) scale: Option<f64>,
    /// `train.steps`: how far the run is meant to go.
    pub(crate) steps: Option<u64>,
}

pub(crate) fn find_runs(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    if dir.join("config.toml").is_file() {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        let hidden = p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if p.is_dir() && !hidden {
            find_runs(&p, out)?;
        }
    }
    Ok(())
}

/// The headline goal's label (as the eval table writes goals) of the env a run's config.toml
/// builds, or why it cannot be had.
pub(crate) fn headline_of(reg: &goalspace_core::Registry, dir: &Path) -> Result<String, String> {
    spec_of(reg, dir)?.task.headline().map(super::goal_label).ok_or("the env has no evaluation goal".into())
}

thread_local! {
    /// Env specs by their `[env]` table: an experiment's runs share a few.
    static SPECS: std::cell::RefCell<std::collections::HashMap<String, goalspace_core::EnvSpec>> =
        std::cell::RefCell::new(Default::default());
}

/// The spec of the env a run's config.toml builds (once per distinct `[env]` on this thread):
/// what the run is scored by (success rule and threshold, Images, the maze's cell size).
pub(crate) fn spec_of(reg: &goalspace_core::Registry, dir: &Path) -> Result<goalspace_core::EnvSpec, String> {
    let text = std::fs::read_to_string(dir.join("config.toml")).map_err(|e| format!("config.toml: {e}"))?;
    let t: toml::Table = text.parse().map_err(|e| format!("config.toml does not parse: {e}"))?;
    let mut env = t.get("env").and_then(|v| v.as_table()).cloned().ok_or("config.toml has no [env]")?;
    let key = toml::to_string(&env).unwrap_or_default();
    if let Some(s) = SPECS.with(|c| c.borrow().get(&key).cloned()) {
        return Ok(s);
    }
    let name =
        env.remove("name").and_then(|v| v.as_str().map(String::from)).ok_or("config.toml lacks env.name")?;
    let settings = serde_json::to_value(&env).map_err(|e| e.to_string())?;
    let spec = reg.build_env(&name, settings).map_err(|e| e.to_string())?.spec().clone();
    SPECS.with(|c| c.borrow_mut().insert(key, spec.clone()));
    Ok(spec)
}

/// The commits that trained a run: provenance.json's segments, else the eval table's `commit`
/// column; runs from before provenance say so.
pub(crate) fn commits_of(dir: &Path) -> Vec<String> {
    let from_prov = crate::rundir::provenance::Provenance::read(dir).map(|p| p.commits()).unwrap_or_default();
    if !from_prov.is_empty() {
        return from_prov;
    }
    let from_table = goalspace_analysis::read_parquet(&dir.join("eval.parquet")).ok().and_then(|df| {
        let c = df.column("commit").ok()?.str().ok()?.clone();
        let mut v: Vec<String> = c.iter().flatten().map(String::from).collect();
        v.sort();
        v.dedup();
        Some(v)
    });
    from_table.filter(|v| !v.is_empty()).unwrap_or_else(|| vec!["unknown (no provenance)".into()])
}

/// The matmul kernel paths a run was trained on (`avx512`, `avx2`, …; several if it moved), from
/// its provenance: the same seed on another path gives other numbers from the first update on.
pub(crate) fn kernels_of(dir: &Path) -> String {
    let segs = crate::rundir::provenance::Provenance::read(dir).map(|p| p.segments).unwrap_or_default();
    let mut k: Vec<&str> = segs.iter().map(|s| s.kernel.as_str()).collect();
    k.dedup();
    if k.is_empty() { "unknown".into() } else { k.join("+") }
}

/// The variant a run is compared under: its `output.variant` less what names the env and the
/// method, which have their own columns. That is the sweep's `env.name=`, `env.images=` and
/// `representation.name=` keys, and a hand-named variant's leading `<method>_` (`norl_wrapped`
/// and `xy_wrapped` are one variant of two methods: their directories must differ, their
/// comparison must pair).
pub(crate) fn variant_label(variant: &str, representation: &str) -> String {
    let rest: Vec<&str> = variant
        .split(',')
        .filter(|p| !["env.name=", "env.images=", "representation.name="].iter().any(|k| p.starts_with(k)))
        .map(|p| p.strip_prefix(representation).and_then(|r| r.strip_prefix('_')).unwrap_or(p))
        .filter(|p| !p.is_empty() && *p != representation)
        .collect();
    if rest.is_empty() { "default".to_string() } else { rest.join(",") }
}

pub(crate) fn meta_of(reg: &goalspace_core::Registry, dir: &Path) -> Result<(RunMeta, Scoring), String> {
    let text = std::fs::read_to_string(dir.join("config.toml")).map_err(|e| format!("config.toml: {e}"))?;
    let t: toml::Table = text.parse().map_err(|e| format!("config.toml does not parse: {e}"))?;
    let get = |sec: &str, key: &str| t.get(sec).and_then(|s| s.get(key)).cloned();
    let s = |sec: &str, key: &str| {
        get(sec, key)
            .and_then(|v| v.as_str().map(String::from))
            .ok_or(format!("config.toml lacks {sec}.{key}"))
    };
    // What the run is scored by comes from its env's spec, not from setting names.
    let spec = spec_of(reg, dir)?;
    // Images variants are their own envs (their own Figure 3 panels); the sweep keys that name
    // the env and the method are already in those columns, so the variant keeps the rest.
    let env = super::env_label(&s("env", "name")?, spec.images);
    let representation = s("representation", "name")?;
    let variant =
        variant_label(&s("output", "variant").unwrap_or_else(|_| "default".into()), &representation);
    let meta = RunMeta {
        dir: dir.to_path_buf(),
        env,
        representation,
        variant,
        seed: get("train", "seed").and_then(|v| v.as_integer()).ok_or("config.toml lacks train.seed")?,
    };
    let scoring = Scoring {
        rule: match spec.task.success_rule {
            goalspace_core::SuccessRule::Final => "final".into(),
            goalspace_core::SuccessRule::Any => "any".into(),
        },
        threshold: spec.task.success_threshold as f64,
        scale: spec.map.as_ref().map(|m| m.cell as f64),
        steps: get("train", "steps").and_then(|v| v.as_integer()).and_then(|v| u64::try_from(v).ok()),
    };
    Ok((meta, scoring))
}

/// The label of the headline goal of the env a run's config.toml builds, if it can be had.
pub(crate) fn headline_label(reg: &goalspace_core::Registry, dir: &Path) -> Option<String> {
    headline_of(reg, dir).ok()
}

/// A run's last evaluation at its env's headline goal: (goal, step, success); `None` before its
/// first evaluation or where its tables cannot be read.
pub(crate) fn last_headline(reg: &goalspace_core::Registry, dir: &Path) -> Option<(String, u64, f64)> {
    let (meta, _) = meta_of(reg, dir).ok()?;
    if !dir.join("eval.parquet").exists() {
        return None;
    }
    let goal = headline_of(reg, dir).ok()?;
    let df = aggregate::run_success(&meta).ok()?;
    let steps = df.column("step").ok()?.u64().ok()?.clone();
    let goals = df.column("eval_goal").ok()?.str().ok()?.clone();
    let succ = df.column("success").ok()?.f64().ok()?.clone();
    (0..df.height())
        .filter_map(|i| Some((steps.get(i)?, goals.get(i)?, succ.get(i)?)))
        .filter(|(_, g, _)| *g == goal)
        .max_by_key(|(s, _, _)| *s)
        .map(|(s, _, v)| (goal.clone(), s, v))
}
