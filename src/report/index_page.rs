//! The report's index page: the run (task, instruction, settings, seed, how it ended), the funnel from
//! attempts to verified demonstrations, failures by stage, key, subtask and predicate, the execution
//! modes, time per stage, plan quality across attempts, and the lists of episodes and failed attempts.

use std::collections::BTreeMap;

use super::charts::{bar_chart, format_value, histogram};
use super::html::{escape, figure, note, page, table, Cell};
use super::load::{RunData, RunStatus};
use super::ReportError;

/// What the index links to for one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLink {
    /// The episode file (`episodes/episode_N.mcap`).
    pub file: String,
    /// Its page, relative to the index.
    pub page: String,
    /// Its replay page, relative to the index, when one was written.
    pub replay: Option<String>,
}

/// The stage of a failure key: the part before its first `:` (`plan`, `verify`, `grasp`, ...).
pub fn stage_of(key: &str) -> &str {
    key.split(':').next().unwrap_or(key)
}

/// The subtask a failure key names: `<stage>:<subtask>/<rest>` (`verify:close/joint_closed`,
/// `plan:close/push:collision`, `placement:insert_banana/no_placement`); keys of failures outside any
/// subtask (`plan:timing:check_failed`, `simulate:...`) name none.
pub fn subtask_of(key: &str) -> Option<&str> {
    let (_, rest) = key.split_once(':')?;
    let (subtask, _) = rest.split_once('/')?;
    (!subtask.is_empty() && !subtask.contains(':')).then_some(subtask)
}

fn sum_by<'a>(
    counts: &'a BTreeMap<String, u64>,
    group: impl Fn(&'a str) -> Option<&'a str>,
) -> Vec<(String, f64)> {
    let mut out: BTreeMap<&str, u64> = BTreeMap::new();
    for (k, n) in counts {
        if let Some(g) = group(k) {
            *out.entry(g).or_default() += n;
        }
    }
    sorted_desc(
        out.into_iter()
            .map(|(k, n)| (k.to_string(), n as f64))
            .collect(),
    )
}

/// Largest first; ties in name order.
fn sorted_desc(mut bars: Vec<(String, f64)>) -> Vec<(String, f64)> {
    bars.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    bars
}

fn status_note(data: &RunData) -> String {
    let mut out = String::new();
    let s = &data.summary;
    match data.status {
        RunStatus::Finished => {}
        RunStatus::Interrupted => out.push_str(&note(
            "status",
            &format!(
                "Interrupted run: Ctrl-C stopped it after {} attempt(s){}.",
                s.attempts,
                data.planned_attempts()
                    .map(|n| format!(" of {n}"))
                    .unwrap_or_default()
            ),
        )),
        RunStatus::Unfinished => out.push_str(&note(
            "status",
            &format!(
                "Interrupted run: there is no summary.json (the process ended before writing it, or is \
                 still running); this report folds the {} finished attempt(s) in journal.jsonl{}.",
                s.attempts,
                data.planned_attempts()
                    .map(|n| format!(" (the run was to make {n})"))
                    .unwrap_or_default()
            ),
        )),
    }
    if s.verified == 0 {
        out.push_str(&note(
            "no-verified",
            "No verified episodes: no attempt of this run was verified and recorded.",
        ));
    }
    out
}

