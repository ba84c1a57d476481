//! `feedopt sweep`: one design at a list of feeds, stored and run as a
//! study, then read back as orders per feed and crossings with the drive's
//! resonances.

use crate::cli::args::SweepArgs;
use crate::cli::progress::ProgressPrinter;
use crate::cli::{load, render, runtime, show, threads_or_default, CliError};
use feedopt::report::sweep::SweepReport;
use feedopt::store::Store;
use feedopt::study::sweep::SweepSpec;
use feedopt::study::ControllerSpace;
use feedopt::worker::runner;

pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let named = load::design(&args.design)?;
    let feeds = &args.feeds.0;
    let sweep = SweepSpec {
        name: format!(
            "sweep {}..{} mm/s, {} revolutions, grade {} ({})",
            feeds.first().copied().unwrap_or_default(),
            feeds.last().copied().unwrap_or_default(),
            args.revolutions,
            args.grade,
            named.source
        ),
        design: named.design,
        grade: args.grade,
        feeds_mm_s: feeds.clone(),
        revolutions: args.revolutions,
        dead_time_v: args.dead_time_v,
        control: args.control,
        controller: ControllerSpace::default(),
    };
    let spec = sweep.study().map_err(|source| CliError::Spec {
        path: "sweep".into(),
        source,
    })?;
    let threads = threads_or_default(args.threads);
    runtime(1)?.block_on(async {
        let store = Store::open(&args.db.db).await?;
        let trials = feedopt::study::sample(&spec);
        let id = store.create_study(&spec, &trials).await?;
        eprintln!(
            "sweep study {id}: {} feeds on {threads} threads",
            trials.len()
        );
        let mut progress = ProgressPrinter::new();
        runner::run_study(&store, id, threads, |p| progress.update(p)).await?;
        let row = store.study(id).await?;
        let report = SweepReport::of(
            &row,
            &spec,
            &store.trials(id).await?,
            &store.trial_orders(id).await?,
        )
        .map_err(CliError::Usage)?;
        show(args.json, &report, || render::sweep(&report));
        Ok(())
    })
}
