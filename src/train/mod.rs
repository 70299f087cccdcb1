//! The training/evaluation loop that drives the traits, with checkpoints and result tables.
//!
//! Run directory (docs/design.md): `config.toml` (resolved), `metrics.parquet|csv`,
//! `eval.parquet|csv`, `provenance.json`, `checkpoint/`, and `done`, written last.

pub mod observers;
pub mod preempt;
pub mod rerun;
pub mod rollout;

use crate::config::RunConfig;
use crate::rundir::provenance::{self, Provenance};
use crate::train::rollout::{Actors, Episode, Goal, Rollout, TrainStreams};
use anyhow::{Context, bail};
use goalspace_analysis::{Column, ColumnData, write_table};
use goalspace_core::{
    Agent, Env, MetricSink, Mode, Registry, RepresentationLearner, Rng, SuccessRule, rng_stream,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The plugins of one run, built from the registry.
pub struct Plugins {
    pub env: Box<dyn Env>,
    pub eval_env: Box<dyn Env>,
    pub repr: Box<dyn RepresentationLearner>,
    pub agent: Box<dyn Agent>,
}

/// Build env, representation and agent. Network initialisation draws from its own stream.
pub fn build(reg: &Registry, cfg: &RunConfig) -> anyhow::Result<Plugins> {
    let env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let eval_env = reg.build_env(&cfg.env.name, cfg.env.settings.clone())?;
    let mut init = rng_stream(cfg.train.seed, streams::INIT);
    let repr = reg.build_representation(
        &cfg.representation.name,
        cfg.representation.settings.clone(),
        env.spec(),
        &cfg.agent.settings,
        &mut init,
    )?;
    // A transferred f held fixed; its parameters come from the source run on a fresh start
    // (`transfer_in`) and from the run's own checkpoint after that.
    let mut repr =
        if cfg.transfer.trainable { repr } else { Box::new(goalspace_core::Frozen::new(repr)) as Box<_> };
    let agent =
        reg.build_agent(&cfg.agent.name, cfg.agent.settings.clone(), env.spec(), repr.as_mut(), &mut init)?;
    Ok(Plugins { env, eval_env, repr, agent })
}

/// `[representation] from_run`: f from another run's last checkpoint, refused unless that run
/// trained the same learner with the same settings on an observation of the same layout;
/// `trainable = false` holds it fixed (the paper's transfer experiment).
fn transfer_in(reg: &Registry, cfg: &RunConfig, p: &mut Plugins) -> anyhow::Result<Option<u64>> {
    let spec = p.env.spec().clone();
    let src = Path::new(&cfg.transfer.from_run);
    let what = format!("representation.from_run = {:?}", cfg.transfer.from_run);
    if !src.join("config.toml").is_file() {
        bail!("{what} is not a run directory (no config.toml there)");
    }
    let m = crate::config::Manifest::load_saved(reg, &src.join("config.toml"), &[])
        .map_err(|p| anyhow::anyhow!("{what}: its config.toml: {p}"))?;
    let scfg = m.runs(reg).map_err(|p| anyhow::anyhow!("{what}: its config.toml: {p}"))?.remove(0);
    if scfg.representation.name != cfg.representation.name {
        bail!(
            "{what} trained the representation `{}`; this run names `{}`: they must be the same learner",
            scfg.representation.name,
            cfg.representation.name
        );
    }
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            o.remove("parallel");
        }
        v
    };
    let (a, b) = (strip(&scfg.representation.settings), strip(&cfg.representation.settings));
    if a != b {
        let table = |v: &serde_json::Value| match crate::config::json_to_toml(v) {
            toml::Value::Table(t) => t,
            _ => toml::Table::new(),
        };
        let mut diffs = Vec::new();
        table_diffs("representation", &table(&a), &table(&b), &mut diffs);
        bail!(
            "{what} trained its representation with other settings (saved = that run's): {}",
            diffs.join(", ")
        );
    }
    // The meta period is the agent's, and f's φ was shaped by it (c actions per segment).
    let (sc, c) = (
        goalspace_core::registry::meta_period(&scfg.agent.settings),
        goalspace_core::registry::meta_period(&cfg.agent.settings),
    );
    if sc != c {
        let show = |c: Option<usize>| c.map_or("none".to_string(), |c| c.to_string());
        bail!(
            "{what} trained its representation with agent.meta_period = {}; this run's is {}",
            show(sc),
            show(c)
        );
    }
    let senv = reg.build_env(&scfg.env.name, scfg.env.settings.clone())?;
    let (so, o) = (&senv.spec().obs, &spec.obs);
    if so.dim != o.dim || so.names != o.names || so.mask != o.mask {
        let show = |name: &str, s: &goalspace_core::ObsSpec| {
            let hidden: Vec<&str> =
                s.names.iter().zip(&s.mask).filter(|(_, m)| **m == 0.0).map(|(n, _)| n.as_str()).collect();
            format!(
                "{name} observes {} values ({}…; hidden: {:?})",
                s.dim,
                s.names.iter().take(6).cloned().collect::<Vec<_>>().join(", "),
                hidden
            )
        };
        bail!(
            "{what}: the observation layouts differ, so its f cannot read this env's states: {} but {}",
            show(&format!("its {}", senv.spec().name), so),
            show(&format!("this run's {}", spec.name), o)
        );
    }
    let ck = reading_dir(src);
    let f = ck.join("representation.bin");
    let bytes =
        std::fs::read(&f).with_context(|| format!("{what}: reading its checkpoint {}", f.display()))?;
    p.repr.load(&bytes).with_context(|| format!("{what}: loading {}", f.display()))?;
    // The source may still be training: the step of the checkpoint f came from.
    let meta = std::fs::read_to_string(ck.join("meta.json")).ok();
    Ok(meta.and_then(|m| serde_json::from_str::<serde_json::Value>(&m).ok()).and_then(|m| m["step"].as_u64()))
}

