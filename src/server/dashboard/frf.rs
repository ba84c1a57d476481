//! `/frequency-responses`: Bode plots of the paper drive linearised about
//! a steady feed, the semi-closed loop (motor encoder) against the
//! full-closed one (a scale on the carriage) on every plot: the position
//! response's magnitude and phase, the compliance, the speed response;
//! the first resonance and each feedback's -3 dB bandwidth marked, and a
//! table of the loops' margins. The numbers are the ones
//! `POST /v1/frequency-responses` answers for the same request (the page
//! calls the same code, two requests that differ in `feedback` only).

use super::plot::{esc, Marker, Plot, Series};
use super::{page, COLORS};
use crate::drive::servo::{Control, Feedback};
use crate::report::frf::{FrfReport, FROM_HZ, TO_HZ};
use crate::server::api::{frequency_responses_of, FrfRequest};
use crate::server::{ApiError, AppState};
use axum::extract::{Query, State};
use axum::response::Html;
use serde::Deserialize;
use std::fmt::Write as _;

/// `?control=&feed_mm_s=&kv_per_s=&position_ms=&per_decade=`, every one
/// optional (an empty value, as a form sends, is absent). Read as text so
/// that a bad value is a 422 naming its field.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrfQuery {
    /// `sampled` (the default) or `continuous`.
    #[serde(default)]
    control: Option<String>,
    /// The operating point's steady feed, mm/s (the REST default).
    #[serde(default)]
    feed_mm_s: Option<String>,
    /// Position-loop gain, 1/s.
    #[serde(default)]
    kv_per_s: Option<String>,
    /// Instead of `kv_per_s`: tune k_v for this bound on the position
    /// loop's M_s (each feedback its own).
    #[serde(default)]
    position_ms: Option<String>,
    /// Points a decade from 1 Hz to 2 kHz.
    #[serde(default)]
    per_decade: Option<String>,
}

/// The value of `field` when given and not empty.
fn given(v: &Option<String>) -> Option<&str> {
    v.as_deref().map(str::trim).filter(|s| !s.is_empty())
}

fn number(field: &str, v: &Option<String>) -> Result<Option<f64>, ApiError> {
    given(v)
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| ApiError::invalid(format!("{field}: '{s}' is not a number")))
        })
        .transpose()
}

impl FrfQuery {
    /// The REST request for `feedback`: the query's fields over the
    /// request's defaults; the ranges are checked where the REST request's
    /// are ([`frequency_responses_of`]).
    fn request(&self, feedback: Feedback) -> Result<FrfRequest, ApiError> {
        let defaults = FrfRequest::default();
        let control = match given(&self.control) {
            None => defaults.control,
            Some(s) => [Control::Sampled, Control::Continuous]
                .into_iter()
                .find(|c| c.as_str() == s)
                .ok_or_else(|| {
                    ApiError::invalid(format!(
                        "control: '{s}' is not one of {}",
                        Control::NAMES.join(", ")
                    ))
                })?,
        };
        let per_decade = match given(&self.per_decade) {
            None => defaults.per_decade,
            Some(s) => s.parse::<u32>().map_err(|_| {
                ApiError::invalid(format!("per_decade: '{s}' is not a whole number"))
            })?,
        };
        let kv_per_s = number("kv_per_s", &self.kv_per_s)?;
        let position_ms = number("position_ms", &self.position_ms)?;
        if kv_per_s.is_some() && position_ms.is_some() {
            return Err(ApiError::invalid(
                "position_ms: give kv_per_s or position_ms (which tunes k_v), not both",
            ));
        }
        Ok(FrfRequest {
            feed_mm_s: number("feed_mm_s", &self.feed_mm_s)?.unwrap_or(defaults.feed_mm_s),
            control,
            feedback,
            kv_per_s,
            position_ms,
            per_decade,
            ..defaults
        })
    }
}

fn hz(v: f64) -> String {
    format!("{v:.1} Hz")
}

fn or_text(v: Option<f64>, shown: impl Fn(f64) -> String, none: &str) -> String {
    v.map_or_else(|| none.to_string(), shown)
}

/// "N points" for a plot, or "N and M points" when the series differ.
fn point_count(series: &[Series]) -> String {
    let counts: Vec<usize> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .count()
        })
        .collect();
    if counts.windows(2).all(|w| w[0] == w[1]) {
        format!("{} points a feedback", counts.first().copied().unwrap_or(0))
    } else {
        let list: Vec<String> = counts.iter().map(usize::to_string).collect();
        format!("{} points", list.join(" and "))
    }
}

