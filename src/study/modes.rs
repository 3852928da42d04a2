//! The paper's Table 1: execution modes verified by complete successful demonstrations, reference-only
//! (the demonstrated contacts and the observed order) against knowdemo (every admissible alternative and
//! order), on Drawer Storage, Two-Fruit Placement and Close Microwave; plus the spread of the door contact
//! positions of Close Microwave's verified demonstrations. With `--from references`, a third
//! configuration (`from_references`) runs knowdemo on the knowledge with its variations removed and then
//! completed, next to the hand-written one.
//!
//! A mode is a contact strategy plus a valid subtask order (`ExecutionMode::id`); contact positions and
//! the plate chosen are not modes. Each (task, config) is one `generate` run into `DIR/<task>/<config>/`
//! (its episodes and `summary.json` stay there); the rows go to `DIR/modes.csv` and `DIR/modes.md`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::attempt::{CandidateRun, Outcome};
use crate::generate::GenerateSummary;

/// The tasks of Table 1, in the paper's order.
pub const MODE_TASKS: [&str; 3] = ["drawer_storage", "two_fruit_placement", "close_microwave"];

/// The paper's Table 1: verified modes (reference-only, knowdemo).
pub const PAPER_MODES: [(&str, usize, usize); 3] = [
    ("drawer_storage", 1, 2),
    ("two_fruit_placement", 1, 2),
    ("close_microwave", 1, 1),
];

/// The task whose contact positions are reported ([`contact_spread`]).
pub const SPREAD_TASK: &str = "close_microwave";

/// A configuration of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModesConfig {
    /// Only the demonstrated contacts and the observed order.
    ReferenceOnly,
    /// Every admissible alternative and order.
    Knowdemo,
    /// Every admissible alternative and order of the knowledge with its variations removed and then
    /// completed (`knowdemo complete`): what the references and the goals alone yield.
    FromReferences,
}

impl ModesConfig {
    /// The `config` column value and run folder name.
    pub fn name(self) -> &'static str {
        match self {
            ModesConfig::ReferenceOnly => "reference_only",
            ModesConfig::Knowdemo => "knowdemo",
            ModesConfig::FromReferences => "from_references",
        }
    }

    /// Whether candidates keep only the demonstrated contacts and order.
    pub fn reference_only(self) -> bool {
        self == ModesConfig::ReferenceOnly
    }
}

impl std::fmt::Display for ModesConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The two configurations compared, in table order.
pub const CONFIGS: [ModesConfig; 2] = [ModesConfig::ReferenceOnly, ModesConfig::Knowdemo];

/// The configurations of a study: [`CONFIGS`], then [`ModesConfig::FromReferences`] when asked for.
pub fn configs(from_references: bool) -> Vec<ModesConfig> {
    let mut c = CONFIGS.to_vec();
    if from_references {
        c.push(ModesConfig::FromReferences);
    }
    c
}

/// One row of `modes.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModesRow {
    pub task: String,
    pub config: ModesConfig,
    pub verified_modes: usize,
    pub verified_demos: usize,
    pub attempts: usize,
    /// Verified demonstrations per mode id.
    pub modes: BTreeMap<String, u64>,
}

impl ModesRow {
    /// The row of one generation run.
    pub fn from_summary(config: ModesConfig, summary: &GenerateSummary) -> ModesRow {
        ModesRow {
            task: summary.task.clone(),
            config,
            verified_modes: summary.modes.len(),
            verified_demos: summary.verified,
            attempts: summary.attempts,
            modes: summary.modes.clone(),
        }
    }
}

/// The spread of contact positions (in the contacted part's frame, m) over verified demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactSpread {
    pub task: String,
    pub config: ModesConfig,
    pub subtask: String,
    /// The contacted part (a door panel's pushes and its handle's grasps are spread apart: each in its
    /// own frame).
    pub part: String,
    pub positions: Vec<[f64; 3]>,
    /// Per axis: max - min.
    pub extent_m: [f64; 3],
    /// Per axis: standard deviation.
    pub std_m: [f64; 3],
}

/// The contact positions of the verified attempts of a run, per articulation subtask and contacted part.
pub fn contact_spread(
    config: ModesConfig,
    run: &CandidateRun,
    summary: &GenerateSummary,
) -> Vec<ContactSpread> {
    let verified: Vec<usize> = summary
        .outcomes
        .iter()
        .filter(|o| o.failure.is_none() && o.episode.is_some())
        .map(|o| o.attempt)
        .collect();
    let mut by_subtask: BTreeMap<(String, String), Vec<[f64; 3]>> = BTreeMap::new();
    for attempt in &run.attempts {
        if !verified.contains(&attempt.index) {
            continue;
        }
        let Outcome::Candidate(c) = &attempt.outcome else {
            continue;
        };
        for step in &c.steps {
            if let Some(p) = step.contact_in_part {
                let part = step.alternative.split('/').next().unwrap_or_default();
                by_subtask
                    .entry((step.subtask.clone(), part.to_string()))
                    .or_default()
                    .push([p.x, p.y, p.z]);
            }
        }
    }
    by_subtask
        .into_iter()
        .map(|((subtask, part), positions)| {
            let n = positions.len().max(1) as f64;
            let mut extent = [0.0; 3];
            let mut std = [0.0; 3];
            for axis in 0..3 {
                let v: Vec<f64> = positions.iter().map(|p| p[axis]).collect();
                let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mean = v.iter().sum::<f64>() / n;
                extent[axis] = if v.is_empty() { 0.0 } else { hi - lo };
                std[axis] = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            }
            ContactSpread {
                task: summary.task.clone(),
                config,
                subtask,
                part,
                positions,
                extent_m: extent,
                std_m: std,
            }
        })
        .collect()
}

