//! The `workers` table: registration, heartbeats, the live-worker list;
//! and this process's identity as a worker.

use super::rows::{time, WorkerRow};
use super::{Backend, Store, StoreError};
use sqlx::Row;
use std::time::Duration;

/// This process as a worker: its host key (host name and PID namespace, so
/// that a PID can be checked for life only where it means something).
pub fn host_key() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into());
    match std::fs::read_link("/proc/self/ns/pid") {
        Ok(ns) => format!("{name} {}", ns.display()),
        Err(_) => name,
    }
}

/// Whether a process of this host (same PID namespace) is alive; `None`
/// when this system cannot tell.
pub(super) fn pid_alive(pid: i64) -> Option<bool> {
    if !std::path::Path::new("/proc/self").exists() {
        return None;
    }
    Some(std::path::Path::new(&format!("/proc/{pid}")).exists())
}

impl Store {
    /// Register (or re-register) a worker, its heartbeat and its deadline.
    /// Trials a previous process of the same name left RUNNING are given
    /// back by the worker's release before its first claim.
    pub async fn register_worker(
        &self,
        name: &str,
        threads: usize,
        stale_after: Duration,
    ) -> Result<(), StoreError> {
        let sql = format!(
            "INSERT INTO workers (name, host, pid, threads, started_at, heartbeat_at, stale_after_s) VALUES ($1, $2, $3, $4, {now}, {now}, $5)
             ON CONFLICT (name) DO UPDATE SET host = excluded.host, pid = excluded.pid, threads = excluded.threads,
             started_at = excluded.started_at, heartbeat_at = excluded.heartbeat_at, stale_after_s = excluded.stale_after_s",
            now = self.now_text()
        );
        with_pool!(self, pool => {
            sqlx::query(&sql)
            .bind(name)
            .bind(host_key())
            .bind(std::process::id() as i64)
            .bind(threads as i64)
            .bind(stale_after.as_secs_f64())
            .execute(pool)
            .await?;
        });
        Ok(())
    }

    /// Refresh the heartbeat of a worker and of every trial it runs.
    pub async fn heartbeat(&self, worker: &str) -> Result<(), StoreError> {
        let clock = format!("SELECT {}", self.now_text());
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let stamp: String = sqlx::query_scalar(&clock).fetch_one(&mut *tx).await?;
            sqlx::query("UPDATE trials SET heartbeat_at = $1 WHERE state = 'RUNNING' AND worker = $2")
                .bind(&stamp)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE workers SET heartbeat_at = $1 WHERE name = $2")
                .bind(&stamp)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
        });
        Ok(())
    }

    /// Workers with a heartbeat in the last `within`, newest first.
    pub async fn workers(&self, within: Duration) -> Result<Vec<WorkerRow>, StoreError> {
        // Every process that ever ran trials has a row (until pruned); only
        // live ones are read, by the database's clock. (SQLite reads DOUBLE
        // PRECISION as REAL.)
        let sql = format!(
            "SELECT name, host, pid, threads, started_at, heartbeat_at, trials_done,
                    {now} - CAST(heartbeat_at AS DOUBLE PRECISION) AS age FROM workers
             WHERE CAST(heartbeat_at AS DOUBLE PRECISION) >= {now} - $1 ORDER BY name",
            now = self.now_s()
        );
        with_pool!(self, pool => {
            let rows = sqlx::query(&sql)
            .bind(within.as_secs_f64())
            .fetch_all(pool)
            .await?;
            rows.iter()
                .map(|r| {
                    Ok(WorkerRow {
                        name: r.try_get(0)?,
                        host: r.try_get(1)?,
                        pid: r.try_get(2)?,
                        threads: r.try_get(3)?,
                        started_at: time(r.try_get(4)?)?,
                        heartbeat_at: time(r.try_get(5)?)?,
                        trials_done: r.try_get(6)?,
                        heartbeat_age_s: r.try_get::<f64, _>(7)?.max(0.0),
                    })
                })
                .collect()
        })
    }
}