fn run_table(data: &RunData, instruction: Option<&str>) -> String {
    let s = &data.summary;
    let instruction = instruction
        .map(str::to_owned)
        .or_else(|| data.episodes.first().map(|e| e.task.clone()))
        .unwrap_or_else(|| "(not recorded: no episode)".into());
    let status = match data.status {
        RunStatus::Finished => "finished",
        RunStatus::Interrupted => "interrupted (Ctrl-C)",
        RunStatus::Unfinished => "interrupted (no summary.json)",
    };
    let mut rows = vec![
        vec![Cell::Text("task".into()), Cell::Text(s.task.clone())],
        vec![Cell::Text("instruction".into()), Cell::Text(instruction)],
        vec![Cell::Text("status".into()), Cell::Text(status.into())],
        vec![
            Cell::Text("dataset".into()),
            Cell::Text(data.dir.display().to_string()),
        ],
    ];
    for (k, v) in data.settings() {
        rows.push(vec![Cell::Text(k), Cell::Text(v)]);
    }
    let rate = |name: &str, v: Option<f64>| {
        vec![
            Cell::Text(name.into()),
            Cell::Num(v.map(format_value).unwrap_or_else(|| "-".into())),
        ]
    };
    rows.push(rate("verified / planned", s.verified_fraction_of_plans));
    rows.push(rate("verified per minute", s.verified_per_minute));
    rows.push(rate("simulation real-time factor", s.real_time_factor));
    rows.push(rate("median planning time (s)", s.planning_median_s));
    table(&["", ""], &rows)
}

fn counts_table(header: [&str; 2], bars: &[(String, f64)]) -> String {
    let rows: Vec<Vec<Cell>> = bars
        .iter()
        .map(|(k, n)| vec![Cell::Num(format_value(*n)), Cell::Text(k.clone())])
        .collect();
    table(&header, &rows)
}

fn chart(
    id: &str,
    svg: Result<Option<String>, super::charts::ChartError>,
    empty: &str,
) -> Result<String, ReportError> {
    Ok(figure(id, svg?.as_deref(), empty))
}

fn failures_section(data: &RunData) -> Result<String, ReportError> {
    let s = &data.summary;
    let mut out = String::from("<h2 id=\"failures\">Failures</h2>\n");
    out.push_str(
        "<p>Each failed attempt counts once, under its first failure key \
         (<code>stage:…</code>); the failed monitors count every failed predicate of the simulated \
         attempts.</p>\n<div class=\"charts\">",
    );
    let by_stage = sum_by(&s.failures, |k| Some(stage_of(k)));
    out.push_str(&chart(
        "failures-stage",
        bar_chart("Failed attempts by stage", &by_stage),
        "No failed attempt.",
    )?);
    let by_subtask = sum_by(&s.failures, subtask_of);
    out.push_str(&chart(
        "failures-subtask",
        bar_chart("Failed attempts by subtask", &by_subtask),
        "No attempt failed inside a subtask.",
    )?);
    let by_key = sorted_desc(
        s.failures
            .iter()
            .map(|(k, n)| (k.clone(), *n as f64))
            .collect(),
    );
    out.push_str(&chart(
        "failures-key",
        bar_chart("Failed attempts by failure key", &by_key),
        "No failed attempt.",
    )?);
    let by_predicate = sorted_desc(
        s.predicate_failures
            .iter()
            .map(|(k, n)| (k.clone(), *n as f64))
            .collect(),
    );
    out.push_str(&chart(
        "failures-predicate",
        bar_chart("Failed monitors by subtask/predicate", &by_predicate),
        "No monitor failed.",
    )?);
    out.push_str("</div>\n");
    if !by_key.is_empty() {
        out.push_str(&counts_table(["attempts", "failure key"], &by_key));
    }
    Ok(out)
}

