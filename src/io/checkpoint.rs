//! Checkpoints: the complete state of a run in one HDF5 file, written collectively by all ranks and
//! readable on any number of ranks.
//!
//! Content: grains in id order (id, position, velocity, angular velocity, force, torque, radius,
//! mass, inertia, material), the non-zero tangential histories of grain pairs (each once) and of
//! grain-wall contacts, the walls (mode is in the case; position, velocity, force, stiffness), time,
//! step, protocol phase, the grain friction in force, the seed, and how many time-series rows and
//! snapshots the run file held, and the physics of the case that wrote it (`case_physics`, the
//! canonical JSON of [`crate::case::Case::physics_fingerprint`], and its hash `fingerprint`), so that
//! a restart continues only the case it came from. Forces are stored because velocity Verlet needs F(t) to start the
//! next step; re-evaluating them would advance the tangential springs a second time.
//!
//! Atomicity: the file is written as `NAME.tmp` and renamed by rank 0 once every rank has closed it,
//! so the newest checkpoint under its final name is always complete. A run killed while writing
//! leaves only a stale `.tmp`.

use super::{open_hdf5, IoError, OpenMode};
use crate::dem::neighbor::History;
use crate::dem::{Contacts, Grains};
use crate::par::Comm;
use nalgebra::Vector3;
use ndarray::{s, Array2};
use std::path::{Path, PathBuf};

/// Prefix of the attributes that hold the rows of each time-series group.
const SERIES_ROWS: &str = "series_rows:";

/// Format version written into every checkpoint.
/// 3: the case's physics fingerprint.
pub const VERSION: u64 = 3;

/// Run-level data of a checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Meta {
    pub step: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// Protocol phase code (see `sim::Phase::code`).
    pub phase: u64,
    /// Grain-grain friction coefficient in force [-].
    pub friction: f64,
    pub seed: u64,
    /// Rows of each time-series group already in the run file.
    pub series: Vec<(String, u64)>,
    /// Snapshots already in the run file.
    pub snapshots: u64,
    /// Flow snapshots already in the run file.
    pub flow_snapshots: u64,
    /// Wall positions \[m\], velocities [m/s], forces \[N\], stiffnesses [N/m].
    pub walls: [[f64; 6]; 4],
    /// Hash and canonical JSON of the physics keys of the case that wrote the checkpoint.
    pub fingerprint: u64,
    pub physics: String,
    /// The slab boundaries of the writing run (`par::slab::Slabs::bounds`; empty if it had none) \[m\]:
    /// a restart on as many ranks cuts the bed where the run did, so that its pore units and
    /// pressure systems are split over the ranks alike.
    pub slab_bounds: Vec<f64>,
    /// The DEM time step of the writing run \[s\] (set at its start from the smallest grain, which
    /// a swelling bed outgrows; 0 in checkpoints before it was kept).
    pub time_step: f64,
}

/// What a restart reads: this rank's block of the grains, and the histories that involve them.
#[derive(Debug, Clone)]
pub struct Restored {
    pub meta: Meta,
    pub grains: Grains,
    pub history: History,
    /// The flow's state, if the run had one.
    pub flow: Option<FlowBlock>,
}

/// The flow's state in a checkpoint (group `/flow`): per-unit fields in global unit order, scalar
/// counters, and exact sums as their limbs. Written collectively: each rank its own `rows` of the
/// fields; the sums must already be reduced over ranks (rank 0 writes them). On reading, the
/// scalars and sums are read at once and the fields only as each rank asks for its rows
/// ([`FlowBlock::field_rows`]), so that no rank holds the whole network's state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlowBlock {
    /// Units over all ranks.
    pub units: u64,
    /// Rows this rank writes (its owned units); on reading, all rows.
    pub rows: std::ops::Range<usize>,
    /// The fields this rank writes (empty on reading: see [`FlowBlock::field_rows`]).
    pub fields: Vec<(String, Vec<f64>)>,
    /// The checkpoint the block was read from.
    pub source: Option<std::path::PathBuf>,
    pub scalars: Vec<(String, f64)>,
    pub sums: Vec<(String, Vec<i64>)>,
}

