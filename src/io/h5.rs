//! The run's HDF5 file, written collectively by all ranks through MPI-IO.
//!
//! Layout:
//! - time series, one group each (`/timeseries` for the DEM: `{step, time, kinetic_energy,
//!   elastic_energy, porosity, unbalanced, contacts}` (n), `box_size` (n x 3) \[m\], `wall_stress`
//!   (n x 6) \[Pa\], wall order x_min, x_max, y_min, y_max, z_min, z_max; see `crate::sim::SeriesRow`):
//!   one row per output interval, extended as the run goes and flushed, so a killed run keeps what it
//!   wrote.
//! - `/snapshots/sNNNNNN/{id, position, velocity, radius}` with attributes `step` and `time` \[s\];
//!   rows in global-id order. Positions and velocities are N x 3 \[m\], [m/s], radii \[m\].
//!
//! Every call here is collective: all ranks call it with the same arguments in the same order.

use super::{meta, open_hdf5, xdmf, IoError, OpenMode};
use crate::dem::Grains;
use crate::par::Comm;
use ndarray::{s, Array2};
use std::path::{Path, PathBuf};

/// One value of a time-series row: a scalar, an integer, or a fixed-length vector (a row of a
/// two-dimensional dataset).
#[derive(Debug, Clone, Copy)]
pub enum Cell<'a> {
    F64(f64),
    U64(u64),
    Vec(&'a [f64]),
}

/// One per-unit column of a flow snapshot, this rank's rows.
#[derive(Debug, Clone)]
pub enum UnitColumn {
    /// One number per unit.
    F64(Vec<f64>),
    /// Three numbers per unit (a position), row-major.
    Xyz(Vec<f64>),
    /// A code or flag per unit.
    U8(Vec<u8>),
}

/// A snapshot already in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotInfo {
    pub group: String,
    pub step: u64,
    pub time: f64,
    pub count: usize,
}

/// The open run file.
pub struct RunFile {
    file: hdf5::File,
    path: PathBuf,
    /// Rows written so far in each time-series group.
    series: std::collections::BTreeMap<String, usize>,
    snapshots: Vec<SnapshotInfo>,
    pores: Option<xdmf::PoresInfo>,
}

impl RunFile {
    /// Creates (truncates) the file at `path` on all ranks of `comm`.
    pub fn create(path: &Path, comm: &Comm) -> Result<Self, IoError> {
        let h = |e| IoError::Hdf5 { path: path.to_path_buf(), source: e };
        let file = open_hdf5(path, OpenMode::Create, comm)?;
        file.create_group("snapshots").map_err(h)?;
        file.flush().map_err(h)?;
        Ok(Self { file, path: path.to_path_buf(), series: Default::default(), snapshots: Vec::new(), pores: None })
    }

