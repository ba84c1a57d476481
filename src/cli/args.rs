//! The command line's grammar (clap): every subcommand, flag, default and
//! range. Values cross into the library's types here, once.

use clap::builder::TypedValueParser as _;
use clap::{Args, Parser, Subcommand, ValueEnum};
use feedopt::drive::servo::{self, Control, Feedback};
use feedopt::drive::PlantStep;
use feedopt::gear::Preset;
use feedopt::range::Range;
use feedopt::study::scenario;
use feedopt::tuning::limits as tuning;
use feedopt::tuning::PlantModel;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "feedopt",
    version,
    about = "Design CNC feed drives: servo motor, reducer, helical rack and pinion"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Serve the REST API and the dashboard (SQLite file or PostgreSQL)
    Serve(ServeArgs),
    /// Run trials of any stored study from a shared database, until stopped (SIGTERM/Ctrl-C)
    Work(WorkArgs),
    /// Print the OpenAPI document of the service
    Openapi,
    /// The paper's stiffness and tolerance results next to feedopt's
    Report {
        #[arg(long)]
        json: bool,
    },
    /// Time-varying mesh stiffness (potential-energy method) and the ISO 6336 cross-check
    Stiffness {
        #[command(flatten)]
        design: DesignArgs,
        /// Slices across the face width
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=10_000))]
        slices: u32,
        /// Samples per mesh period
        #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(2..=65_536))]
        positions: u32,
        /// Carriage feed for the shaft and mesh frequencies, 0..=1000 mm/s
        #[arg(long = "feed-mm-s", default_value_t = 50.0, value_parser = ranged(STIFFNESS_FEED_MM_S))]
        feed_mm_s: f64,
        #[arg(long)]
        json: bool,
    },
    /// Simulate the motor-alone step test or the coupled drive
    Simulate(SimulateArgs),
    /// Tune the speed PI for a sensitivity bound M_s (sequence of QPs)
    Tune(TuneArgs),
    /// Frequency responses of the linearised drive: command to position, command to speed,
    /// compliance, and each loop's margins
    Frf(FrfArgs),
    /// Design studies stored in SQLite: run, list, show, resume, export
    Study {
        #[command(subcommand)]
        action: StudyAction,
    },
    /// Run one design at a list of feeds and find where its orders meet the drive's resonances
    Sweep(SweepArgs),
    /// Evaluate trials read as JSON lines on stdin (a study spec's or a test problem's), one answer line each
    Evaluate(EvaluateArgs),
    /// Compare accuracy grades for one geometry against a tolerance
    Grades {
        #[command(subcommand)]
        action: GradesAction,
    },
    /// ISO 1328-1 tolerances by accuracy grade
    Tolerances {
        #[command(flatten)]
        design: DesignArgs,
        /// One grade (1..12)
        #[arg(long, conflicts_with = "grades", value_parser = clap::value_parser!(u32).range(1..=12))]
        grade: Option<u32>,
        /// A range of grades, A-B (default 1-12)
        #[arg(long, value_parser = grade_range)]
        grades: Option<GradeRange>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub enum StudyAction {
    /// Submit a study and run it to completion
    Run {
        file: PathBuf,
        #[command(flatten)]
        db: DbArgs,
        /// Worker threads (default: all cores)
        #[arg(long, conflicts_with = "no_local_workers", value_parser = threads)]
        threads: Option<usize>,
        /// Only submit and wait: `feedopt work` processes on the shared database run it
        #[arg(long = "no-local-workers")]
        no_local_workers: bool,
        #[arg(long)]
        json: bool,
    },
    /// List stored studies
    List {
        #[command(flatten)]
        db: DbArgs,
        #[arg(long)]
        json: bool,
    },
    /// A study's state, best trial and Pareto front
    Show {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long)]
        json: bool,
    },
    /// Continue an interrupted study
    Resume {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long, value_parser = threads)]
        threads: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// Every trial of a study
    Export {
        id: i64,
        #[command(flatten)]
        db: DbArgs,
        #[arg(long, conflicts_with = "json")]
        csv: bool,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub enum GradesAction {
    /// Evaluate each grade and recommend the cheapest that meets the
    /// tolerance; or, for a file of manufacturing `options`, each option's
    /// yield and cost per good axis by Monte Carlo
    Compare {
        file: PathBuf,
        #[arg(long, value_parser = threads)]
        threads: Option<usize>,
        /// Samples per option (an options file only; overrides its `samples`)
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=feedopt::study::manufacturing::MAX_SAMPLES as i64))]
        samples: Option<u32>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Args)]
