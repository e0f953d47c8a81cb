//! `amb sensitivity <rig.toml>`: each radial control axis's sensitivity function
//! measured per ISO 14839-3 in the co-simulated loop, against the linearised closed
//! loop's prediction (docs/sensitivity.md).

use crate::sensitivity::measure::{measure, measure_on_bus, AxisSensitivity, MeasureOptions};
use std::path::{Path, PathBuf};

/// Why `amb sensitivity` failed.
#[derive(Debug, thiserror::Error)]
pub enum SensitivityCliError {
    #[error("{0}")]
    Arg(String),
    #[error("{0}")]
    Setup(#[from] crate::cosim::setup::SetupError),
    #[error("{file}: {source}")]
    Measure {
        file: String,
        source: crate::sensitivity::measure::MeasureError,
    },
    #[cfg(feature = "plots")]
    #[error("{0}")]
    Plot(#[from] crate::plot::PlotError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}
type Arg = SensitivityCliError;

/// Options of `amb sensitivity`.
#[derive(Debug, clap::Args)]
pub struct SensitivityArgs {
    /// Rig file with a `[controller]`, e.g. configs/rigs/expander.toml.
    pub rig: PathBuf,
    /// One radial control axis (2·AMB + 0 for x, + 1 for y), or `all`.
    #[arg(long, default_value = "all")]
    pub axis: String,
    /// Spin speed during the measurement, rpm (gyroscopics move the peaks).
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// The band of the multisine, Hz: `LO..HI`.
    #[arg(long, default_value = "5..2000")]
    pub band: String,
    /// Peak of the excitation, A (default 4 % of each axis's current limit; at most
    /// a quarter of it).
    #[arg(long)]
    pub amplitude: Option<f64>,
    /// Lines of the multisine (at most 64).
    #[arg(long, default_value_t = 40)]
    pub lines: u32,
    /// Periods of the multisine averaged (more run before them to settle: five time
    /// constants of the loop's slowest mode).
    #[arg(long, default_value_t = 15)]
    pub periods: u32,
    /// Lines with a lower coherence are reported as not to be trusted and left out of
    /// the peak.
    #[arg(long, default_value_t = 0.95)]
    pub min_coherence: f64,
    /// Sensor-noise seed.
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Measure as the controller on this bus (vcan0, can0+can1, shm:NAME) against the
    /// rig there (`amb plant --bus … RIG` for a virtual one), instead of in-process.
    #[arg(long)]
    pub bus: Option<String>,
    /// Write one PNG per axis (magnitude, phase, coherence) into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Replace plots that are already there.
    #[arg(long)]
    pub overwrite: bool,
    /// Machine-readable output (docs/sensitivity.md).
    #[arg(long)]
    pub json: bool,
}

/// `LO..HI` in Hz.
pub fn parse_band(s: &str) -> Result<(f64, f64), SensitivityCliError> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| Arg::Arg(format!("--band {s:?}: expected LO..HI in Hz, e.g. 5..2000")))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .map_err(|_| Arg::Arg(format!("--band {s:?}: {t:?} is not a number")))
    };
    Ok((num(a)?, num(b)?))
}

/// `all` or an axis number.
pub fn parse_axis(s: &str) -> Result<Option<usize>, SensitivityCliError> {
    if s == "all" {
        return Ok(None);
    }
    s.parse::<usize>()
        .map(Some)
        .map_err(|_| Arg::Arg(format!("--axis {s:?}: expected an axis number or `all`")))
}

/// The JSON of one axis (docs/sensitivity.md).
#[derive(Debug, serde::Serialize)]
struct Json<'a> {
    rig: &'a str,
    file: String,
    axes: &'a [AxisSensitivity],
}

