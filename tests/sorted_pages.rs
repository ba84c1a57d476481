//! Trials pages sorted by a metric, on both backends: by one of the
//! study's first two objectives through its typed, indexed column, by any
//! other metric through the stored JSON; either way the order of sorting
//! every trial here (value, ties by number, then the trials without one by
//! number), at offsets that start, cross and pass the end of the valued
//! trials. Also: a store migrated from before the typed columns fills them;
//! the best-so-far line read from the ranking's steps and the density
//! plots' points read by number are those of every trial.

mod common;

use common::fixture::{runtime, TempDir};
use common::pg::Pg;
use feedopt::store::{Store, TrialRow};

/// The trials' numbers in the order a sort by `metric` must give.
fn reference(trials: &[TrialRow], metric: &str, desc: bool) -> Vec<i64> {
    let value = |t: &TrialRow| t.metrics.as_ref().and_then(|m| m.get(metric).copied());
    let mut valued: Vec<(f64, i64)> = trials
        .iter()
        .filter_map(|t| value(t).map(|v| (v, t.number)))
        .collect();
    valued.sort_by(|a, b| {
        let by_value = if desc {
            b.0.total_cmp(&a.0)
        } else {
            a.0.total_cmp(&b.0)
        };
        by_value.then(a.1.cmp(&b.1))
    });
    let mut rest: Vec<i64> = trials
        .iter()
        .filter(|t| value(t).is_none())
        .map(|t| t.number)
        .collect();
    rest.sort_unstable();
    valued.into_iter().map(|(_, n)| n).chain(rest).collect()
}

/// Run `statements` on the database at `url` (SQLite or PostgreSQL) past
/// the store: to make it look like an older release's.
async fn execute(url: &str, statements: &[&str]) {
    if url.starts_with("sqlite") {
        let pool = sqlx::SqlitePool::connect(url).await.unwrap();
        for sql in statements {
            sqlx::query(sql).execute(&pool).await.unwrap();
        }
        pool.close().await;
    } else {
        let pool = sqlx::PgPool::connect(url).await.unwrap();
        for sql in statements {
            sqlx::query(sql).execute(&pool).await.unwrap();
        }
        pool.close().await;
    }
}

#[test]
fn pages_sorted_by_objectives_and_other_metrics_match_a_sort_of_every_trial() {
    let dir = TempDir::new("sorted-pages");
    let (urls, _pg) = Pg::both(dir.sqlite("sorted.db"), "sorted-pages", "feedopt_sorted");
    let n = 1200;
    for url in urls {
        runtime().block_on(async {
            let store = Store::open(&url).await.unwrap();
            let (id, _) = common::synthetic::study(&store, n).await;
            let trials = store.trials(id).await.unwrap();
            // te_rms_um and cost are the objectives (cost has many ties:
            // three grades); kv_per_s is on every third trial only.
            for metric in ["te_rms_um", "cost", "kv_per_s"] {
                for desc in [false, true] {
                    let want = reference(&trials, metric, desc);
                    let valued = trials
                        .iter()
                        .filter(|t| t.metrics.as_ref().is_some_and(|m| m.contains_key(metric)))
                        .count();
                    for offset in [0, 7, valued - 30, valued, n - 10, n + 5] {
                        let (total, page) = store
                            .trials_page(id, offset, 50, Some(metric), desc)
                            .await
                            .unwrap();
                        assert_eq!(total, n as i64);
                        let got: Vec<i64> = page.iter().map(|t| t.number).collect();
                        let end = (offset + 50).min(want.len());
                        let expected = want.get(offset..end).unwrap_or_default();
                        assert_eq!(got, expected, "{url}: {metric} desc={desc} offset {offset}");
                    }
                }
            }
            store.close().await;
            // As a store of the release before: no typed columns, their
            // migration not applied. Opened again, the migration fills
            // them from the stored JSON, and the pages are the same.
            let undo = [
                "DROP INDEX trials_objective_0",
                "DROP INDEX trials_objective_1",
                "ALTER TABLE trials DROP COLUMN objective_0",
                "ALTER TABLE trials DROP COLUMN objective_1",
                "DELETE FROM _sqlx_migrations WHERE version = 20261217000008",
            ];
            execute(&url, &undo).await;
            let store = Store::open(&url).await.unwrap();
            for (metric, desc) in [("te_rms_um", false), ("cost", true)] {
                let want = reference(&trials, metric, desc);
                let (_, page) = store
                    .trials_page(id, 0, 100, Some(metric), desc)
                    .await
                    .unwrap();
                let got: Vec<i64> = page.iter().map(|t| t.number).collect();
                assert_eq!(got, want[..100], "{url}: migrated, {metric}");
            }
            store.close().await;
        });
    }
}

/// The best-so-far line kept by the ranking as results are written (out of
/// number order) is the line of every trial read in number order; the
/// points of a density plot, read by number, are the trials' own values;
/// a study from before the ranking kept the line says it has none.
#[test]
fn the_best_line_and_the_density_points_are_those_of_every_trial() {
    let dir = TempDir::new("best-line");
    let (urls, _pg) = Pg::both(dir.sqlite("line.db"), "best-line", "feedopt_best_line");
    let n = 1500;
    for url in urls {
        runtime().block_on(async {
            let store = Store::open(&url).await.unwrap();
            let (id, spec) = common::synthetic::study(&store, n).await;
            let trials = store.trials(id).await.unwrap();
            let mut want: Vec<(i64, f64)> = Vec::new();
            for t in &trials {
                let v = t.metrics.as_ref().and_then(|m| m.get("te_rms_um").copied());
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    if want.last().is_none_or(|&(_, b)| v < b) {
                        want.push((t.number, v));
                    }
                }
            }
            // The line improves at least once, and ends at the study's best
            // (no constraints: the least TE RMS, the first of its ties).
            let ranking = store.ranking(id, &spec).await.unwrap().unwrap();
            assert!(want.len() >= 2, "{url}: {} steps", want.len());
            assert_eq!(want.last().map(|s| s.0), ranking.best(), "{url}");
            let got = ranking.best_line(&spec);
            assert_eq!(got.as_ref(), Some(&want), "{url}");
            // What an older study's dashboard reads from its trials instead.
            let streamed = feedopt::server::dashboard::large::line_from_trials(&store, id, &spec)
                .await
                .unwrap();
            assert_eq!(streamed, want, "{url}");

            let numbers: Vec<i64> = (0..n as i64 + 20).step_by(7).collect();
            let points = store.trial_points(id, &numbers).await.unwrap();
            let expected: Vec<i64> = numbers.iter().copied().filter(|&k| k < n as i64).collect();
            assert_eq!(
                points.iter().map(|p| p.number).collect::<Vec<_>>(),
                expected
            );
            for p in &points {
                let t = &trials[p.number as usize];
                assert_eq!(p.params, t.params, "{url}: trial {}", p.number);
                let value = |k: &str| t.metrics.as_ref().and_then(|m| m.get(k).copied());
                assert_eq!(
                    p.objectives,
                    [value("te_rms_um"), value("cost")],
                    "{url}: trial {}",
                    p.number
                );
            }
            assert!(
                points.iter().any(|p| p.objectives[0].is_none()),
                "a failed trial sampled"
            );
            store.close().await;

            execute(&url, &["UPDATE studies SET best_line = 0"]).await;
            let store = Store::open(&url).await.unwrap();
            let ranking = store.ranking(id, &spec).await.unwrap().unwrap();
            assert_eq!(ranking.best_line(&spec), None, "{url}");
            store.close().await;
        });
    }
}
