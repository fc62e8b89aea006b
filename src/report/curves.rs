//! The learning curves in numbers: per panel (a column) one curve per row, success rate (or, for a
//! return column, return) mean ± std over seeds, with every run's change aligned.

use std::collections::BTreeMap;

use super::collect::distinct_rows;
use super::{Column, RowKey, RunRecord};
use crate::metrics::MeanStd;

/// One learning curve of a panel: success rate (or return) mean ± std over seeds at each (aligned) step.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Row (method).
    pub row: RowKey,
    /// (step, mean, std, seeds) in step order.
    pub points: Vec<(u64, f64, f64, usize)>,
}

/// One panel: a column's curves and where its change happens.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Task and scenario.
    pub column: Column,
    /// The warm-start/adaptation boundary (the most common scenario start of its runs).
    pub boundary: Option<u64>,
    /// One curve per method, in table order.
    pub curves: Vec<Curve>,
}

/// The curves of the learning runs, one panel per column. Runs whose scenario starts elsewhere than
/// the panel's boundary (batch PPO without warm start starts its change at step 0) are shifted so that
/// their change lines up with the boundary. Two experiments of one method in one scenario are two curves,
/// labelled as in the tables.
pub fn panels(runs: &[RunRecord]) -> Vec<Panel> {
    let mut by_column: BTreeMap<_, Vec<(&RunRecord, RowKey)>> = BTreeMap::new();
    for (r, row) in runs.iter().zip(distinct_rows(runs)).filter(|(r, _)| !r.row.evaluate_only) {
        by_column.entry(r.column.rank()).or_default().push((r, row));
    }
    let mut out = Vec::new();
    for (_, rs) in by_column {
        let mut starts: BTreeMap<u64, usize> = BTreeMap::new();
        for (r, _) in &rs {
            if let Some(s) = r.start {
                *starts.entry(s).or_default() += 1;
            }
        }
        let boundary = starts.into_iter().max_by_key(|&(s, n)| (n, s)).map(|(s, _)| s);
        let mut by_row: BTreeMap<RowKey, BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
        for (r, row) in &rs {
            let shift = match (boundary, r.start) {
                (Some(b), Some(s)) => b as i128 - s as i128,
                _ => 0,
            };
            let series = by_row.entry(row.clone()).or_default();
            for e in &r.evals {
                let x = (e.step as i128 + shift).max(0) as u64;
                series.entry(x).or_default().push(r.column.measure.of(e));
            }
        }
        let curves = by_row
            .into_iter()
            .map(|(row, series)| Curve {
                row,
                points: series
                    .into_iter()
                    .map(|(x, ys)| {
                        let m = MeanStd::of(&ys).expect("non-empty");
                        (x, m.mean, m.std, m.n)
                    })
                    .collect(),
            })
            .collect();
        out.push(Panel { column: rs[0].0.column, boundary, curves });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::record;

    #[test]
    fn panels_align_a_run_that_changes_at_step_zero() {
        let a = record("adaptive-obgd", "broken-leg", 0, &[0.5, 0.5, 0.5, 0.1, 0.3], false);
        let mut b = record("obgd", "broken-leg", 0, &[0.0, 0.2, 0.4], false);
        // A run whose change starts at 0 (like PPO without warm start) is drawn from the boundary on.
        b.start = Some(0);
        let p = panels(&[a, b]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].boundary, Some(20));
        let obgd = p[0].curves.iter().find(|c| c.row.label == "ObGD").unwrap();
        assert_eq!(obgd.points.iter().map(|q| q.0).collect::<Vec<_>>(), [20, 30, 40]);
    }
}