impl FlowBlock {
    /// Rows `rows` (global unit ids) of field `name`: from the fields held, or read from the
    /// checkpoint the block came from. `None` if the block has no such field.
    pub fn field_rows(&self, name: &str, rows: std::ops::Range<usize>) -> Option<Vec<f64>> {
        if let Some((_, v)) = self.fields.iter().find(|(n, _)| n == name) {
            return v.get(rows).map(|x| x.to_vec());
        }
        let f = hdf5::File::open(self.source.as_ref()?).ok()?;
        let ds = f.group("flow").ok()?.dataset(name).ok()?;
        ds.read_slice_1d::<f64, _>(rows).ok().map(|a| a.to_vec())
    }

    pub fn scalar(&self, name: &str) -> Option<f64> {
        self.scalars.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    pub fn sum(&self, name: &str) -> Option<crate::par::ExactSum> {
        self.sums.iter().find(|(n, _)| n == name).map(|(_, l)| crate::par::ExactSum::from_limbs(l))
    }
}

fn h5err(path: &Path) -> impl Fn(hdf5::Error) -> IoError + '_ {
    move |e| IoError::Hdf5 { path: path.to_path_buf(), source: e }
}

/// Writes a checkpoint of the owned grains of every rank to `path` (collective, atomic).
pub fn write(path: &Path, g: &Grains, c: &Contacts, meta: &Meta, flow: Option<&FlowBlock>, comm: &Comm) -> Result<(), IoError> {
    let tmp = PathBuf::from(format!("{}.tmp", path.display()));
    let f = open_hdf5(&tmp, OpenMode::Create, comm)?;
    let res = write_content(&f, &tmp, g, c, meta, comm).and_then(|_| match flow {
        Some(b) => write_flow(&f, &tmp, b, comm),
        None => Ok(()),
    });
    if let Err(e) = res {
        // Closing is collective; a rank that failed alone must not wait in it (see sim::run).
        if comm.size() > 1 {
            std::mem::forget(f);
        }
        return Err(e);
    }
    drop(f);
    comm.barrier();
    if comm.is_root() {
        std::fs::rename(&tmp, path).map_err(|e| IoError::file(path, e))?;
    }
    comm.barrier();
    Ok(())
}