/// FNV-1a of a learner's saved bytes: equal before and after a run ⇔ f did not change.
fn repr_hash(repr: &dyn RepresentationLearner) -> String {
    let mut h = 0xcbf29ce484222325u64;
    for b in repr.save() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// `transfer.json` of a run whose f came from another run: where from, whether it trained, the
/// source's commits and checkpoint step, f's hash as loaded and at every checkpoint since.
fn write_transfer(
    dir: &Path,
    cfg: &RunConfig,
    p: &Plugins,
    step: u64,
    loaded: Option<(String, Option<u64>)>,
) -> anyhow::Result<()> {
    if cfg.transfer.from_run.is_empty() {
        return Ok(());
    }
    let path = dir.join("transfer.json");
    let mut t: serde_json::Value = std::fs::read_to_string(&path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_else(|| serde_json::json!({}));
    let src = Path::new(&cfg.transfer.from_run);
    t["from_run"] =
        serde_json::json!(std::fs::canonicalize(src).unwrap_or(src.to_path_buf()).display().to_string());
    t["trainable"] = serde_json::json!(cfg.transfer.trainable);
    t["source_commits"] = serde_json::json!(Provenance::read(src).map(|p| p.commits()).unwrap_or_default());
    if let Some((h, step)) = loaded {
        t["hash_loaded"] = serde_json::json!(h);
        t["source_step"] = serde_json::json!(step);
    }
    let h = repr_hash(p.repr.as_ref());
    match t.get_mut("hash_at").and_then(|v| v.as_array_mut()) {
        Some(a) => a.push(serde_json::json!({ "step": step, "hash": h })),
        None => t["hash_at"] = serde_json::json!([{ "step": step, "hash": h }]),
    }
    Ok(goalspace_core::fsx::write_bytes_atomic(&path, serde_json::to_string_pretty(&t)?.as_bytes())?)
}

/// Random streams of a run (see `rng_stream`).
pub mod streams {
    pub const INIT: u64 = 1;
    pub const ENV: u64 = 2;
    pub const AGENT: u64 = 3;
    pub const GOALS: u64 = 4;
    pub const FIGURE: u64 = 5;
    /// Evaluation at step s uses stream EVAL + s, so it needs no checkpointed state.
    pub const EVAL: u64 = 1 << 40;
}

/// Running means of named metrics over one logging window.
#[derive(Default, Clone, Serialize, Deserialize)]
pub struct Window {
    entries: Vec<(String, f64, u64)>,
}

impl MetricSink for Window {
    fn record(&mut self, name: &'static str, value: f64) {
        match self.entries.iter_mut().find(|e| e.0 == name) {
            Some(e) => {
                e.1 += value;
                e.2 += 1;
            }
            None => self.entries.push((name.to_string(), value, 1)),
        }
    }
}

impl Window {
    pub fn drain_means(&mut self) -> Vec<(String, f64)> {
        let out = self.entries.iter().filter(|e| e.2 > 0).map(|e| (e.0.clone(), e.1 / e.2 as f64)).collect();
        for e in &mut self.entries {
            e.1 = 0.0;
            e.2 = 0;
        }
        out
    }
}

#[derive(Clone, Serialize, Deserialize)]
pub struct MetricRow {
    pub step: u64,
    pub episode: u64,
    pub values: Vec<(String, f64)>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalRow {
    pub step: u64,
    pub eval_goal: String,
    pub episode: u64,
    pub success: bool,
    pub final_distance: f64,
    pub ret: f64,
}

/// Counters, random streams, the current episode and the result rows: the runner's part of a
/// checkpoint.
#[derive(Clone, Serialize, Deserialize)]
/// (Its serialized form is the checkpoint's `run.bin`: fields keep their order.)
pub struct Progress {
    pub step: u64,
    pub episode: u64,
    pub ep: Episode,
    pub env_rng: Rng,
    pub agent_rng: Rng,
    pub goal_rng: Rng,
    pub ep_return: f64,
    pub window: Window,
    pub metric_rows: Vec<MetricRow>,
    pub eval_rows: Vec<EvalRow>,
}

#[derive(Clone, Copy, Default)]
pub struct RunOptions {
    pub resume: bool,
    pub overwrite: bool,
    pub quiet: bool,
    /// Test hook: abort the process right after the first checkpoint (a crash).
    pub crash_after_checkpoint: bool,
    /// A task of a Slurm array: on the time-limit warning (SIGUSR1) the run requeues its task.
    pub slurm_task: bool,
    /// Resume with other precision settings or another kernel path than the checkpoint's.
    pub allow_precision_change: bool,
}

/// What a finished run reports.
pub struct Outcome {
    pub dir: PathBuf,
    pub eval_rows: Vec<EvalRow>,
    pub skipped: bool,
}

pub fn goal_label(g: &[f32]) -> String {
    let parts: Vec<String> = g.iter().map(|v| format!("{v}")).collect();
    format!("({})", parts.join(","))
}

/// One deterministic episode toward `goal` from a fresh reset of the evaluation env. `visit`
/// sees each observation before the step taken from it. Returns (Σ r_task, final distance,
/// smallest distance).
pub fn eval_episode(
    p: &mut Plugins,
    goal: &[f32],
    rng: &mut Rng,
    visit: &mut dyn FnMut(&[f32]),
) -> anyhow::Result<(f64, f32, f32)> {
    let spec = p.eval_env.spec().clone();
    let mut rollout = Rollout::new(&spec, Mode::Eval);
    let mut ep = Episode::new(&spec);
    let mut a = Actors { env: p.eval_env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
    rollout.begin(&mut a, Goal::Given(goal), rng, &mut ep);
    let (mut ret, mut min_d, mut d) = (0.0f64, f32::INFINITY, spec.task.distance(&ep.obs, &ep.task_goal));
    for _ in 0..spec.episode_len {
        visit(&ep.obs);
        let r = rollout.step(&mut a, rng, &mut ep).context("in an evaluation episode")?.reward;
        ret += r as f64;
        d = -r;
        min_d = min_d.min(d);
    }
    Ok((ret, d, min_d))
}

/// Evaluate deterministic policies: `episodes` per evaluation goal, starting from fresh resets.
pub fn evaluate(p: &mut Plugins, episodes: usize, step: u64, seed: u64) -> anyhow::Result<Vec<EvalRow>> {
    let task = p.eval_env.spec().task.clone();
    let mut rng = rng_stream(seed, streams::EVAL + step);
    let mut rows = Vec::new();
    for goal in &task.eval_goals {
        for e in 0..episodes {
            let (ret, d, min_d) = eval_episode(p, goal, &mut rng, &mut |_| {})?;
            let success = match task.success_rule {
                SuccessRule::Final => d < task.success_threshold,
                SuccessRule::Any => min_d < task.success_threshold,
            };
            rows.push(EvalRow {
                step,
                eval_goal: goal_label(goal),
                episode: e as u64,
                success,
                final_distance: d as f64,
                ret,
            });
        }
    }
    Ok(rows)
}

/// `embedding.png`: one deterministic trajectory per evaluation goal, its x,y over the maze
/// beside its f(s) (the first two dims of f), coloured by time (the paper's Figure 2).
/// One deterministic trajectory per evaluation goal with its embedding (Figure 2's data), from
/// the random stream `stream` (so drawing never touches training's streams).
pub fn figure_trajectories(
    p: &mut Plugins,
    seed: u64,
    stream: u64,
) -> anyhow::Result<Vec<crate::train::rerun::Trajectory>> {
    let spec = p.eval_env.spec().clone();
    let (od, gd) = (spec.obs_dim(), p.repr.goal_dim());
    let mut rng = rng_stream(seed, stream);
    let mut trajs = Vec::new();
    for goal in &spec.task.eval_goals {
        let mut states = Vec::new();
        eval_episode(p, goal, &mut rng, &mut |o| states.extend_from_slice(o))?;
        let n = states.len() / od;
        let mut emb = vec![0.0; n * gd];
        p.repr.encode(&states, n, &mut emb);
        let [ix, iy] = spec.obs.xy;
        trajs.push(crate::train::rerun::Trajectory {
            label: goal_label(goal),
            xy: (0..n).map(|i| (states[i * od + ix], states[i * od + iy])).collect(),
            emb: (0..n).map(|i| emb[i * gd..(i + 1) * gd].to_vec()).collect(),
        });
    }
    Ok(trajs)
}

pub fn write_figure(p: &mut Plugins, dir: &Path, seed: u64) -> anyhow::Result<PathBuf> {
    let spec = p.eval_env.spec().clone();
    let trajs: Vec<crate::report::figure::Trajectory> = figure_trajectories(p, seed, streams::FIGURE)?
        .into_iter()
        .map(|t| crate::report::figure::Trajectory {
            xy: t.xy,
            emb: t.emb.iter().map(|e| (e[0], *e.get(1).unwrap_or(&0.0))).collect(),
        })
        .collect();
    let path = dir.join("embedding.png");
    crate::report::figure::embedding_png(&path, spec.map.as_ref(), &trajs)?;
    Ok(path)
}

/// An env as tables and figures name it: Images variants are their own env (`ant_maze (images)`).
pub fn env_label(name: &str, images: bool) -> String {
    if images { format!("{name} (images)") } else { name.to_string() }
}

/// What a table is, written into it as columns so that a copy out of its run directory still
/// says so: env, representation, the run's variant, the representation's own `variant`
/// setting where it has one, seed, and per row the commit of the binary that produced it.
pub struct Identity {
    env: String,
    representation: String,
    variant: String,
    repr_variant: String,
    seed: u64,
}

impl Identity {
    pub fn of(cfg: &RunConfig) -> Self {
        let images = cfg.env.settings.get("images").and_then(|v| v.as_bool()).unwrap_or(false);
        Self {
            env: env_label(&cfg.env.name, images),
            representation: cfg.representation.name.clone(),
            variant: cfg.output.variant.clone(),
            repr_variant: cfg
                .representation
                .settings
                .get("variant")
                .and_then(|v| v.as_str())
                .unwrap_or("")
                .to_string(),
            seed: cfg.train.seed,
        }
    }

    fn columns(&self, steps: &[u64], prov: &Provenance) -> Vec<Column> {
        let n = steps.len();
        let rep = |v: &str| ColumnData::Str(vec![v.to_string(); n]);
        vec![
            Column::new("env", rep(&self.env)),
            Column::new("representation", rep(&self.representation)),
            Column::new("variant", rep(&self.variant)),
            Column::new("repr_variant", rep(&self.repr_variant)),
            Column::new("seed", ColumnData::U64(vec![self.seed; n])),
            Column::new("commit", ColumnData::Str(steps.iter().map(|s| prov.commit_at(*s)).collect())),
        ]
    }
}

fn write_eval(dir: &Path, rows: &[EvalRow], id: &Identity, prov: &Provenance) -> anyhow::Result<()> {
    let steps: Vec<u64> = rows.iter().map(|r| r.step).collect();
    let mut cols = vec![
        Column::new("step", ColumnData::U64(rows.iter().map(|r| r.step).collect())),
        Column::new("eval_goal", ColumnData::Str(rows.iter().map(|r| r.eval_goal.clone()).collect())),
        Column::new("episode", ColumnData::U64(rows.iter().map(|r| r.episode).collect())),
        Column::new("success", ColumnData::Bool(rows.iter().map(|r| r.success).collect())),
        Column::new("final_distance", ColumnData::F64(rows.iter().map(|r| Some(r.final_distance)).collect())),
        Column::new("return", ColumnData::F64(rows.iter().map(|r| Some(r.ret)).collect())),
    ];
    cols.extend(id.columns(&steps, prov));
    write_table(&dir.join("eval"), cols)
}

fn write_metrics(dir: &Path, rows: &[MetricRow], id: &Identity, prov: &Provenance) -> anyhow::Result<()> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        for (k, _) in &r.values {
            if !names.contains(k) {
                names.push(k.clone());
            }
        }
    }
    names.sort();
    let mut cols = vec![
        Column::new("step", ColumnData::U64(rows.iter().map(|r| r.step).collect())),
        Column::new("episode", ColumnData::U64(rows.iter().map(|r| r.episode).collect())),
    ];
    for n in names {
        let v = rows.iter().map(|r| r.values.iter().find(|(k, _)| *k == n).map(|(_, v)| *v)).collect();
        cols.push(Column::new(n, ColumnData::F64(v)));
    }
    let steps: Vec<u64> = rows.iter().map(|r| r.step).collect();
    cols.extend(id.columns(&steps, prov));
    write_table(&dir.join("metrics"), cols)
}

fn write_checkpoint(
    dir: &Path,
    p: &Plugins,
    prog: &Progress,
    kernel_paths: &std::collections::BTreeMap<String, String>,
) -> anyhow::Result<()> {
    let tmp = dir.join("checkpoint.tmp");
    let fin = dir.join("checkpoint");
    let old = dir.join("checkpoint.old");
    // What a failure keeps: the last complete checkpoint, whose step the error names.
    let kept = || match std::fs::read_to_string(checkpoint_dir(dir).join("meta.json")) {
        Ok(m) => serde_json::from_str::<serde_json::Value>(&m)
            .ok()
            .and_then(|m| m["step"].as_u64())
            .map_or("the previous checkpoint is kept".to_string(), |s| {
                format!("the checkpoint of step {s} is kept")
            }),
        Err(_) => "there is no earlier checkpoint, so the run cannot be resumed".to_string(),
    };
    let written = (|| -> anyhow::Result<()> {
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).with_context(|| format!("removing the stale {}", tmp.display()))?;
        }
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let meta = serde_json::json!({
            "step": prog.step,
            "episode": prog.episode,
            "format": provenance::CHECKPOINT_FORMAT,
            "kernel": provenance::kernel(),
            "precision": kernel_paths,
            "commit": provenance::commit_label(),
        });
        let files: [(&str, Vec<u8>); 5] = [
            ("agent.bin", p.agent.save()),
            ("representation.bin", p.repr.save()),
            ("env.bin", p.env.save_state()),
            ("run.bin", goalspace_core::to_bytes(prog)),
            ("meta.json", serde_json::to_string_pretty(&meta)?.into_bytes()),
        ];
        for (name, bytes) in files {
            let f = tmp.join(name);
            let mut h = std::fs::File::create(&f).with_context(|| format!("creating {}", f.display()))?;
            std::io::Write::write_all(&mut h, &bytes)
                .and_then(|_| h.sync_data())
                .with_context(|| format!("writing {}", f.display()))?;
        }
        Ok(())
    })();
    if let Err(e) = written {
        std::fs::remove_dir_all(&tmp).ok();
        return Err(e.context(format!(
            "writing the checkpoint of {} at step {}: {}; free space and --resume",
            dir.display(),
            prog.step,
            kept()
        )));
    }
    // Swap in: the old checkpoint stays until the new one is complete (a crash in between
    // leaves `checkpoint.old`, which `checkpoint_dir` loads).
    let swap = (|| -> std::io::Result<()> {
        if fin.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old)?;
            }
            std::fs::rename(&fin, &old)?;
        }
        std::fs::rename(&tmp, &fin)?;
        if old.exists() {
            std::fs::remove_dir_all(&old)?;
        }
        Ok(())
    })();
    swap.with_context(|| {
        format!("moving the checkpoint of step {} into place in {}", prog.step, dir.display())
    })
}

