//! TLS to PostgreSQL through rustls: a throwaway server with a
//! certificate from a self-signed CA made here (openssl), then
//! `sslmode=require` (encrypted, any certificate), `verify-ca` and
//! `verify-full` with that CA (`sslrootcert=`), and the refusals: another
//! CA, and a host name the certificate does not name. The server's own
//! view (`pg_stat_ssl`) says whether a connection is encrypted.

mod common;

use common::fixture::{runtime, SpecBuilder, TempDir};
use common::pg::Pg;
use feedopt::store::Store;
use feedopt::study::sample;
use std::path::Path;
use std::process::Command;

/// `openssl req` arguments for a new P-256 key, unencrypted.
const NEW_EC_KEY: [&str; 6] = [
    "req",
    "-newkey",
    "ec",
    "-pkeyopt",
    "ec_paramgen_curve:prime256v1",
    "-nodes",
];

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("openssl runs");
    assert!(
        out.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A CA (`NAME.crt`, `NAME.key`) on P-256.
fn ca(dir: &Path, name: &str) {
    let (crt, key, subj) = (
        format!("{name}.crt"),
        format!("{name}.key"),
        format!("/CN=feedopt {name}"),
    );
    let args = [
        "-x509",
        "-keyout",
        &key,
        "-out",
        &crt,
        "-days",
        "2",
        "-subj",
        &subj,
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign,cRLSign",
    ];
    openssl(dir, &[&NEW_EC_KEY[..], &args].concat());
}

/// The server's key and certificate, signed by `ca`, naming only
/// `localhost` (so that 127.0.0.1 is a host name it does not name).
fn server_cert(dir: &Path) {
    std::fs::write(
        dir.join("server.ext"),
        "subjectAltName=DNS:localhost\nbasicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    let args = [
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
    ];
    openssl(dir, &[&NEW_EC_KEY[..], &args].concat());
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            "server.csr",
            "-CA",
            "ca.crt",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            "server.crt",
            "-days",
            "2",
            "-extfile",
            "server.ext",
        ],
    );
}

/// A server with TLS on, its certificates in `DIR/tls`.
fn tls_server() -> Option<(Pg, std::path::PathBuf)> {
    let mut tls = None;
    let pg = Pg::own("tls", |dir| {
        let certs = dir.join("tls");
        std::fs::create_dir_all(&certs).unwrap();
        ca(&certs, "ca");
        ca(&certs, "other-ca");
        server_cert(&certs);
        // PostgreSQL refuses a key others can read; as root it runs as
        // `postgres`, which must own it.
        let key = certs.join("server.key");
        Command::new("chmod").arg("600").arg(&key).status().unwrap();
        if Command::new("id")
            .arg("-u")
            .output()
            .is_ok_and(|o| o.stdout.starts_with(b"0"))
        {
            Command::new("chown")
                .args(["-R", "postgres"])
                .arg(&certs)
                .status()
                .unwrap();
        }
        let opts = format!(
            "-c ssl=on -c ssl_cert_file={} -c ssl_key_file={}",
            certs.join("server.crt").display(),
            key.display()
        );
        tls = Some(certs);
        opts
    })?;
    Some((pg, tls.unwrap()))
}

/// Open the store at `url` and write a study through it; then ask the
/// server whether every connection to that database is encrypted.
fn open_and_write(pg: &Pg, url: &str, database: &str) -> Result<bool, String> {
    runtime().block_on(async {
        let store = Store::open(url).await.map_err(|e| e.to_string())?;
        let spec = SpecBuilder::new(2).spec();
        store
            .create_study(&spec, &sample(&spec))
            .await
            .map_err(|e| e.to_string())?;
        let admin = sqlx::postgres::PgPool::connect(&pg.admin_url)
            .await
            .unwrap();
        let (encrypted, all): (i64, i64) = sqlx::query_as(
            "SELECT COUNT(*) FILTER (WHERE s.ssl), COUNT(*) FROM pg_stat_ssl s
             JOIN pg_stat_activity a ON a.pid = s.pid WHERE a.datname = $1",
        )
        .bind(database)
        .fetch_one(&admin)
        .await
        .unwrap();
        admin.close().await;
        store.close().await;
        assert!(all >= 1, "no connection of the store seen");
        Ok(encrypted == all)
    })
}

#[test]
fn tls_require_verify_ca_and_verify_full_with_a_self_signed_ca() {
    let Some((pg, certs)) = tls_server() else {
        return;
    };
    let _dir = TempDir::new("tls");
    let url = pg.database("feedopt_tls");
    let (base, db) = url.rsplit_once('/').unwrap();
    let port = base.rsplit_once(':').unwrap().1;
    let ca = certs.join("ca.crt");
    let other = certs.join("other-ca.crt");
    let at = |host: &str, query: String| format!("postgres://feedopt@{host}:{port}/{db}?{query}");

    // Plain, as before: the server allows it, and nothing is encrypted.
    assert_eq!(
        open_and_write(&pg, &at("127.0.0.1", "sslmode=disable".into()), db),
        Ok(false)
    );
    // Encrypted, certificate not checked.
    assert_eq!(
        open_and_write(&pg, &at("127.0.0.1", "sslmode=require".into()), db),
        Ok(true)
    );
    // Checked against the given CA.
    let with = |mode: &str, root: &Path| format!("sslmode={mode}&sslrootcert={}", root.display());
    assert_eq!(
        open_and_write(&pg, &at("localhost", with("verify-full", &ca)), db),
        Ok(true)
    );
    assert_eq!(
        open_and_write(&pg, &at("localhost", with("verify-ca", &ca)), db),
        Ok(true)
    );
    // verify-ca checks the host name too in this build, stricter than
    // libpq's: sqlx 0.8.6 misses rustls 0.23.24's new name-mismatch error
    // (transact-rs/sqlx#3793, fixed upstream after 0.8.6). When this
    // starts to pass, the README's note on verify-ca can go.
    let ca_only = open_and_write(&pg, &at("127.0.0.1", with("verify-ca", &ca)), db).unwrap_err();
    assert!(ca_only.contains("not valid for name"), "{ca_only}");

    // Refused: a host name the certificate does not name, and another CA.
    let wrong_name =
        open_and_write(&pg, &at("127.0.0.1", with("verify-full", &ca)), db).unwrap_err();
    assert!(
        wrong_name.contains("not valid for name \"127.0.0.1\""),
        "{wrong_name}"
    );
    let wrong_ca =
        open_and_write(&pg, &at("localhost", with("verify-full", &other)), db).unwrap_err();
    assert!(wrong_ca.contains("UnknownIssuer"), "{wrong_ca}");

    // The CLI says so in one line and exits non-zero (a worker does not
    // wait for a certificate that will never verify).
    let out = Command::new(env!("CARGO_BIN_EXE_feedopt"))
        .args([
            "work",
            "--db",
            &at("localhost", with("verify-full", &other)),
            "--exit-when-idle",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    let last = stderr.lines().last().unwrap_or_default();
    assert!(
        last.starts_with("error:") && last.contains("UnknownIssuer"),
        "{stderr}"
    );
}