fn write_content(f: &hdf5::File, tmp: &Path, g: &Grains, c: &Contacts, meta: &Meta, comm: &Comm) -> Result<(), IoError> {
    let h = h5err(tmp);
    {
        let scalar_u = |name: &str, v: u64| -> Result<(), IoError> {
            f.new_attr::<u64>().create(name).map_err(&h)?.write_scalar(&v).map_err(&h)
        };
        scalar_u("version", VERSION)?;
        scalar_u("step", meta.step)?;
        scalar_u("phase", meta.phase)?;
        scalar_u("seed", meta.seed)?;
        for (group, rows) in &meta.series {
            scalar_u(&format!("{SERIES_ROWS}{group}"), *rows)?;
        }
        scalar_u("snapshots", meta.snapshots)?;
        scalar_u("flow_snapshots", meta.flow_snapshots)?;
        scalar_u("ranks", comm.size() as u64)?;
        scalar_u("fingerprint", meta.fingerprint)?;
        let ds = f.new_dataset::<u8>().shape(meta.physics.len()).create("case_physics").map_err(&h)?;
        if comm.is_root() {
            ds.write(meta.physics.as_bytes()).map_err(&h)?;
        }
        f.new_attr::<f64>().create("time").map_err(&h)?.write_scalar(&meta.time).map_err(&h)?;
        f.new_attr::<f64>().create("friction").map_err(&h)?.write_scalar(&meta.friction).map_err(&h)?;
        f.new_attr::<f64>().create("time_step").map_err(&h)?.write_scalar(&meta.time_step).map_err(&h)?;
        if !meta.slab_bounds.is_empty() {
            let ds = f.new_dataset::<f64>().shape(meta.slab_bounds.len()).create("slab_bounds").map_err(&h)?;
            if comm.is_root() {
                ds.write(&meta.slab_bounds).map_err(&h)?;
            }
        }
        let walls: Vec<f64> = meta.walls.iter().flatten().copied().collect();
        let ds = f.new_dataset::<f64>().shape((4, 6)).create("walls").map_err(&h)?;
        if comm.is_root() {
            ds.write(&Array2::from_shape_vec((4, 6), walls).expect("4 x 6")).map_err(&h)?;
        }

        // Grains: rows by id (ids are 0..N-1), one hyperslab per run of consecutive ids.
        let owned = g.owned;
        let total = comm.sum(owned as f64) as usize;
        let mut order: Vec<usize> = (0..owned).collect();
        order.sort_by_key(|&i| g.id[i]);
        let gr = f.create_group("grains").map_err(&h)?;
        let vec_fields: [(&str, &Vec<Vector3<f64>>); 5] =
            [("position", &g.pos), ("velocity", &g.vel), ("angular_velocity", &g.angvel), ("force", &g.force), ("torque", &g.torque)];
        let scal_fields: [(&str, &Vec<f64>); 4] = [("radius", &g.radius), ("mass", &g.mass), ("inertia", &g.inertia), ("dry_radius", &g.dry_radius)];
        let ds_id = gr.new_dataset::<u64>().shape(total).create("id").map_err(&h)?;
        let ds_mat = gr.new_dataset::<u16>().shape(total).create("material").map_err(&h)?;
        let ds_vec: Vec<_> = vec_fields
            .iter()
            .map(|(n, _)| gr.new_dataset::<f64>().shape((total, 3)).create(*n))
            .collect::<Result<_, _>>()
            .map_err(&h)?;
        let ds_sc: Vec<_> =
            scal_fields.iter().map(|(n, _)| gr.new_dataset::<f64>().shape(total).create(*n)).collect::<Result<_, _>>().map_err(&h)?;
        for run in order.chunk_by(|&a, &b| g.id[b] == g.id[a] + 1) {
            let start = g.id[run[0]] as usize;
            let rows = start..start + run.len();
            ds_id.write_slice(&run.iter().map(|&i| g.id[i]).collect::<Vec<_>>(), rows.clone()).map_err(&h)?;
            ds_mat.write_slice(&run.iter().map(|&i| g.material[i]).collect::<Vec<_>>(), rows.clone()).map_err(&h)?;
            for (ds, (_, field)) in ds_vec.iter().zip(vec_fields.iter()) {
                let flat: Vec<f64> = run.iter().flat_map(|&i| [field[i].x, field[i].y, field[i].z]).collect();
                let a = Array2::from_shape_vec((run.len(), 3), flat).expect("rows x 3");
                ds.write_slice(&a, s![rows.clone(), ..]).map_err(&h)?;
            }
            for (ds, (_, field)) in ds_sc.iter().zip(scal_fields.iter()) {
                ds.write_slice(&run.iter().map(|&i| field[i]).collect::<Vec<_>>(), rows.clone()).map_err(&h)?;
            }
        }

        // Histories: a pair is written by the rank that owns its smaller-id grain (each pair once).
        let mut pairs: Vec<[f64; 5]> = Vec::new();
        for p in 0..c.pair_i.len() {
            let (i, j) = (c.pair_i[p] as usize, c.pair_j[p] as usize);
            let sh = c.shear[p];
            if i < owned && sh != Vector3::zeros() {
                pairs.push([f64::from_bits(g.id[i]), f64::from_bits(g.id[j]), sh.x, sh.y, sh.z]);
            }
        }
        let mut wall: Vec<[f64; 5]> = Vec::new();
        for p in 0..c.wall_grain.len() {
            let sh = c.wall_shear[p];
            if sh != Vector3::zeros() {
                wall.push([f64::from_bits(g.id[c.wall_grain[p] as usize]), c.wall_id[p] as f64, sh.x, sh.y, sh.z]);
            }
        }
        for (name, rows) in [("pair_history", &pairs), ("wall_history", &wall)] {
            let n = rows.len();
            let tot = comm.sum(n as f64) as usize;
            let off = comm.exclusive_offset(n as u64) as usize;
            let ds = f.new_dataset::<f64>().shape((tot, 5)).create(name).map_err(&h)?;
            if n > 0 {
                let a = Array2::from_shape_vec((n, 5), rows.iter().flatten().copied().collect()).expect("rows x 5");
                ds.write_slice(&a, s![off..off + n, ..]).map_err(&h)?;
            }
        }
        f.flush().map_err(&h)?;
    }
    Ok(())
}

