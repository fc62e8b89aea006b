//! Tables 1 and 2 (Table 3 for the manipulation tasks) in numbers, as Markdown and as CSV.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use anyhow::anyhow;

use super::collect::distinct_rows;
use super::{Column, RowKey, RunRecord};
use crate::metrics::{MeanStd, Measure, RunMetrics, Window};

/// One cell of the tables: a (row, column) over seeds, of the column's measure.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Max success (or return) over M1, mean ± std over seeds.
    pub max: MeanStd,
    /// Mean success (or return) over M1, mean ± std over seeds.
    pub mean: MeanStd,
    /// MASD over M1, over the seeds that have one.
    pub masd: Option<MeanStd>,
    /// The runs' seeds.
    pub seeds: Vec<u64>,
    /// The runs' metrics, in the order of `seeds`.
    pub per_seed: Vec<RunMetrics>,
}

/// Tables 1 and 2 in numbers.
#[derive(Debug, Clone)]
pub struct Tables {
    /// Rows in the paper's order.
    pub rows: Vec<RowKey>,
    /// Columns in the paper's order.
    pub columns: Vec<Column>,
    /// Cells that have runs.
    pub cells: BTreeMap<(RowKey, Column), Cell>,
    /// Runs with an empty M1 window (named in the notes).
    pub empty_windows: Vec<String>,
    /// Rows whose runs in one task and scenario are measured differently (some worlds report success,
    /// some do not): tabulated apart, a success column and a return column, and named in the notes.
    pub split_measures: Vec<String>,
}

impl Tables {
    /// Group runs into cells. Two experiments landing in one cell (same method, task and scenario, e.g. two
    /// learning rates) would be averaged as if they were seeds, so such rows get the experiment name
    /// added to their label instead.
    pub fn new(runs: &[RunRecord]) -> Self {
        let mut values: BTreeMap<(RowKey, Column), Vec<(u64, RunMetrics)>> = BTreeMap::new();
        let mut empty_windows = Vec::new();
        for (r, row) in runs.iter().zip(distinct_rows(runs)) {
            match r.metrics {
                Some(m) => values.entry((row, r.column)).or_default().push((r.cfg.seed, m)),
                None => empty_windows.push(r.dir.display().to_string()),
            }
        }
        // A column per measure keeps success rates and returns apart; say where that split a row's seeds.
        let mut measures: BTreeMap<(&str, &str, &str), BTreeSet<Measure>> = BTreeMap::new();
        for (row, col) in values.keys() {
            measures.entry((&row.label, col.task, col.scenario)).or_default().insert(col.measure);
        }
        let split_measures = measures
            .iter()
            .filter(|(_, m)| m.len() > 1)
            .map(|((row, task, scenario), _)| {
                format!(
                    "{row} in {} ({scenario}): some runs' worlds report success and some do not; \
                     their success rates and returns are separate columns",
                    task
                )
            })
            .collect();
        let mut cells = BTreeMap::new();
        for (key, v) in values {
            let col = |f: &dyn Fn(&RunMetrics) -> f64| MeanStd::of(&v.iter().map(|(_, m)| f(m)).collect::<Vec<_>>());
            let masds: Vec<f64> = v.iter().filter_map(|(_, m)| m.masd).collect();
            cells.insert(
                key,
                Cell {
                    max: col(&|m| m.max).expect("a cell has runs"),
                    mean: col(&|m| m.mean).expect("a cell has runs"),
                    masd: MeanStd::of(&masds),
                    seeds: v.iter().map(|(s, _)| *s).collect(),
                    per_seed: v.iter().map(|(_, m)| *m).collect(),
                },
            );
        }
        let rows: BTreeSet<RowKey> = cells.keys().map(|(r, _)| r.clone()).collect();
        let mut columns: Vec<Column> = cells.keys().map(|(_, c)| *c).collect::<BTreeSet<_>>().into_iter().collect();
        columns.sort_by_key(Column::rank);
        Self { rows: rows.into_iter().collect(), columns, cells, empty_windows, split_measures }
    }

    fn cell(&self, row: &RowKey, column: Column) -> Option<&Cell> {
        self.cells.get(&(row.clone(), column))
    }

    /// Every column is a manipulation task: the paper's Table 3 rather than Table 1.
    pub(super) fn manipulation_only(&self) -> bool {
        self.columns.iter().all(Column::is_manipulation)
    }

