//! The bench report: its rows (a setting's time against its error), the skip rows, and the JSON
//! file read and written.
use super::*;

pub const SCHEMA: &str = "melanin-bench/1";

/// One setting's time and error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    /// "render" or "fit".
    #[serde(deserialize_with = "static_str")]
    pub side: &'static str,
    /// The scene or photo.
    pub scene: String,
    /// What is varied: "spp", "table", "terms", ...
    #[serde(deserialize_with = "static_str")]
    pub family: &'static str,
    pub setting: String,
    /// Median wall seconds, and every run.
    #[serde(deserialize_with = "f64_or_nan")]
    pub seconds: f64,
    pub runs: Vec<f64>,
    /// Against the most accurate setting: mean Delta E00 (render) or largest |rho| (fit).
    #[serde(deserialize_with = "f64_or_nan")]
    pub error: f64,
    /// "dE00" or "rho".
    #[serde(deserialize_with = "static_str")]
    pub unit: &'static str,
    /// Fits: largest |rho - truth| over the observed t.
    pub error_truth: Option<f64>,
    pub reference: bool,
    /// Not beaten in both time and error by another row of the same side and scene.
    pub pareto: bool,
    pub detail: String,
}

/// One skip's measured saving and error.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SkipRow {
    #[serde(deserialize_with = "static_str")]
    pub side: &'static str,
    pub skip: String,
    pub scene: String,
    /// The planner's decision on this scene ("skip", "keep", "negligible, kept") and its
    /// estimate of the share of the mean radiance (culling: of the strands).
    pub planner: String,
    pub estimate: Option<f64>,
    /// The planner's estimate of the saving, as a fraction of the render time.
    pub estimated_saving: Option<f64>,
    /// Median seconds without and with the skip.
    pub seconds_without: Option<f64>,
    pub seconds_with: Option<f64>,
    pub saved_seconds: Option<f64>,
    pub saved_percent: Option<f64>,
    /// The same in process CPU seconds (user + system of every thread, from /proc/self/stat):
    /// median CPU of the run without the skip, and the median paired CPU saving in percent of
    /// it. Less scattered than wall time when other work shares the cores. None where not
    /// measured (not Linux, fits, older reports).
    #[serde(default)]
    pub cpu_without: Option<f64>,
    #[serde(default)]
    pub cpu_saved_percent: Option<f64>,
    /// Delta E00 (render) or largest |rho| (fit) between the runs with and without the skip.
    #[serde(deserialize_with = "f64_or_nan")]
    pub error_added: f64,
    #[serde(deserialize_with = "static_str")]
    pub unit: &'static str,
    /// Render: measured relative change of the hair's mean radiance (largest channel), the
    /// quantity the planner's bound limits, and that bound (culling: 0).
    pub radiance_change: Option<f64>,
    pub bound: Option<f64>,
    /// Fits: largest |rho - truth| without and with the skip, and the added error in units of
    /// the std the fit without the skip reports (largest over the knots).
    pub truth_without: Option<f64>,
    pub truth_with: Option<f64>,
    pub error_in_std: Option<f64>,
    pub note: String,
}

/// The bench report (JSON).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchReport {
    #[serde(deserialize_with = "static_str")]
    pub schema: &'static str,
    pub quick: bool,
    pub repeats: usize,
    pub bound: f64,
    pub rows: Vec<Row>,
    pub skips: Vec<SkipRow>,
    /// The planners' explanations per scene.
    pub plans: Vec<(String, String)>,
    pub notes: Vec<String>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub total_seconds: f64,
}

/// The report's few fixed words (sides, families, units, the schema) as static strings; any
/// other word in a hand-edited report is leaked (a one-shot CLI reading one file).
pub(super) fn static_str<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    const KNOWN: [&str; 18] = [
        "render",
        "fit",
        "dE00",
        "rho",
        SCHEMA,
        "reference",
        "default",
        "spp",
        "table",
        "shadows",
        "ambient",
        "resolution",
        "terms",
        "cull",
        "plan",
        "surrogate",
        "downsample",
        "skip",
    ];
    let s = String::deserialize(d)?;
    Ok(KNOWN
        .iter()
        .find(|&&k| k == s)
        .copied()
        .unwrap_or_else(|| Box::leak(s.into_boxed_str())))
}

/// JSON writes NaN as null: read it back as NaN.
pub(super) fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Reads a report written by [`write_report`] (to re-print its tables or re-draw its plot).
pub fn read_report(path: &Path) -> Result<BenchReport, EvalError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| EvalError::Input(format!("cannot read {}: {e}", path.display())))?;
    // The report's static words borrow from the text: kept for the process (one file, once).
    let text: &'static str = Box::leak(text.into_boxed_str());
    let rep: BenchReport = serde_json::from_str(text)
        .map_err(|e| EvalError::Input(format!("{}: not a {SCHEMA} report: {e}", path.display())))?;
    if rep.schema != SCHEMA {
        return Err(EvalError::Input(format!(
            "{}: schema {:?}, expected {SCHEMA}",
            path.display(),
            rep.schema
        )));
    }
    Ok(rep)
}

/// Writes the report atomically.
pub fn write_report(rep: &BenchReport, path: &Path) -> Result<(), EvalError> {
    Ok(regress::write_json_atomic(path, rep)?)
}
