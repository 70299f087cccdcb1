//! A run's training metrics per window of steps (`goalspace metrics`): the diagnostics the
//! Figure 3 campaign reads each session (issue 14's gate): the low level's progress toward its
//! subgoals, the size of the goals it is given, the critics' Q values and losses, how often
//! relabelling kept the original goal, the representation's loss, and the distance to the task
//! goal at the end of training episodes.

use polars::prelude::*;

/// Derived: the low level's progress toward its subgoal over a meta period, initial − final
/// distance in goal-space units (positive: it moves toward the goals it is given).
pub const PROGRESS: &str = "low/subgoal_progress";

/// What `goalspace metrics` shows unless told otherwise (those the run logs).
pub const DEFAULT_COLUMNS: [&str; 9] = [
    PROGRESS,
    "low/subgoal_initial_distance",
    "low/q",
    "low/critic_loss",
    "meta/q",
    "meta/relabel_kept_original",
    "repr/loss",
    "train/final_distance",
    "steps_per_s",
];

/// Means per window: `rows[i]` = (last step of the window, logged rows in it, one mean per column,
/// `None` where the window has no finite value of that column).
pub struct Windows {
    pub window: u64,
    pub columns: Vec<String>,
    pub rows: Vec<(u64, usize, Vec<Option<f64>>)>,
}

/// A numeric column as f64, NaN and unparsable cells as `None`.
fn floats(df: &DataFrame, name: &str) -> anyhow::Result<Vec<Option<f64>>> {
    let c = df.column(name)?.cast(&DataType::Float64)?;
    Ok(c.f64()?.iter().map(|v| v.filter(|x| x.is_finite())).collect())
}

/// Mean of each column per window of `window` steps (steps 1..=window, window+1..=2·window, …).
/// `columns` empty: the defaults the table has. An unknown column is an error that lists the
/// numeric ones there are.
pub fn windows(df: &DataFrame, window: u64, columns: &[String]) -> anyhow::Result<Windows> {
    anyhow::ensure!(window > 0, "the window is at least one step");
    let have: Vec<String> = df.get_column_names().iter().map(|s| s.to_string()).collect();
    let derivable = have.iter().any(|c| c == "low/subgoal_initial_distance")
        && have.iter().any(|c| c == "low/subgoal_final_distance");
    let known = |c: &str| have.iter().any(|h| h == c) || (c == PROGRESS && derivable);
    let columns: Vec<String> = if columns.is_empty() {
        DEFAULT_COLUMNS.iter().filter(|c| known(c)).map(|c| c.to_string()).collect()
    } else {
        for c in columns {
            if !known(c) {
                let numeric: Vec<&str> = have
                    .iter()
                    .filter(|h| df.column(h).map(|s| s.dtype().is_primitive_numeric()).unwrap_or(false))
                    .map(String::as_str)
                    .collect();
                anyhow::bail!(
                    "no column `{c}` in the metrics; there are {PROGRESS} and {}",
                    numeric.join(", ")
                );
            }
        }
        columns.to_vec()
    };
    let steps: Vec<u64> =
        df.column("step")?.cast(&DataType::UInt64)?.u64()?.iter().map(|v| v.unwrap_or(0)).collect();
    let mut data = Vec::new();
    for c in &columns {
        data.push(if c == PROGRESS && !have.iter().any(|h| h == PROGRESS) {
            let (a, b) =
                (floats(df, "low/subgoal_initial_distance")?, floats(df, "low/subgoal_final_distance")?);
            a.iter().zip(&b).map(|(a, b)| Some((*a)? - (*b)?)).collect()
        } else {
            floats(df, c)?
        });
    }
    let mut by: std::collections::BTreeMap<u64, (usize, Vec<(f64, usize)>)> = Default::default();
    for (i, s) in steps.iter().enumerate() {
        let w = s.saturating_sub(1) / window;
        let e = by.entry(w).or_insert_with(|| (0, vec![(0.0, 0); columns.len()]));
        e.0 += 1;
        for (k, col) in data.iter().enumerate() {
            if let Some(v) = col[i] {
                e.1[k].0 += v;
                e.1[k].1 += 1;
            }
        }
    }
    let rows = by
        .into_iter()
        .map(|(w, (n, sums))| {
            let means = sums.iter().map(|(s, k)| (*k > 0).then(|| s / *k as f64)).collect();
            ((w + 1) * window, n, means)
        })
        .collect();
    Ok(Windows { window, columns, rows })
}

impl Windows {
    /// As a table: `step` (the window's last step), `rows`, then one column per metric.
    pub fn columns(&self) -> Vec<crate::Column> {
        use crate::{Column, ColumnData};
        let mut out = vec![
            Column::new("step", ColumnData::U64(self.rows.iter().map(|r| r.0).collect())),
            Column::new("rows", ColumnData::U64(self.rows.iter().map(|r| r.1 as u64).collect())),
        ];
        for (k, c) in self.columns.iter().enumerate() {
            out.push(Column::new(c.clone(), ColumnData::F64(self.rows.iter().map(|r| r.2[k]).collect())));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four logs in two windows of 2 steps; progress is derived, NaN cells do not count.
    #[test]
    fn means_per_window_with_derived_progress() {
        let df = df!(
            "step" => [1u64, 2, 3, 4],
            "low/subgoal_initial_distance" => [5.0, 7.0, 4.0, f64::NAN],
            "low/subgoal_final_distance" => [4.0, 5.0, 1.0, 2.0],
            "low/q" => [1.0, 3.0, f64::NAN, f64::NAN],
        )
        .unwrap();
        let w = windows(&df, 2, &[]).unwrap();
        assert_eq!(w.columns, vec![PROGRESS, "low/subgoal_initial_distance", "low/q"]);
        assert_eq!(w.rows.len(), 2);
        assert_eq!((w.rows[0].0, w.rows[0].1), (2, 2));
        assert_eq!(w.rows[0].2, vec![Some(1.5), Some(6.0), Some(2.0)]);
        // Step 4's progress has no initial distance: only step 3's (3.0) counts; no Q at all.
        assert_eq!((w.rows[1].0, w.rows[1].2.clone()), (4, vec![Some(3.0), Some(4.0), None]));
        let err = windows(&df, 2, &["meta/q".to_string()]).err().unwrap().to_string();
        assert!(err.contains("no column `meta/q`") && err.contains("low/q"), "{err}");
        assert!(windows(&df, 0, &[]).is_err());
    }
}
