//! `feedopt evaluate`: feedopt's own evaluation behind a line protocol, so
//! an outside optimiser (the Optuna comparison in `benches/`) scores its
//! trials exactly as a study would. The first line out describes the
//! problem; then each line in, `{"params": {name: value}}`, is answered by
//! one line, `{"values": [...], "violation": v, "error": null}` (values in
//! the objectives' own directions; `null` with the error when the trial
//! failed).

use crate::cli::args::EvaluateArgs;
use crate::cli::{load, CliError};
use feedopt::study::ask::Varying;
use feedopt::study::pareto::violation;
use feedopt::study::sampler::adaptive::Dim;
use feedopt::study::sampler::problems::Problem;
use feedopt::study::space::Direction;
use feedopt::study::{evaluate, Outcome, Params, StudySpec};
use serde_json::{json, Value};
use std::io::{BufRead, Write};

enum Target {
    Problem(Problem),
    /// A spec and its fixed parameters (built once, not per line).
    Spec(Box<StudySpec>, Params),
}

fn describe_dim(name: &str, d: &Dim) -> Value {
    match d {
        Dim::Float { lo, hi, log } => {
            json!({"name": name, "kind": "float", "lo": lo, "hi": hi, "log": log})
        }
        Dim::Int { lo, hi } => {
            json!({"name": name, "kind": "int", "lo": lo, "hi": hi, "log": false})
        }
        Dim::Choice(c) => json!({"name": name, "kind": "choice", "choices": c}),
    }
}

pub fn run(args: &EvaluateArgs) -> Result<(), CliError> {
    let target = match (&args.problem, &args.spec) {
        (Some(name), None) => Target::Problem(Problem::by_name(name).ok_or_else(|| {
            CliError::Usage(format!(
                "--problem {name}: not one of {}",
                Problem::ALL.map(|p| p.name()).join(", ")
            ))
        })?),
        (None, Some(path)) => {
            let spec = load::study(path)?;
            let fixed = Varying::of(&spec).fixed;
            Target::Spec(Box::new(spec), fixed)
        }
        _ => {
            return Err(CliError::Usage(
                "give --problem NAME or --spec FILE.json".into(),
            ))
        }
    };
    let (names, description): (Vec<String>, Value) = match &target {
        Target::Problem(p) => {
            let names: Vec<String> = (0..p.space().dims.len()).map(|i| format!("x{i}")).collect();
            let params: Vec<Value> = names
                .iter()
                .zip(&p.space().dims)
                .map(|(n, d)| describe_dim(n, d))
                .collect();
            let objectives: Vec<Value> = (0..p.objectives())
                .map(|k| json!({"name": format!("f{k}"), "direction": "min"}))
                .collect();
            let constrained = matches!(p, Problem::Gramacy);
            (
                names,
                json!({"problem": p.name(), "params": params, "objectives": objectives,
                       "constraints": if constrained { 2 } else { 0 }, "optimum": p.optimum()}),
            )
        }
        Target::Spec(spec, _) => {
            let v = Varying::of(spec);
            let names: Vec<String> = v.names.iter().map(|n| n.to_string()).collect();
            let params: Vec<Value> = names
                .iter()
                .zip(&v.space.dims)
                .map(|(n, d)| describe_dim(n, d))
                .collect();
            let objectives: Vec<Value> = spec
                .objectives
                .iter()
                .map(|o| {
                    json!({"name": o.metric, "direction": match o.direction { Direction::Min => "min", Direction::Max => "max" }})
                })
                .collect();
            (
                names,
                json!({"problem": spec.name, "params": params, "objectives": objectives,
                       "constraints": spec.constraints.len(), "optimum": null}),
            )
        }
    };
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let io = |source: std::io::Error| CliError::Io {
        what: "standard output".into(),
        source,
    };
    writeln!(out, "{description}").map_err(io)?;
    out.flush().map_err(io)?;
    for line in std::io::stdin().lock().lines() {
        let line = line.map_err(|source| CliError::Io {
            what: "standard input".into(),
            source,
        })?;
        if line.trim().is_empty() {
            continue;
        }
        let answer = match serde_json::from_str::<Value>(&line) {
            Err(e) => json!({"values": null, "violation": 0.0, "error": format!("bad JSON: {e}")}),
            Ok(v) => {
                let params = v.get("params").and_then(Value::as_object);
                match params {
                    None => {
                        json!({"values": null, "violation": 0.0, "error": "expected {\"params\": {...}}"})
                    }
                    Some(p) => answer(&target, &names, p),
                }
            }
        };
        writeln!(out, "{answer}").map_err(io)?;
        out.flush().map_err(io)?;
    }
    Ok(())
}

fn answer(target: &Target, names: &[String], p: &serde_json::Map<String, Value>) -> Value {
    let get = |n: &str| p.get(n).and_then(Value::as_f64);
    match target {
        Target::Problem(problem) => {
            let x: Option<Vec<f64>> = names.iter().map(|n| get(n)).collect();
            match x {
                None => json!({"values": null, "violation": 0.0, "error": "missing parameter"}),
                Some(x) => {
                    let o = problem.evaluate(&x);
                    json!({"values": o.values, "violation": o.violation, "error": null})
                }
            }
        }
        Target::Spec(spec, fixed) => {
            let mut params: Params = fixed.clone();
            for n in names {
                match get(n) {
                    Some(x) => {
                        params.insert(n.clone(), x);
                    }
                    None => {
                        return json!({"values": null, "violation": 0.0, "error": format!("missing parameter {n}")})
                    }
                }
            }
            match evaluate(spec, &params) {
                Outcome::Complete { metrics, .. } => {
                    let values: Option<Vec<f64>> = spec
                        .objectives
                        .iter()
                        .map(|o| metrics.get(&o.metric).copied())
                        .collect();
                    json!({"values": values, "violation": violation(spec, &metrics), "error": null})
                }
                Outcome::Failed { error, .. } => {
                    json!({"values": null, "violation": 0.0, "error": error})
                }
            }
        }
    }
}
