//! The dashboard: plain HTML served by the binary, no build step, no
//! external resources. Plots are server-rendered SVG ([`plot`]) with axes,
//! units and legends; pages refresh every 2 s while a study runs.

mod compare;
mod density;
mod frf;
pub mod large;
mod options;
pub mod parallel;
pub mod plot;
mod sweep;
mod table;
mod trial;
pub mod waterfall;

use crate::server::{path_id, ApiError, AppState, WORKER_LIVE};
use axum::extract::{Path, State};
use axum::response::Html;
use axum::routing::get;
use axum::Router;
use plot::{esc, svg_plot, Plot, Series};
use std::fmt::Write as _;

/// The pages (the state is given by [`crate::server::app`]).
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/", get(index))
        .route("/studies/{id}", get(study))
        .route("/studies/{id}/trials", get(table::trials))
        .route("/studies/{id}/trials/{number}", get(trial::trial))
        .route("/compare", get(compare::compare))
        .route("/frequency-responses", get(frf::frequency_responses))
        .route("/grade-comparisons/{id}", get(grade_comparison))
}

pub(crate) fn page(title: &str, refresh: bool, body: &str) -> Html<String> {
    Html(format!(
        r#"<!doctype html><html><head><meta charset="utf-8"><title>{}</title>{}
<style>body{{font-family:system-ui,sans-serif;margin:24px;color:#222}}table{{border-collapse:collapse}}.params{{overflow-wrap:anywhere;font-family:monospace;font-size:12px}}td,th{{padding:4px 10px;border-bottom:1px solid #ddd;text-align:left}}
.bar{{background:#eee;width:160px;height:10px}}.bar div{{background:#2a7;height:10px}}pre{{background:#f6f6f6;padding:8px;max-height:300px;overflow:auto}}svg.plot{{margin:8px 8px 8px 0;border:1px solid #ddd}}</style></head>
<body><p><a href="/">feedopt studies</a></p>{}</body></html>"#,
        esc(title),
        if refresh {
            r#"<meta http-equiv="refresh" content="2">"#
        } else {
            ""
        },
        body
    ))
}

pub async fn index(State(state): State<AppState>) -> Result<Html<String>, ApiError> {
    let rows = state.store.studies().await?;
    let running = rows.iter().any(|r| r.state.is_open());
    let mut body = String::from("<h1>feedopt studies</h1><table><tr><th>id</th><th>name</th><th>state</th><th>progress</th><th>trials</th><th>failed</th></tr>");
    for r in &rows {
        let frac = if r.trials_total > 0 {
            r.trials_done as f64 / r.trials_total as f64
        } else {
            0.0
        };
        let _ = write!(
            body,
            r#"<tr><td><a href="/studies/{id}">{id}</a></td><td>{}</td><td>{}</td><td><div class="bar"><div style="width:{:.0}%"></div></div></td><td>{}/{}</td><td>{}</td></tr>"#,
            esc(&r.name),
            r.state,
            frac * 100.0,
            r.trials_done,
            r.trials_total,
            r.trials_failed,
            id = r.id
        );
    }
    body.push_str("</table>");
    body.push_str(
        r#"<p><a href="/frequency-responses">Frequency responses of the paper drive</a></p>"#,
    );
    if rows.is_empty() {
        body.push_str("<p>No studies yet: POST a study spec to <code>/v1/studies</code>.</p>");
    }
    if rows.len() >= 2 {
        body.push_str(&compare_links(&rows));
    }
    let comparisons = state.store.comparisons_list().await?;
    if !comparisons.is_empty() {
        body.push_str("<h2>Grade comparisons and manufacturing options</h2><table><tr><th>id</th><th>name</th><th>kind</th><th>status</th></tr>");
        for c in &comparisons {
            let _ = write!(
                body,
                r#"<tr><td><a href="/grade-comparisons/{id}">{id}</a></td><td>{}</td><td>{}</td><td>{}</td></tr>"#,
                esc(&c.name),
                if c.options { "options" } else { "grades" },
                esc(&c.status),
                id = c.id
            );
        }
        body.push_str("</table>");
    }
    let running = running || comparisons.iter().any(|c| c.status == "running");
    // Who runs the trials: this process, or `feedopt work` processes.
    let workers = state.store.workers(WORKER_LIVE).await?;
    let _ = write!(
        body,
        "<h2>Workers</h2><p>Database: {}. {}</p>",
        state.store.backend(),
        if state.local_workers {
            "Studies run in this process, one at a time."
        } else {
            "This service runs no trials; <code>feedopt work</code> processes do."
        }
    );
    if workers.is_empty() {
        body.push_str("<p>No worker has sent a heartbeat in the last minute.</p>");
    } else {
        body.push_str("<table><tr><th>worker</th><th>threads</th><th>trials done</th><th>last heartbeat</th></tr>");
        for w in &workers {
            let ago = w.heartbeat_age_s;
            let _ = write!(
                body,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0} s ago</td></tr>",
                esc(&w.name),
                w.threads,
                w.trials_done,
                ago.max(0.0)
            );
        }
        body.push_str("</table>");
    }
    Ok(page("feedopt studies", running, &body))
}

pub(crate) const COLORS: [&str; 10] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// The index page's way to the comparison page: a link per problem that
/// two or more studies share (to compare their samplers), and a form for
/// any ids.
fn compare_links(rows: &[crate::store::StudyRow]) -> String {
    let mut groups: Vec<(String, Vec<i64>)> = Vec::new();
    for r in rows {
        let Ok(spec) = r.spec() else { continue };
        let key = compare::problem_key(&spec);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, ids)) => ids.push(r.id),
            None => groups.push((key, vec![r.id])),
        }
    }
    let mut out = String::from("<h2>Compare studies</h2>");
    let links: Vec<String> = groups
        .iter()
        .filter(|(_, ids)| ids.len() >= 2)
        .map(|(_, ids)| {
            // The latest studies of the problem, as many as a page holds.
            let ids = &ids[ids.len().saturating_sub(compare::MAX_STUDIES)..];
            let list: Vec<String> = ids.iter().map(i64::to_string).collect();
            format!(
                "<li><a class=\"compare\" href=\"/compare?studies={}\">studies {}</a> (the same problem)</li>",
                list.join(","),
                list.join(", ")
            )
        })
        .collect();
    if !links.is_empty() {
        let _ = write!(out, "<ul>{}</ul>", links.join(""));
    }
    let latest: Vec<String> = rows
        .iter()
        .rev()
        .take(compare::MAX_STUDIES)
        .rev()
        .map(|r| r.id.to_string())
        .collect();
    let _ = write!(
        out,
        "<form action=\"/compare\" method=\"get\">best so far and Pareto fronts of studies <input name=\"studies\" value=\"{}\" size=\"24\"> <button>compare</button></form>",
        latest.join(",")
    );
    out
}

