//! A study's trials as a table, `/studies/{id}/trials`: sorted in SQL by
//! trial number or any metric (`?sort=METRIC&order=asc|desc`, the header
//! cells link to each), paged 100 a page (`offset`), each row linking to
//! its trial's page. An unknown sort key or order answers the REST API's
//! 422 `invalid` JSON, naming the field.

use super::page;
use super::plot::esc;
use crate::server::{path_id, ApiError, AppState};
use crate::study::pareto::violation;
use crate::study::space::{Param, METRICS};
use crate::study::{StudySpec, TrialState};
use axum::extract::{Path, Query, State};
use axum::response::Html;
use serde::Deserialize;
use std::fmt::Write as _;

/// Rows a page holds.
pub const PAGE_ROWS: usize = 100;

#[derive(Debug, Default, Deserialize)]
pub struct TableQuery {
    /// `number` (default) or a metric name.
    #[serde(default)]
    sort: Option<String>,
    /// `asc` (default) or `desc`.
    #[serde(default)]
    order: Option<String>,
    /// First row, from 0.
    #[serde(default)]
    offset: Option<u32>,
}

/// The sort a query asks for: a metric (`None`: trial number) and whether
/// descending; the REST API's error for an unknown key.
pub fn sort_of(q: &TableQuery) -> Result<(Option<&str>, bool), ApiError> {
    let metric = q
        .sort
        .as_deref()
        .filter(|m| *m != "number" && !m.is_empty());
    if let Some(m) = metric {
        if !METRICS.contains(&m) {
            return Err(ApiError::invalid(format!(
                "sort: unknown metric '{}' (number or one of: {})",
                m.chars().take(40).collect::<String>(),
                METRICS.join(", ")
            )));
        }
    }
    let desc = match q.order.as_deref() {
        None | Some("") | Some("asc") => false,
        Some("desc") => true,
        Some(other) => {
            return Err(ApiError::invalid(format!(
                "order: unknown order '{}' (asc or desc)",
                other.chars().take(40).collect::<String>()
            )))
        }
    };
    Ok((metric, desc))
}

/// The columns: varying parameters, then the objectives and the
/// constraints' metrics (each once).
pub fn columns(spec: &StudySpec) -> (Vec<&'static str>, Vec<String>) {
    let params = spec
        .parameters()
        .into_iter()
        .filter(|(_, p)| !matches!(p, Param::Fixed(_)))
        .map(|(n, _)| n)
        .collect();
    let mut metrics: Vec<String> = Vec::new();
    for m in spec
        .objectives
        .iter()
        .map(|o| &o.metric)
        .chain(spec.constraints.iter().map(|c| &c.metric))
    {
        if !metrics.contains(m) {
            metrics.push(m.clone());
        }
    }
    (params, metrics)
}

fn href(id: i64, sort: &str, desc: bool, offset: usize) -> String {
    let mut s = format!(
        "/studies/{id}/trials?sort={}&amp;order={}",
        esc(sort),
        if desc { "desc" } else { "asc" }
    );
    if offset > 0 {
        let _ = write!(s, "&amp;offset={offset}");
    }
    s
}