/// The checkpoint's precision kernel paths (none named: all f32, written before precision
/// settings existed) against this process's: another path is refused unless `allow`, since the
/// run would go on from other numbers than it was trained with.
fn check_kernel_paths(dir: &Path, cfg: &RunConfig, allow: bool) -> anyhow::Result<()> {
    let meta = checkpoint_dir(dir).join("meta.json");
    let Ok(text) = std::fs::read_to_string(&meta) else { return Ok(()) };
    let saved: std::collections::BTreeMap<String, String> = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v.get("precision").cloned())
        .and_then(|v| serde_json::from_value(v).ok())
        .unwrap_or_default();
    let now = cfg.kernel_paths();
    let differs: Vec<String> = now
        .iter()
        .filter_map(|(k, v)| {
            let was = saved.get(k).map(String::as_str).unwrap_or("f32");
            (was != v).then(|| format!("{k}: {was} → {v}"))
        })
        .collect();
    if differs.is_empty() {
        return Ok(());
    }
    let what = differs.join(", ");
    if allow {
        eprintln!("warning: {} resumes on other kernel paths than its checkpoint's ({what})", dir.display());
        return Ok(());
    }
    bail!(
        "{}: its checkpoint was trained on other kernel paths than this process would resume it on ({what}); \
         the numbers would change mid-run. Resume on a machine with the same path, or pass \
         --allow-precision-change (provenance.json records the paths of each segment)",
        dir.display()
    )
}