pub async fn study(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> Result<Html<String>, ApiError> {
    let id = path_id(&raw, "study")?;
    let row = state.store.study(id).await?;
    let spec = row.spec().map_err(ApiError::from)?;
    let summary = crate::worker::runner::summarise(&state.store, id).await?;
    let running = row.state.is_open();
    let mut body = format!(
        "<h1>Study {id}: {}</h1><p class=\"sampler\">sampler <b>{}</b>{}</p><p>state <b>{}</b>, {} of {} trials done, {} failed. <a href=\"/studies/{id}/trials\">All trials (a table sortable by any metric)</a></p>",
        esc(&row.name),
        esc(&summary.sampler),
        row.stop_reason.as_deref().map_or(String::new(), |r| format!(
            "; <span class=\"stop-reason\">{}{}</span>",
            if r.starts_with("stop") { "" } else { "stopped: " },
            esc(r)
        )),
        row.state,
        row.trials_done,
        row.trials_total,
        row.trials_failed
    );
    // Point by point up to LARGE_STUDY_TRIALS finished trials; density
    // views above, streamed from the store in bounded memory.
    if row.trials_done > large::LARGE_STUDY_TRIALS {
        let key = (row.trials_done, row.state);
        let kept = {
            let cache = state.large_plots.lock().expect("plot cache");
            cache
                .get(&id)
                .filter(|(k, _)| *k == key)
                .map(|(_, p)| p.clone())
        };
        let plots = match kept {
            Some(p) => p,
            None => {
                let p: std::sync::Arc<str> =
                    large::plots(&state, id, &spec, &summary).await?.into();
                let mut cache = state.large_plots.lock().expect("plot cache");
                cache.insert(id, (key, p.clone()));
                p
            }
        };
        body.push_str(&plots);
    } else {
        body.push_str(&point_plots(&state, id, &spec, &row, &summary).await?);
    }
    if let Some(b) = &summary.best {
        if let Some(a) = state.store.artifacts(id, b.number).await? {
            let _ = write!(
                body,
                "<h2>Best trial <a href=\"/studies/{id}/trials/{}\">{}</a></h2><p class=\"params\">{}</p>",
                b.number,
                b.number,
                esc(&serde_json::to_string(&b.params).unwrap_or_default())
            );
            body.push_str(&trial::trial_plots(&a));
        }
    }
    if !summary.pareto.is_empty() && spec.objectives.len() >= 2 {
        let links: Vec<String> = summary
            .pareto
            .iter()
            .map(|n| format!("<a href=\"/studies/{id}/trials/{n}\">{n}</a>"))
            .collect();
        let _ = write!(body, "<p>Pareto front trials: {}</p>", links.join(" "));
    }
    let _ = write!(
        body,
        "<h2>Spec</h2><pre>{}</pre>",
        esc(&serde_json::to_string_pretty(&spec).unwrap_or_default())
    );
    Ok(page(&format!("study {id}"), running, &body))
}

/// A stored grade comparison: the metric and cost per grade, the
/// tolerance and the recommendation.
pub async fn grade_comparison(
    State(state): State<AppState>,
    Path(raw): Path<String>,
) -> Result<Html<String>, ApiError> {
    let id = path_id(&raw, "grade comparison")?;
    let stored = state.store.grade_comparison(id).await?;
    if stored.spec.is_options() {
        let samples = state.store.comparison_samples(id).await?;
        return Ok(options::page_of(&stored, &samples));
    }
    let crate::store::StoredComparison { name, result, .. } = stored;
    let Some(result) = result else {
        return Err(ApiError::not_found(format!(
            "grade comparison {id} has no result"
        )));
    };
    let rows = &result.grades;
    let metric = result.tolerance.metric.clone();
    let limit = result.tolerance.max;
    // Grades whose run failed have no value to plot.
    let values: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.grade as f64, *r.metrics.get(&metric)?)))
        .collect();
    let cost: Vec<(f64, f64)> = rows.iter().map(|r| (r.grade as f64, r.cost)).collect();
    let mut series = vec![Series {
        name: &metric,
        points: values.clone(),
        color: COLORS[0],
        line: true,
    }];
    if let Some(l) = limit {
        series.push(Series {
            name: "tolerance",
            points: values.iter().map(|(g, _)| (*g, l)).collect(),
            color: COLORS[1],
            line: true,
        });
    }
    let recommended = result.recommended_grade;
    let mut body = format!(
        "<h1>Grade comparison {id}: {}</h1><p>recommended: <b>{}</b></p>",
        esc(&name),
        recommended.map_or("no grade meets the tolerance".to_string(), |g| format!(
            "grade {g}, the cheapest that meets {} {}",
            esc(&metric),
            limit.map_or(String::new(), |l| format!("&lt;= {}", crate::range::num(l)))
        ))
    );
    body.push_str(&svg_plot(
        &format!("{metric} per grade"),
        "ISO 1328 grade",
        &metric,
        &series,
        &[],
    ));
    body.push_str(&svg_plot(
        "cost per grade",
        "ISO 1328 grade",
        "cost per part",
        &[Series {
            name: "cost",
            points: cost,
            color: COLORS[2],
            line: true,
        }],
        &[],
    ));
    body.push_str("<table><tr><th>grade</th><th>cost</th><th>TE RMS um</th><th>TE pp um</th><th>F_p um</th><th>f'_i um</th><th>meets</th></tr>");
    let cell =
        |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |v| format!("{v:.digits$}"));
    for r in rows {
        let _ = write!(
            body,
            "<tr><td>{}</td><td>{:.2}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}{}</td></tr>",
            r.grade,
            r.cost,
            cell(r.te_rms_um, 3),
            cell(r.te_pp_um, 3),
            cell(r.fp_um, 1),
            cell(r.fi_prime_um, 2),
            if r.meets_tolerance { "yes" } else { "no" },
            r.error.as_ref().map_or(String::new(), |e| format!(" ({})", esc(e)))
        );
    }
    body.push_str("</table>");
    Ok(page(&format!("grade comparison {id}"), false, &body))
}