#[cfg(feature = "plots")]
fn write_plots(
    dir: &Path,
    rig: &str,
    axes: &[AxisSensitivity],
    band: (f64, f64),
    overwrite: bool,
) -> Result<Vec<PathBuf>, SensitivityCliError> {
    std::fs::create_dir_all(dir).map_err(|source| Arg::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    for a in axes {
        let dest = dir.join(format!("sensitivity-axis-{}.png", a.axis));
        if dest.exists() && !overwrite {
            return Err(Arg::Arg(format!(
                "{}: exists; pass --overwrite to replace it, or choose another --plots",
                dest.display()
            )));
        }
        // Drawn into a hidden temporary, renamed into place whole.
        let tmp = dir.join(format!(
            ".sensitivity-axis-{}.partial-{}.png",
            a.axis,
            std::process::id()
        ));
        crate::sensitivity::plot::plot_axis(&tmp, rig, a, band)?;
        std::fs::rename(&tmp, &dest).map_err(|source| Arg::Io {
            path: dest.clone(),
            source,
        })?;
        out.push(dest);
    }
    Ok(out)
}

#[cfg(not(feature = "plots"))]
fn write_plots(
    dir: &Path,
    _: &str,
    _: &[AxisSensitivity],
    _: (f64, f64),
    _: bool,
) -> Result<Vec<PathBuf>, SensitivityCliError> {
    Err(Arg::Arg(format!(
        "--plots {}: this amb was built without the `plots` feature",
        dir.display()
    )))
}

/// Run `amb sensitivity`.
pub fn cmd_sensitivity(a: &SensitivityArgs) -> Result<(), SensitivityCliError> {
    let setup = crate::cosim::setup::RigSetup::load(&a.rig)?;
    let o = MeasureOptions {
        axis: parse_axis(&a.axis)?,
        speed_rpm: a.speed,
        band_hz: parse_band(&a.band)?,
        amplitude_a: a.amplitude,
        lines: a.lines,
        periods: a.periods,
        min_coherence: a.min_coherence,
        seed: a.seed,
    };
    let axes = match &a.bus {
        None => measure(&setup, &o),
        Some(spec) => {
            let bus = rig_io::transport::BusSpec::parse(spec)
                .and_then(|s| s.open(crate::cmd_bus::CONTROLLER_NODE))
                .map_err(|e| Arg::Arg(format!("--bus {spec}: {e}")))?;
            measure_on_bus(&setup, &o, bus)
        }
    }
    .map_err(|source| Arg::Measure {
        file: a.rig.display().to_string(),
        source,
    })?;
    let name = setup.rig.rig.name.clone();
    let plots = match &a.plots {
        Some(d) => write_plots(d, &name, &axes, o.band_hz, a.overwrite)?,
        None => Vec::new(),
    };
    if a.json {
        let j = Json {
            rig: &name,
            file: a.rig.display().to_string(),
            axes: &axes,
        };
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    println!(
        "{name}: sensitivity per ISO 14839-3 at {:.0} rpm, multisine {}..{} Hz ({} lines), coherence ≥ {}",
        o.speed_rpm, o.band_hz.0, o.band_hz.1, o.lines, o.min_coherence
    );
    println!(
        "{:>4}  {:<22} {:>9} {:>8} {:>4}   {:>9} {:>8} {:>4}   {:>7}  low coherence",
        "axis", "name", "peak dB", "at Hz", "zone", "pred. dB", "at Hz", "zone", "max |Δ|",
    );
    for x in &axes {
        let low = if x.low_coherence_hz.is_empty() {
            "-".to_string()
        } else {
            x.low_coherence_hz
                .iter()
                .map(|f| format!("{f:.0}"))
                .collect::<Vec<_>>()
                .join(", ")
                + " Hz"
        };
        println!(
            "{:>4}  {:<22} {:>9.2} {:>8.1} {:>4}   {:>9.2} {:>8.1} {:>4}   {:>6.2} dB  {low}",
            x.axis,
            x.name,
            x.peak_db,
            x.peak_hz,
            format!("{:?}", x.zone),
            x.predicted_peak_db,
            x.predicted_peak_hz,
            format!("{:?}", x.predicted_zone),
            x.largest_difference_db,
        );
    }
    if let Some(x) = axes.first() {
        println!(
            "periods of {:.3} s: {} left to settle (5 time constants of the slowest closed-loop mode), {} averaged",
            o.period_s(),
            x.settle_periods,
            x.averaged_periods
        );
        if !x.synchronous_hz.is_empty() {
            println!(
                "left out as synchronous with the rotation (1×–3×, the unbalance response): {} Hz",
                x.synchronous_hz
                    .iter()
                    .map(|f| format!("{f:.0}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    for p in plots {
        println!("plot: {}", p.display());
    }
    Ok(())
}
