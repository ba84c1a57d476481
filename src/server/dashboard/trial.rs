//! One trial's page: its parameters and metrics, its transmission-error
//! trace, its spectrum on a log frequency axis with every order marked
//! (unresolved ones dashed and said so), and its orders as a table.

use super::plot::{esc, Label, Marker, Plot, Series};
use super::{page, COLORS};
use crate::analysis::{OrderLabel, PeakLabel};
use crate::server::{path_id, ApiError, AppState};
use crate::study::Artifacts;
use axum::extract::{Path, State};
use axum::response::Html;
use std::fmt::Write as _;

/// The name of an order on a plot: `mesh 2`, `shaft`, ...
fn order_name(label: OrderLabel, k: u32) -> String {
    match (label, k) {
        (OrderLabel::Resonance, k) => format!("mode {k}"),
        (l, 1) => l.as_str().replace('_', " "),
        (l, k) => format!("{} {k}", l.as_str().replace('_', " ")),
    }
}

/// The TE trace and spectrum of a trial, the spectrum with its orders
/// marked. Shaft, mesh and sideband orders are marked; the modes only
/// when the order analysis fitted them in the plotted band.
pub fn trial_plots(a: &Artifacts) -> String {
    let mut out = super::plot::svg_plot(
        "transmission error",
        "time, s",
        "transmission error, um",
        &[Series {
            name: "TE",
            points: a.te_trace.clone(),
            color: COLORS[0],
            line: true,
        }],
        &[],
    );
    let top = a.te_peaks.first().map_or(0.0, |p| p.amplitude);
    // Only what no order explains gets a text label; orders have markers.
    let labels: Vec<Label> = a
        .te_peaks
        .iter()
        .filter(|p| p.label == PeakLabel::Unlabelled && p.hz <= 200.0 && p.amplitude >= 0.05 * top)
        .take(4)
        .map(|p| Label {
            x: p.hz,
            y: p.amplitude,
            text: "unlabelled".into(),
        })
        .collect();
    let markers: Vec<Marker> = a
        .orders
        .as_ref()
        .map(|o| {
            o.te.iter()
                // The modes are marked where the fit resolved them.
                .filter(|l| l.hz <= 200.0 && (l.label != OrderLabel::Resonance || l.resolved))
                .map(|l| Marker {
                    x: l.hz,
                    text: order_name(l.label, l.k),
                    unresolved: !l.resolved,
                })
                .collect()
        })
        .unwrap_or_default();
    out.push_str(
        &Plot {
            title: "transmission-error amplitude spectrum, orders marked",
            x_label: "frequency, Hz",
            y_label: "amplitude, um",
            series: &[Series {
                name: "|TE(f)|",
                points: a.te_spectrum.clone(),
                color: COLORS[3],
                line: true,
            }],
            labels: &labels,
            markers: &markers,
            log_x: true,
            log_y: true,
        }
        .svg(),
    );
    out
}

/// The orders of a trial's transmission error as a table.
pub fn orders_table(a: &Artifacts) -> String {
    let Some(orders) = &a.orders else {
        return "<p>This trial was stored before order analysis: no orders.</p>".into();
    };
    let mut s = String::from(
        "<table><tr><th>order</th><th>Hz</th><th>amplitude, um</th><th>phase, deg</th><th>periods</th><th></th></tr>",
    );
    for l in &orders.te {
        let _ = write!(
            s,
            "<tr><td>{}</td><td>{:.4}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{}</td></tr>",
            esc(&order_name(l.label, l.k)),
            l.hz,
            l.amplitude.map_or("-".into(), |v| format!("{v:.5}")),
            l.phase_deg.map_or("-".into(), |v| format!("{v:.1}")),
            l.periods,
            l.reason
                .as_ref()
                .map_or(String::new(), |r| format!("unresolved: {}", esc(r)))
        );
    }
    s.push_str("</table>");
    s
}

pub async fn trial(
    State(state): State<AppState>,
    Path((raw_id, raw_number)): Path<(String, String)>,
) -> Result<Html<String>, ApiError> {
    let id = path_id(&raw_id, "study")?;
    let number = raw_number
        .parse::<i64>()
        .ok()
        .filter(|n| *n >= 0)
        .ok_or_else(|| {
            ApiError::not_found(format!(
                "no trial '{}'",
                raw_number.chars().take(40).collect::<String>()
            ))
        })?;
    let row = state.store.study(id).await?;
    let trials = state.store.trials_numbered(id, &[number]).await?;
    let t = trials
        .first()
        .ok_or_else(|| ApiError::not_found(format!("study {id} has no trial {number}")))?;
    let mut body = format!(
        "<p><a href=\"/studies/{id}\">study {id}: {}</a></p><h1>Trial {number}</h1><p>state <b>{}</b></p>",
        esc(&row.name),
        t.state
    );
    let params: Vec<String> = t
        .params
        .iter()
        .map(|(k, v)| format!("{k} {}", crate::range::num(*v)))
        .collect();
    let _ = write!(body, "<p>{}</p>", esc(&params.join(", ")));
    if let Some(m) = &t.metrics {
        let metrics: Vec<String> = m
            .iter()
            .map(|(k, v)| format!("{k} {}", crate::range::num(*v)))
            .collect();
        let _ = write!(body, "<p>{}</p>", esc(&metrics.join(", ")));
    }
    if let Some(e) = &t.error {
        let _ = write!(body, "<p>error: {}</p>", esc(e));
    }
    // Stored, or recomputed now (a trial that did not lead) and kept.
    if let Some((a, source)) = crate::server::artifacts::trial_artifacts(&state, id, number).await?
    {
        if source == crate::server::artifacts::ArtifactsSource::Recomputed {
            body.push_str("<p class=\"note\">Plot data recomputed for this view from the trial's parameters (it did not lead when it completed); kept from now on.</p>");
        }
        body.push_str(&trial_plots(&a));
        body.push_str("<h2>Orders of the transmission error</h2>");
        body.push_str(&orders_table(&a));
    }
    Ok(page(&format!("study {id} trial {number}"), false, &body))
}