/// The run's last complete checkpoint: `checkpoint/`, or `checkpoint.old/` where a crash during
/// the swap left only that one (the one `load_checkpoint` loads).
pub fn checkpoint_dir(dir: &Path) -> PathBuf {
    let ck = dir.join("checkpoint");
    if !ck.join("run.bin").exists() && dir.join("checkpoint.old").join("run.bin").exists() {
        return dir.join("checkpoint.old");
    }
    ck
}

/// Whether the run directory holds a complete checkpoint (`checkpoint/` or `checkpoint.old/`).
pub fn has_checkpoint(dir: &Path) -> bool {
    checkpoint_dir(dir).join("run.bin").exists()
}

/// Where a reading command finds the run's f: its checkpoint, or its snapshot where it has no
/// checkpoint (`goalspace snapshot`); both hold `representation.bin` and `meta.json` (the step).
fn reading_dir(dir: &Path) -> PathBuf {
    crate::rundir::snapshot::snapshot_of(dir).unwrap_or_else(|| checkpoint_dir(dir))
}

pub fn load_checkpoint(dir: &Path, p: &mut Plugins) -> anyhow::Result<Progress> {
    let ck = checkpoint_dir(dir);
    if crate::rundir::snapshot::snapshot_of(dir).is_some() {
        bail!(
            "{} is a snapshot (`goalspace snapshot`: the trained networks without the replay buffers, the \
             agent's optimiser state or the training streams), so it cannot be resumed; resume the run \
             directory it was made from (its snapshot/meta.json names it), or start over with --overwrite",
            dir.display()
        );
    }
    if !ck.join("run.bin").exists() {
        let partial =
            if dir.join("checkpoint.tmp").exists() { " (only a partial checkpoint.tmp)" } else { "" };
        bail!(
            "no checkpoint in {}{partial} (expected {}); start it over with --overwrite",
            dir.display(),
            ck.join("run.bin").display()
        );
    }
    let read = |n: &str| {
        std::fs::read(ck.join(n)).with_context(|| format!("reading checkpoint file {}", ck.join(n).display()))
    };
    // Format and kernel path: another format does not load; another matmul path
    // loads, but the run's bits then differ from what the old path would have given.
    let meta: serde_json::Value = serde_json::from_slice(&read("meta.json")?)
        .with_context(|| format!("{} does not parse", ck.join("meta.json").display()))?;
    let format = meta.get("format").and_then(|v| v.as_u64()).unwrap_or(0);
    if format != provenance::CHECKPOINT_FORMAT {
        bail!(
            "the checkpoint in {} has format {format}; this goalspace ({}) reads format {} (format 1 predates the \
             reference TD3 critic). Finish that run with the binary that wrote it (provenance.json \
             names its commit), or start over with --overwrite",
            ck.display(),
            provenance::commit_label(),
            provenance::CHECKPOINT_FORMAT
        );
    }
    if let Some(k) = meta.get("kernel").and_then(|v| v.as_str())
        && k != provenance::kernel()
    {
        eprintln!(
            "warning: the checkpoint in {} was written on the {k} matmul path and resumes on {}: the numbers \
             from here on will not match bit for bit what the {k} path gives (provenance.json records both)",
            ck.display(),
            provenance::kernel()
        );
    }
    p.agent.load(&read("agent.bin")?)?;
    p.repr.load(&read("representation.bin")?)?;
    p.env.load_state(&read("env.bin")?)?;
    Ok(goalspace_core::from_bytes(&read("run.bin")?, "run progress")?)
}