    /// Which of the paper's tables these columns are ("Table 1. ", none for tasks of no table of the
    /// paper), and of which tasks.
    fn paper_tables(&self) -> (&'static str, String) {
        let paper = self.columns.iter().all(|c| c.is_quadruped() || c.is_manipulation());
        let table = match (self.manipulation_only(), self.columns.iter().all(Column::is_quadruped)) {
            _ if !paper => "",
            (true, _) => "Table 3. ",
            (false, true) => "Table 1. ",
            (false, false) => "Tables 1 and 3. ",
        };
        let mut tasks: Vec<&str> = Vec::new();
        for c in &self.columns {
            let name = if c.is_quadruped() {
                "quadruped"
            } else if c.is_manipulation() {
                "manipulation"
            } else {
                c.task
            };
            if !tasks.contains(&name) {
                tasks.push(name);
            }
        }
        let tasks = match tasks.split_last() {
            Some((last, [])) => last.to_string(),
            Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
            None => "quadruped".to_string(),
        };
        (table, tasks)
    }

    /// Which measures the columns have: (success rates, returns).
    fn measures(&self) -> (bool, bool) {
        let has = |m| self.columns.iter().any(|c| c.measure == m);
        (has(Measure::Success) || self.columns.is_empty(), has(Measure::Return))
    }

    /// The most common number of seeds per cell (cells with another count are marked).
    fn usual_seeds(&self) -> usize {
        let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
        for c in self.cells.values() {
            *counts.entry(c.seeds.len()).or_default() += 1;
        }
        counts.into_iter().max_by_key(|&(n, k)| (k, n)).map_or(0, |(n, _)| n)
    }

    fn best(&self, column: Column, f: &dyn Fn(&Cell) -> f64) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| !r.evaluate_only)
            .filter_map(|r| self.cell(r, column).map(f))
            .fold(None, |b: Option<f64>, x| Some(b.map_or(x, |b| b.max(x))))
    }
}

/// `mean ± std` to three decimals, as the tables print a cell.
pub(crate) fn pm(m: &MeanStd) -> String {
    format!("{:.3} ± {:.3}", m.mean, m.std)
}

fn seeds_note(c: &Cell, usual: usize) -> String {
    if c.seeds.len() == usual { String::new() } else { format!(" (n={})", c.seeds.len()) }
}

/// What the tables' notes say about the M1 window.
fn window_note(window: Window) -> &'static str {
    match window {
        Window::AfterStart => {
            "M1 = the evaluations of the changed world (step − 1 ≥ the scenario's start; with the paper's \
             schedule the 150 evaluations at 510k … 2M). SEED's analysis script instead starts at the first \
             evaluation with step ≥ start and success < 0.5 (`--window seed-script`)."
        }
        Window::SeedScript => {
            "M1 = SEED's analysis-script window: from the first evaluation with step ≥ the scenario's start \
             and success < 0.5 (from the first evaluation when the start is 0)."
        }
    }
}

/// What the notes say about return columns, whose M1 has no success to fall below 0.5.
fn return_note(window: Window) -> &'static str {
    match window {
        Window::AfterStart => {
            "Columns marked return are of worlds that report no success: their max, mean and MASD are of the \
             evaluations' mean return, over the same M1. SEED's success < 0.5 rule does not apply to returns; \
             with `--window seed-script` their M1 starts at the first evaluation with step ≥ the scenario's start."
        }
        Window::SeedScript => {
            "Columns marked return are of worlds that report no success: their max, mean and MASD are of the \
             evaluations' mean return. SEED's success < 0.5 rule does not apply to returns: their M1 starts at \
             the first evaluation with step ≥ the scenario's start."
        }
    }
}

fn notes(t: &Tables, left_out: &[String], window: Window) -> String {
    let returns = if t.measures().1 { format!("\n{}\n", return_note(window)) } else { String::new() };
    let mut s = format!(
        "\n{}\n{returns}Mean ± population std over seeds; {} per cell unless marked (n=…).\n",
        window_note(window),
        match t.usual_seeds() {
            1 => "1 seed".to_string(),
            n => format!("{n} seeds"),
        }
    );
    for (what, list) in [
        ("Runs with an empty M1 window", &t.empty_windows),
        ("Measured apart", &t.split_measures),
        ("Runs left out", &left_out.to_vec()),
    ] {
        if !list.is_empty() {
            let _ = writeln!(s, "\n{what}:\n");
            for l in list {
                let _ = writeln!(s, "- {l}");
            }
        }
    }
    s
}

