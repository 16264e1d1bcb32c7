//! A finished (or stopped) run read back from its output folder: `summary.json` and the series and
//! snapshots of its HDF5 file (`docs/postprocessing.md` gives the layout). Serial: the plot
//! command reads on one process.

use super::PostError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A snapshot in the run file: its group, step and time \[s\].
#[derive(Debug, Clone, PartialEq)]
pub struct Snap {
    pub group: String,
    pub step: u64,
    pub time: f64,
}

/// One run's output.
pub struct RunData {
    /// The run folder.
    pub dir: PathBuf,
    /// The case name (`run.name`), the legend of the figures.
    pub name: String,
    /// `summary.json` as written.
    pub summary: serde_json::Value,
    /// The run's HDF5 file.
    pub h5: PathBuf,
    /// The 1-D series: group -> column -> values (integers as f64).
    pub series: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
    /// Grain snapshots (`/snapshots`) and flow snapshots (`/flow_snapshots`), in file order.
    pub grain_snaps: Vec<Snap>,
    pub flow_snaps: Vec<Snap>,
    file: hdf5::File,
}

fn h5err(path: &Path) -> impl Fn(hdf5::Error) -> PostError + '_ {
    move |e| PostError::Run { dir: path.to_path_buf(), message: format!("cannot read its HDF5 file: {e}") }
}

/// Reads a dataset of any of the number types the run file uses as f64.
pub fn read_f64(ds: &hdf5::Dataset) -> hdf5::Result<Vec<f64>> {
    let ty = ds.dtype()?;
    Ok(if ty.is::<u64>() {
        ds.read_raw::<u64>()?.into_iter().map(|x| x as f64).collect()
    } else if ty.is::<u8>() {
        ds.read_raw::<u8>()?.into_iter().map(f64::from).collect()
    } else if ty.is::<i64>() {
        ds.read_raw::<i64>()?.into_iter().map(|x| x as f64).collect()
    } else {
        ds.read_raw::<f64>()?
    })
}

impl RunData {
    /// Opens the run in `dir`: it must hold `summary.json` and the HDF5 file the summary names.
    pub fn open(dir: &Path) -> Result<RunData, PostError> {
        let not_run = |message: String| PostError::Run { dir: dir.to_path_buf(), message };
        if !dir.is_dir() {
            return Err(not_run("is not a directory".into()));
        }
        let sp = dir.join("summary.json");
        let text = std::fs::read_to_string(&sp)
            .map_err(|e| not_run(format!("is not a run folder: cannot read summary.json ({e}); give the output folder of a swell-hpc run")))?;
        let summary: serde_json::Value = serde_json::from_str(&text).map_err(|e| not_run(format!("summary.json is not valid JSON: {e}")))?;
        let name = summary.get("case").and_then(|v| v.as_str()).map(str::to_string).unwrap_or_else(|| dir.file_name().map_or("run".into(), |f| f.to_string_lossy().into_owned()));
        // The run file: the .h5 the summary lists (by file name, so that a moved folder still
        // works), else NAME.h5 beside it.
        let listed = summary.get("files").and_then(|f| f.as_array()).into_iter().flatten().filter_map(|f| f.as_str()).map(Path::new).find(|p| p.extension().is_some_and(|e| e == "h5") && p.file_name().is_some_and(|f| f != "checkpoint.h5"));
        let h5 = listed.and_then(|p| p.file_name()).map(|f| dir.join(f)).unwrap_or_else(|| dir.join(format!("{name}.h5")));
        if !h5.is_file() {
            return Err(not_run(format!("has summary.json but no run file {}", h5.display())));
        }
        let h = h5err(dir);
        let file = hdf5::File::open(&h5).map_err(&h)?;
        let mut series = BTreeMap::new();
        for g in ["timeseries", "swelling_series", "flow_series", "coupled_series", "flow_curve"] {
            let Ok(grp) = file.group(g) else { continue };
            let mut cols = BTreeMap::new();
            for n in grp.member_names().map_err(&h)? {
                let ds = grp.dataset(&n).map_err(&h)?;
                if ds.ndim() == 1 {
                    cols.insert(n, read_f64(&ds).map_err(&h)?);
                }
            }
            series.insert(g.to_string(), cols);
        }
        let snaps = |g: &str| -> Result<Vec<Snap>, PostError> {
            let Ok(grp) = file.group(g) else { return Ok(Vec::new()) };
            let mut names = grp.member_names().map_err(&h)?;
            names.sort();
            names
                .into_iter()
                .map(|n| {
                    let s = grp.group(&n).map_err(&h)?;
                    let step = s.attr("step").and_then(|a| a.read_scalar::<u64>()).map_err(&h)?;
                    let time = s.attr("time").and_then(|a| a.read_scalar::<f64>()).map_err(&h)?;
                    Ok(Snap { group: n, step, time })
                })
                .collect()
        };
        let (grain_snaps, flow_snaps) = (snaps("snapshots")?, snaps("flow_snapshots")?);
        Ok(RunData { dir: dir.to_path_buf(), name, summary, h5, series, grain_snaps, flow_snaps, file })
    }

    /// Column `name` of series group `group`, if the run wrote it.
    pub fn column(&self, group: &str, name: &str) -> Option<&[f64]> {
        self.series.get(group)?.get(name).map(|v| v.as_slice())
    }

    /// Whether the run is a coupled swelling run (it wrote `/coupled_series`).
    pub fn coupled(&self) -> bool {
        self.series.contains_key("coupled_series")
    }

    /// A number of `summary.json`.
    pub fn figure(&self, key: &str) -> Option<f64> {
        self.summary.get(key).and_then(|v| v.as_f64())
    }

    /// Reads dataset `name` (any number type, as f64) of group `group` (an HDF5 path).
    pub fn read(&self, group: &str, name: &str) -> Result<Vec<f64>, PostError> {
        let h = h5err(&self.dir);
        let ds = self.file.group(group).and_then(|g| g.dataset(name)).map_err(&h)?;
        read_f64(&ds).map_err(&h)
    }

    /// Whether group `group` has dataset `name`.
    pub fn has(&self, group: &str, name: &str) -> bool {
        self.file.group(group).and_then(|g| g.dataset(name)).is_ok()
    }
}