    /// Reopens the run file of a restarted run and cuts it back to what it held at the checkpoint:
    /// `series` (group, rows) of time series and `snapshots` snapshots (a run killed after the
    /// checkpoint may have written more). Creates a fresh file if there is none. Collective.
    pub fn reopen(path: &Path, series: &[(String, u64)], snapshots: u64, flow_snapshots: u64, comm: &Comm) -> Result<Self, IoError> {
        let mut exists = [path.exists() as u64];
        comm.sum_u64_in_place(&mut exists);
        if exists[0] != comm.size() as u64 {
            return Self::create(path, comm);
        }
        let h = |e| IoError::Hdf5 { path: path.to_path_buf(), source: e };
        let file = open_hdf5(path, OpenMode::ReadWrite, comm)?;
        let mut kept = std::collections::BTreeMap::new();
        for (group, rows) in series {
            let rows = *rows as usize;
            if let Ok(g) = file.group(group) {
                for name in g.member_names().map_err(h)? {
                    let ds = g.dataset(&name).map_err(h)?;
                    match ds.shape().as_slice() {
                        [_] => ds.resize(rows).map_err(h)?,
                        [_, w] => ds.resize((rows, *w)).map_err(h)?,
                        _ => {}
                    }
                }
            }
            kept.insert(group.clone(), rows);
        }
        let sg = file.group("snapshots").map_err(h)?;
        let mut names = sg.member_names().map_err(h)?;
        names.sort();
        let mut snaps = Vec::new();
        for (k, name) in names.iter().enumerate() {
            if k as u64 >= snapshots {
                sg.unlink(name).map_err(h)?;
                continue;
            }
            let grp = sg.group(name).map_err(h)?;
            snaps.push(SnapshotInfo {
                group: name.clone(),
                step: grp.attr("step").map_err(h)?.read_scalar::<u64>().map_err(h)?,
                time: grp.attr("time").map_err(h)?.read_scalar::<f64>().map_err(h)?,
                count: grp.dataset("id").map_err(h)?.size(),
            });
        }
        // The pore units and the flow snapshots written before the checkpoint.
        let mut pores = None;
        if let Ok(pg) = file.group("pores") {
            let units = pg.dataset("unit_volume").map_err(h)?.size();
            let cells = pg.dataset("cell_void_volume").map_or(0, |d| d.size());
            let mut info = xdmf::PoresInfo { units, cells, pressure: file.dataset("flow/pressure").is_ok(), flow_snapshots: Vec::new() };
            if let Ok(fg) = file.group("flow_snapshots") {
                let mut names = fg.member_names().map_err(h)?;
                names.sort();
                for (k, name) in names.iter().enumerate() {
                    if k as u64 >= flow_snapshots {
                        fg.unlink(name).map_err(h)?;
                        continue;
                    }
                    let grp = fg.group(name).map_err(h)?;
                    let time = grp.attr("time").map_err(h)?.read_scalar::<f64>().map_err(h)?;
                    let mut fields = Vec::new();
                    let mut n = 0;
                    for f in grp.member_names().map_err(h)? {
                        let ds = grp.dataset(&f).map_err(h)?;
                        n = ds.shape().first().copied().unwrap_or(0);
                        let ty = if ds.dtype().map_err(h)?.is::<u8>() { xdmf::NumType::UInt8 } else { xdmf::NumType::Float64 };
                        fields.push((f, ty));
                    }
                    info.flow_snapshots.push(xdmf::FlowSnapshotInfo { group: name.clone(), time, units: n, fields });
                }
            }
            pores = Some(info);
        }
        file.flush().map_err(h)?;
        Ok(Self { file, path: path.to_path_buf(), series: kept, snapshots: snaps, pores })
    }

