//! A speed sweep as users read it (`feedopt sweep --json`,
//! `GET /v1/studies/{id}/sweep`): per feed the TE RMS and the orders of the
//! transmission error, and the crossings of orders with the drive's
//! resonances. The keys are a stable interface.

use crate::report::simulate::OrderUm;
use crate::store::{StudyRow, TrialRow};
use crate::study::run::TrialOrders;
use crate::study::sweep::{crossings, is_sweep, Crossing};
use crate::study::{StudySpec, TrialState};
use serde::Serialize;

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SweepFeed {
    pub feed_mm_s: f64,
    pub te_rms_um: Option<f64>,
    /// Whole pinion revolutions the trial's window held.
    pub window_revolutions: Option<f64>,
    pub orders: Vec<OrderUm>,
    /// Why the trial failed, when it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SweepReport {
    pub study_id: i64,
    /// Done trials, slowest feed first; failed ones with their error.
    pub feeds: Vec<SweepFeed>,
    pub crossings: Vec<Crossing>,
}

impl SweepReport {
    /// The sweep of a stored study, or why it is none.
    pub fn of(
        row: &StudyRow,
        spec: &StudySpec,
        trials: &[TrialRow],
        orders: &[(i64, Option<TrialOrders>)],
    ) -> Result<SweepReport, String> {
        is_sweep(spec)?;
        let mut feeds = Vec::new();
        let mut with_orders = Vec::new();
        for t in trials.iter().filter(|t| t.state.is_finished()) {
            let Some(feed) = t.params.get("feed_mm_s").copied() else {
                continue;
            };
            let te = orders
                .iter()
                .find(|(n, _)| *n == t.number)
                .and_then(|(_, o)| o.as_ref())
                .map(|o| o.te.clone())
                .unwrap_or_default();
            if t.state == TrialState::Done && !te.is_empty() {
                with_orders.push((feed, te.clone()));
            }
            let metric = |k: &str| t.metrics.as_ref().and_then(|m| m.get(k).copied());
            feeds.push(SweepFeed {
                feed_mm_s: feed,
                te_rms_um: metric("te_rms_um"),
                window_revolutions: metric("window_revolutions"),
                orders: te.iter().map(OrderUm::from).collect(),
                error: t.error.clone(),
            });
        }
        feeds.sort_by(|a, b| a.feed_mm_s.total_cmp(&b.feed_mm_s));
        with_orders.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(SweepReport {
            study_id: row.id,
            feeds,
            crossings: crossings(&with_orders),
        })
    }
}
