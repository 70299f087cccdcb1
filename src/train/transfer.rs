//! Transfer: f loaded from another run (`representation.from_run`), its hash, transfer.json.

#[allow(unused_imports)]
use super::*;

/// `[representation] from_run`: f from another run's last checkpoint, refused unless that run
/// trained the same learner with the same settings on an observation of the same layout;
/// `trainable = false` holds it fixed (the paper's transfer experiment).
pub(crate) fn transfer_in(reg: &Registry, cfg: &RunConfig, p: &mut Plugins) -> anyhow::Result<Option<u64>> {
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
    let (a, b) = (scfg.representation.numbers_only(), cfg.representation.numbers_only());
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
pub(crate) fn repr_hash(repr: &dyn RepresentationLearner) -> String {
    fnv1a(repr.save())
}

/// FNV-1a (64-bit) of bytes, as 16 hex digits: a fingerprint, not a cryptographic hash.
pub(crate) fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> String {
    let mut h = 0xcbf29ce484222325u64;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// `transfer.json` of a run whose f came from another run: where from, whether it trained, the
/// source's commits and checkpoint step, f's hash as loaded and at every checkpoint since.
pub(crate) fn write_transfer(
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
