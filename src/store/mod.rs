//! Persistence of studies, trials, artifacts and workers with sqlx, on
//! SQLite (one machine: WAL, busy timeout) or PostgreSQL (many machines);
//! the database URL picks the backend. Migrations for each backend are
//! embedded from `migrations/sqlite` and `migrations/postgres` (the same
//! versions, each in its dialect) and applied on open, exactly once however
//! many processes open a database together. Everything backend-specific
//! lives in this module: the rest of feedopt sees one [`Store`], split by
//! table: [`studies`], [`trials`] (claims and results), [`reaper`],
//! [`workers`], [`comparisons`]; `rows` holds the typed rows.
//!
//! Trial lifecycle (as Optuna's; see [`crate::study::state`]): queued ->
//! running -> done | failed. Every trial row is created with the study, so a
//! trial number exists exactly once. A claim is one atomic statement (on
//! PostgreSQL with `FOR UPDATE SKIP LOCKED`, so concurrent workers never take
//! the same row); a result is written only by the worker that holds the
//! claim, so a trial completes exactly once even when a slow worker's claim
//! was reaped and given to another. The reaper puts running trials of dead
//! workers (stale heartbeat, or a process of this host that no longer
//! exists) back to queued, up to a retry limit, then fails them with the
//! reason.

use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::str::FromStr;
use std::time::Duration;

/// Run `$body` with `$pool` bound to the backend's typed pool. The body is
/// written once and compiled for each backend; SQL uses `$N` placeholders,
/// which both accept.
macro_rules! with_pool {
    ($store:expr, $pool:ident => $body:expr) => {
        match &$store.backend {
            Backend::Sqlite($pool) => $body,
            Backend::Postgres($pool) => $body,
        }
    };
}

#[macro_use]
mod rows;
pub mod batches;
pub mod comparisons;
mod pages;
pub mod ranks;
pub mod reaper;
pub mod studies;
pub mod trials;
pub mod workers;

pub use batches::Suggested;
pub use comparisons::{ComparisonListed, StoredComparison};
pub use pages::TrialPoint;
pub use reaper::{ReapPolicy, ReapScope, Reaped};
pub use rows::{Claimed, StudyRow, TrialAttempts, TrialRow, WorkerRow};
pub use trials::StudyOutcomes;
pub use workers::host_key;

