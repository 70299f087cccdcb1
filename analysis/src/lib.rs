//! goalspace-analysis: tables over run directories with polars (Parquet and CSV).

pub mod aggregate;
pub mod small_n;
pub mod windows;

/// The table type of every function here.
pub use polars::prelude::DataFrame;

use polars::prelude::*;
use std::fs::File;
use std::path::{Path, PathBuf};

/// One column of a table.
pub enum ColumnData {
    U64(Vec<u64>),
    I64(Vec<i64>),
    F64(Vec<Option<f64>>),
    Bool(Vec<bool>),
    Str(Vec<String>),
}

/// A named column.
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

impl Column {
    pub fn new(name: impl Into<String>, data: ColumnData) -> Self {
        Self { name: name.into(), data }
    }
}

fn frame(cols: Vec<Column>) -> anyhow::Result<DataFrame> {
    let series: Vec<polars::prelude::Column> = cols
        .into_iter()
        .map(|c| {
            let n = PlSmallStr::from(c.name.as_str());
            match c.data {
                ColumnData::U64(v) => Series::new(n, v),
                ColumnData::I64(v) => Series::new(n, v),
                ColumnData::F64(v) => Series::new(n, v),
                ColumnData::Bool(v) => Series::new(n, v),
                ColumnData::Str(v) => Series::new(n, v),
            }
            .into()
        })
        .collect();
    Ok(DataFrame::new_infer_height(series)?)
}