pub struct DbArgs {
    /// Database URL (default: feedopt.db in the working directory)
    #[arg(long, default_value = feedopt::store::DEFAULT_DB)]
    pub db: String,
}

#[derive(Debug, Args)]
pub struct DesignArgs {
    /// A built-in design: paper (mate read as a 30-tooth gear) or paper-rack
    #[arg(long, conflicts_with = "design", value_parser = preset())]
    pub preset: Option<Preset>,
    /// A gear design as JSON (module_mm, helix_deg, teeth, face_width_mm, ...)
    #[arg(long)]
    pub design: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// A standard test problem: branin, hartmann6, gramacy, zdt1, zdt2
    #[arg(long, conflicts_with = "spec")]
    pub problem: Option<String>,
    /// A study spec whose trials to evaluate (its space, objectives and constraints)
    #[arg(long)]
    pub spec: Option<std::path::PathBuf>,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Feeds A:B:STEP, mm/s (e.g. 10:100:5), each 0.1..=1000
    #[arg(long, value_parser = feeds)]
    pub feeds: FeedList,
    /// Whole pinion revolutions after the start-up at each feed, 1..=1000
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub revolutions: u32,
    #[command(flatten)]
    pub design: DesignArgs,
    /// ISO 1328 accuracy grade of the pinion
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(1..=12))]
    pub grade: u32,
    /// Inverter dead-time voltage U_dt, 0..=50 V (adds the 6 f_e orders); off by default
    #[arg(long = "dead-time-v", value_parser = ranged(scenario::DEAD_TIME_V))]
    pub dead_time_v: Option<f64>,
    /// Controller model: sampled (the digital loops, the default) or continuous (the paper's)
    #[arg(long, value_parser = control())]
    pub control: Option<Control>,
    #[command(flatten)]
    pub db: DbArgs,
    /// Worker threads, 1..=1024 (default: all cores)
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

/// The feeds of `--feeds A:B:STEP`.
#[derive(Debug, Clone)]
pub struct FeedList(pub Vec<f64>);

fn feeds(text: &str) -> Result<FeedList, String> {
    let v = feedopt::study::sweep::parse_feeds(text)?;
    for f in &v {
        scenario::FEED_MM_S.check(*f).map_err(|e| e.to_string())?;
    }
    Ok(FeedList(v))
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Database URL: sqlite://FILE (default feedopt.db here) or postgres://USER@HOST:PORT/DB
    #[arg(long, default_value = feedopt::store::DEFAULT_DB)]
    pub db: String,
    /// Address to listen on (loopback by default; port 0 picks a free one)
    #[arg(long, default_value = "127.0.0.1:8080", value_parser = socket_addr)]
    pub bind: String,
    /// Worker threads for trials and synchronous requests, 1..=1024 (default: all cores)
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    /// Serve the API and dashboard only; `feedopt work` processes run the studies
    #[arg(long = "no-local-workers")]
    pub no_local_workers: bool,
    /// Bearer token every mutating request must carry (unset or empty: none)
    #[arg(long, env = "FEEDOPT_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Time budget of every synchronous request (simulation, tuning, grade comparison), 0.1..=600 s
    /// (default: 10 s, 10 s and 20 s)
    #[arg(long = "request-budget-s", value_parser = ranged(REQUEST_BUDGET_S))]
    pub request_budget_s: Option<f64>,
    /// Niceness of the trial threads, 0..=19 (default 10; 0: as the server's own): requests are
    /// answered first while a study runs (Linux)
    #[arg(long = "trial-nice", default_value_t = feedopt::server::TRIAL_NICE,
          value_parser = clap::value_parser!(i32).range(0..=19))]
    pub trial_nice: i32,
    /// Read every page of trials from the database, keeping none (for comparison in
    /// benches/service.sh; by default full pages of finished trials are kept as sent)
    #[arg(long = "no-page-cache")]
    pub no_page_cache: bool,
}