/// A finished or interrupted run, rebuilt from its `config.toml` with its last checkpoint loaded
/// (for `repr score`, `repr fit --from`, `perturb`, `render --from`).
pub fn open_run(reg: &Registry, run: &Path) -> anyhow::Result<(RunConfig, Plugins)> {
    open_run_at(reg, run).map(|(cfg, p, _)| (cfg, p))
}

/// `open_run`, with the step of the checkpoint it loaded.
pub fn open_run_at(reg: &Registry, run: &Path) -> anyhow::Result<(RunConfig, Plugins, u64)> {
    open_run_with(reg, run, &[])
}

/// `open_run_at` with `--set`-style changes to the run's saved settings (`trace --set env.…`:
/// the same policy in a changed env).
pub fn open_run_with(
    reg: &Registry,
    run: &Path,
    sets: &[String],
) -> anyhow::Result<(RunConfig, Plugins, u64)> {
    let cfg_path = run.join("config.toml");
    if !cfg_path.exists() {
        bail!("{} is not a run directory (no config.toml)", run.display());
    }
    let m = crate::config::Manifest::load_saved(reg, &cfg_path, sets)
        .map_err(|p| anyhow::anyhow!("{}: {p}", cfg_path.display()))?;
    let cfg = m.runs(reg).map_err(|p| anyhow::anyhow!("{}: {p}", cfg_path.display()))?.remove(0);
    let mut p = build(reg, &cfg)?;
    if let Some(snap) = crate::rundir::snapshot::snapshot_of(run) {
        let step = load_snapshot(&snap, &mut p)
            .with_context(|| format!("loading the snapshot {}", snap.display()))?;
        return Ok((cfg, p, step));
    }
    let progress = load_checkpoint(run, &mut p)
        .with_context(|| format!("loading the checkpoint of {}", run.display()))?;
    Ok((cfg, p, progress.step))
}

