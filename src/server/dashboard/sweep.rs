//! The sweep section of a study page (a study that varies the feed alone):
//! the waterfall map with orders, modes and crossings, the main orders'
//! amplitudes against feed, and the crossings as a table.

use super::plot::{esc, Plot, Series};
use super::waterfall::{svg_waterfall, CrossingMark, OrderTrace, Row};
use super::COLORS;
use crate::analysis::OrderLabel;
use crate::report::sweep::SweepReport;
use crate::server::{ApiError, AppState};
use crate::store::{StudyRow, TrialRow};
use crate::study::StudySpec;
use std::fmt::Write as _;

pub async fn section(
    state: &AppState,
    id: i64,
    spec: &StudySpec,
    row: &StudyRow,
    trials: &[TrialRow],
) -> Result<String, ApiError> {
    let orders = state.store.trial_orders(id).await?;
    let Ok(report) = SweepReport::of(row, spec, trials, &orders) else {
        return Ok(String::new());
    };
    let mut out = String::from("<h2>Speed sweep</h2>");
    // Each feed's stored spectrum (the trial's whole-revolution window).
    let mut spectra: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    for t in trials.iter().filter(|t| t.metrics.is_some()) {
        let Some(feed) = t.params.get("feed_mm_s").copied() else {
            continue;
        };
        if let Some((a, _)) = crate::server::artifacts::trial_artifacts(state, id, t.number).await?
        {
            spectra.push((feed, a.te_spectrum));
        }
    }
    let rows: Vec<Row> = spectra
        .iter()
        .map(|(feed, s)| Row {
            feed_mm_s: *feed,
            spectrum: s,
        })
        .collect();
    let mut traces = Vec::new();
    let mut resonances = Vec::new();
    if let Some(first) = report.feeds.iter().find(|f| !f.orders.is_empty()) {
        for o in &first.orders {
            match o.label {
                OrderLabel::Resonance => resonances.push(o.hz),
                OrderLabel::Shaft | OrderLabel::Mesh if o.k <= 3 => traces.push(OrderTrace {
                    name: format!("{} {}", o.label.as_str(), o.k),
                    hz_per_mm_s: o.hz / first.feed_mm_s,
                }),
                _ => {}
            }
        }
    }
    let marks: Vec<CrossingMark> = report
        .crossings
        .iter()
        .map(|c| CrossingMark {
            feed_mm_s: c.feed_mm_s,
            hz: c.resonance_hz,
            text: crate::study::sweep::describe(c),
        })
        .collect();
    out.push_str(&svg_waterfall(
        "transmission-error spectrum by feed (Campbell map)",
        &rows,
        &traces,
        &resonances,
        &marks,
    ));
    // Amplitudes of the main orders against feed.
    let wanted = [
        (OrderLabel::Shaft, 1, "shaft"),
        (OrderLabel::Mesh, 1, "mesh"),
        (OrderLabel::Mesh, 2, "mesh 2"),
        (OrderLabel::Mesh, 3, "mesh 3"),
    ];
    let series: Vec<Series> = wanted
        .iter()
        .enumerate()
        .map(|(k, (label, order, name))| Series {
            name,
            points: report
                .feeds
                .iter()
                .filter_map(|f| {
                    let o = f
                        .orders
                        .iter()
                        .find(|o| o.label == *label && o.k == *order)?;
                    Some((f.feed_mm_s, o.amplitude_um?))
                })
                .collect(),
            color: COLORS[k],
            line: true,
        })
        .collect();
    out.push_str(
        &Plot {
            title: "order amplitudes against feed",
            x_label: "feed, mm/s",
            y_label: "amplitude, um",
            series: &series,
            labels: &[],
            markers: &[],
            log_x: false,
            log_y: true,
        }
        .svg(),
    );
    if report.crossings.is_empty() {
        out.push_str("<p>No order meets a resonance of the drive inside the swept feeds.</p>");
    } else {
        out.push_str("<table><tr><th>order</th><th>mode, Hz</th><th>at feed, mm/s</th><th>nearest swept feed</th><th>amplitude there, um</th></tr>");
        for c in &report.crossings {
            let _ = write!(
                out,
                "<tr><td>{} {}</td><td>{:.3}</td><td>{:.2}</td><td>{}</td><td>{}</td></tr>",
                esc(c.label.as_str()),
                c.k,
                c.resonance_hz,
                c.feed_mm_s,
                c.nearest_feed_mm_s,
                c.amplitude_um
                    .map_or("unresolved".into(), |a| format!("{a:.4}"))
            );
        }
        out.push_str("</table>");
    }
    Ok(out)
}
