//! Several studies on one plot, `/compare?studies=1,2,3`: the best
//! feasible value of the first objective so far against trial number, one
//! series per study labelled with its sampler; for two-objective studies
//! their Pareto fronts on one plot; and a table of the studies' best
//! trials. Made to compare samplers on one problem ([`problem_key`] groups
//! the studies of the index page that share one).

use super::plot::{esc, svg_plot, Series};
use super::{page, COLORS};
use crate::report::study::{sampler_label, Summary};
use crate::server::{path_id, ApiError, AppState};
use crate::store::TrialRow;
use crate::study::pareto::violation;
use crate::study::space::Direction;
use crate::study::{StudySpec, TrialState};
use axum::extract::{Query, State};
use axum::response::Html;
use serde::Deserialize;
use std::fmt::Write as _;

/// Studies one page compares at most.
pub const MAX_STUDIES: usize = COLORS.len();

#[derive(Debug, Default, Deserialize)]
pub struct CompareQuery {
    /// Study ids separated by commas: `1,2,3`.
    #[serde(default)]
    studies: Option<String>,
}

/// The ids of `?studies=1,2,3`, each once, in the order given. A
/// malformed id is a 404 as on the study page; none, or too many, a 422.
pub fn study_ids(raw: Option<&str>) -> Result<Vec<i64>, ApiError> {
    let mut ids = Vec::new();
    for part in raw.unwrap_or("").split(',').map(str::trim) {
        if part.is_empty() {
            continue;
        }
        let id = path_id(part, "study")?;
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    if ids.is_empty() {
        return Err(ApiError::invalid(
            "studies: give study ids separated by commas, e.g. /compare?studies=1,2",
        ));
    }
    if ids.len() > MAX_STUDIES {
        return Err(ApiError::invalid(format!(
            "studies: at most {MAX_STUDIES} studies on one page, not {}",
            ids.len()
        )));
    }
    Ok(ids)
}

/// The best feasible value of the first objective after each done trial,
/// in trial order, from the first feasible trial on.
pub fn best_so_far(spec: &StudySpec, trials: &[TrialRow]) -> Vec<(f64, f64)> {
    let Some(o) = spec.objectives.first() else {
        return Vec::new();
    };
    let mut done: Vec<&TrialRow> = trials
        .iter()
        .filter(|t| t.state == TrialState::Done)
        .collect();
    done.sort_by_key(|t| t.number);
    let mut best: Option<f64> = None;
    let mut out = Vec::new();
    for t in done {
        let Some(m) = &t.metrics else { continue };
        if let Some(v) = m.get(&o.metric).copied().filter(|v| v.is_finite()) {
            if violation(spec, m) == 0.0 {
                best = Some(match (best, o.direction) {
                    (None, _) => v,
                    (Some(b), Direction::Min) => b.min(v),
                    (Some(b), Direction::Max) => b.max(v),
                });
            }
        }
        if let Some(b) = best {
            out.push((t.number as f64, b));
        }
    }
    out
}

/// What makes two studies the same problem: the spec but its name and
/// sampler (space, scenario, objectives, constraints, costs).
pub fn problem_key(spec: &StudySpec) -> String {
    let mut v = serde_json::to_value(spec).unwrap_or_default();
    if let Some(m) = v.as_object_mut() {
        m.remove("name");
        m.remove("sampler");
    }
    v.to_string()
}

struct Loaded {
    id: i64,
    name: String,
    spec: StudySpec,
    label: String,
    summary: Summary,
    trials: Vec<TrialRow>,
    open: bool,
}

pub async fn compare(
    State(state): State<AppState>,
    query: Result<Query<CompareQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Html<String>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::invalid(e.body_text()))?;
    let ids = study_ids(q.studies.as_deref())?;
    let mut studies = Vec::new();
    for id in ids {
        let row = state.store.study(id).await?;
        let spec = row.spec().map_err(ApiError::from)?;
        let trials = state.store.trials(id).await?;
        let summary = Summary::of(&row, &spec, &trials);
        studies.push(Loaded {
            id,
            name: row.name.clone(),
            label: sampler_label(&spec),
            open: row.state.is_open(),
            spec,
            summary,
            trials,
        });
    }
    let labels: Vec<String> = studies
        .iter()
        .map(|s| format!("study {}: {}", s.id, s.label))
        .collect();
    let list: Vec<String> = studies.iter().map(|s| s.id.to_string()).collect();
    let mut body = format!("<h1>Studies {} compared</h1>", list.join(", "));
    let first = &studies[0].spec;
    let metric = first.objectives[0].metric.clone();
    let same_metric = studies
        .iter()
        .all(|s| s.spec.objectives[0].metric == metric);
    let same_problem = studies
        .iter()
        .all(|s| problem_key(&s.spec) == problem_key(first));
    if !same_problem {
        body.push_str("<p class=\"note\">These studies are not all the same problem (their spaces, scenarios, objectives or constraints differ): their curves compare different things.</p>");
    }
    let y_label = if same_metric {
        format!(
            "best feasible {metric} ({})",
            match first.objectives[0].direction {
                Direction::Min => "min",
                Direction::Max => "max",
            }
        )
    } else {
        "best feasible first objective".to_string()
    };
    let curves: Vec<Series> = studies
        .iter()
        .zip(&labels)
        .enumerate()
        .map(|(k, (s, label))| {
            let points = best_so_far(&s.spec, &s.trials);
            Series {
                name: label,
                line: points.len() >= 2,
                points,
                color: COLORS[k % COLORS.len()],
            }
        })
        .collect();
    body.push_str(&svg_plot(
        &format!(
            "best so far against trial number: {}",
            if same_metric {
                metric.as_str()
            } else {
                "first objectives"
            }
        ),
        "trial number",
        &y_label,
        &curves,
        &[],
    ));
    // Pareto fronts of the two-objective studies.
    let two: Vec<(usize, &Loaded)> = studies
        .iter()
        .enumerate()
        .filter(|(_, s)| s.spec.objectives.len() >= 2)
        .collect();
    if let Some((_, f)) = two.first() {
        let (o0, o1) = (
            f.spec.objectives[0].metric.clone(),
            f.spec.objectives[1].metric.clone(),
        );
        let fronts: Vec<Series> = two
            .iter()
            .map(|(k, s)| {
                let mut pts: Vec<(f64, f64)> = s
                    .trials
                    .iter()
                    .filter(|t| s.summary.pareto.contains(&t.number))
                    .filter_map(|t| {
                        let m = t.metrics.as_ref()?;
                        Some((*m.get(&o0)?, *m.get(&o1)?))
                    })
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series {
                    name: &labels[*k],
                    line: pts.len() >= 2,
                    points: pts,
                    color: COLORS[k % COLORS.len()],
                }
            })
            .collect();
        body.push_str(&svg_plot("Pareto fronts", &o0, &o1, &fronts, &[]));
    }
    let _ = write!(
        body,
        "<table class=\"compared\"><tr><th>study</th><th>name</th><th>sampler</th><th>trials done</th><th>failed</th><th>best trial</th><th>best {}</th><th>stopped</th></tr>",
        if same_metric { esc(&metric) } else { "value".into() }
    );
    for s in &studies {
        let best = s.summary.best.as_ref();
        let m0 = &s.spec.objectives[0].metric;
        let _ = write!(
            body,
            "<tr><td><a href=\"/studies/{id}\">{id}</a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&s.name),
            esc(&s.label),
            s.summary.completed,
            s.summary.failed,
            best.map_or("-".into(), |b| format!(
                "<a href=\"/studies/{}/trials/{n}\">{n}</a>",
                s.id,
                n = b.number
            )),
            best.and_then(|b| b.metrics.get(m0))
                .map_or("-".into(), |v| if same_metric {
                    crate::range::num(*v)
                } else {
                    format!("{} {}", esc(m0), crate::range::num(*v))
                }),
            s.summary
                .stop_reason
                .as_deref()
                .map_or(String::new(), esc),
            id = s.id
        );
    }
    body.push_str("</table>");
    let open = studies.iter().any(|s| s.open);
    Ok(page(
        &format!("studies {} compared", list.join(", ")),
        open,
        &body,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_listed_once_and_bad_ones_answer_like_the_study_page() {
        assert_eq!(study_ids(Some("1, 2,2,3,")).unwrap(), vec![1, 2, 3]);
        let e = study_ids(Some("1,x")).unwrap_err();
        assert_eq!((e.status.as_u16(), e.code), (404, "not_found"));
        assert_eq!(e.detail, "no study 'x'");
        assert_eq!(study_ids(Some("0")).unwrap_err().code, "not_found");
        for none in [None, Some(""), Some(" , ")] {
            assert_eq!(study_ids(none).unwrap_err().status.as_u16(), 422);
        }
        let many: Vec<String> = (1..=MAX_STUDIES + 1).map(|k| k.to_string()).collect();
        assert_eq!(
            study_ids(Some(&many.join(","))).unwrap_err().code,
            "invalid"
        );
    }

    #[test]
    fn best_so_far_counts_feasible_trials_only_and_problems_ignore_the_sampler() {
        let spec: StudySpec = serde_json::from_str(
            r#"{"name":"a","gear":{"helix_deg":{"range":[12,28]}},
                "objectives":[{"metric":"te_rms_um","direction":"min"}],
                "constraints":[{"metric":"ms","max":1.6}],
                "sampler":{"kind":"lhs","trials":4}}"#,
        )
        .unwrap();
        let t = |number: i64, state: TrialState, rms: f64, ms: f64| TrialRow {
            number,
            state,
            params: Default::default(),
            metrics: (state == TrialState::Done).then(|| {
                [("te_rms_um".to_string(), rms), ("ms".to_string(), ms)]
                    .into_iter()
                    .collect()
            }),
            error: None,
            wall_ms: None,
        };
        let trials = vec![
            t(3, TrialState::Done, 8.0, 1.0),
            t(0, TrialState::Done, 5.0, 3.0), // infeasible: never the best
            t(1, TrialState::Done, 9.0, 1.0),
            t(2, TrialState::Failed, 0.0, 0.0),
            t(4, TrialState::Done, 8.5, 1.0),
        ];
        assert_eq!(
            best_so_far(&spec, &trials),
            vec![(1.0, 9.0), (3.0, 8.0), (4.0, 8.0)]
        );
        let mut other = spec.clone();
        other.name = "b".into();
        other.sampler.kind = crate::study::space::SamplerKind::Tpe;
        assert_eq!(problem_key(&spec), problem_key(&other));
        other.constraints.clear();
        assert_ne!(problem_key(&spec), problem_key(&other));
    }
}
