//! Reading the files users give: gear designs, study specs, grade
//! comparisons. Each is parsed into its library type and validated there;
//! errors name the file.

use super::args::DesignArgs;
use super::CliError;
use feedopt::gear::{GearDesign, GearSpec, Preset};
use feedopt::study::grades::GradeComparisonSpec;
use feedopt::study::StudySpec;
use serde::de::DeserializeOwned;
use std::path::Path;

/// A design and where it came from.
#[derive(Debug, Clone)]
pub struct NamedDesign {
    pub source: String,
    pub design: GearDesign,
}

/// A JSON file parsed into `T`.
fn read_json<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T, CliError> {
    let shown = path.display().to_string();
    let bad = |reason: String| CliError::File {
        path: format!("{what} {shown}"),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| bad(e.to_string()))
}

/// Pick the design: a JSON file (a [`GearSpec`]) if given, else a preset
/// (default `paper`).
pub fn design(args: &DesignArgs) -> Result<NamedDesign, CliError> {
    design_from(args.preset, args.design.as_deref())
}

pub fn design_from(preset: Option<Preset>, file: Option<&Path>) -> Result<NamedDesign, CliError> {
    if let Some(path) = file {
        let spec: GearSpec = read_json(path, "design file")?;
        let shown = path.display().to_string();
        let design = GearDesign::new(&spec).map_err(|source| CliError::Design {
            path: shown.clone(),
            source,
        })?;
        return Ok(NamedDesign {
            source: shown,
            design,
        });
    }
    let preset = preset.unwrap_or(Preset::Paper);
    Ok(NamedDesign {
        source: format!("preset {preset}"),
        design: GearDesign::preset(preset),
    })
}

/// Read and validate a study spec file.
pub fn study(path: &Path) -> Result<StudySpec, CliError> {
    let spec = read_json::<StudySpec>(path, "study file")?.with_stored_defaults();
    spec.validate().map_err(|source| CliError::Spec {
        path: format!("study file {}", path.display()),
        source,
    })?;
    Ok(spec)
}

/// Read and validate a grade-comparison file.
pub fn grade_comparison(path: &Path) -> Result<GradeComparisonSpec, CliError> {
    let spec =
        read_json::<GradeComparisonSpec>(path, "grade comparison file")?.with_stored_defaults();
    spec.validate().map_err(|source| CliError::Spec {
        path: format!("grade comparison file {}", path.display()),
        source,
    })?;
    Ok(spec)
}
