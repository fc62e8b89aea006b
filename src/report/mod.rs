//! `streamrl report`: the paper's Table 1 (quadruped) or Table 3 (manipulation) of max / mean success
//! over M1, Table 2 (MASD over M1) and learning curves in the style of its Fig. 3, from a sweep's run
//! directories.
//!
//! Runs are found as `<dir>/<experiment>/<seed>/` with a resolved `config.toml`, a `run.json` and an
//! `eval.csv`; only runs whose `run.json` says `complete` and whose `eval.csv` has every evaluation the
//! config schedules count (the others are listed in the tables' notes). A run's row is its method (the
//! paper's names and order, [`ROWS`]) or, for evaluate-only runs ([`crate::evaluate`]), "Pretrained
//! Policy" / "Pretrained Policy (with LN)"; its column ([`Column`]) is its task and its scenario,
//! the preset named in the resolved config ([`crate::metrics::scenario_name`]). Per run the
//! metrics are taken over M1 ([`crate::metrics::adaptation_window`]); per cell they are averaged over seeds
//! (mean ± population std).

mod collect;
mod curves;
#[cfg(test)]
mod fixtures;
mod layout;
mod plots;
mod tables;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

pub use collect::{RunRecord, collect};
pub use curves::{Curve, Panel, panels};
pub use layout::{Column, ROWS, RowKey, SCENARIOS, row_key};
pub use plots::plot_curves;
pub(crate) use tables::pm;
pub use tables::{Cell, Tables, table1_csv, table1_markdown, table2_csv, table2_markdown};

use crate::metrics::Window;

/// What `streamrl report` wrote.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// Complete runs used.
    pub runs: usize,
    /// Runs left out, with the reason.
    pub left_out: Vec<String>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Where the reproduction page goes and what it is made from ([`crate::paper`]).
#[derive(Debug, Clone)]
pub struct PageOptions {
    /// Directory with the paper's `table1.csv`, `table2.csv` and `findings.toml`.
    pub paper: PathBuf,
    /// The page to write, e.g. `results/README.md`.
    pub page: PathBuf,
    /// The command line, quoted on the page.
    pub command: String,
}

/// Read the runs under `dirs` and write `table1.md`, `table1.csv` (`table3.*` when every run is a
/// manipulation task, as in the paper), `table2.md`, `table2.csv`, `curves.png` and `curves.svg` into
/// `out` (default: the one dir), and the reproduction page when `page` says where.
pub fn write(
    dirs: &[PathBuf],
    out: Option<&Path>,
    window: Window,
    page: Option<&PageOptions>,
) -> anyhow::Result<ReportSummary> {
    let (runs, left_out) = collect(dirs, window)?;
    let names = || dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ");
    if runs.is_empty() {
        bail!("no complete runs under {} ({} left out)", names(), left_out.len());
    }
    let out = match (out, dirs) {
        (Some(o), _) => o,
        (None, [one]) => one.as_path(),
        (None, _) => bail!("several results directories ({}): say where the report goes with --out", names()),
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let tables = Tables::new(&runs);
    let mut files = Vec::new();
    let mut put = |name: &str, text: String| -> anyhow::Result<()> {
        let p = out.join(name);
        common::records::write_atomic(&p, text.as_bytes()).with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
        Ok(())
    };
    // The success table is the paper's Table 3 when every column is a manipulation task.
    let success = if tables.manipulation_only() { "table3" } else { "table1" };
    put(&format!("{success}.md"), table1_markdown(&tables, &left_out, window))?;
    put(&format!("{success}.csv"), table1_csv(&tables)?)?;
    put("table2.md", table2_markdown(&tables, &left_out, window))?;
    put("table2.csv", table2_csv(&tables)?)?;
    let panels = panels(&runs);
    if !panels.is_empty() {
        let (png, svg) = (out.join("curves.png"), out.join("curves.svg"));
        plot_curves(&panels, &png, &svg)?;
        files.extend([png, svg]);
    }
    if let Some(p) = page {
        files.push(crate::paper::write(&p.paper, &p.page, &tables, &runs, &left_out, &p.command)?);
    }
    Ok(ReportSummary { runs: runs.len(), left_out, files })
}