pub async fn frequency_responses(
    State(state): State<AppState>,
    query: Result<Query<FrfQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Html<String>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::invalid(e.body_text()))?;
    let (semi_req, full_req) = (
        q.request(Feedback::SemiClosed)?,
        q.request(Feedback::FullClosed)?,
    );
    let bodies = [request_json(&semi_req), request_json(&full_req)];
    let (feed, friction, control, per_decade, ms) = (
        semi_req.feed_mm_s,
        semi_req.friction_n,
        semi_req.control,
        semi_req.per_decade,
        semi_req.position_ms,
    );
    let (semi, full) = tokio::try_join!(
        frequency_responses_of(&state, semi_req),
        frequency_responses_of(&state, full_req)
    )?;
    let reports = [semi, full];
    let mut body = String::from("<h1>Frequency responses of the paper drive</h1>");
    let kv = match (&reports[0].position_tuning, &reports[1].position_tuning) {
        (Some(a), Some(b)) => format!(
            "k_v tuned for the position loop's M_s &lt;= {}: {} 1/s semi-closed, {} 1/s full-closed",
            crate::range::num(ms.unwrap_or(f64::NAN)),
            kv_text(a.kv_per_s),
            kv_text(b.kv_per_s)
        ),
        _ => format!("k_v = {} 1/s", kv_text(reports[0].kv_per_s)),
    };
    let _ = write!(
        body,
        "<p class=\"operating-point\">The drive ({}) linearised about a steady feed of <b>{} mm/s</b> against {} N of Coulomb friction, under <b>{control}</b> control ({}), {kv}; {} points a decade from {} Hz to {} Hz. Each plot overlays the position loop read from the motor encoder (<b>{}</b>) and from a scale on the carriage (<b>{}</b>).</p>",
        esc(&reports[0].source),
        crate::range::num(feed),
        crate::range::num(friction),
        match control {
            Control::Sampled =>
                "the digital loops at their sampling rates, with their holds and computation delay",
            Control::Continuous => "the paper's ideal continuous cascade",
        },
        per_decade,
        crate::range::num(FROM_HZ),
        crate::range::num(TO_HZ),
        Feedback::SemiClosed,
        Feedback::FullClosed,
    );
    let _ = write!(
        body,
        "<p class=\"json\">The same data as JSON: <code>POST /v1/frequency-responses</code> (schema in <a href=\"/openapi.json\">/openapi.json</a>) with the body <code>{}</code> or <code>{}</code>.</p>",
        esc(&bodies[0]),
        esc(&bodies[1])
    );
    body.push_str(&form(&q, control, per_decade));

    let series = |value: fn(&crate::drive::frf::FrfPoint) -> f64| -> Vec<Series> {
        reports
            .iter()
            .zip(COLORS)
            .map(|(r, color)| Series {
                name: r.frf.feedback.as_str(),
                points: r.frf.points.iter().map(|p| (p.hz, value(p))).collect(),
                color,
                line: true,
            })
            .collect()
    };
    // The first resonance (the mechanics', the same for both feedbacks
    // unless the model says otherwise) and each feedback's bandwidth.
    let mut markers: Vec<Marker> = Vec::new();
    for r in &reports {
        if let Some(f) = r.frf.first_resonance_hz {
            if !markers.iter().any(|m| m.x == f) {
                markers.push(Marker {
                    x: f,
                    text: format!("first resonance {}", hz(f)),
                    unresolved: false,
                });
            }
        }
    }
    let resonance_markers = markers.len();
    for r in &reports {
        if let Some(f) = r.frf.bandwidth_hz {
            markers.push(Marker {
                x: f,
                text: format!("{} -3 dB {}", r.frf.feedback, hz(f)),
                unresolved: false,
            });
        }
    }
    let plot = |title: &str, y_label: &str, series: &[Series], markers: &[Marker], log_y| {
        Plot {
            title: &format!("{title} ({})", point_count(series)),
            x_label: "frequency, Hz",
            y_label,
            series,
            labels: &[],
            markers,
            log_x: true,
            log_y,
        }
        .svg()
    };
    // How far apart the feedbacks' curves are (where they agree, the
    // second is drawn over the first).
    let apart = |value: fn(&crate::drive::frf::FrfPoint) -> f64| {
        reports[0]
            .frf
            .points
            .iter()
            .zip(&reports[1].frf.points)
            .map(|(a, b)| (value(a) - value(b)).abs())
            .fold(0.0, f64::max)
    };
    let mut no_bandwidth: Vec<String> = Vec::new();
    for r in &reports {
        if r.frf.bandwidth_hz.is_none() {
            no_bandwidth.push(format!(
                "{}: no -3 dB point below {}",
                r.frf.feedback,
                hz(TO_HZ)
            ));
        }
    }
    body.push_str(
        "<h2>Position response: commanded to actual carriage position, all loops closed</h2>",
    );
    body.push_str(&plot(
        "position response magnitude",
        "magnitude, dB",
        &series(|p| p.position_db),
        &markers,
        false,
    ));
    body.push_str(&plot(
        "position response phase",
        "phase, deg",
        &series(|p| p.position_deg),
        &markers,
        false,
    ));
    let _ = write!(
        body,
        "<p class=\"marks\">{}. The feedbacks' curves differ by at most {:.3} dB and {:.2} deg.</p>",
        marks(&markers, &no_bandwidth),
        apart(|p| p.position_db),
        apart(|p| p.position_deg)
    );
    body.push_str(
        "<h2>Compliance: force on the carriage to its displacement, all loops closed</h2>",
    );
    let mut compliance_markers: Vec<Marker> = markers[..resonance_markers]
        .iter()
        .map(|m| Marker {
            x: m.x,
            text: m.text.clone(),
            unresolved: false,
        })
        .collect();
    for r in &reports {
        compliance_markers.push(Marker {
            x: r.frf.compliance_peak_hz,
            text: format!(
                "{} peak {:.4} um/N at {}",
                r.frf.feedback,
                r.frf.compliance_peak_um_per_n,
                hz(r.frf.compliance_peak_hz)
            ),
            unresolved: false,
        });
    }
    body.push_str(&plot(
        "compliance magnitude",
        "compliance, um/N",
        &series(|p| p.compliance_um_per_n),
        &compliance_markers,
        true,
    ));
    let _ = write!(
        body,
        "<p class=\"marks\">{}. The feedbacks' curves differ by at most {:.4} um/N.</p>",
        marks(&compliance_markers, &[]),
        apart(|p| p.compliance_um_per_n)
    );
    body.push_str("<h2>Speed response: speed command to motor speed, position loop open</h2>");
    body.push_str(&plot(
        "speed response magnitude",
        "magnitude, dB",
        &series(|p| p.speed_db),
        &markers[..resonance_markers],
        false,
    ));
    let _ = write!(
        body,
        "<p class=\"marks\">{}. The speed loop reads the motor encoder under either feedback: the two curves differ by at most {:.3} dB.</p>",
        marks(&markers[..resonance_markers], &[]),
        apart(|p| p.speed_db)
    );
    body.push_str(&summary_table(&reports));
    body.push_str(&margins_table(&reports));
    Ok(page("frequency responses", false, &body))
}