pub static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/sqlite");
pub static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/postgres");

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Sqlx(#[from] sqlx::Error),
    #[error("migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("stored JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// `what` is the kind of record: "study", "grade comparison".
    #[error("{what} {id} not found")]
    NotFound { what: &'static str, id: i64 },
    #[error("unsupported database URL '{0}': use sqlite://FILE or postgres://USER@HOST:PORT/DB")]
    Url(String),
    /// The lock that serialises opening a new SQLite file.
    #[error("database lock file: {0}")]
    Lock(std::io::Error),
    /// A row that this release cannot read (an unknown state word, a time
    /// that is not a number).
    #[error("stored {what} '{value}' cannot be read")]
    Corrupt { what: &'static str, value: String },
}

impl StoreError {
    /// True when the caller asked for something that is not there or
    /// cannot be (an unknown id, an unsupported URL), as opposed to the
    /// database failing.
    pub fn is_input(&self) -> bool {
        matches!(self, StoreError::NotFound { .. } | StoreError::Url(_))
    }

    /// True when the database could not be reached (down, restarting,
    /// pool exhausted): worth retrying, unlike a bad query or bad data.
    pub fn is_transient(&self) -> bool {
        match self {
            StoreError::Sqlx(e) | StoreError::Migrate(sqlx::migrate::MigrateError::Execute(e)) => {
                transient(e)
            }
            _ => false,
        }
    }
}

fn transient(e: &sqlx::Error) -> bool {
    match e {
        // A TLS refusal (a certificate that does not verify, a handshake
        // alert) arrives as malformed data: retrying cannot mend it.
        sqlx::Error::Io(e) => e.kind() != std::io::ErrorKind::InvalidData,
        sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed
        | sqlx::Error::Protocol(_) => true,
        sqlx::Error::Database(db) => db.code().is_some_and(|c| {
            // PostgreSQL: operator intervention (57P01 admin shutdown, ...),
            // connection exceptions (08...), deadlock and serialization
            // failures (40P01, 40001: the transaction rolled back whole),
            // read-only after a failover (25006).
            c.starts_with("57P")
                || c.starts_with("08")
                || c == "40P01"
                || c == "40001"
                || c == "25006"
                // SQLite: busy (5) or locked (6), and their extended codes.
                || c.parse::<i32>().is_ok_and(|n| matches!(n & 0xff, 5 | 6))
        }),
        _ => false,
    }
}

/// The default database: `feedopt.db` in the working directory.
pub const DEFAULT_DB: &str = "sqlite://feedopt.db";

/// Connections per process on PostgreSQL: a worker needs one at a time (two
/// with its heartbeat), so many machines stay well under `max_connections`.
pub const PG_POOL_CONNECTIONS: u32 = 4;

#[derive(Debug, Clone)]
enum Backend {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

#[derive(Debug, Clone)]
pub struct Store {
    backend: Backend,
    /// Each study's spec as stored, parsed once (a spec never changes once
    /// created): its ranking and which values go to the typed objective
    /// columns, for every write and sorted page.
    specs: std::sync::Arc<
        std::sync::Mutex<std::collections::HashMap<i64, std::sync::Arc<crate::study::StudySpec>>>,
    >,
}

/// CREATE DATABASE for a URL whose database does not exist yet; another
/// process creating it at the same moment is not an error.
async fn create_pg_database(options: &PgConnectOptions) -> Result<(), StoreError> {
    use sqlx::Connection;
    let name = options.get_database().unwrap_or("feedopt").to_string();
    let mut admin =
        sqlx::postgres::PgConnection::connect_with(&options.clone().database("postgres")).await?;
    let quoted = format!("\"{}\"", name.replace('"', "\"\""));
    let result = sqlx::query(&format!("CREATE DATABASE {quoted}"))
        .execute(&mut admin)
        .await;
    let _ = admin.close().await;
    match result {
        Ok(_) => {
            tracing::info!("created database {name}");
            Ok(())
        }
        // duplicate_database, or the catalog's unique index when two
        // creators race.
        Err(sqlx::Error::Database(e)) if matches!(e.code().as_deref(), Some("42P04" | "23505")) => {
            Ok(())
        }
        Err(e) => Err(e.into()),
    }
}

/// An exclusive lock on `<database>.lock`, held until dropped (an advisory
/// `flock`, so a process that dies gives it back). In-memory databases
/// need none.
async fn open_lock(database: &std::path::Path) -> Result<Option<std::fs::File>, StoreError> {
    let name = database.as_os_str();
    if name.is_empty() || name == ":memory:" {
        return Ok(None);
    }
    let mut path = name.to_owned();
    path.push(".lock");
    let path = std::path::PathBuf::from(path);
    let locked = tokio::task::spawn_blocking(move || {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)?;
        file.lock()?;
        Ok::<_, std::io::Error>(file)
    })
    .await
    .map_err(|e| StoreError::Lock(std::io::Error::other(e)))?
    .map_err(StoreError::Lock)?;
    Ok(Some(locked))
}

impl Store {
    /// Open and migrate: `sqlite://FILE` or `postgres://USER@HOST/DB`,
    /// each created if missing (PostgreSQL: when the user may create
    /// databases).
    pub async fn open(url: &str) -> Result<Self, StoreError> {
        let backend = if url.starts_with("sqlite:") {
            let options = SqliteConnectOptions::from_str(url)?
                .create_if_missing(true)
                .journal_mode(SqliteJournalMode::Wal)
                .synchronous(SqliteSynchronous::Normal)
                .busy_timeout(Duration::from_secs(30))
                .foreign_keys(true);
            // sqlx's SQLite migrator takes no lock, and switching a new file
            // to WAL needs it alone: several processes opening one new file
            // at once would apply a migration twice or fail "database is
            // locked". So the first connection and the migrations happen
            // under an exclusive lock on a file beside the database; those
            // who wait for it find the work done.
            let _lock = open_lock(options.get_filename()).await?;
            let pool = SqlitePoolOptions::new()
                .max_connections(4)
                .idle_timeout(Duration::from_secs(60))
                .connect_with(options)
                .await?;
            SQLITE_MIGRATOR.run(&pool).await?;
            Backend::Sqlite(pool)
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            let options = PgConnectOptions::from_str(url)?.application_name("feedopt");
            // Small, recycled pool: idle connections close after 30 s and
            // every connection after 10 min; each is pinged before use, so
            // connections broken by a database restart are replaced.
            let pool_options = || {
                PgPoolOptions::new()
                    .max_connections(PG_POOL_CONNECTIONS)
                    .min_connections(0)
                    .acquire_timeout(Duration::from_secs(10))
                    .idle_timeout(Duration::from_secs(30))
                    .max_lifetime(Duration::from_secs(600))
                    .test_before_acquire(true)
            };
            let pool = match pool_options().connect_with(options.clone()).await {
                Err(sqlx::Error::Database(e)) if e.code().as_deref() == Some("3D000") => {
                    // No such database: create it (from the maintenance
                    // database), then connect again.
                    create_pg_database(&options).await?;
                    pool_options().connect_with(options).await?
                }
                other => other?,
            };
            POSTGRES_MIGRATOR.run(&pool).await?;
            Backend::Postgres(pool)
        } else {
            return Err(StoreError::Url(url.chars().take(80).collect()));
        };
        Ok(Self {
            backend,
            specs: Default::default(),
        })
    }

    /// "sqlite" or "postgres".
    pub fn backend(&self) -> &'static str {
        match self.backend {
            Backend::Sqlite(_) => "sqlite",
            Backend::Postgres(_) => "postgres",
        }
    }

    /// Migrations applied to this database, and how many this build has.
    pub async fn migrations(&self) -> Result<(i64, usize), StoreError> {
        let applied: i64 = with_pool!(self, pool => {
            sqlx::query("SELECT COUNT(*) FROM _sqlx_migrations WHERE success")
                .fetch_one(pool)
                .await?
                .try_get(0)?
        });
        let known = match self.backend {
            Backend::Sqlite(_) => SQLITE_MIGRATOR.iter().count(),
            Backend::Postgres(_) => POSTGRES_MIGRATOR.iter().count(),
        };
        Ok((applied, known))
    }

    /// Close the pool (waits for connections in use to be returned).
    pub async fn close(&self) {
        with_pool!(self, pool => pool.close().await)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::borrow::Cow;

    /// A database error with a code, as the drivers report one.
    #[derive(Debug)]
    struct Coded(&'static str);

    impl std::fmt::Display for Coded {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "code {}", self.0)
        }
    }
    impl std::error::Error for Coded {}
    impl sqlx::error::DatabaseError for Coded {
        fn message(&self) -> &str {
            self.0
        }
        fn code(&self) -> Option<Cow<'_, str>> {
            Some(Cow::Borrowed(self.0))
        }
        fn as_error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
            self
        }
        fn as_error_mut(&mut self) -> &mut (dyn std::error::Error + Send + Sync + 'static) {
            self
        }
        fn into_error(self: Box<Self>) -> Box<dyn std::error::Error + Send + Sync + 'static> {
            self
        }
        fn kind(&self) -> sqlx::error::ErrorKind {
            sqlx::error::ErrorKind::Other
        }
    }

    fn db(code: &'static str) -> StoreError {
        StoreError::Sqlx(sqlx::Error::Database(Box::new(Coded(code))))
    }

    #[test]
    fn outages_are_transient_and_bad_queries_are_not() {
        for code in [
            "57P01", "57P03", "08006", "08001", "40P01", "40001", "25006", "5", "6", "517", "262",
        ] {
            assert!(db(code).is_transient(), "{code}");
        }
        // Syntax, unique violation, missing table, SQLite constraint (19),
        // a missing database (3D000: created on open, not retried).
        for code in ["42601", "23505", "42P01", "19", "3D000", "1555"] {
            assert!(!db(code).is_transient(), "{code}");
        }
        assert!(StoreError::Sqlx(sqlx::Error::PoolTimedOut).is_transient());
        assert!(StoreError::Sqlx(sqlx::Error::Io(std::io::Error::other("reset"))).is_transient());
        let refused = std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "invalid peer certificate: UnknownIssuer",
        );
        assert!(!StoreError::Sqlx(sqlx::Error::Io(refused)).is_transient());
        assert!(!StoreError::Sqlx(sqlx::Error::RowNotFound).is_transient());
        assert!(!StoreError::Url("mysql://x".into()).is_transient());
        let missing = StoreError::NotFound {
            what: "study",
            id: 1,
        };
        assert!(!missing.is_transient() && missing.is_input());
        assert!(!db("08006").is_input());
    }
}