fn write_flow(f: &hdf5::File, tmp: &Path, b: &FlowBlock, comm: &Comm) -> Result<(), IoError> {
    let h = h5err(tmp);
    let g = f.create_group("flow").map_err(&h)?;
    g.new_attr::<u64>().create("units").map_err(&h)?.write_scalar(&b.units).map_err(&h)?;
    for (name, vals) in &b.fields {
        let ds = g.new_dataset::<f64>().shape(b.units as usize).create(name.as_str()).map_err(&h)?;
        if !b.rows.is_empty() {
            ds.write_slice(vals, b.rows.clone()).map_err(&h)?;
        }
    }
    for (name, v) in &b.scalars {
        g.new_attr::<f64>().create(name.as_str()).map_err(&h)?.write_scalar(v).map_err(&h)?;
    }
    let sums = g.create_group("sums").map_err(&h)?;
    for (name, limbs) in &b.sums {
        let ds = sums.new_dataset::<i64>().shape(limbs.len()).create(name.as_str()).map_err(&h)?;
        if comm.is_root() {
            ds.write(limbs).map_err(&h)?;
        }
    }
    Ok(())
}

fn read_flow(f: &hdf5::File, path: &Path) -> Result<Option<FlowBlock>, IoError> {
    let h = h5err(path);
    let Ok(g) = f.group("flow") else { return Ok(None) };
    let units = g.attr("units").map_err(&h)?.read_scalar::<u64>().map_err(&h)?;
    let mut b = FlowBlock { units, rows: 0..units as usize, source: Some(path.to_path_buf()), ..Default::default() };
    for name in g.attr_names().map_err(&h)? {
        if name != "units" {
            b.scalars.push((name.clone(), g.attr(&name).map_err(&h)?.read_scalar::<f64>().map_err(&h)?));
        }
    }
    let sums = g.group("sums").map_err(&h)?;
    for name in sums.member_names().map_err(&h)? {
        b.sums.push((name.clone(), sums.dataset(&name).map_err(&h)?.read_raw::<i64>().map_err(&h)?));
    }
    Ok(Some(b))
}

/// Rows of a contact-history table read at a time \[rows\] (5 f64 each: 40 MB).
const HISTORY_BLOCK_ROWS: usize = 1 << 20;