    /// Rows written so far in each time-series group.
    pub fn series_rows(&self) -> Vec<(String, u64)> {
        self.series.iter().map(|(g, &n)| (g.clone(), n as u64)).collect()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn snapshots(&self) -> &[SnapshotInfo] {
        &self.snapshots
    }

    fn err(&self) -> impl Fn(hdf5::Error) -> IoError {
        let path = self.path.clone();
        move |e| IoError::Hdf5 { path: path.clone(), source: e }
    }

    /// Appends one row to the time-series group `group` (`/group/COLUMN`, one dataset per column,
    /// created at the first row: 1-D for scalars, n x k for vectors of k values). Every rank extends
    /// the datasets and writes rank 0's row. Collective.
    ///
    /// Every rank writes. Written by rank 0 alone, a 2-rank run stopped in a later H5Gcreate2 with
    /// MPI_ERR_TRUNCATE (docs/results.md, "1 and 2 ranks"); most likely the write brought the chunk
    /// index into rank 0's metadata cache only, where parallel HDF5 needs the ranks' caches to agree.
    pub fn append_row(&mut self, group: &str, row: &[(&str, Cell)], comm: &Comm) -> Result<(), IoError> {
        let h = self.err();
        let n = self.series.get(group).copied().unwrap_or(0);
        let grp = match self.file.group(group) {
            Ok(g) => g,
            Err(_) => self.file.create_group(group).map_err(&h)?,
        };
        // Rank 0's values, bit for bit (an integer travels as the bits of an f64).
        let mut flat: Vec<f64> = Vec::new();
        for (_, cell) in row {
            match *cell {
                Cell::F64(v) => flat.push(v),
                Cell::U64(v) => flat.push(f64::from_bits(v)),
                Cell::Vec(v) => flat.extend_from_slice(v),
            }
        }
        comm.broadcast_f64(&mut flat);
        let mut at = 0;
        for (name, cell) in row {
            let existing = grp.dataset(name).ok();
            match *cell {
                Cell::F64(_) => {
                    append_scalar(&grp, existing, name, n, flat[at], &h)?;
                    at += 1;
                }
                Cell::U64(_) => {
                    append_scalar(&grp, existing, name, n, flat[at].to_bits(), &h)?;
                    at += 1;
                }
                Cell::Vec(v) => {
                    let v = &flat[at..at + v.len()];
                    at += v.len();
                    let w = v.len();
                    let ds = match existing {
                        Some(d) => d,
                        None => {
                            let ds = grp
                                .new_dataset::<f64>()
                                .chunk((256, w.max(1)))
                                .shape([hdf5::Extent::resizable(0), hdf5::Extent::fixed(w)])
                                .create(*name)
                                .map_err(&h)?;
                            annotate(&ds, group, name, &h)?;
                            ds
                        }
                    };
                    ds.resize((n + 1, w)).map_err(&h)?;
                    let a = Array2::from_shape_vec((1, w), v.to_vec()).expect("row shape");
                    ds.write_slice(&a, s![n..n + 1, ..]).map_err(&h)?;
                }
            }
        }
        self.series.insert(group.to_string(), n + 1);
        self.file.flush().map_err(&h)?;
        Ok(())
    }

    /// Writes a grain snapshot: each rank its own grains, rows in global-id order; then rewrites the
    /// XDMF sidecar (rank 0) so that ParaView sees every snapshot written so far.
    pub fn write_snapshot(&mut self, g: &Grains, step: u64, time: f64, comm: &Comm) -> Result<(), IoError> {
        let h = self.err();
        let owned = g.owned;
        let mut order: Vec<usize> = (0..owned).collect();
        order.sort_by_key(|&i| g.id[i]);
        let total = comm.sum(owned as f64) as usize;
        let name = format!("s{:06}", self.snapshots.len());
        let grp = self.file.group("snapshots").map_err(&h)?.create_group(&name).map_err(&h)?;
        grp.new_attr::<u64>().create("step").map_err(&h)?.write_scalar(&step).map_err(&h)?;
        grp.new_attr::<f64>().create("time").map_err(&h)?.write_scalar(&time).map_err(&h)?;
        let ds_id = grp.new_dataset::<u64>().shape(total).create("id").map_err(&h)?;
        let ds_r = grp.new_dataset::<f64>().shape(total).create("radius").map_err(&h)?;
        let ds_x = grp.new_dataset::<f64>().shape((total, 3)).create("position").map_err(&h)?;
        let ds_v = grp.new_dataset::<f64>().shape((total, 3)).create("velocity").map_err(&h)?;
        for (ds, name) in [(&ds_id, "id"), (&ds_r, "radius"), (&ds_x, "position"), (&ds_v, "velocity")] {
            annotate(ds, "snapshots", name, &h)?;
        }
        // Grain ids are 0..N-1, so row = id: each rank writes its grains' rows, one hyperslab per run
        // of consecutive ids (slabs of a bed numbered by height hold few, long runs).
        for run in id_runs(&order, &g.id) {
            let rows = g.id[run[0]] as usize..g.id[run[0]] as usize + run.len();
            let ids: Vec<u64> = run.iter().map(|&i| g.id[i]).collect();
            ds_id.write_slice(&ids, rows.clone()).map_err(&h)?;
            let radius: Vec<f64> = run.iter().map(|&i| g.radius[i]).collect();
            ds_r.write_slice(&radius, rows.clone()).map_err(&h)?;
            for (ds, field) in [(&ds_x, &g.pos), (&ds_v, &g.vel)] {
                let flat: Vec<f64> = run.iter().flat_map(|&i| [field[i].x, field[i].y, field[i].z]).collect();
                let a = Array2::from_shape_vec((run.len(), 3), flat).expect("snapshot shape");
                ds.write_slice(&a, s![rows.clone(), ..]).map_err(&h)?;
            }
        }
        self.snapshots.push(SnapshotInfo { group: name, step, time, count: total });
        self.flush_and_refresh_sidecar(comm)
    }
}

impl RunFile {
    /// Writes the pore-unit assembly to group `/pores` (units, throats and, with `mesh`, the cells
    /// with their vertices): each rank writes the rows it owns; then rewrites the XDMF sidecar.
    /// Collective.
    pub fn write_pores(&mut self, a: &crate::pore::Assembly, mesh: bool, comm: &Comm) -> Result<(), IoError> {
        let h = self.err();
        if self.file.group("pores").is_ok() {
            // A restarted run finds the assembly of its first build in the file.
            return Ok(());
        }
        let grp = self.file.create_group("pores").map_err(&h)?;
        let (nu, nt, nc) = (a.total_units as usize, a.total_throats as usize, a.total_cells as usize);
        let own = &a.units[..a.owned_units];
        let urows = a.owned_unit_rows();
        let unit = |name: &str, k: usize, vals: Vec<f64>| write_rows(&grp, name, nu, k, &vals, urows.clone(), &h);
        // Positions in user coordinates: the assembly's are relative to its frame (docs/method.md §3.7).
        let frame = crate::pore::Frame { origin: a.origin };
        let user = |x: &[f64; 3]| frame.to_user(x);
        unit("unit_position", 3, own.iter().flat_map(|u| user(&u.position)).collect())?;
        unit("unit_volume", 1, own.iter().map(|u| u.volume).collect())?;
        let counts = |name: &str, vals: Vec<u64>| write_rows(&grp, name, nu, 1, &vals, urows.clone(), &h);
        counts("unit_cells", own.iter().map(|u| u.cells as u64).collect())?;
        counts("unit_n", own.iter().map(|u| u.n as u64).collect())?;
        unit("unit_body_radius", 1, own.iter().map(|u| u.body_radius).collect())?;
        unit("unit_threshold_pressure", 1, own.iter().map(|u| u.threshold_pressure).collect())?;
        unit("unit_threshold_saturation", 1, own.iter().map(|u| u.threshold_saturation).collect())?;
        counts("unit_walls", own.iter().map(|u| u.walls.bits() as u64).collect())?;
        unit("unit_wall_area", 6, own.iter().flat_map(|u| u.wall_area).collect())?;
        let ot = &a.throats[..a.owned_throats];
        let t0 = a.first_throat as usize;
        let trows = t0..t0 + ot.len();
        let throat = |name: &str, k: usize, vals: Vec<f64>| write_rows(&grp, name, nt, k, &vals, trows.clone(), &h);
        let units: Vec<u64> = ot.iter().flat_map(|t| t.units.map(|u| u as u64)).collect();
        write_rows(&grp, "throat_units", nt, 2, &units, trows.clone(), &h)?;
        throat("throat_radius", 1, ot.iter().map(|t| t.radius).collect())?;
        throat("throat_entry_pressure", 1, ot.iter().map(|t| t.entry_pressure).collect())?;
        throat("throat_fluid_area", 1, ot.iter().map(|t| t.fluid_area).collect())?;
        throat("throat_conductance_factor", 1, ot.iter().map(|t| t.conductance_factor).collect())?;
        let facets: Vec<u64> = ot.iter().map(|t| t.facets as u64).collect();
        write_rows(&grp, "throat_facets", nt, 1, &facets, trows.clone(), &h)?;
        if mesh {
            let (c0, oc) = (a.first_cell as usize, a.owned_cells.len());
            let crows = c0..c0 + oc;
            let vertices: Vec<f64> = a.owned_cell_vertices.iter().flat_map(user).collect();
            write_rows(&grp, "cell_vertices", 4 * nc, 3, &vertices, 4 * c0..4 * (c0 + oc), &h)?;
            let conn: Vec<u64> = (4 * c0 as u64..4 * (c0 + oc) as u64).collect();
            write_rows(&grp, "cell_connectivity", nc, 4, &conn, crows.clone(), &h)?;
            let cell = |name: &str, vals: Vec<f64>| write_rows(&grp, name, nc, 1, &vals, crows.clone(), &h);
            cell("cell_void_volume", a.owned_cells.iter().map(|c| c.void_volume).collect())?;
            cell("cell_tet_volume", a.owned_cells.iter().map(|c| c.tet_volume).collect())?;
            let unit_of: Vec<i64> = a.owned_cell_units.iter().map(|&u| if u == crate::pore::units::NO_UNIT { -1 } else { u as i64 }).collect();
            write_rows(&grp, "cell_unit", nc, 1, &unit_of, crows.clone(), &h)?;
        }
        let flow_snapshots = self.pores.take().map(|p| p.flow_snapshots).unwrap_or_default();
        self.pores = Some(xdmf::PoresInfo { units: nu, cells: if mesh { nc } else { 0 }, pressure: false, flow_snapshots });
        self.flush_and_refresh_sidecar(comm)
    }