fn quality_section(data: &RunData) -> Result<String, ReportError> {
    let o = &data.summary.outcomes;
    let pick = |f: fn(&crate::generate::AttemptOutcome) -> Option<f64>| -> Vec<f64> {
        o.iter().filter_map(f).collect()
    };
    let duration = pick(|o| o.duration_s);
    let path = pick(|o| o.path_length_rad);
    let jerk = pick(|o| o.max_jerk);
    let clearance: Vec<f64> = pick(|o| o.min_clearance_m)
        .into_iter()
        .map(|c| c * 1e3)
        .collect();
    let mut out = String::from("<h2 id=\"quality\">Plan quality</h2>\n");
    out.push_str(&format!(
        "<p>Over the {} planned attempt(s): the timed plan's duration, its joint-space path length, \
         its largest joint jerk and its minimum robot clearance over the free-space motions (capped at \
         100 mm).</p>\n<div class=\"charts\">",
        duration.len()
    ));
    out.push_str(&chart(
        "quality-duration",
        histogram("Plan duration", "s", &duration),
        "No plan.",
    )?);
    out.push_str(&chart(
        "quality-path",
        histogram("Joint path length", "rad", &path),
        "No plan.",
    )?);
    out.push_str(&chart(
        "quality-jerk",
        histogram("Max joint jerk", "rad/s^3", &jerk),
        "No plan.",
    )?);
    out.push_str(&chart(
        "quality-clearance",
        histogram("Min clearance", "mm", &clearance),
        "No plan with a free-space motion.",
    )?);
    out.push_str("</div>\n");
    Ok(out)
}

fn episodes_section(data: &RunData, links: &[EpisodeLink]) -> String {
    let mut out = String::from("<h2 id=\"episodes\">Episodes</h2>\n");
    if data.episodes.is_empty() {
        out.push_str("<p>No episode was recorded.</p>\n");
        return out;
    }
    let rows: Vec<Vec<Cell>> = data
        .episodes
        .iter()
        .map(|e| {
            let link = links.iter().find(|l| l.file == e.file);
            let page = link.map_or_else(
                || Cell::Text(e.file.clone()),
                |l| {
                    Cell::Html(format!(
                        "<a href=\"{}\">{}</a>",
                        escape(&l.page),
                        escape(&e.file)
                    ))
                },
            );
            let replay = link.and_then(|l| l.replay.as_ref()).map_or_else(
                || Cell::Text("-".into()),
                |r| Cell::Html(format!("<a href=\"{}\">3-D replay</a>", escape(r))),
            );
            vec![
                page,
                Cell::Text(e.mode.clone()),
                Cell::Num(e.frames.to_string()),
                Cell::Num(format!("{:.2}", e.duration_s)),
                replay,
            ]
        })
        .collect();
    out.push_str(&table(
        &[
            "episode",
            "execution mode",
            "frames",
            "duration (s)",
            "replay",
        ],
        &rows,
    ));
    out
}

/// The replay page of a failed attempt's recorded rollout and the simulated seconds it shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedReplay {
    pub page: String,
    pub duration_s: f64,
}

fn failed_attempts_section(data: &RunData, failed_replays: &BTreeMap<u64, FailedReplay>) -> String {
    let rows: Vec<Vec<Cell>> = data
        .summary
        .outcomes
        .iter()
        .filter_map(|o| {
            let key = o.failure.as_ref()?;
            let replay = failed_replays.get(&(o.attempt as u64)).map_or_else(
                || Cell::Text("-".into()),
                |r| {
                    Cell::Html(format!(
                        "<a href=\"{}\">3-D replay</a> (0 to {:.1} s of {:.1} s)",
                        escape(&r.page),
                        r.duration_s,
                        o.sim_time_s
                    ))
                },
            );
            Some(vec![
                Cell::Num(o.attempt.to_string()),
                Cell::Text(key.clone()),
                Cell::Text(o.detail.clone().unwrap_or_default()),
                Cell::Text(o.mode.clone().unwrap_or_default()),
                replay,
            ])
        })
        .collect();
    let mut out = String::from("<h2 id=\"failed-attempts\">Failed attempts</h2>\n");
    if rows.is_empty() {
        out.push_str("<p>No attempt failed.</p>\n");
    } else {
        out.push_str(
            "<p>A replay shows the simulated rollout of an attempt that failed verification \
             (recorded with <code>generate --record-failed</code>): up to a second past the moment \
             its failure was observed (a slip, a touch), or the whole rollout when the failure was \
             decided on the final state.</p>\n",
        );
        out.push_str(&table(
            &[
                "attempt",
                "failure key",
                "detail",
                "claimed execution mode",
                "replay",
            ],
            &rows,
        ));
    }
    out
}