/// Reads a checkpoint; every rank reads a contiguous block of the grains (the first rebuild then
/// sends each grain to its slab's rank), the contact histories involving them (scanning the tables
/// in blocks) and the flow block's scalars; the flow fields are read later, each rank its rows.
pub fn read(path: &Path, comm: &Comm) -> Result<Restored, IoError> {
    let h = h5err(path);
    let f = hdf5::File::open(path).map_err(&h)?;
    let au = |n: &str| -> Result<u64, IoError> { f.attr(n).map_err(&h)?.read_scalar::<u64>().map_err(&h) };
    let af = |n: &str| -> Result<f64, IoError> { f.attr(n).map_err(&h)?.read_scalar::<f64>().map_err(&h) };
    let version = au("version")?;
    if version != VERSION {
        return Err(IoError::file(path, format!("checkpoint format {version}, this build reads {VERSION}")));
    }
    let wv: Vec<f64> = f.dataset("walls").map_err(&h)?.read_raw().map_err(&h)?;
    let mut walls = [[0.0; 6]; 4];
    for (k, row) in walls.iter_mut().enumerate() {
        row.copy_from_slice(&wv[6 * k..6 * k + 6]);
    }
    let mut series = Vec::new();
    for name in f.attr_names().map_err(&h)? {
        if let Some(group) = name.strip_prefix(SERIES_ROWS) {
            series.push((group.to_string(), au(&name)?));
        }
    }
    series.sort();
    let meta = Meta {
        step: au("step")?,
        time: af("time")?,
        phase: au("phase")?,
        friction: af("friction")?,
        seed: au("seed")?,
        series,
        snapshots: au("snapshots")?,
        flow_snapshots: au("flow_snapshots")?,
        walls,
        fingerprint: au("fingerprint")?,
        physics: String::from_utf8_lossy(&f.dataset("case_physics").map_err(&h)?.read_raw::<u8>().map_err(&h)?).into_owned(),
        time_step: af("time_step").unwrap_or(0.0),
        slab_bounds: match f.dataset("slab_bounds") {
            Ok(ds) => ds.read_raw().map_err(&h)?,
            Err(_) => Vec::new(),
        },
    };
    let gr = f.group("grains").map_err(&h)?;
    let id_ds = gr.dataset("id").map_err(&h)?;
    let total = id_ds.shape().first().copied().unwrap_or(0);
    let (r, n) = (comm.rank(), comm.size());
    let (a, b) = (r * total / n, (r + 1) * total / n);
    let ids: Vec<u64> = id_ds.read_slice_1d::<u64, _>(a..b).map_err(&h)?.to_vec();
    let read_vec = |name: &str| -> Result<Vec<Vector3<f64>>, IoError> {
        let ds = gr.dataset(name).map_err(&h)?;
        let v: Array2<f64> = ds.read_slice(s![a..b, ..]).map_err(&h)?;
        Ok(v.rows().into_iter().map(|r| Vector3::new(r[0], r[1], r[2])).collect())
    };
    let read_sc = |name: &str| -> Result<Vec<f64>, IoError> {
        let ds = gr.dataset(name).map_err(&h)?;
        Ok(ds.read_slice_1d::<f64, _>(a..b).map_err(&h)?.to_vec())
    };
    let material: Vec<u16> = gr.dataset("material").map_err(&h)?.read_slice_1d::<u16, _>(a..b).map_err(&h)?.to_vec();
    let g = Grains {
        id: ids,
        pos: read_vec("position")?,
        vel: read_vec("velocity")?,
        angvel: read_vec("angular_velocity")?,
        force: read_vec("force")?,
        torque: read_vec("torque")?,
        radius: read_sc("radius")?,
        mass: read_sc("mass")?,
        inertia: read_sc("inertia")?,
        material,
        // Checkpoints before dry radii were kept lack them: NaN, which the restart replaces by
        // the case's grains.diameter / 2 (all their grains started there).
        dry_radius: read_sc("dry_radius").unwrap_or_else(|_| vec![f64::NAN; b - a]),
        owned: b - a,
    };
    let mine = |id: u64| (a as u64..b as u64).contains(&id);
    // Rows of (id, id-or-wall, sx, sy, sz), kept when their first id (or either, for pairs) is
    // ours; read in blocks, so that a rank holds its own rows and one block, never the whole table.
    let blocks = |name: &str, keep: &mut dyn FnMut(ndarray::ArrayView1<f64>)| -> Result<(), IoError> {
        let ds = f.dataset(name).map_err(&h)?;
        let rows = ds.shape().first().copied().unwrap_or(0);
        for lo in (0..rows).step_by(HISTORY_BLOCK_ROWS) {
            let hi = (lo + HISTORY_BLOCK_ROWS).min(rows);
            let v: Array2<f64> = ds.read_slice(s![lo..hi, ..]).map_err(&h)?;
            v.rows().into_iter().for_each(&mut *keep);
        }
        Ok(())
    };
    let shear = |r: &ndarray::ArrayView1<f64>| Vector3::new(r[2], r[3], r[4]);
    let mut history = History::default();
    blocks("pair_history", &mut |r| {
        let (i, j) = (r[0].to_bits(), r[1].to_bits());
        if mine(i) || mine(j) {
            history.pairs.push(((i, j), shear(&r)));
        }
    })?;
    blocks("wall_history", &mut |r| {
        if mine(r[0].to_bits()) {
            history.walls.push(((r[0].to_bits(), r[1] as u8), shear(&r)));
        }
    })?;
    history.normalize();
    let flow = read_flow(&f, path)?;
    Ok(Restored { meta, grains: g, history, flow })
}