    /// Writes the pressure of every owned pore unit to `/flow/pressure` (and `/flow/excluded`, 1 for
    /// units left out of the system). Collective.
    pub fn write_flow(&mut self, a: &crate::pore::Assembly, pressure: &[f64], excluded: &[bool], comm: &Comm) -> Result<(), IoError> {
        let h = self.err();
        let grp = self.file.create_group("flow").map_err(&h)?;
        let (n, rows) = (a.total_units as usize, a.owned_unit_rows());
        write_rows(&grp, "pressure", n, 1, pressure, rows.clone(), &h)?;
        let e: Vec<u8> = excluded.iter().map(|&x| x as u8).collect();
        write_rows(&grp, "excluded", n, 1, &e, rows, &h)?;
        if let Some(p) = self.pores.as_mut() {
            p.pressure = true;
        }
        self.flush_and_refresh_sidecar(comm)
    }

    /// Writes a snapshot of per-unit fields to `/flow_snapshots/fNNNNNN/NAME` (one dataset of
    /// `n_units` rows per field, each rank its own `rows`), with attributes `step` and `time` [s],
    /// and rewrites the XDMF sidecar so that ParaView shows the fields on the pore units over time.
    /// Collective.
    pub fn write_unit_snapshot(
        &mut self,
        n_units: usize,
        rows: std::ops::Range<usize>,
        step: u64,
        time: f64,
        fields: &[(&str, UnitColumn)],
        comm: &Comm,
    ) -> Result<(), IoError> {
        let h = self.err();
        let top = match self.file.group("flow_snapshots") {
            Ok(g) => g,
            Err(_) => self.file.create_group("flow_snapshots").map_err(&h)?,
        };
        let info = self.pores.get_or_insert(xdmf::PoresInfo { units: n_units, cells: 0, pressure: false, flow_snapshots: Vec::new() });
        let name = format!("f{:06}", info.flow_snapshots.len());
        let grp = top.create_group(&name).map_err(&h)?;
        grp.new_attr::<u64>().create("step").map_err(&h)?.write_scalar(&step).map_err(&h)?;
        grp.new_attr::<f64>().create("time").map_err(&h)?.write_scalar(&time).map_err(&h)?;
        for (field, col) in fields {
            match col {
                UnitColumn::F64(v) => write_rows(&grp, field, n_units, 1, v, rows.clone(), &h)?,
                UnitColumn::Xyz(v) => write_rows(&grp, field, n_units, 3, v, rows.clone(), &h)?,
                UnitColumn::U8(v) => write_rows(&grp, field, n_units, 1, v, rows.clone(), &h)?,
            }
        }
        let fields = fields.iter().map(|(f, c)| (f.to_string(), if matches!(c, UnitColumn::U8(_)) { xdmf::NumType::UInt8 } else { xdmf::NumType::Float64 })).collect();
        info.flow_snapshots.push(xdmf::FlowSnapshotInfo { group: name, time, units: n_units, fields });
        self.flush_and_refresh_sidecar(comm)
    }