#[derive(Debug, Args)]
pub struct WorkArgs {
    /// Database URL shared by every worker, e.g. postgres://feedopt@db:5432/feedopt
    #[arg(long)]
    pub db: String,
    /// Threads for trials, 1..=1024 (default: all cores)
    #[arg(long, value_parser = threads)]
    pub threads: Option<usize>,
    /// Name in the trials and workers tables, 1 to 200 characters (default HOST-PID); unique per process
    #[arg(long = "worker-id", value_parser = worker_id)]
    pub worker_id: Option<String>,
    /// Trials per claim (default: 0.5 s of work per thread, from the cost of the trials last written; 8 to 64 per thread)
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub batch: Option<u32>,
    /// A trial whose heartbeat is older than this is re-queued, 1..=86400 s
    #[arg(long = "stale-after-s", default_value_t = 30.0, value_parser = stale_after_s)]
    pub stale_after_s: f64,
    /// Claims per trial before a lost trial is failed instead of re-queued
    #[arg(long = "max-attempts", default_value_t = 3, value_parser = clap::value_parser!(i64).range(1..=100))]
    pub max_attempts: i64,
    /// Pause between claims when no trial is waiting, ms
    #[arg(long = "poll-ms", default_value_t = 500, value_parser = clap::value_parser!(u64).range(10..=60_000))]
    pub poll_ms: u64,
    /// Exit once no study has a waiting trial
    #[arg(long = "exit-when-idle")]
    pub exit_when_idle: bool,
    /// Print what the worker did as JSON when it stops
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// motor-step (motor alone), paper-coupled (the whole drive at a speed command), or a
    /// position-loop motion: move, reversal or sine
    #[arg(long, value_enum, default_value_t = Scenario::PaperCoupled)]
    pub scenario: Scenario,
    /// Controller model: continuous (the paper's; default of motor-step and paper-coupled) or
    /// sampled (the digital loops; default of move, reversal and sine)
    #[arg(long, value_parser = control())]
    pub control: Option<Control>,
    /// move, reversal, sine: where the position loop reads the position
    #[arg(long, default_value = "semi_closed", value_parser = feedback())]
    pub feedback: Feedback,
    /// move, reversal, sine: position-loop gain k_v, 0..=1000 1/s (default 20)
    #[arg(long = "kv-per-s", conflicts_with = "position_ms", value_parser = ranged(servo::limits::KV_PER_S))]
    pub kv_per_s: Option<f64>,
    /// move, reversal, sine: tune the speed PI first on the drive's own speed loop at the
    /// motion's feed for this M_s, (1, 10] (default: the paper's gains)
    #[arg(long = "tune-ms", value_parser = ranged(tuning::MS))]
    pub tune_ms: Option<f64>,
    /// move, reversal, sine: tune k_v first, the largest gain whose position loop keeps M_s
    /// within this bound, (1, 10] (after --tune-ms when both are given)
    #[arg(long = "position-ms", value_parser = ranged(tuning::MS))]
    pub position_ms: Option<f64>,
    /// move, reversal: acceleration, (0, 50] m/s^2 (default 1)
    #[arg(long = "accel-m-s2")]
    pub accel_m_s2: Option<f64>,
    /// move: travel; reversal: out and back, mm (default 50 and 20)
    #[arg(long = "distance-mm")]
    pub distance_mm: Option<f64>,
    /// sine: radius of the circle, mm (default 10)
    #[arg(long = "radius-mm")]
    pub radius_mm: Option<f64>,
    /// Gear of the coupled drive: paper (the paper's mesh) or paper-rack
    #[arg(long, default_value = "paper", value_parser = preset())]
    pub preset: Preset,
    /// Carriage feed, 0.1..=1000 mm/s
    #[arg(long = "speed-mm-s", conflicts_with = "motor_rpm", value_parser = ranged(scenario::FEED_MM_S))]
    pub speed_mm_s: Option<f64>,
    /// Motor speed command, (0, 6000] r/min (default 750.73)
    #[arg(long = "motor-rpm", value_parser = ranged(MOTOR_RPM))]
    pub motor_rpm: Option<f64>,
    /// Simulated time, 1.5..=600 s coupled (default 10), 0.67..=600 s motor-step (default 0.8)
    #[arg(long = "duration-s", value_parser = ranged(DURATION_S), conflicts_with = "revolutions")]
    pub duration_s: Option<f64>,
    /// Instead of --duration-s: the 1 s start-up and N whole pinion revolutions, 1..=1000
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub revolutions: Option<u32>,
    /// Switch the meshing error off
    #[arg(long = "no-mesh-error")]
    pub no_mesh_error: bool,
    /// Inverter dead-time voltage U_dt, 0..=50 V (e.g. 6.2); off by default
    #[arg(long = "dead-time-v", value_parser = ranged(scenario::DEAD_TIME_V))]
    pub dead_time_v: Option<f64>,
    /// ISO 1328 accuracy grade of the pinion
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(1..=12))]
    pub grade: u32,
    /// Integration step, 1..=1000 us (ETD2; default 100)
    #[arg(long = "step-us", value_parser = ranged(STEP_US))]
    pub step_us: Option<f64>,
    /// Under sampled control, how the plant is stepped: forcing (ETD2 in forcing form, the
    /// default) or dense (the previous form, three dense products a step)
    #[arg(long = "plant-step", value_parser = plant_step())]
    pub plant_step: Option<PlantStep>,
    /// Write the recorded time series as CSV
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// paper-coupled: write every number the model's right-hand side reads, as JSON (for the
    /// compiled-Python reference in benches/)
    #[arg(long = "model-json")]
    pub model_json: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct FrfArgs {
    /// Where the position loop reads the position
    #[arg(long, default_value = "semi_closed", value_parser = feedback())]
    pub feedback: Feedback,
    /// Controller model (default sampled)
    #[arg(long, value_parser = control())]
    pub control: Option<Control>,
    /// A gear design as JSON (default: the paper's drive)
    #[arg(long)]
    pub design: Option<PathBuf>,
    /// The operating point: steady feed, 0.1..=1000 mm/s (default 50)
    #[arg(long = "speed-mm-s", default_value_t = 50.0, value_parser = ranged(scenario::FEED_MM_S))]
    pub speed_mm_s: f64,
    /// Position-loop gain, 0..=1000 1/s (default 20)
    #[arg(long = "kv-per-s", conflicts_with = "position_ms", value_parser = ranged(servo::limits::KV_PER_S))]
    pub kv_per_s: Option<f64>,
    /// Tune k_v first: the largest gain whose position loop keeps M_s within this bound, (1, 10]
    #[arg(long = "position-ms", value_parser = ranged(tuning::MS))]
    pub position_ms: Option<f64>,
    /// Points a decade from 1 Hz to 2 kHz, 1..=200
    #[arg(long = "per-decade", default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=200))]
    pub per_decade: u32,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TuneArgs {
    /// rigid (total inertia) or two-mass (through the reducer)
    #[arg(long, default_value = "rigid", value_parser = plant_model())]
    pub plant: PlantModel,
    /// Maximum sensitivity M_s, (1, 10]
    #[arg(long, default_value_t = 1.4, value_parser = ranged(tuning::MS))]
    pub ms: f64,
    /// Loop delay, 0 or 1..=100000 us
    #[arg(long = "delay-us", default_value_t = 0.0, value_parser = ranged(tuning::DELAY_US))]
    pub delay_us: f64,
    /// Set-point weight b of the proportional term, 0..=1, for the step prediction
    #[arg(long = "setpoint-weight", default_value_t = 1.0, value_parser = ranged(tuning::SETPOINT_WEIGHT))]
    pub setpoint_weight: f64,
    /// Design the current PIs by pole-zero cancellation at this bandwidth first, 10..=1e6 rad/s
    #[arg(long = "current-bandwidth-rad-s", value_parser = ranged(tuning::CURRENT_BANDWIDTH_RAD_S))]
    pub current_bandwidth_rad_s: Option<f64>,
    /// A gear design as JSON (default: the paper's drive)
    #[arg(long)]
    pub design: Option<PathBuf>,
    /// Analyse these speed gains instead of tuning (needs --ki too), 0..=1e3 A per rad/s
    #[arg(long, requires = "ki", value_parser = ranged(tuning::SPEED_KP))]
    pub kp: Option<f64>,
    /// Analyse these speed gains instead of tuning (needs --kp too), 0..=1e6 A per rad
    #[arg(long, requires = "kp", value_parser = ranged(tuning::SPEED_KI))]
    pub ki: Option<f64>,
    #[arg(long)]
    pub json: bool,
}

/// The paper's section-7 scenarios and the position-loop motions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scenario {
    /// The motor alone: speed and load steps
    MotorStep,
    /// The whole drive from rest
    PaperCoupled,
    /// A constant-feed move with start and stop, position loop closed
    Move,
    /// Out and back through zero speed, position loop closed
    Reversal,
    /// One axis of a circle (circular interpolation), position loop closed
    Sine,
}