/// A snapshot's networks into freshly built plugins; its step.
fn load_snapshot(snap: &Path, p: &mut Plugins) -> anyhow::Result<u64> {
    let read =
        |n: &str| std::fs::read(snap.join(n)).with_context(|| format!("reading {}", snap.join(n).display()));
    let meta: serde_json::Value = serde_json::from_slice(&read("meta.json")?)
        .with_context(|| format!("{} does not parse", snap.join("meta.json").display()))?;
    let format = meta.get("snapshot_format").and_then(|v| v.as_u64()).unwrap_or(0);
    if format != crate::rundir::snapshot::FORMAT {
        bail!(
            "{} has snapshot format {format}; this goalspace ({}) reads format {}",
            snap.display(),
            provenance::commit_label(),
            crate::rundir::snapshot::FORMAT
        );
    }
    p.agent.load_snapshot(&read("agent.bin")?)?;
    p.repr.load(&read("representation.bin")?)?;
    meta.get("step")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: no step", snap.join("meta.json").display()))
}

/// A run's saved config.toml resolved again through the registry: settings added to goalspace
/// since it was written take their defaults (it ran with them by construction) and old spellings
/// read as today's (an unset choice once written as "" is "auto"), so it compares with a fresh
/// resolution of the manifest.
fn resolve_saved(reg: &Registry, path: &Path) -> anyhow::Result<toml::Table> {
    let m = crate::config::Manifest::load_saved(reg, path, &[]).map_err(|p| anyhow::anyhow!("{p}"))?;
    Ok(m.runs(reg).map_err(|p| anyhow::anyhow!("{p}"))?.remove(0).to_toml())
}

