//! A study filled through the store's own writes with made-up metrics
//! (nothing simulated), for the tests of reads at size.

#![allow(dead_code)]

use super::fixture::SpecBuilder;
use feedopt::store::Store;
use feedopt::study::{sample, StudySpec};

/// A study of `n` random designs whose results are written as a worker
/// writes them but made up (TE RMS from the helix and grade, cost from the
/// grade, every 97th failed), without simulating. Each claimed batch is
/// written in reverse, so that results arrive out of number order, as
/// from parallel workers.
pub async fn study(store: &Store, n: usize) -> (i64, StudySpec) {
    study_done(store, n, n).await
}

/// [`study`] with only its first `done` trials (claimed lowest number
/// first, as workers claim them) written: a study still running.
pub async fn study_done(store: &Store, n: usize, done: usize) -> (i64, StudySpec) {
    use feedopt::store::StudyOutcomes;
    use feedopt::study::{Metrics, Outcome};
    let spec: StudySpec =
        serde_json::from_str(&SpecBuilder::new(n).sampler("random").json()).unwrap();
    let id = store.create_study(&spec, &sample(&spec)).await.unwrap();
    let mut written = 0;
    while written < done {
        let claimed = store
            .claim(Some(id), (done - written).min(500), "w")
            .await
            .unwrap();
        written += claimed.len();
        if claimed.is_empty() {
            break;
        }
        let outcomes = claimed
            .iter()
            .rev()
            .map(|c| {
                let h = c.params["helix_deg"];
                let outcome = if c.number % 97 == 5 {
                    Outcome::Failed {
                        error: "synthetic \"failure\"".into(),
                        wall_ms: 1.0,
                    }
                } else {
                    let mut m = Metrics::new();
                    m.insert(
                        "te_rms_um".into(),
                        (h * 7.3).sin().abs() * 10.0 + c.params["grade"],
                    );
                    m.insert("cost".into(), 200.0 - 20.0 * c.params["grade"]);
                    // A metric only some trials have: still a column.
                    if c.number % 3 == 0 {
                        m.insert("kv_per_s".into(), h);
                    }
                    Outcome::Complete {
                        metrics: m,
                        artifacts: Default::default(),
                        wall_ms: 2.5,
                    }
                };
                (c.number, outcome)
            })
            .collect();
        let batch = [StudyOutcomes {
            study_id: id,
            outcomes,
        }];
        store.complete("w", &batch).await.unwrap();
    }
    if done == n {
        store.finish_if_done(id).await.unwrap();
    }
    (id, spec)
}