fn control() -> impl clap::builder::TypedValueParser<Value = Control> {
    clap::builder::PossibleValuesParser::new(Control::NAMES).map(|name| match name.as_str() {
        "sampled" => Control::Sampled,
        _ => Control::Continuous,
    })
}

fn plant_step() -> impl clap::builder::TypedValueParser<Value = PlantStep> {
    clap::builder::PossibleValuesParser::new(PlantStep::NAMES).map(|name| match name.as_str() {
        "dense" => PlantStep::Dense,
        _ => PlantStep::Forcing,
    })
}

fn feedback() -> impl clap::builder::TypedValueParser<Value = Feedback> {
    clap::builder::PossibleValuesParser::new(Feedback::NAMES).map(|name| match name.as_str() {
        "full_closed" => Feedback::FullClosed,
        _ => Feedback::SemiClosed,
    })
}

/// The library's own names, so each enum has one spelling everywhere.
fn plant_model() -> impl clap::builder::TypedValueParser<Value = PlantModel> {
    clap::builder::PossibleValuesParser::new(PlantModel::NAMES)
        .try_map(|name| name.parse::<PlantModel>())
}

fn preset() -> impl clap::builder::TypedValueParser<Value = Preset> {
    clap::builder::PossibleValuesParser::new(Preset::NAMES).try_map(|name| name.parse::<Preset>())
}

