//! Experiment manifests: figment layering (built-in defaults < manifest file < `GOALSPACE_*`
//! environment < `--set key.path=value`), validation with errors that name the key path and its
//! source, and `[sweep]` expansion.

pub mod rerun;
pub mod slurm;

use figment::providers::{Env, Format, Toml};
use figment::value::{Dict, Map, Value as FValue};
use figment::{Figment, Metadata, Profile, Provider};
use goalspace_core::registry::parse_config;
use goalspace_core::{Kind, PluginConfig, Registry};
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;
use std::fmt;
use std::path::{Path, PathBuf};

mod sections;
pub use sections::*;
mod run_config;
pub use run_config::*;
mod problems;
pub use problems::*;
mod layering;
pub use layering::*;
mod resolve;
pub use resolve::*;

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
    pub fn slurm(&self) -> Result<crate::config::slurm::SlurmConfig, Problems> {
        let file = self.path.display().to_string();
        let top: Dict = self.figment.extract().map_err(|e| figment_problems(e, &file))?;
        let v = top.get("slurm").map(|v| serde_json::to_value(v).expect("figment values are JSON"));
        parse_config::<crate::config::slurm::SlurmConfig>(
            "slurm",
            v.unwrap_or(Json::Object(Default::default())),
        )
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

#[cfg(test)]
mod tests;