/// A plot's caption: what its vertical lines mark, and what is not marked.
fn marks(markers: &[Marker], missing: &[String]) -> String {
    let shown: Vec<String> = markers.iter().map(|m| esc(&m.text)).collect();
    let mut out = if shown.is_empty() {
        format!(
            "No lines marked (no lightly damped mode above {})",
            hz(FROM_HZ)
        )
    } else {
        format!("Lines mark: {}", shown.join("; "))
    };
    for m in missing {
        let _ = write!(out, "; {}", esc(m));
    }
    out
}

fn kv_text(v: f64) -> String {
    crate::range::num((v * 1000.0).round() / 1000.0)
}

/// The REST body that asks for the same responses.
fn request_json(r: &FrfRequest) -> String {
    let mut v = serde_json::json!({
        "feed_mm_s": r.feed_mm_s,
        "control": r.control,
        "feedback": r.feedback,
        "per_decade": r.per_decade,
    });
    if let Some(kv) = r.kv_per_s {
        v["kv_per_s"] = kv.into();
    }
    if let Some(ms) = r.position_ms {
        v["position_ms"] = ms.into();
    }
    v.to_string()
}

/// A GET form for the page's parameters.
fn form(q: &FrfQuery, control: Control, per_decade: u32) -> String {
    let value = |v: &Option<String>| esc(given(v).unwrap_or(""));
    let option = |c: Control| {
        format!(
            "<option value=\"{c}\"{}>{c}</option>",
            if c == control { " selected" } else { "" }
        )
    };
    format!(
        "<form action=\"/frequency-responses\" method=\"get\">control <select name=\"control\">{}{}</select> feed, mm/s <input name=\"feed_mm_s\" value=\"{}\" size=\"6\" placeholder=\"{}\"> k_v, 1/s <input name=\"kv_per_s\" value=\"{}\" size=\"6\" placeholder=\"{}\"> or tune k_v for M_s <input name=\"position_ms\" value=\"{}\" size=\"5\"> points a decade <input name=\"per_decade\" value=\"{per_decade}\" size=\"4\"> <button>show</button></form>",
        option(Control::Sampled),
        option(Control::Continuous),
        value(&q.feed_mm_s),
        crate::range::num(FrfRequest::default().feed_mm_s),
        value(&q.kv_per_s),
        crate::range::num(crate::drive::servo::DEFAULT_KV_PER_S),
        value(&q.position_ms),
    )
}