/// `key: saved → now` for every setting that differs between two resolved configs.
fn table_diffs(prefix: &str, was: &toml::Table, now: &toml::Table, out: &mut Vec<String>) {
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
fn missing_keys(prefix: &str, saved: &toml::Table, now: &toml::Table, out: &mut Vec<String>) {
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
fn comparable(t: &toml::Table, ignore_precision: bool) -> toml::Table {
    let mut t = t.clone();
    if ignore_precision {
        for section in ["agent", "representation"] {
            if let Some(toml::Value::Table(s)) = t.get_mut(section) {
                s.retain(|k, _| !crate::config::is_precision_key(k));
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
    for section in ["agent", "representation"] {
        if let Some(toml::Value::Table(s)) = t.get_mut(section) {
            s.remove("parallel");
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
    let (was, now) = (comparable(&resolved, ignore_precision), comparable(&cfg.to_toml(), ignore_precision));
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

/// Run (or resume) one configuration to completion.
pub fn run(reg: &Registry, cfg: &RunConfig, opts: RunOptions) -> anyhow::Result<Outcome> {
    let dir = cfg.run_dir();
    let config_path = dir.join("config.toml");
    let resolved = cfg.to_toml_string();
    let mut p = build(reg, cfg)?;
    // One writer per run directory: a second process (another sweep, a second terminal) is
    // refused instead of interleaving checkpoints. The lock sits beside the directory, which
    // --overwrite may delete; the OS drops it when this process ends, however it ends.
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let lock_path = dir.with_extension("lock");
    let lock =
        std::fs::File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    if lock.try_lock().is_err() {
        bail!("{} is in use by another goalspace process (lock {})", dir.display(), lock_path.display());
    }
    if dir.join("done").exists() && !opts.overwrite {
        // A finished run is the answer only to the settings that made it: any other
        // setting is refused by name, and more steps need --resume.
        let saved = compare_saved(reg, cfg, false)?;
        if let Some(diffs) = &saved.differences {
            // A default changed since the run's binary: the saved values, set, take it as it is.
            let older = if saved.differences_unnamed {
                "; it was made by a goalspace without these settings (its config.toml does not name them): \
                 --set them to the saved values to take it as it is"
            } else {
                ""
            };
            bail!(
                "{} is a finished run made by other settings than this manifest resolves to: {diffs}{older}; \
                 its result is kept: give this run another output.variant, or use --overwrite to replace it",
                dir.display()
            );
        }
        let saved_steps =
            saved.resolved.get("train").and_then(|t| t.get("steps")).and_then(|s| s.as_integer());
        if saved_steps == Some(cfg.train.steps as i64) {
            // Settings added to goalspace since the run finished compare as their defaults,
            // which the run's binary may not have had: say so (provenance.json names it).
            if !saved.added.is_empty() {
                eprintln!(
                    "warning: {} was made by a goalspace without {} (its config.toml does not name {}); \
                     the result shown is that run's — see its provenance.json, or --overwrite to redo it",
                    dir.display(),
                    if saved.added.len() == 1 { "this setting" } else { "these settings" },
                    saved.added.join(", ")
                );
            }
            let rows = read_eval_rows(&dir).unwrap_or_default();
            return Ok(Outcome { dir, eval_rows: rows, skipped: true });
        }
        if !opts.resume {
            bail!(
                "{} finished at train.steps = {}; this manifest asks for {}: use --resume to train it on \
                 from its checkpoint, or --overwrite to start over",
                dir.display(),
                saved_steps.map_or("?".into(), |s| s.to_string()),
                cfg.train.steps
            );
        }
    }
    // A run that starts again is neither preempted nor failed any more.
    for marker in ["preempted", "failed"] {
        std::fs::remove_file(dir.join(marker)).ok();
    }
    let prog = if opts.resume && config_path.exists() {
        let saved = compare_saved(reg, cfg, opts.allow_precision_change)?;
        if let Some(diffs) = &saved.differences {
            bail!(
                "{} was made by other settings than this manifest resolves to (only train.steps may change on --resume): {diffs}; \
                 compare it with `goalspace check`, or use --overwrite to start over",
                config_path.display()
            );
        }
        if !saved.added.is_empty() {
            eprintln!(
                "warning: {} does not name {} (settings added since the run started); resuming with {}",
                config_path.display(),
                if saved.added.len() == 1 { "this setting" } else { "these settings" },
                saved.added.join(", ")
            );
        }
        check_kernel_paths(&dir, cfg, opts.allow_precision_change)?;
        let prog = load_checkpoint(&dir, &mut p).context("--resume needs a complete checkpoint")?;
        std::fs::remove_file(dir.join("done")).ok();
        goalspace_core::fsx::write_bytes_atomic(&config_path, resolved.as_bytes())?;
        prog
    } else {
        // The source's f first: a refused transfer leaves the run directory as it was.
        let source_step =
            if cfg.transfer.from_run.is_empty() { None } else { transfer_in(reg, cfg, &mut p)? };
        if dir.exists() {
            if !opts.overwrite && std::fs::read_dir(&dir)?.next().is_some() {
                bail!(
                    "run directory {} already holds a run; use --resume to continue it or --overwrite to start over",
                    dir.display()
                );
            }
            std::fs::remove_dir_all(&dir)?;
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        goalspace_core::fsx::write_bytes_atomic(&config_path, resolved.as_bytes())?;
        write_transfer(&dir, cfg, &p, 0, Some((repr_hash(p.repr.as_ref()), source_step)))?;
        let seed = cfg.train.seed;
        Progress {
            step: 0,
            episode: 0,
            ep: Episode::new(p.env.spec()),
            env_rng: rng_stream(seed, streams::ENV),
            agent_rng: rng_stream(seed, streams::AGENT),
            goal_rng: rng_stream(seed, streams::GOALS),
            ep_return: 0.0,
            window: Window::default(),
            metric_rows: Vec::new(),
            eval_rows: Vec::new(),
        }
    };
    train_loop(&mut p, cfg, &dir, prog, opts)
}

/// Algorithm 1: each step the agent acts with exploration noise, the world steps, the agent
/// stores the transition and both levels update; the observers (metrics, evaluation, Rerun,
/// checkpoints, the progress bar) see every step after that.
fn train_loop(
    p: &mut Plugins,
    cfg: &RunConfig,
    dir: &Path,
    prog: Progress,
    opts: RunOptions,
) -> anyhow::Result<Outcome> {
    let spec = p.env.spec().clone();
    let mut run = Training::start(cfg, dir, p, prog)?;
    let mut observers = observers::standard(&mut run, &spec, opts)?;
    let mut rollout = Rollout::new(&spec, Mode::Train);
    while run.prog.step < cfg.train.steps {
        let (p, prog) = (&mut *run.plugins, &mut run.prog);
        let mut a = Actors { env: p.env.as_mut(), agent: p.agent.as_mut(), repr: p.repr.as_mut() };
        let mut rng =
            TrainStreams { env: &mut prog.env_rng, goals: &mut prog.goal_rng, agent: &mut prog.agent_rng };
        let began = prog.ep.t == 0;
        let step = rollout.train_step(&mut a, &mut rng, &mut prog.ep).with_context(|| {
            format!(
                "training step {} of {} (the last checkpoint and tables are kept)",
                prog.step + 1,
                dir.display()
            )
        })?;
        prog.step += 1;
        p.agent
            .update(prog.step, p.repr.as_mut(), &mut prog.agent_rng, &mut prog.window)
            .with_context(|| format!("training step {} of {}", prog.step, dir.display()))?;
        if began {
            prog.ep_return = 0.0;
        }
        prog.ep_return += step.reward as f64;
        if step.ended {
            prog.episode += 1;
        }
        for o in observers.iter_mut() {
            let at = run.prog.step;
            o.on_step(&mut run, &step)
                .with_context(|| format!("at training step {at} of {}", dir.display()))?;
        }
        if let Some(signal) = crate::train::preempt::requested() {
            return Err(stop_on_signal(&mut run, signal, opts));
        }
    }
    for o in observers.iter_mut() {
        o.on_end(&mut run)?;
    }
    write_figure(run.plugins, dir, cfg.train.seed).context("drawing embedding.png")?;
    run.prov.advance(run.prog.step, None);
    run.prov.write(dir)?;
    let summary = serde_json::json!({
        "steps": run.prog.step,
        "episodes": run.prog.episode,
        "last_success": run.last_success,
    });
    goalspace_core::fsx::write_bytes_atomic(
        &dir.join("done"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(Outcome { dir: dir.to_path_buf(), eval_rows: std::mem::take(&mut run.prog.eval_rows), skipped: false })
}

/// A signal arrived: the checkpoint and tables as of this step, a `preempted` marker, and for
/// a Slurm task's time-limit warning (SIGUSR1) a requeue of the task, which resumes from here.
fn stop_on_signal(run: &mut Training, signal: i32, opts: RunOptions) -> anyhow::Error {
    let step = run.prog.step;
    let written = (|| -> anyhow::Result<()> {
        run.write_tables()?;
        run.write_checkpoint()?;
        run.prov.write(run.dir)?;
        run.write_transfer()?;
        let marker = serde_json::json!({
            "step": step,
            "signal": crate::train::preempt::name(signal),
            "at": crate::rundir::provenance::now(),
            "slurm_job": std::env::var("SLURM_JOB_ID").ok(),
        });
        std::fs::write(run.dir.join("preempted"), serde_json::to_string_pretty(&marker)?)?;
        Ok(())
    })();
    if let Err(e) = written {
        return e.context(format!("stopping on {} at step {step}", crate::train::preempt::name(signal)));
    }
    let mut requeued = false;
    if opts.slurm_task
        && signal == libc::SIGUSR1
        && let Ok(job) = std::env::var("SLURM_JOB_ID")
    {
        match crate::train::preempt::status_ignoring_sigterm(
            std::process::Command::new("scontrol").args(["requeue", &job]),
        ) {
            Ok(s) if s.success() => requeued = true,
            Ok(s) => {
                eprintln!("warning: `scontrol requeue {job}` exited with {s}; resubmit the sweep to continue")
            }
            Err(e) => eprintln!("warning: `scontrol requeue {job}`: {e}; resubmit the sweep to continue"),
        }
    }
    crate::train::preempt::Preempted { signal, step, dir: run.dir.to_path_buf(), requeued }.into()
}

/// A run in training, as the observers see it.
pub struct Training<'a> {
    pub cfg: &'a RunConfig,
    pub dir: &'a Path,
    pub plugins: &'a mut Plugins,
    pub prog: Progress,
    pub prov: Provenance,
    pub id: Identity,
    /// Agent steps per second over the last logging window.
    pub steps_per_s: f64,
    /// Success over every goal at the last evaluation.
    pub last_success: Option<f64>,
}

impl<'a> Training<'a> {
    /// A provenance segment opens at the step the run starts (or resumes) from.
    fn start(
        cfg: &'a RunConfig,
        dir: &'a Path,
        plugins: &'a mut Plugins,
        prog: Progress,
    ) -> anyhow::Result<Self> {
        let mut prov = Provenance::read(dir)?;
        let threads = cfg.threads();
        prov.start_segment(prog.step, threads, cfg.kernel_paths());
        prov.write(dir)?;
        let last_success = last_success_rate(&prog.eval_rows);
        Ok(Self { cfg, dir, plugins, prog, prov, id: Identity::of(cfg), steps_per_s: 0.0, last_success })
    }

    /// Whether the step just taken is followed by an evaluation.
    pub fn eval_now(&self) -> bool {
        let t = &self.cfg.train;
        self.prog.step.is_multiple_of(t.eval_every) || self.prog.step == t.steps
    }

    /// eval and metrics tables, each row with the commit of the binary that produced it.
    pub fn write_tables(&mut self) -> anyhow::Result<()> {
        self.prov.advance(self.prog.step, None);
        write_eval(self.dir, &self.prog.eval_rows, &self.id, &self.prov)?;
        write_metrics(self.dir, &self.prog.metric_rows, &self.id, &self.prov)
    }

    pub fn write_checkpoint(&self) -> anyhow::Result<()> {
        write_checkpoint(self.dir, self.plugins, &self.prog, &self.cfg.kernel_paths())
    }

    pub fn write_transfer(&self) -> anyhow::Result<()> {
        write_transfer(self.dir, self.cfg, self.plugins, self.prog.step, None)
    }
}

pub fn last_success_rate(rows: &[EvalRow]) -> Option<f64> {
    let last = rows.last()?.step;
    let r: Vec<_> = rows.iter().filter(|r| r.step == last).collect();
    Some(r.iter().filter(|r| r.success).count() as f64 / r.len() as f64)
}

pub fn read_eval_rows(dir: &Path) -> anyhow::Result<Vec<EvalRow>> {
    let df = goalspace_analysis::read_parquet(&dir.join("eval.parquet"))?;
    let step = df.column("step")?.u64()?.clone();
    let goal = df.column("eval_goal")?.str()?.clone();
    let ep = df.column("episode")?.u64()?.clone();
    let succ = df.column("success")?.bool()?.clone();
    let fd = df.column("final_distance")?.f64()?.clone();
    let ret = df.column("return")?.f64()?.clone();
    Ok((0..df.height())
        .map(|i| EvalRow {
            step: step.get(i).unwrap_or(0),
            eval_goal: goal.get(i).unwrap_or("").to_string(),
            episode: ep.get(i).unwrap_or(0),
            success: succ.get(i).unwrap_or(false),
            final_distance: fd.get(i).unwrap_or(f64::NAN),
            ret: ret.get(i).unwrap_or(f64::NAN),
        })
        .collect())
}

/// The table printed at the end of a run: success per evaluation goal at the last evaluation.
pub fn success_table(rows: &[EvalRow]) -> String {
    let Some(last) = rows.last().map(|r| r.step) else {
        return "no evaluation yet\n".into();
    };
    let mut goals: Vec<&str> = Vec::new();
    for r in rows.iter().filter(|r| r.step == last) {
        if !goals.contains(&r.eval_goal.as_str()) {
            goals.push(&r.eval_goal);
        }
    }
    let mut s = format!(
        "evaluation at step {last}\n{:<16} {:>9} {:>9} {:>16} {:>12}\n",
        "eval_goal", "episodes", "success", "final_dist_med", "return_mean"
    );
    for g in goals {
        let r: Vec<&EvalRow> = rows.iter().filter(|r| r.step == last && r.eval_goal == g).collect();
        let n = r.len();
        let succ = r.iter().filter(|r| r.success).count() as f64 / n as f64;
        let mut d: Vec<f64> = r.iter().map(|r| r.final_distance).collect();
        d.sort_by(|a, b| a.total_cmp(b));
        let med = if n % 2 == 1 { d[n / 2] } else { 0.5 * (d[n / 2 - 1] + d[n / 2]) };
        let ret = r.iter().map(|r| r.ret).sum::<f64>() / n as f64;
        s += &format!("{g:<16} {n:>9} {succ:>9.2} {med:>16.2} {ret:>12.1}\n");
    }
    s
}