pub async fn trials(
    State(state): State<AppState>,
    Path(raw): Path<String>,
    query: Result<Query<TableQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Html<String>, ApiError> {
    let id = path_id(&raw, "study")?;
    let Query(q) = query.map_err(|e| ApiError::invalid(e.body_text()))?;
    let (metric, desc) = sort_of(&q)?;
    let offset = q.offset.unwrap_or(0);
    if offset > 1_000_000_000 {
        return Err(ApiError::invalid("offset: must be 0..=1e9"));
    }
    let offset = offset as usize;
    let row = state.store.study(id).await?;
    let spec = row.spec().map_err(ApiError::from)?;
    let (total, rows) = state
        .store
        .trials_page(id, offset, PAGE_ROWS, metric, desc)
        .await?;
    let sort = metric.unwrap_or("number");
    let (params, metrics) = columns(&spec);
    let mut body = format!(
        "<p><a href=\"/studies/{id}\">study {id}: {}</a></p><h1>Trials of study {id}</h1>",
        esc(&row.name)
    );
    let shown_to = (offset + rows.len()).min(total.max(0) as usize);
    let _ = write!(
        body,
        "<p class=\"sorted\">{} trials; sorted by <b>{}</b> {}{}; showing {}&ndash;{}. Click a header to sort by it; infeasible trials are greyed.</p>",
        total,
        esc(sort),
        if desc { "descending" } else { "ascending" },
        if metric.is_some() { " (trials without it last)" } else { "" },
        if rows.is_empty() { offset } else { offset + 1 },
        shown_to
    );
    let nav = {
        let mut n = String::from("<p class=\"pages\">");
        if offset > 0 {
            let _ = write!(
                n,
                "<a rel=\"prev\" href=\"{}\">previous {PAGE_ROWS}</a> ",
                href(id, sort, desc, offset.saturating_sub(PAGE_ROWS))
            );
        }
        if ((offset + PAGE_ROWS) as i64) < total {
            let _ = write!(
                n,
                "<a rel=\"next\" href=\"{}\">next {PAGE_ROWS}</a>",
                href(id, sort, desc, offset + PAGE_ROWS)
            );
        }
        n.push_str("</p>");
        n
    };
    body.push_str(&nav);
    // A header cell that sorts by `key`: ascending first, then toggles.
    let header = |key: &str, label: &str| {
        let current = key == sort;
        let next_desc = current && !desc;
        let arrow = match (current, desc) {
            (true, false) => " &#9650;",
            (true, true) => " &#9660;",
            _ => "",
        };
        format!(
            "<th><a class=\"sort\" data-sort=\"{}\" href=\"{}\">{}</a>{arrow}</th>",
            esc(key),
            href(id, key, next_desc, 0),
            esc(label)
        )
    };
    body.push_str("<table class=\"trials\"><tr>");
    body.push_str(&header("number", "trial"));
    body.push_str("<th>state</th><th>feasible</th>");
    for p in &params {
        let _ = write!(body, "<th>{}</th>", esc(p));
    }
    for m in &metrics {
        body.push_str(&header(m, m));
    }
    body.push_str("</tr>");
    let cell = |v: Option<f64>| v.map_or("-".to_string(), crate::range::num);
    for t in &rows {
        let values = &t.params;
        let feasible = t.metrics.as_ref().map(|m| violation(&spec, m) == 0.0);
        let class = match (t.state, feasible) {
            (TrialState::Done, Some(true)) => "feasible",
            (TrialState::Done, Some(false)) => "infeasible",
            _ => "unfinished",
        };
        let _ = write!(
            body,
            "<tr class=\"trial-row {class}\" data-number=\"{n}\"><td><a href=\"/studies/{id}/trials/{n}\">{n}</a></td><td>{}</td><td>{}</td>",
            t.state,
            match feasible {
                Some(true) => "yes",
                Some(false) => "no",
                None => "-",
            },
            n = t.number
        );
        for p in &params {
            let _ = write!(body, "<td>{}</td>", cell(values.get(*p).copied()));
        }
        for m in &metrics {
            let v = t.metrics.as_ref().and_then(|x| x.get(m)).copied();
            let _ = write!(body, "<td data-metric=\"{}\">{}</td>", esc(m), cell(v));
        }
        body.push_str("</tr>");
    }
    body.push_str("</table>");
    if rows.is_empty() {
        body.push_str("<p>No trials on this page.</p>");
    }
    body.push_str(&nav);
    // Every other metric the trials report can sort the table too.
    let others: Vec<&str> = METRICS
        .iter()
        .copied()
        .filter(|m| !metrics.iter().any(|c| c == m))
        .filter(|m| {
            rows.iter()
                .any(|t| t.metrics.as_ref().is_some_and(|x| x.contains_key(*m)))
        })
        .collect();
    if !others.is_empty() {
        let links: Vec<String> = others
            .iter()
            .map(|m| {
                format!(
                    "<a class=\"sort\" data-sort=\"{m}\" href=\"{}\">{m}</a>",
                    href(id, m, false, 0)
                )
            })
            .collect();
        let _ = write!(
            body,
            "<p class=\"other-sorts\">Sort by another metric: {}</p>",
            links.join(" ")
        );
    }
    let style = "<style>tr.infeasible td{color:#888}tr.unfinished td{color:#aaa}table.trials td{font-variant-numeric:tabular-nums}</style>";
    Ok(page(
        &format!("study {id} trials"),
        row.state.is_open(),
        &format!("{style}{body}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(sort: Option<&str>, order: Option<&str>) -> TableQuery {
        TableQuery {
            sort: sort.map(str::to_string),
            order: order.map(str::to_string),
            offset: None,
        }
    }

    #[test]
    fn sort_keys_are_number_or_a_metric_and_unknown_ones_are_invalid() {
        assert_eq!(sort_of(&q(None, None)).unwrap(), (None, false));
        assert_eq!(
            sort_of(&q(Some("number"), Some("desc"))).unwrap(),
            (None, true)
        );
        assert_eq!(
            sort_of(&q(Some("te_rms_um"), Some("asc"))).unwrap(),
            (Some("te_rms_um"), false)
        );
        let e = sort_of(&q(Some("nope; DROP TABLE"), None)).unwrap_err();
        assert_eq!((e.status.as_u16(), e.code), (422, "invalid"));
        assert!(e
            .detail
            .starts_with("sort: unknown metric 'nope; DROP TABLE'"));
        let e = sort_of(&q(None, Some("sideways"))).unwrap_err();
        assert!(e.detail.starts_with("order:"), "{}", e.detail);
    }

    #[test]
    fn columns_are_the_varying_parameters_and_the_ranked_metrics() {
        let spec: StudySpec = serde_json::from_str(
            r#"{"name":"p","gear":{"helix_deg":{"range":[12,28]}},
                "objectives":[{"metric":"te_rms_um","direction":"min"},{"metric":"ms","direction":"min"}],
                "constraints":[{"metric":"ms","max":1.6},{"metric":"overshoot_pct","max":5}],
                "sampler":{"kind":"lhs","trials":4}}"#,
        )
        .unwrap();
        let (p, m) = columns(&spec);
        assert_eq!(p, ["helix_deg"]);
        assert_eq!(m, ["te_rms_um", "ms", "overshoot_pct"]);
        assert_eq!(
            href(3, "te_rms_um", true, 200),
            "/studies/3/trials?sort=te_rms_um&amp;order=desc&amp;offset=200"
        );
    }
}