/// The index page of the report of `data`; `instruction` is the task's (from its knowledge) when known.
///
/// Errors: [`ReportError::Chart`].
pub fn index_page(
    data: &RunData,
    instruction: Option<&str>,
    links: &[EpisodeLink],
    failed_replays: &BTreeMap<u64, FailedReplay>,
) -> Result<String, ReportError> {
    let s = &data.summary;
    let mut body = status_note(data);
    body.push_str("<h2 id=\"run\">Run</h2>\n");
    body.push_str(&run_table(data, instruction));
    body.push_str("<h2 id=\"funnel-section\">From attempts to verified demonstrations</h2>\n");
    let funnel: Vec<(String, f64)> = [
        ("attempts", s.attempts),
        ("sampled (reached the planner)", s.candidates),
        ("planned (complete task plans)", s.planned),
        ("simulated", s.simulated),
        ("verified", s.verified),
    ]
    .into_iter()
    .map(|(k, n)| (k.to_string(), n as f64))
    .collect();
    body.push_str(&chart(
        "funnel",
        bar_chart("Attempts through the stages", &funnel),
        "",
    )?);
    body.push_str(&failures_section(data)?);
    body.push_str("<h2 id=\"modes-section\">Execution modes</h2>\n");
    let modes = sorted_desc(
        s.modes
            .iter()
            .map(|(k, n)| (k.clone(), *n as f64))
            .collect(),
    );
    body.push_str(&chart(
        "modes",
        bar_chart("Verified demonstrations per execution mode", &modes),
        "No verified demonstration, so no execution mode.",
    )?);
    if !modes.is_empty() {
        body.push_str(&counts_table(["episodes", "execution mode"], &modes));
    }
    body.push_str("<h2 id=\"time-section\">Time per stage</h2>\n");
    let time: Vec<(String, f64)> = s
        .time_s
        .iter()
        .map(|(k, v)| (format!("{k} (s)"), *v))
        .collect();
    body.push_str(&chart(
        "time",
        bar_chart("Wall-clock seconds per stage", &time),
        "No time recorded.",
    )?);
    body.push_str(&quality_section(data)?);
    body.push_str(&episodes_section(data, links));
    body.push_str(&failed_attempts_section(data, failed_replays));
    let title = format!("knowdemo report: {}", s.task);
    Ok(page(
        &title,
        &[
            ("#run", "run"),
            ("#failures", "failures"),
            ("#episodes", "episodes"),
            ("#failed-attempts", "failed attempts"),
        ],
        &body,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_keys_group_by_stage_and_subtask() {
        assert_eq!(stage_of("plan:grasp:ik_failed"), "plan");
        assert_eq!(stage_of("verify:close/joint_closed"), "verify");
        assert_eq!(subtask_of("verify:close/joint_closed"), Some("close"));
        assert_eq!(subtask_of("labels:open/part_touched"), Some("open"));
        assert_eq!(subtask_of("plan:grasp:ik_failed"), None);
        assert_eq!(subtask_of("plan:close/push:collision"), Some("close"));
        assert_eq!(
            subtask_of("placement:insert_banana/no_placement"),
            Some("insert_banana")
        );
        let counts: BTreeMap<String, u64> = [
            ("verify:close/a".to_string(), 2),
            ("verify:close/b".to_string(), 1),
            ("labels:open/c".to_string(), 4),
            ("plan:x:y".to_string(), 5),
        ]
        .into();
        assert_eq!(
            sum_by(&counts, subtask_of),
            vec![("open".to_string(), 4.0), ("close".to_string(), 3.0)]
        );
        assert_eq!(
            sum_by(&counts, |k| Some(stage_of(k))),
            vec![
                ("plan".to_string(), 5.0),
                ("labels".to_string(), 4.0),
                ("verify".to_string(), 3.0)
            ]
        );
    }
}