/// Motor speed command of `simulate`.
pub const MOTOR_RPM: Range = Range::above(0.0, 6000.0, "r/min");
/// `simulate --duration-s`: the widest of the two scenarios' ranges; each
/// scenario checks its own lower end.
pub const DURATION_S: Range = Range::closed(0.67, 600.0, "s");
pub const REQUEST_BUDGET_S: Range = Range::closed(0.1, 600.0, "s");
pub const STEP_US: Range = Range::closed(1.0, 1000.0, "us");
/// `stiffness --feed-mm-s` (0 gives zero frequencies, not an error).
pub const STIFFNESS_FEED_MM_S: Range = Range::closed(0.0, 1000.0, "mm/s");

/// A number inside its range, as clap parses a flag.
fn ranged(range: Range) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text: &str| {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("'{}' is not a number", clip(text)))?;
        range.check(v).map_err(|e| e.to_string())
    }
}

fn threads(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if (1..=1024).contains(&n) => Ok(n),
        _ => Err(format!(
            "'{}' is not a thread count in 1..=1024",
            clip(text)
        )),
    }
}

/// HOST:PORT (an IP address or a host name, and a port).
fn socket_addr(text: &str) -> Result<String, String> {
    let ok = text.parse::<std::net::SocketAddr>().is_ok()
        || text
            .rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
    if ok {
        Ok(text.to_string())
    } else {
        Err(format!(
            "'{}' is not an address like 127.0.0.1:8080",
            clip(text)
        ))
    }
}

fn stale_after_s(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if (1.0..=86_400.0).contains(&v) => Ok(v),
        _ => Err(format!("'{}' s is outside 1..=86400 s", clip(text))),
    }
}

fn worker_id(text: &str) -> Result<String, String> {
    if text.trim().is_empty() || text.len() > 200 {
        return Err("must be 1 to 200 characters".into());
    }
    Ok(text.to_string())
}

/// At most 40 characters of what the user typed, in a message.
fn clip(text: &str) -> String {
    text.chars().take(40).collect()
}

/// `A-B` (or a single `Q`): an inclusive range of ISO 1328 grades.
fn grade_range(text: &str) -> Result<GradeRange, String> {
    use feedopt::gear::accuracy::{GRADE_MAX, GRADE_MIN};
    let bad = || format!("'{text}': expected A-B with {GRADE_MIN} <= A <= B <= {GRADE_MAX}");
    let (a, b) = match text.split_once('-') {
        Some((a, b)) => (a.trim(), b.trim()),
        None => (text.trim(), text.trim()),
    };
    let (a, b) = (
        a.parse::<u32>().map_err(|_| bad())?,
        b.parse::<u32>().map_err(|_| bad())?,
    );
    if a > b || a < GRADE_MIN || b > GRADE_MAX {
        return Err(bad());
    }
    Ok(GradeRange((a..=b).collect()))
}

/// The grades of `--grades A-B`, in order.
#[derive(Debug, Clone)]
pub struct GradeRange(pub Vec<u32>);

/// Parse the command line; a bad one is printed as one line and exits 2
/// (help and version print as usual and exit 0).
pub fn parse() -> Result<Cli, std::process::ExitCode> {
    use clap::error::ErrorKind;
    let err = match Cli::try_parse() {
        Ok(parsed) => return Ok(parsed),
        Err(err) => err,
    };
    match err.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = err.print();
            return Err(std::process::ExitCode::SUCCESS);
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand | ErrorKind::MissingSubcommand => {
            eprintln!("error: a command is required: serve, work, report, stiffness, tolerances, simulate, tune, study, grades or openapi (see feedopt --help)");
            return Err(std::process::ExitCode::from(super::EXIT_INPUT));
        }
        _ => {}
    }
    // One readable line: clap's message up to its usage block, joined.
    let text = err.render().to_string();
    let line = text
        .lines()
        .take_while(|l| !l.starts_with("Usage:"))
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    eprintln!("error: {}", line.trim_start_matches("error: "));
    Err(std::process::ExitCode::from(super::EXIT_INPUT))
}
