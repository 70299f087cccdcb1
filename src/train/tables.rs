//! The run's metrics and eval tables, each row with the run's identity and commit.

#[allow(unused_imports)]
use super::*;

/// What a table is, written into it as columns so that a copy out of its run directory still
/// says so: env, representation, the run's variant, the representation's own `variant`
/// setting where it has one, seed, and per row the commit of the binary that produced it.
pub struct Identity {
    pub(crate) env: String,
    pub(crate) representation: String,
    pub(crate) variant: String,
    pub(crate) repr_variant: String,
    pub(crate) seed: u64,
}

impl Identity {
    pub fn of(cfg: &RunConfig, spec: &goalspace_core::EnvSpec) -> Self {
        Self {
            env: env_label(&cfg.env.name, spec.images),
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

    pub(crate) fn columns(&self, steps: &[u64], prov: &Provenance) -> Vec<Column> {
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

pub(crate) fn write_eval(
    dir: &Path,
    rows: &[EvalRow],
    id: &Identity,
    prov: &Provenance,
) -> anyhow::Result<()> {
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

pub(crate) fn write_metrics(
    dir: &Path,
    rows: &[MetricRow],
    id: &Identity,
    prov: &Provenance,
) -> anyhow::Result<()> {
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