/// The study page's plots drawn point by point (every finished trial).
async fn point_plots(
    state: &AppState,
    id: i64,
    spec: &crate::study::StudySpec,
    row: &crate::store::StudyRow,
    summary: &crate::report::study::Summary,
) -> Result<String, ApiError> {
    let trials = state.store.trials(id).await?;
    let mut body = String::new();
    let done: Vec<(i64, &crate::study::Metrics)> = trials
        .iter()
        .filter(|t| t.state == crate::study::TrialState::Done)
        .filter_map(|t| t.metrics.as_ref().map(|m| (t.number, m)))
        .collect();
    let obj0 = &spec.objectives[0].metric;
    // Objective history with the best feasible value so far (the best
    // trial's ranking: an infeasible trial never improves it); with
    // constraints, infeasible trials are grey.
    let feasible = |m: &crate::study::Metrics| crate::study::pareto::violation(spec, m) == 0.0;
    let history = |keep: bool| -> Vec<(f64, f64)> {
        done.iter()
            .filter(|(_, m)| feasible(m) == keep)
            .filter_map(|(n, m)| m.get(obj0).map(|v| (*n as f64, *v)))
            .collect()
    };
    let mut series = vec![Series {
        name: if spec.constraints.is_empty() {
            "trial"
        } else {
            "feasible trial"
        },
        points: history(true),
        color: COLORS[0],
        line: false,
    }];
    if !spec.constraints.is_empty() {
        series.push(Series {
            name: "infeasible trial",
            points: history(false),
            color: "#aaa",
            line: false,
        });
    }
    series.push(Series {
        name: "best feasible so far",
        points: compare::best_so_far(spec, &trials),
        color: COLORS[1],
        line: true,
    });
    body.push_str(&svg_plot(
        &format!("objective history: {obj0}"),
        "trial number",
        obj0,
        &series,
        &[],
    ));
    if spec.objectives.len() >= 2 {
        let o1 = &spec.objectives[1].metric;
        let pts: Vec<(f64, f64)> = done
            .iter()
            .filter_map(|(_, m)| Some((*m.get(obj0)?, *m.get(o1)?)))
            .collect();
        let front: Vec<(f64, f64)> = {
            let mut f: Vec<(f64, f64)> = done
                .iter()
                .filter(|(n, _)| summary.pareto.contains(n))
                .filter_map(|(_, m)| Some((*m.get(obj0)?, *m.get(o1)?)))
                .collect();
            f.sort_by(|a, b| a.0.total_cmp(&b.0));
            f
        };
        body.push_str(&svg_plot(
            "Pareto front",
            obj0,
            o1,
            &[
                Series {
                    name: "trials",
                    points: pts,
                    color: COLORS[0],
                    line: false,
                },
                Series {
                    name: "Pareto front",
                    points: front,
                    color: COLORS[1],
                    line: true,
                },
            ],
            &[],
        ));
    }
    // Every finished trial across the parameters and objectives.
    let mut pinned = summary.pareto.clone();
    pinned.extend(summary.best.as_ref().map(|b| b.number));
    body.push_str(&parallel::parallel_coordinates(
        spec,
        &trials,
        &pinned,
        parallel::MAX_LINES,
    ));
    // Parameters against the first objective (scatter, one plot per varying
    // parameter; a log-distributed one on a log axis).
    for (name, p) in spec.parameters() {
        if p.is_fixed() {
            continue;
        }
        let pts: Vec<(f64, f64)> = trials
            .iter()
            .filter(|t| t.state == crate::study::TrialState::Done)
            .filter_map(|t| Some((*t.params.get(name)?, *t.metrics.as_ref()?.get(obj0)?)))
            .collect();
        body.push_str(
            &Plot {
                title: &format!("{name} against {obj0}"),
                x_label: name,
                y_label: obj0,
                series: &[Series {
                    name: "trial",
                    points: pts,
                    color: COLORS[2],
                    line: false,
                }],
                labels: &[],
                markers: &[],
                log_x: matches!(p, crate::study::space::Param::Range { log: true, .. }),
                log_y: false,
            }
            .svg(),
        );
    }
    if crate::study::sweep::is_sweep(spec).is_ok() {
        body.push_str(&sweep::section(state, id, spec, row, &trials).await?);
    }
    Ok(body)
}