fn tmp_path(p: &Path) -> PathBuf {
    let mut s = p.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Write `stem.parquet` and `stem.csv`, each atomically (temp file, then rename), so a reader or
/// a crash never sees half a table.
pub fn write_table(stem: &Path, cols: Vec<Column>) -> anyhow::Result<()> {
    write_frame(stem, &mut frame(cols)?)
}

/// Test hook (`goalspace run --crash-in-table-write N`): the Nth table file written from now
/// stops the process halfway through its temporary file, as a kill in the middle of a write
/// would. 0: off.
pub static CRASH_AT_TABLE_WRITE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// [`write_table`] for a frame that already exists. Each file is encoded in memory, written to
/// its `.tmp`, synced and renamed over the old one; a failure removes the `.tmp` and leaves the
/// old file as it was, and the error names the file.
pub fn write_frame(stem: &Path, df: &mut DataFrame) -> anyhow::Result<()> {
    use std::io::Write;
    use std::sync::atomic::Ordering;
    let pq = stem.with_extension("parquet");
    let csv = stem.with_extension("csv");
    for (path, parquet) in [(pq, true), (csv, false)] {
        let tmp = tmp_path(&path);
        let res = (|| -> anyhow::Result<()> {
            let mut buf = Vec::new();
            if parquet {
                ParquetWriter::new(&mut buf).finish(df)?;
            } else {
                CsvWriter::new(&mut buf).include_header(true).finish(df)?;
            }
            let mut f = File::create(&tmp)?;
            let n = CRASH_AT_TABLE_WRITE.load(Ordering::SeqCst);
            if n > 0 && CRASH_AT_TABLE_WRITE.fetch_sub(1, Ordering::SeqCst) == 1 {
                f.write_all(&buf[..buf.len() / 2])?;
                f.sync_data()?;
                eprintln!("test hook: stopping halfway through writing {}", tmp.display());
                std::process::abort();
            }
            f.write_all(&buf)?;
            f.sync_data()?;
            drop(f);
            std::fs::rename(&tmp, &path)?;
            Ok(())
        })();
        if let Err(e) = res {
            std::fs::remove_file(&tmp).ok();
            return Err(e.context(format!("writing {} (the previous table is kept)", path.display())));
        }
    }
    Ok(())
}

/// Read a Parquet table.
pub fn read_parquet(path: &Path) -> anyhow::Result<DataFrame> {
    let f = File::open(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(ParquetReader::new(f).finish()?)
}

/// One of a run directory's tables (`metrics`, `eval`): `STEM.parquet`, else `STEM.csv`.
pub fn read_run_table(run: &Path, stem: &str) -> anyhow::Result<DataFrame> {
    let pq = run.join(format!("{stem}.parquet"));
    if pq.is_file() {
        return read_parquet(&pq);
    }
    let csv = run.join(format!("{stem}.csv"));
    if !csv.is_file() {
        anyhow::bail!(
            "{}: no {stem}.parquet or {stem}.csv (a run writes them from its first log)",
            run.display()
        );
    }
    CsvReadOptions::default()
        .with_has_header(true)
        .with_infer_schema_length(None)
        .try_into_reader_with_file_path(Some(csv.clone()))?
        .finish()
        .map_err(|e| anyhow::anyhow!("{}: {e}", csv.display()))
}

/// Success rate, median final distance and mean return per (step, eval_goal) of an eval table.
pub fn eval_summary(eval: &DataFrame) -> anyhow::Result<DataFrame> {
    Ok(eval
        .clone()
        .lazy()
        .group_by([col("step"), col("eval_goal")])
        .agg([
            col("success").cast(DataType::Float64).mean().alias("success"),
            col("final_distance").median().alias("final_distance_median"),
            col("return").mean().alias("return_mean"),
            len().alias("episodes"),
        ])
        .sort(["step", "eval_goal"], Default::default())
        .collect()?)
}

/// One row of `eval_summary`'s table: (step, eval_goal, success, median final distance, episodes).
pub type EvalRow = (u64, String, f64, f64, u64);

/// The rows of `eval_summary`'s table.
pub fn eval_rows(summary: &DataFrame) -> anyhow::Result<Vec<EvalRow>> {
    let col = |name: &str, t: &DataType| summary.column(name).and_then(|c| c.cast(t));
    let steps = col("step", &DataType::UInt64)?;
    let goals = col("eval_goal", &DataType::String)?;
    let succ = col("success", &DataType::Float64)?;
    let dist = col("final_distance_median", &DataType::Float64)?;
    let eps = col("episodes", &DataType::UInt64)?;
    let (steps, goals, succ, dist, eps) = (steps.u64()?, goals.str()?, succ.f64()?, dist.f64()?, eps.u64()?);
    Ok((0..summary.height())
        .filter_map(|i| {
            Some((
                steps.get(i)?,
                goals.get(i)?.to_string(),
                succ.get(i).unwrap_or(f64::NAN),
                dist.get(i).unwrap_or(f64::NAN),
                eps.get(i).unwrap_or(0),
            ))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_round_trips_and_summarises() {
        let dir = std::env::temp_dir().join(format!("gs-analysis-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stem = dir.join("eval");
        write_table(
            &stem,
            vec![
                Column::new("step", ColumnData::U64(vec![10, 10, 10, 10])),
                Column::new(
                    "eval_goal",
                    ColumnData::Str(vec!["a".into(), "a".into(), "b".into(), "b".into()]),
                ),
                Column::new("episode", ColumnData::U64(vec![0, 1, 0, 1])),
                Column::new("success", ColumnData::Bool(vec![true, false, true, true])),
                Column::new(
                    "final_distance",
                    ColumnData::F64(vec![Some(1.0), Some(7.0), Some(2.0), Some(4.0)]),
                ),
                Column::new("return", ColumnData::F64(vec![Some(-1.0), Some(-3.0), Some(-2.0), Some(-2.0)])),
            ],
        )
        .unwrap();
        assert!(stem.with_extension("csv").exists());
        let df = read_parquet(&stem.with_extension("parquet")).unwrap();
        assert_eq!(df.height(), 4);
        let s = eval_summary(&df).unwrap();
        let succ: Vec<f64> = s.column("success").unwrap().f64().unwrap().into_no_null_iter().collect();
        assert_eq!(succ, vec![0.5, 1.0]);
        let med: Vec<f64> =
            s.column("final_distance_median").unwrap().f64().unwrap().into_no_null_iter().collect();
        assert_eq!(med, vec![4.0, 3.0]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