/// What each feedback's responses say, one column a feedback.
fn summary_table(reports: &[FrfReport; 2]) -> String {
    let mut out = String::from("<h2>Summary</h2><table class=\"summary\"><tr><th></th>");
    for r in reports {
        let _ = write!(out, "<th>{}</th>", r.frf.feedback);
    }
    out.push_str("</tr>");
    let row = |out: &mut String, name: &str, class: &str, cell: &dyn Fn(&FrfReport) -> String| {
        let _ = write!(out, "<tr><td>{name}</td>");
        for r in reports {
            let _ = write!(
                out,
                "<td class=\"{class}\" data-feedback=\"{}\">{}</td>",
                r.frf.feedback,
                cell(r)
            );
        }
        out.push_str("</tr>");
    };
    row(&mut out, "position gain k_v", "kv", &|r| {
        let how = match &r.position_tuning {
            Some(t) => format!(" (tuned: M_s {:.3}, |S| peaks at {})", t.ms, hz(t.peak_hz)),
            None => String::new(),
        };
        format!("{} 1/s{how}", kv_text(r.kv_per_s))
    });
    row(
        &mut out,
        "bandwidth (-3 dB of the position response)",
        "bandwidth",
        &|r| or_text(r.frf.bandwidth_hz, hz, &format!("none below {}", hz(TO_HZ))),
    );
    row(
        &mut out,
        "first resonance (zeta &lt; 0.2)",
        "first-resonance",
        &|r| {
            or_text(
                r.frf.first_resonance_hz,
                hz,
                &format!("no lightly damped mode above {}", hz(FROM_HZ)),
            )
        },
    );
    row(&mut out, "compliance peak", "compliance-peak", &|r| {
        format!(
            "{:.4} um/N at {}",
            r.frf.compliance_peak_um_per_n,
            hz(r.frf.compliance_peak_hz)
        )
    });
    row(
        &mut out,
        "dynamic stiffness (1 / compliance peak)",
        "dynamic-stiffness",
        &|r| format!("{:.4} N/um", r.frf.dynamic_stiffness_n_per_um),
    );
    out.push_str("</table>");
    out
}

/// Each loop's margins per feedback, broken at its controller's output
/// and scanned up to its Nyquist frequency.
fn margins_table(reports: &[FrfReport; 2]) -> String {
    let mut out = String::from("<h2>Loop margins</h2><p>Each loop broken at its controller's output (the outer loops open, the inner ones closed), scanned from 0.1 Hz to the loop's Nyquist frequency.</p><table class=\"margins\"><tr><th>feedback</th><th>loop</th><th>crossover</th><th>gain margin</th><th>phase margin</th></tr>");
    for r in reports {
        for l in &r.frf.loops {
            let _ = write!(
                out,
                "<tr class=\"loop\" data-feedback=\"{}\" data-loop=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                r.frf.feedback,
                esc(&l.name),
                r.frf.feedback,
                esc(&l.name),
                or_text(l.crossover_hz, hz, "no crossover below Nyquist"),
                or_text(
                    l.gain_margin_db,
                    |v| format!("{v:.2} dB"),
                    "none below Nyquist (no -180 deg crossing)"
                ),
                or_text(
                    l.phase_margin_deg,
                    |v| format!("{v:.1} deg"),
                    "none (no crossover below Nyquist)"
                ),
            );
        }
    }
    out.push_str("</table>");
    out
}