/// `modes.csv`: `task,config,verified_modes,verified_demos,attempts`.
pub fn modes_csv(rows: &[ModesRow]) -> String {
    let mut out = String::from("task,config,verified_modes,verified_demos,attempts\n");
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{}",
            r.task, r.config, r.verified_modes, r.verified_demos, r.attempts
        );
    }
    out
}

/// `modes.md`: the table beside the paper's numbers, the modes found, the contact spread, the command.
pub fn modes_markdown(rows: &[ModesRow], spreads: &[ContactSpread], command: &str) -> String {
    let mut out = String::from("# Verified execution modes (the paper's Table 1)\n\n");
    let _ = writeln!(out, "Produced by `{command}`.\n");
    out.push_str("| task | config | verified modes | paper | verified demos / attempts |\n|---|---|---|---|---|\n");
    for r in rows {
        let paper = PAPER_MODES
            .iter()
            .find(|(t, _, _)| *t == r.task)
            .map(|(_, reference, ours)| {
                if r.config.reference_only() {
                    reference.to_string()
                } else {
                    ours.to_string()
                }
            })
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} / {} |",
            r.task, r.config, r.verified_modes, paper, r.verified_demos, r.attempts
        );
    }
    out.push_str("\n## Modes\n\n");
    for r in rows {
        let _ = writeln!(out, "- {} / {}:", r.task, r.config);
        if r.modes.is_empty() {
            out.push_str("  - (none verified)\n");
        }
        for (m, n) in &r.modes {
            let _ = writeln!(out, "  - `{m}`: {n}");
        }
    }
    if !spreads.is_empty() {
        out.push_str("\n## Contact positions (part frame)\n\n| task | config | subtask | part | demos | extent x/y/z (mm) | std x/y/z (mm) |\n|---|---|---|---|---|---|---|\n");
        for s in spreads {
            let mm =
                |v: [f64; 3]| format!("{:.0} / {:.0} / {:.0}", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3);
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                s.task,
                s.config,
                s.subtask,
                s.part,
                s.positions.len(),
                mm(s.extent_m),
                mm(s.std_m)
            );
        }
    }
    out
}

/// The run folder of a (task, config) inside the study folder.
pub fn run_dir(out: &Path, task: &str, config: ModesConfig) -> PathBuf {
    out.join(task).join(config.name())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(task: &str, config: ModesConfig, modes: &[&str]) -> ModesRow {
        ModesRow {
            task: task.into(),
            config,
            verified_modes: modes.len(),
            verified_demos: modes.len() * 2,
            attempts: 10,
            modes: modes.iter().map(|m| (m.to_string(), 2)).collect(),
        }
    }

    #[test]
    fn csv_has_the_interface_columns() {
        let csv = modes_csv(&[
            row("drawer_storage", ModesConfig::ReferenceOnly, &["a"]),
            row("drawer_storage", ModesConfig::Knowdemo, &["a", "b"]),
        ]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "task,config,verified_modes,verified_demos,attempts"
        );
        assert_eq!(lines[1], "drawer_storage,reference_only,1,2,10");
        assert_eq!(lines[2], "drawer_storage,knowdemo,2,4,10");
    }

    #[test]
    fn from_references_adds_rows_after_the_papers_configurations() {
        assert_eq!(configs(false), CONFIGS.to_vec());
        assert_eq!(
            configs(true),
            vec![
                ModesConfig::ReferenceOnly,
                ModesConfig::Knowdemo,
                ModesConfig::FromReferences
            ]
        );
        assert!(!ModesConfig::FromReferences.reference_only());
        let csv = modes_csv(&[row("close_microwave", ModesConfig::FromReferences, &["a"])]);
        assert_eq!(
            csv.lines().nth(1),
            Some("close_microwave,from_references,1,2,10")
        );
        let md = modes_markdown(
            &[row("close_microwave", ModesConfig::FromReferences, &["a"])],
            &[],
            "c",
        );
        assert!(
            md.contains("| close_microwave | from_references | 1 | 1 | 2 / 10 |"),
            "{md}"
        );
    }

    #[test]
    fn markdown_puts_the_papers_numbers_beside_ours() {
        let md = modes_markdown(
            &[row("drawer_storage", ModesConfig::Knowdemo, &["x", "y"])],
            &[],
            "knowdemo study modes --out d",
        );
        assert!(
            md.contains("| drawer_storage | knowdemo | 2 | 2 | 4 / 10 |"),
            "{md}"
        );
        assert!(md.contains("`x`: 2"));
        assert!(md.contains("knowdemo study modes --out d"));
    }
}
