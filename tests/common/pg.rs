//! A PostgreSQL server for tests and benches: the one `.ci/run` started
//! (`FEEDOPT_TEST_PG_URL`, `FEEDOPT_TEST_PG_DIR`), or else a throwaway one
//! started here with `.ci/pg-cluster` and stopped on drop. `None` (the test
//! skips, saying why) only when no server can be started and
//! `FEEDOPT_REQUIRE_PG` is not set; `.ci/run` sets it.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

pub struct Pg {
    /// URL of the maintenance database (`postgres`), for CREATE DATABASE.
    pub admin_url: String,
    /// The cluster directory, for restarts.
    pub dir: PathBuf,
    owned: bool,
}

fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".ci/pg-cluster")
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

impl Pg {
    /// The server for tests: `.ci/run`'s, or a fast (fsync off) one.
    pub fn get(test: &str) -> Option<Pg> {
        Self::get_with(test, "-c fsync=off")
    }

    /// As [`Pg::get`], with these server options for a server started here.
    pub fn get_with(test: &str, pg_opts: &str) -> Option<Pg> {
        if let (Ok(url), Ok(dir)) = (
            std::env::var("FEEDOPT_TEST_PG_URL"),
            std::env::var("FEEDOPT_TEST_PG_DIR"),
        ) {
            return Some(Pg {
                admin_url: url,
                dir: dir.into(),
                owned: false,
            });
        }
        Self::own(test, |_| pg_opts.to_string())
    }

    /// A server of this test's own, always (not `.ci/run`'s): `prepare`
    /// may write files into its (new, empty) directory and returns the
    /// server options. `None` as for [`Pg::get`].
    pub fn own(test: &str, prepare: impl FnOnce(&std::path::Path) -> String) -> Option<Pg> {
        // Under the system's temp directory, which the `postgres` user can
        // reach (a checkout under /root may not be).
        let dir = std::env::temp_dir().join(format!("feedopt-pg-{test}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let pg_opts = prepare(&dir);
        let out = Command::new("bash")
            .arg(script())
            .arg("start")
            .arg(&dir)
            .arg(free_port().to_string())
            .env("PG_OPTS", pg_opts)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Pg {
                admin_url: String::from_utf8_lossy(&o.stdout).trim().to_string(),
                dir,
                owned: true,
            }),
            other => {
                let why = match other {
                    Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_string(),
                    Err(e) => e.to_string(),
                };
                if std::env::var_os("FEEDOPT_REQUIRE_PG").is_some() {
                    panic!("FEEDOPT_REQUIRE_PG is set but no PostgreSQL server could be started: {why}");
                }
                eprintln!("SKIPPED {test}: no PostgreSQL server could be started ({why}); .ci/run installs and starts one");
                None
            }
        }
    }

    /// The URLs a test runs on both backends with: `sqlite` first, then a
    /// fresh PostgreSQL database `name` (when a server is there, which the
    /// second value keeps running).
    pub fn both(sqlite: String, test: &str, name: &str) -> (Vec<String>, Option<Pg>) {
        let pg = Pg::get(test);
        let mut urls = vec![sqlite];
        urls.extend(pg.as_ref().map(|pg| pg.database(name)));
        (urls, pg)
    }

    /// A fresh database for one test; returns its URL.
    pub fn database(&self, name: &str) -> String {
        let name = format!("{name}_{}", std::process::id());
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            use sqlx::Executor;
            let admin = sqlx::postgres::PgPool::connect(&self.admin_url)
                .await
                .unwrap();
            admin
                .execute(format!("DROP DATABASE IF EXISTS {name} WITH (FORCE)").as_str())
                .await
                .unwrap();
            admin
                .execute(format!("CREATE DATABASE {name}").as_str())
                .await
                .unwrap();
            admin.close().await;
        });
        let base = self
            .admin_url
            .rsplit_once('/')
            .map(|(b, _)| b.to_string())
            .unwrap();
        format!("{base}/{name}")
    }

    /// Stop the server and start it again (connections are cut).
    pub fn restart(&self) {
        let st = Command::new("bash")
            .arg(script())
            .arg("restart")
            .arg(&self.dir)
            .status()
            .unwrap();
        assert!(st.success(), "restarting PostgreSQL failed");
    }
}

impl Drop for Pg {
    fn drop(&mut self) {
        if self.owned {
            let _ = Command::new("bash")
                .arg(script())
                .arg("stop")
                .arg(&self.dir)
                .status();
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}
