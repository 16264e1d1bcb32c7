//! Post-processing: the figures of a run, read back from its output folder (`swell-hpc plot`).
//!
//! From one or several runs, overlaid with a legend by case name: the paper's Figs. 5-11 for
//! coupled swelling runs (the regime map of the time scales, pc-S, the swelling rate, the
//! interfacial area, Sw and the bed height against the absorption ratio, and the wetted fraction
//! against Sw with the 1:1 line and the fit of Eq. 22), pc-S and Sw(t) for drainage runs, the water
//! balance error of every run, and per run a sequence of natural-neighbour maps of saturation and
//! water pressure on a vertical section ([`section`]). Every chart is PNG and SVG with its points
//! as CSV; the fitted alpha_exp goes into the run's `summary.json`. Serial: one process reads and
//! draws.

pub mod chart;
pub mod fit;
pub mod run;
pub mod section;

mod figures;

pub use figures::{plot, PlotOptions, PlotReport, SectionOptions};
pub use run::RunData;

use std::path::PathBuf;

/// Errors of the plot command: each names the run, file or option and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum PostError {
    #[error("{}: {message}", dir.display())]
    Run { dir: PathBuf, message: String },
    #[error("cannot write {}: {message}", path.display())]
    Write { path: PathBuf, message: String },
    #[error("{0}")]
    Input(String),
}
