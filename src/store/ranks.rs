//! The `study_ranks` table: each study's leading trials
//! ([`crate::study::ranking`]), updated in the transaction that writes
//! their results, and read in the size of the ranking.

use super::{Backend, Store, StoreError};
use crate::study::ranking::Ranking;
use crate::study::StudySpec;
use sqlx::Row;
use std::collections::BTreeSet;

/// Objective vectors as stored: f64 little-endian, exact.
pub(super) fn encode_objectives(objectives: &[f64]) -> Vec<u8> {
    objectives.iter().flat_map(|v| v.to_le_bytes()).collect()
}

pub(super) fn decode_objectives(bytes: &[u8]) -> Result<Vec<f64>, StoreError> {
    if !bytes.len().is_multiple_of(8) {
        return Err(StoreError::Corrupt {
            what: "objective vector",
            value: format!("{} bytes", bytes.len()),
        });
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect())
}

/// A member from `SELECT number, violation, objectives, front, leads`.
macro_rules! member_row {
    ($r:expr) => {{
        let r = $r;
        let bytes: Vec<u8> = r.try_get(2)?;
        let front: i64 = r.try_get(3)?;
        let leads: i64 = r.try_get(4)?;
        Ok::<_, StoreError>($crate::study::ranking::Member {
            number: r.try_get(0)?,
            violation: r.try_get(1)?,
            objectives: $crate::store::ranks::decode_objectives(&bytes)?,
            front: front != 0,
            leads: leads as u64,
        })
    }};
}
pub(super) use member_row;

pub(super) const MEMBER_COLUMNS: &str = "number, violation, objectives, front, leads";

/// A study's ranking being updated in a write transaction: its spec, the
/// ranking as read, and the members whose rows changed.
pub(super) struct Open {
    pub spec: std::sync::Arc<StudySpec>,
    pub ranking: Ranking,
    pub touched: BTreeSet<i64>,
}

impl Open {
    /// Offer a written trial; true when it keeps its plot data.
    pub fn offer(&mut self, number: i64, metrics: &crate::study::Metrics) -> bool {
        let (entered, change) = self.ranking.offer(&self.spec, number, metrics);
        self.touched.extend(change.upserts.iter().map(|m| m.number));
        self.touched.extend(change.removed);
        entered || self.spec.plot_data.keep == crate::study::ranking::Keep::All
    }
}

/// Read study `$study`'s ranking inside `$tx` if the study is ranked (on
/// PostgreSQL its row locked, so that writers of one study rank in turn;
/// without the best-so-far line's steps for a study created before them),
/// with its spec as stored (`&Arc<StudySpec>`): `Option<Open>`.
macro_rules! open_ranking {
    ($tx:expr, $lock:expr, $study:expr, $spec:expr) => {{
        let flags: Option<(i64, i64)> = sqlx::query(&format!(
            "SELECT ranked, best_line FROM studies WHERE id = $1 {}",
            $lock
        ))
        .bind($study)
        .fetch_optional(&mut *$tx)
        .await?
        .map(|r| Ok::<_, sqlx::Error>((r.try_get(0)?, r.try_get(1)?)))
        .transpose()?;
        if let Some((1, best_line)) = flags {
            let spec: &std::sync::Arc<$crate::study::StudySpec> = $spec;
            let rows = sqlx::query(&format!(
                "SELECT {} FROM study_ranks WHERE study_id = $1",
                $crate::store::ranks::MEMBER_COLUMNS
            ))
            .bind($study)
            .fetch_all(&mut *$tx)
            .await?;
            let members = rows
                .iter()
                .map(|r| $crate::store::ranks::member_row!(r))
                .collect::<Result<Vec<_>, StoreError>>()?;
            let ranking = $crate::study::ranking::Ranking::stored(spec, members, best_line == 1);
            Some($crate::store::ranks::Open {
                spec: spec.clone(),
                ranking,
                touched: Default::default(),
            })
        } else {
            None
        }
    }};
}
pub(super) use open_ranking;

/// Write the rows of the members an [`Open`] ranking touched.
macro_rules! write_ranking {
    ($tx:expr, $study:expr, $open:expr) => {{
        let open: &$crate::store::ranks::Open = $open;
        for number in &open.touched {
            match open.ranking.members().iter().find(|m| m.number == *number) {
                Some(m) => {
                    sqlx::query(
                        "INSERT INTO study_ranks (study_id, number, violation, objectives, front, leads) VALUES ($1, $2, $3, $4, $5, $6)
                         ON CONFLICT (study_id, number) DO UPDATE SET violation = excluded.violation,
                         objectives = excluded.objectives, front = excluded.front, leads = excluded.leads",
                    )
                    .bind($study)
                    .bind(m.number)
                    .bind(m.violation)
                    .bind($crate::store::ranks::encode_objectives(&m.objectives))
                    .bind(m.front as i64)
                    .bind(m.leads as i64)
                    .execute(&mut *$tx)
                    .await?;
                }
                None => {
                    sqlx::query("DELETE FROM study_ranks WHERE study_id = $1 AND number = $2")
                        .bind($study)
                        .bind(*number)
                        .execute(&mut *$tx)
                        .await?;
                }
            }
        }
    }};
}
pub(super) use write_ranking;

impl Store {
    /// Study `id`'s ranking, if it is ranked (created by a release that
    /// ranks as it writes; older studies are ranked from their trials),
    /// with the best-so-far line's steps if the study keeps them.
    pub async fn ranking(&self, id: i64, spec: &StudySpec) -> Result<Option<Ranking>, StoreError> {
        with_pool!(self, pool => {
            let flags: Option<(i64, i64)> =
                sqlx::query("SELECT ranked, best_line FROM studies WHERE id = $1")
                    .bind(id)
                    .fetch_optional(pool)
                    .await?
                    .map(|r| Ok::<_, sqlx::Error>((r.try_get(0)?, r.try_get(1)?)))
                    .transpose()?;
            match flags {
                None => Err(StoreError::NotFound { what: "study", id }),
                Some((1, best_line)) => {
                    let rows = sqlx::query(&format!(
                        "SELECT {MEMBER_COLUMNS} FROM study_ranks WHERE study_id = $1"
                    ))
                    .bind(id)
                    .fetch_all(pool)
                    .await?;
                    let members = rows
                        .iter()
                        .map(|r| member_row!(r))
                        .collect::<Result<Vec<_>, StoreError>>()?;
                    Ok(Some(Ranking::stored(spec, members, best_line == 1)))
                }
                Some(_) => Ok(None),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objective_vectors_round_trip_exactly() {
        let v = vec![0.1 + 0.2, -f64::MIN_POSITIVE, f64::INFINITY, 1e300, -0.0];
        let back = decode_objectives(&encode_objectives(&v)).unwrap();
        assert_eq!(
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(decode_objectives(&[0u8; 7]).is_err());
    }
}
