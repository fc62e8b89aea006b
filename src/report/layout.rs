//! Where a run goes in the paper's tables and figure: its row (the method, or the frozen policy an
//! evaluate-only run evaluated) and its column (task and scenario), in the paper's order and with its
//! labels.

use common::config::{Method, RunConfig};

use crate::metrics::{self, Measure};

/// Table 1's learning rows, in the paper's order: (method, label). Methods not listed
/// follow them under their config name.
pub const ROWS: [(Method, &str); 7] = [
    (Method::Adam, "Adam"),
    (Method::ObGd, "ObGD"),
    (Method::AdaptiveObGd, "AdaptiveObGD"),
    (Method::AdaptiveObGdCbp, "AdaptiveObGD + CBP"),
    (Method::AdaptiveObGdLn, "AdaptiveObGD + LN"),
    (Method::PpoNoWarmStart, "Batch PPO (No Warm-Start)"),
    (Method::Ppo, "Batch PPO"),
];

/// Table 1's columns in the paper's order: (preset, label); other scenarios follow.
pub const SCENARIOS: [(&str, &str); 5] = [
    ("broken-leg", "Broken Leg"),
    ("goal-shift", "Goal Shift"),
    ("slippery-floor", "Slippery Floor"),
    ("impaired-joints", "Impaired Joints"),
    ("none", "No Change"),
];

/// The tasks in the paper's order (Table 1 is the quadruped's, Table 3 the manipulation tasks') and the
/// name their columns carry; the quadruped's columns are named by scenario alone, as in Table 1.
const TASKS: [(&str, &str); 3] =
    [("quadruped-reach", ""), ("push-cube", "Push Cube"), ("transport-box", "Transport Box")];

/// A table column and a plot panel: one scenario of one task, and what its numbers are of. Runs whose
/// worlds report no success are measured by their return (docs/experiment.md, "Metrics"), so they are
/// columns of their own and never averaged with success rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Column {
    /// Task config name, e.g. `push-cube`.
    pub task: &'static str,
    /// Scenario preset name (`custom` if none matches).
    pub scenario: &'static str,
    /// Success rate, or return.
    pub measure: Measure,
}

impl Column {
    /// The column of a run measured by `measure`.
    pub fn of(cfg: &RunConfig, measure: Measure) -> Self {
        Self { task: cfg.task.name.name(), scenario: metrics::scenario_name(cfg), measure }
    }

    /// A column of the quadruped's table (Table 1).
    pub fn is_quadruped(&self) -> bool {
        self.task == TASKS[0].0
    }

    /// A column of the manipulation tasks' table (Table 3).
    pub fn is_manipulation(&self) -> bool {
        TASKS[1..].iter().any(|(t, _)| *t == self.task)
    }

    /// Sort key: the paper's task order, then its scenario order, success before return.
    pub(super) fn rank(&self) -> (usize, usize, &'static str, &'static str, Measure) {
        let task = TASKS.iter().position(|(t, _)| *t == self.task).unwrap_or(TASKS.len());
        (task, scenario_label(self.scenario).0, self.task, self.scenario, self.measure)
    }

    /// What the column's numbers are: " return" after its Max/Mean headers for a return column,
    /// nothing for success rates.
    pub(super) fn unit(&self) -> &'static str {
        match self.measure {
            Measure::Success => "",
            Measure::Return => " return",
        }
    }

    /// "Broken Leg" for the quadruped (Table 1), "Push Cube (Goal Shift)" for the others (Table 3).
    pub fn label(&self) -> String {
        let scenario = scenario_label(self.scenario).1;
        match TASKS.iter().find(|(t, _)| *t == self.task) {
            Some((_, "")) => scenario,
            Some((_, task)) => format!("{task} ({scenario})"),
            None => format!("{} ({scenario})", self.task),
        }
    }

    /// CSV column prefix: `broken_leg` for the quadruped, `push_cube_goal_shift` for the others,
    /// `external_none_return` for a return column.
    pub(super) fn csv_key(&self) -> String {
        let key =
            if self.is_quadruped() { self.scenario.to_string() } else { format!("{}-{}", self.task, self.scenario) };
        format!("{key}{}", self.unit()).replace(['-', ' '], "_")
    }
}