/// Table 1 (quadruped) or Table 3 (manipulation) as Markdown: per column Max and Mean, best learning
/// method in bold.
pub fn table1_markdown(t: &Tables, left_out: &[String], window: Window) -> String {
    let usual = t.usual_seeds();
    let (table, tasks) = t.paper_tables();
    let what = match t.measures() {
        (true, false) => "success rates",
        (false, _) => "returns",
        (true, true) => "success rates (returns where marked)",
    };
    let mut s = format!("# {table}Average {what} ± std across seeds on {tasks} adaptation scenarios\n\n| Method |");
    for col in &t.columns {
        let (l, u) = (col.label(), col.unit());
        let _ = write!(s, " {l} Max{u} | {l} Mean{u} |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---|---|".repeat(t.columns.len()));
    s.push('\n');
    for row in &t.rows {
        let _ = write!(s, "| {} |", row.label);
        for &col in &t.columns {
            let Some(c) = t.cell(row, col) else {
                s.push_str(" | |");
                continue;
            };
            let bold = |x: f64, best: Option<f64>| !row.evaluate_only && best == Some(x);
            let max = if bold(c.max.mean, t.best(col, &|c| c.max.mean)) {
                format!("**{:.3}** ± {:.3}", c.max.mean, c.max.std)
            } else {
                pm(&c.max)
            };
            let mean = if row.evaluate_only {
                "–".to_string()
            } else if bold(c.mean.mean, t.best(col, &|c| c.mean.mean)) {
                format!("**{:.3}** ± {:.3}", c.mean.mean, c.mean.std)
            } else {
                pm(&c.mean)
            };
            let _ = write!(s, " {max}{} | {mean} |", seeds_note(c, usual));
        }
        s.push('\n');
    }
    s + &notes(t, left_out, window)
}

/// Table 2 as Markdown: MASD per column for the learning methods (the paper reports MASD for the
/// quadruped only; manipulation columns get the same metric).
pub fn table2_markdown(t: &Tables, left_out: &[String], window: Window) -> String {
    let usual = t.usual_seeds();
    let (table, tasks) = t.paper_tables();
    let table = if table.is_empty() { "" } else { "Table 2. " };
    let of = match t.measures() {
        (true, false) => "",
        (false, _) => " of the return",
        (true, true) => " (of the return where marked)",
    };
    let mut s = format!(
        "# {table}Average MASD{of} ± std across seeds during the {tasks} adaptation phase (lower is more stable)\n\n\
         | Method |"
    );
    for col in &t.columns {
        let _ = write!(s, " {}{} |", col.label(), col.unit());
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(t.columns.len()));
    s.push('\n');
    for row in t.rows.iter().filter(|r| !r.evaluate_only) {
        let _ = write!(s, "| {} |", row.label);
        for &col in &t.columns {
            match t.cell(row, col).and_then(|c| c.masd.map(|m| (c, m))) {
                Some((c, m)) => {
                    let _ = write!(s, " {}{} |", pm(&m), seeds_note(c, usual));
                }
                None => s.push_str(" |"),
            }
        }
        s.push('\n');
    }
    s + &notes(t, left_out, window)
}

fn csv_writer() -> csv::Writer<Vec<u8>> {
    csv::Writer::from_writer(Vec::new())
}

fn csv_finish(w: csv::Writer<Vec<u8>>) -> anyhow::Result<String> {
    Ok(String::from_utf8(w.into_inner().map_err(|e| anyhow!("{e}"))?)?)
}

fn num(x: f64) -> String {
    format!("{x}")
}

/// Table 1 as CSV, the paper's layout flattened: one row per method; per scenario `<s>_max`,
/// `<s>_max_std`, `<s>_mean`, `<s>_mean_std`, `<s>_seeds` (full precision; empty where there is no run,
/// and no Mean for evaluate-only rows).
pub fn table1_csv(t: &Tables) -> anyhow::Result<String> {
    let mut w = csv_writer();
    let mut header = vec!["method".to_string()];
    for col in &t.columns {
        let k = col.csv_key();
        header.extend(["max", "max_std", "mean", "mean_std", "seeds"].map(|c| format!("{k}_{c}")));
    }
    w.write_record(&header)?;
    for row in &t.rows {
        let mut rec = vec![row.label.clone()];
        for &col in &t.columns {
            match t.cell(row, col) {
                Some(c) if row.evaluate_only => {
                    rec.extend([num(c.max.mean), num(c.max.std), String::new(), String::new()]);
                    rec.push(c.seeds.len().to_string());
                }
                Some(c) => {
                    rec.extend([num(c.max.mean), num(c.max.std), num(c.mean.mean), num(c.mean.std)]);
                    rec.push(c.seeds.len().to_string());
                }
                None => rec.extend(std::iter::repeat_n(String::new(), 5)),
            }
        }
        w.write_record(&rec)?;
    }
    csv_finish(w)
}

/// Table 2 as CSV: one row per learning method; per scenario `<s>_masd`, `<s>_masd_std`, `<s>_seeds`.
pub fn table2_csv(t: &Tables) -> anyhow::Result<String> {
    let mut w = csv_writer();
    let mut header = vec!["method".to_string()];
    for col in &t.columns {
        let k = col.csv_key();
        header.extend(["masd", "masd_std", "seeds"].map(|c| format!("{k}_{c}")));
    }
    w.write_record(&header)?;
    for row in t.rows.iter().filter(|r| !r.evaluate_only) {
        let mut rec = vec![row.label.clone()];
        for &col in &t.columns {
            match t.cell(row, col).and_then(|c| c.masd) {
                Some(m) => rec.extend([num(m.mean), num(m.std), m.n.to_string()]),
                None => rec.extend(std::iter::repeat_n(String::new(), 3)),
            }
        }
        w.write_record(&rec)?;
    }
    csv_finish(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::{external, record, record_of, task_cfg};
    use crate::report::panels;

    #[test]
    fn rows_and_columns_follow_the_paper() {
        // Given in reverse order; the tables must put them in Table 1's order.
        let runs = vec![
            record("adaptive-obgd+ln", "slippery-floor", 0, &[0.0, 0.1, 0.2, 0.3, 0.4], false),
            record("adaptive-obgd", "slippery-floor", 0, &[0.5], true),
            record("adaptive-obgd+ln", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.2, 0.6], false),
            record("adaptive-obgd+ln", "broken-leg", 1, &[0.0, 0.0, 0.0, 0.4, 0.2], false),
            record("adam", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false),
            record("adaptive-obgd+ln", "goal-shift", 0, &[0.1], true),
        ];
        let t = Tables::new(&runs);
        let labels: Vec<&str> = t.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["Adam", "AdaptiveObGD + LN", "Pretrained Policy", "Pretrained Policy (with LN)"]);
        let quad = |scenario| Column { task: "quadruped-reach", scenario, measure: Measure::Success };
        assert_eq!(t.columns, ["broken-leg", "goal-shift", "slippery-floor"].map(quad));
        let ln = t.cell(&t.rows[1], quad("broken-leg")).unwrap();
        // M1 = steps 30, 40 (world step ≥ 20): seed 0 → max 0.6, mean 0.4; seed 1 → max 0.4, mean 0.3.
        assert!((ln.max.mean - 0.5).abs() < 1e-12 && (ln.max.std - 0.1).abs() < 1e-12, "{ln:?}");
        assert!((ln.mean.mean - 0.35).abs() < 1e-12 && (ln.mean.std - 0.05).abs() < 1e-12, "{ln:?}");
        assert!((ln.masd.unwrap().mean - 0.3).abs() < 1e-12, "{ln:?}");

        let md = table1_markdown(&t, &["x/9: not complete".into()], Window::AfterStart);
        assert!(md.starts_with("# Table 1. Average success rates ± std across seeds on quadruped"), "{md}");
        assert!(md.contains("| Method | Broken Leg Max | Broken Leg Mean | Goal Shift Max |"), "{md}");
        // One seed is the usual count here, so the two-seed cell is marked.
        assert!(md.contains("| AdaptiveObGD + LN | **0.500** ± 0.100 (n=2) | **0.350** ± 0.050 |"), "{md}");
        assert!(md.contains("| Adam | 0.100 ± 0.000 | 0.100 ± 0.000 | | |"), "{md}");
        // Evaluate-only rows have no Mean (as in the paper) and are never bold.
        assert!(md.contains("| Pretrained Policy (with LN) | | | 0.100 ± 0.000 | – | | |"), "{md}");
        assert!(md.contains("x/9: not complete"), "{md}");
        let md2 = table2_markdown(&t, &[], Window::AfterStart);
        assert!(!md2.contains("Pretrained"), "{md2}");
        assert!(md2.contains("| AdaptiveObGD + LN | 0.300 ± 0.100 (n=2) |"), "{md2}");

        let csv1 = table1_csv(&t).unwrap();
        let lines: Vec<&str> = csv1.lines().collect();
        assert!(lines[0].starts_with("method,broken_leg_max,broken_leg_max_std,broken_leg_mean,broken_leg_mean_std,"));
        let ln_fields: Vec<f64> = lines[2].split(',').skip(1).take(5).map(|v| v.parse().unwrap()).collect();
        let want = [0.5, 0.1, 0.35, 0.05, 2.0];
        assert!(ln_fields.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{}", lines[2]);
        assert!(lines[3].starts_with("Pretrained Policy,,,,,,,,,,,0.5,0,,,1"), "{}", lines[3]);
        let csv2 = table2_csv(&t).unwrap();
        assert_eq!(csv2.lines().count(), 3, "{csv2}");
    }

    #[test]
    fn manipulation_columns_follow_table_3_and_keep_tasks_apart() {
        let runs = vec![
            record_of(
                task_cfg("transport-box", "obgd", "impaired-joints", false, 0),
                &[0.0, 0.0, 0.0, 0.2, 0.1],
                false,
            ),
            record_of(task_cfg("push-cube", "obgd", "goal-shift", false, 0), &[0.0, 0.0, 0.0, 0.4, 0.6], false),
            record_of(task_cfg("push-cube", "adaptive-obgd+ln", "goal-shift", true, 0), &[0.1], true),
        ];
        let t = Tables::new(&runs);
        let labels: Vec<String> = t.columns.iter().map(Column::label).collect();
        assert_eq!(labels, ["Push Cube (Goal Shift)", "Transport Box (Impaired Joints)"]);
        let md = table1_markdown(&t, &[], Window::AfterStart);
        assert!(md.starts_with("# Table 3. Average success rates ± std across seeds on manipulation"), "{md}");
        assert!(md.contains("| Method | Push Cube (Goal Shift) Max | Push Cube (Goal Shift) Mean |"), "{md}");
        assert!(md.contains("| ObGD | **0.600** ± 0.000 | **0.500** ± 0.000 | **0.200** ± 0.000 |"), "{md}");
        assert!(md.contains("| Pretrained Policy (with LN) | 0.100 ± 0.000 | – | | |"), "{md}");
        assert!(table1_csv(&t).unwrap().starts_with("method,push_cube_goal_shift_max,"));
        // A goal shift of the quadruped is another column than the push-cube's.
        let mut mixed = runs.clone();
        mixed.push(record("obgd", "goal-shift", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false));
        let t = Tables::new(&mixed);
        let labels: Vec<String> = t.columns.iter().map(Column::label).collect();
        assert_eq!(labels, ["Goal Shift", "Push Cube (Goal Shift)", "Transport Box (Impaired Joints)"]);
        assert!(table1_markdown(&t, &[], Window::AfterStart).starts_with("# Tables 1 and 3."));
        assert_eq!(panels(&mixed).len(), 3);
    }

    #[test]
    fn worlds_without_success_are_tabulated_by_return() {
        // Pendulum-like returns; M1 = steps 30, 40 (world step ≥ 20): seed 0 → max −500, mean −600, MASD
        // 200; seed 1 → max −600, mean −700, MASD 200.
        let runs = vec![
            external("obgd", 0, &[-1200.0, -1000.0, -900.0, -700.0, -500.0], false),
            external("obgd", 1, &[-1100.0, -1000.0, -1000.0, -800.0, -600.0], false),
        ];
        let t = Tables::new(&runs);
        let col = Column { task: "external", scenario: "custom", measure: Measure::Return };
        assert_eq!(t.columns, [col]);
        let c = t.cell(&t.rows[0], col).unwrap();
        assert!((c.max.mean + 550.0).abs() < 1e-9 && (c.max.std - 50.0).abs() < 1e-9, "{c:?}");
        assert!((c.mean.mean + 650.0).abs() < 1e-9 && (c.mean.std - 50.0).abs() < 1e-9, "{c:?}");
        assert!((c.masd.unwrap().mean - 200.0).abs() < 1e-9, "{c:?}");
        let md = table1_markdown(&t, &[], Window::AfterStart);
        assert!(md.starts_with("# Average returns ± std across seeds on external adaptation scenarios\n"), "{md}");
        assert!(md.contains("| Method | external (custom) Max return | external (custom) Mean return |"), "{md}");
        assert!(md.contains("| ObGD | **-550.000** ± 50.000 | **-650.000** ± 50.000 |"), "{md}");
        assert!(md.contains("SEED's success < 0.5 rule does not apply to returns"), "{md}");
        assert!(!md.contains("success rates"), "{md}");
        let seed_md = table1_markdown(&t, &[], Window::SeedScript);
        assert!(
            seed_md.contains("their M1 starts at the first evaluation with step ≥ the scenario's start"),
            "{seed_md}"
        );
        let md2 = table2_markdown(&t, &[], Window::AfterStart);
        assert!(md2.starts_with("# Average MASD of the return ± std across seeds during the external"), "{md2}");
        assert!(md2.contains("| Method | external (custom) return |"), "{md2}");
        assert!(md2.contains("| ObGD | 200.000 ± 0.000 |"), "{md2}");
        assert!(
            table1_csv(&t).unwrap().starts_with("method,external_custom_return_max,external_custom_return_max_std,")
        );
        assert!(table2_csv(&t).unwrap().starts_with("method,external_custom_return_masd,"));
        let p = panels(&runs);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].column.measure, Measure::Return);
        assert_eq!(
            p[0].curves[0].points.iter().map(|q| q.1).collect::<Vec<_>>(),
            [-1150.0, -1000.0, -950.0, -750.0, -550.0]
        );
    }

    #[test]
    fn success_and_return_are_never_averaged_together() {
        // Seed 2's world reported success (another version of the script, say): its own column.
        let runs = vec![
            external("obgd", 0, &[-1200.0, -1000.0, -900.0, -700.0, -500.0], false),
            external("obgd", 1, &[-1100.0, -1000.0, -1000.0, -800.0, -600.0], false),
            external("obgd", 2, &[0.0, 0.1, 0.2, 0.4, 0.6], true),
            record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.2, 0.6], false),
        ];
        let t = Tables::new(&runs);
        let ext = |measure| Column { task: "external", scenario: "custom", measure };
        let quad = Column { task: "quadruped-reach", scenario: "broken-leg", measure: Measure::Success };
        assert_eq!(t.columns, [quad, ext(Measure::Success), ext(Measure::Return)]);
        let row = &t.rows[0];
        assert_eq!(t.cell(row, ext(Measure::Return)).unwrap().seeds, [0, 1]);
        let success = t.cell(row, ext(Measure::Success)).unwrap();
        assert_eq!((success.seeds.as_slice(), success.max.mean), (&[2][..], 0.6));
        assert_eq!(t.split_measures.len(), 1, "{:?}", t.split_measures);
        let md = table1_markdown(&t, &[], Window::AfterStart);
        assert!(
            md.starts_with(
                "# Average success rates (returns where marked) ± std across seeds on quadruped and external"
            ),
            "{md}"
        );
        assert!(md.contains("| Broken Leg Max | Broken Leg Mean | external (custom) Max | external (custom) Mean | external (custom) Max return |"), "{md}");
        assert!(
            md.contains(
                "Measured apart:\n\n- ObGD in external (custom): some runs' worlds report success and some do not"
            ),
            "{md}"
        );
        // The bold best is per column: a return is never compared with a success rate.
        assert!(md.contains("| ObGD | **0.600** ± 0.000 | **0.400** ± 0.000 | **0.600** ± 0.000 | **0.500** ± 0.000 | **-550.000** ± 50.000 (n=2) |"), "{md}");
        let md2 = table2_markdown(&t, &[], Window::AfterStart);
        assert!(md2.contains("# Average MASD (of the return where marked) ± std"), "{md2}");
        assert_eq!(panels(&runs).len(), 3);
    }
}