    /// Flow snapshots written so far.
    pub fn flow_snapshots(&self) -> usize {
        self.pores.as_ref().map_or(0, |p| p.flow_snapshots.len())
    }

    /// Flushes the file and rewrites the XDMF sidecar (rank 0) for everything written so far.
    fn flush_and_refresh_sidecar(&self, comm: &Comm) -> Result<(), IoError> {
        self.file.flush().map_err(self.err())?;
        if comm.is_root() {
            xdmf::write_grains(&xdmf::sidecar_path(&self.path), &self.path, &self.snapshots, self.pores.as_ref())?;
        }
        Ok(())
    }
}

/// Appends value `v` as row `n` of the 1-D series dataset `name` of `grp` (created if `existing` is
/// `None`); every rank extends it and writes `v`, the same on every rank. Collective.
fn append_scalar<T: hdf5::H5Type + Copy>(
    grp: &hdf5::Group,
    existing: Option<hdf5::Dataset>,
    name: &str,
    n: usize,
    v: T,
    h: &impl Fn(hdf5::Error) -> IoError,
) -> Result<(), IoError> {
    let ds = match existing {
        Some(d) => d,
        None => {
            let ds = grp.new_dataset::<T>().chunk(256).shape(hdf5::Extent::resizable(0)).create(name).map_err(h)?;
            annotate(&ds, &grp.name(), name, h)?;
            ds
        }
    };
    ds.resize(n + 1).map_err(h)?;
    ds.write_slice(&[v], n..n + 1).map_err(h)?;
    Ok(())
}

/// Creates a dataset of `n` rows (1-D when `k` = 1, else `k` columns) in `grp` and writes this
/// rank's `rows` of it from `vals` (row-major). Collective for the creation.
fn write_rows<T: hdf5::H5Type + Clone>(
    grp: &hdf5::Group,
    name: &str,
    n: usize,
    k: usize,
    vals: &[T],
    rows: std::ops::Range<usize>,
    h: &impl Fn(hdf5::Error) -> IoError,
) -> Result<(), IoError> {
    if k == 1 {
        let ds = grp.new_dataset::<T>().shape(n).create(name).map_err(h)?;
        annotate(&ds, &grp.name(), name, h)?;
        if !rows.is_empty() {
            ds.write_slice(vals, rows).map_err(h)?;
        }
    } else {
        let ds = grp.new_dataset::<T>().shape((n, k)).create(name).map_err(h)?;
        annotate(&ds, &grp.name(), name, h)?;
        if !rows.is_empty() {
            let arr = Array2::from_shape_vec((rows.len(), k), vals.to_vec()).expect("rows x columns values");
            ds.write_slice(&arr, s![rows, ..]).map_err(h)?;
        }
    }
    Ok(())
}

/// Writes the `units` and `description` attributes of dataset `name` in the group at `group`
/// (an HDF5 path or a group name) from [`meta::describe`]; a name the table does not know gets
/// `units = "?"` (the test of the file layout fails on it). Collective.
fn annotate(ds: &hdf5::Dataset, group: &str, name: &str, h: &impl Fn(hdf5::Error) -> IoError) -> Result<(), IoError> {
    use hdf5::types::VarLenUnicode;
    let m = meta::describe(meta::group_key(group), name).unwrap_or(meta::Meta { units: "?", description: "?" });
    for (key, text) in [("units", m.units), ("description", m.description)] {
        let v: VarLenUnicode = text.parse().expect("ASCII attribute text");
        ds.new_attr::<VarLenUnicode>().create(key).map_err(h)?.write_scalar(&v).map_err(h)?;
    }
    Ok(())
}

/// Splits local indices sorted by id into runs of consecutive ids.
fn id_runs<'a>(order: &'a [usize], id: &'a [u64]) -> impl Iterator<Item = &'a [usize]> + 'a {
    order.chunk_by(move |&a, &b| id[b] == id[a] + 1)
}