/// A table row: its position and its label.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RowKey {
    /// Sort rank (the paper's order).
    pub rank: usize,
    /// Label, e.g. "AdaptiveObGD + LN".
    pub label: String,
    /// Whether the row is an evaluate-only policy (no learning, no Mean column, no MASD).
    pub evaluate_only: bool,
}

/// The row of a run: its method, or the kind of frozen policy an evaluate-only run evaluated.
pub fn row_key(cfg: &RunConfig, evaluate_only: bool) -> RowKey {
    let name = cfg.learner.method.name();
    if evaluate_only {
        let ln = cfg.learner.method.layer_norm();
        let (rank, label) = match (cfg.learner.pretrained.is_some(), ln) {
            (true, false) => (ROWS.len(), "Pretrained Policy"),
            (true, true) => (ROWS.len() + 1, "Pretrained Policy (with LN)"),
            (false, false) => (ROWS.len() + 2, "Fresh Network (no checkpoint)"),
            (false, true) => (ROWS.len() + 3, "Fresh Network (with LN, no checkpoint)"),
        };
        return RowKey { rank, label: label.into(), evaluate_only };
    }
    match ROWS.iter().position(|(m, _)| *m == cfg.learner.method) {
        Some(i) => RowKey { rank: i, label: format!("{}{}", ROWS[i].1, variant(cfg)), evaluate_only },
        None => RowKey { rank: ROWS.len() + 10, label: name.into(), evaluate_only },
    }
}

/// What sets a run's CBP apart from the method's defaults, as a label suffix, e.g. " (ρ = 1e-5)": such a
/// run is its own row beside the method's, not another seed of it.
fn variant(cfg: &RunConfig) -> String {
    let (cbp, default) = (&cfg.learner.cbp, common::config::CbpConfig::default());
    if cfg.learner.method != common::config::Method::AdaptiveObGdCbp || *cbp == default {
        return String::new();
    }
    let mut parts = Vec::new();
    if cbp.replacement_rate != default.replacement_rate {
        parts.push(format!("ρ = {:e}", cbp.replacement_rate));
    }
    if cbp.utility != default.utility {
        parts.push(format!("{} utility", cbp.utility.name()));
    }
    if cbp.maturity != default.maturity {
        parts.push(format!("m = {}", cbp.maturity));
    }
    if cbp.decay != default.decay {
        parts.push(format!("η = {}", cbp.decay));
    }
    format!(" ({})", parts.join(", "))
}

/// Column rank and label of a scenario preset name.
fn scenario_label(name: &str) -> (usize, String) {
    match SCENARIOS.iter().position(|(n, _)| *n == name) {
        Some(i) => (i, SCENARIOS[i].1.to_string()),
        None => (SCENARIOS.len(), name.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::cfg;

    #[test]
    fn a_cbp_run_off_the_defaults_is_a_row_of_its_own() {
        let mut c = cfg("adaptive-obgd+cbp", "broken-leg", true, 0);
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD + CBP");
        c.learner.cbp.replacement_rate = 1e-5;
        let variant = row_key(&c, false);
        assert_eq!(variant.label, "AdaptiveObGD + CBP (ρ = 1e-5)");
        c.learner.cbp.utility = common::config::CbpUtility::ActivityWeighted;
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD + CBP (ρ = 1e-5, activity-weighted utility)");
        assert_eq!(variant.rank, row_key(&cfg("adaptive-obgd+cbp", "broken-leg", true, 0), false).rank);
    }

    #[test]
    fn unknown_methods_and_fresh_networks_have_honest_labels() {
        let c = cfg("adaptive-obgd", "broken-leg", false, 0);
        assert_eq!(row_key(&c, true).label, "Fresh Network (no checkpoint)");
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD");
        let ln = cfg("adaptive-obgd+ln", "broken-leg", false, 0);
        assert_eq!(row_key(&ln, true).label, "Fresh Network (with LN, no checkpoint)");
    }
}
