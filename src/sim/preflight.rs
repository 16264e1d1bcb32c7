//! Checks of a case from the physics, before any work: what the key ranges of
//! [`Case::validate`] cannot see because it depends on several keys or on the packing file.
//!
//! - **The packing file** (`protocol.initial = { kind = "file" }`): it must exist and state its box
//!   (`# box x0 y0 z0 x1 y1 z1`); every grain must be smaller than the box and lie in it, crossing
//!   a wall (that is not open) by at most half its radius. Errors name the file and the line.
//! - **The time step** against the Rayleigh critical step dt_R of the smallest grain: refused above
//!   [`MAX_RAYLEIGH_FRACTION`] dt_R, warned above [`WARN_RAYLEIGH_FRACTION`] dt_R (both measured,
//!   `docs/case-reference.md`).
//! - **Checkpoint intervals** of simulated time shorter than the time step.
//! - **Speeds, stresses, weights and wall masses** that the explicit Hertz DEM cannot carry. A
//!   speed, a stress or a weight is refused when it would press a grain into a wall of its own
//!   material by more than [`MAX_OVERLAP`] of its radius, the end of Hertz's small-strain range
//!   (Johnson 1985, Sect. 4.2; `dem`'s module doc): with E* the effective modulus of a grain
//!   against the wall, rho the density and R the radius,
//!   - impact speed (the kinetic energy stored at overlap eps R): v <= sqrt(4 / (5 pi) eps^(5/2) E* / rho);
//!   - weight of the largest grain on a wall: g <= E* eps^(3/2) / (pi rho R_max);
//!   - a wall stress sigma carried by contact forces sigma d^2: sigma <= E* eps^(3/2) / 3.
//!
//!   A free wall must be at least as heavy as the layer of smallest grains that can touch it,
//!   M >= rho A d_min pi / 6: its contacts then oscillate no faster than one grain on a wall,
//!   which the grains' time step resolves.
//! - **Memory**: [`MemoryEstimate`], an estimate of the busiest rank's peak from the grain count
//!   and the stages, against `run.max_memory_gb` or the node's available memory.

use super::SimError;
use crate::case::{limits, Case, CaseError, CriticalStep, InitialSpec, ProtocolSpec, WallSet, WallSpec};
use crate::dem::material::{effective_modulus, Material};
use crate::dem::{timestep, DemError};
use crate::io::packing_txt::{self, TextPacking};
use std::path::Path;

/// Largest time step, as a fraction of the Rayleigh critical step of the smallest grain, that the
/// case accepts. Measured on the shipped dry packing (`cases/dry-packing.toml`, 3000 SAP beads
/// compacted to 10 Pa by servo walls, three seeds): up to 0.4 it converges in 1000-1900 steps to
/// the porosity of 0.2 (0.3779-0.3787); from 0.45 the compaction no longer converges (20 000 steps,
/// the porosity drifting below 0.372) and from 0.8 the state turns non-finite. See
/// `docs/case-reference.md`.
pub const MAX_RAYLEIGH_FRACTION: f64 = 0.4;
/// Smallest time step, as a fraction of the Rayleigh critical step, that the case accepts: below
/// it a contact takes more than about a million steps, and a subnormal `time_step_safety` would
/// give a step of 0.
pub const MIN_RAYLEIGH_FRACTION: f64 = 1e-5;
/// Above this fraction of the Rayleigh step the case is accepted with a warning: the measured
/// limit is near, and a collision is resolved by fewer than about 10 steps.
pub const WARN_RAYLEIGH_FRACTION: f64 = 0.3;
/// Largest Hertz overlap, as a fraction of the radius, that a speed, stress or weight of the case
/// may cause [-].
pub const MAX_OVERLAP: f64 = 0.1;

// Memory, measured as the peak resident set (`/usr/bin/time -f %M`) of rigid random scenes with
// the pore assembly and the saturated solve, and of DEM runs (docs/case-reference.md, `[run]`):
// 34 MB for 100 grains; 30 000 grains at porosity 0.75 (207 314 cells): 408 MB on one rank, 324 and
// 182 MB on two (rank 0 and 1, halo 14 diameters, 71 % of the grains on each rank): 1.09 kB per
// cell on the rank that triangulates it and 0.70 kB per cell of the whole packing on rank 0; the
// DEM alone 0.4 kB per grain in a loose bed. The constants are these, rounded up.

/// Pore cells per grain of the regular triangulation: 22 496 cells for the 3000 grains of the dry
/// packing (7.5), 6.9 for loose random packings.
pub const CELLS_PER_GRAIN: f64 = 7.5;
/// Resident memory of a rank before any grain: the binary, MPI, HDF5 and hypre \[bytes\].
pub const BASE_BYTES: f64 = 40e6;
/// Peak bytes per grain a rank holds for the DEM (grains, ghosts, neighbour and contact lists,
/// migration buffers): 0.4 kB measured in a loose bed, more contacts in a dense one.
pub const DEM_BYTES_PER_GRAIN: f64 = 1.0e3;
/// Peak bytes per cell a rank holds for the triangulation and cell geometry of its slab and halo.
pub const LOCAL_BYTES_PER_CELL: f64 = 1.2e3;
/// Peak bytes per grain of the whole population that every rank holds at set-up: the seeded random
/// placement builds all grains (and its search grid) on every rank before each keeps its block.
pub const SETUP_BYTES_PER_GRAIN_RANDOM: f64 = 0.3e3;
/// The same for a packing file, which every rank reads (its text and the x y z r table) and of
/// which it keeps its block. The pore assembly has no such part: the merge into pore units is
/// distributed (no rank gathers the cells).
pub const SETUP_BYTES_PER_GRAIN_FILE: f64 = 0.15e3;

/// What the preflight found.
#[derive(Debug, Clone)]
pub struct Preflight {
    /// The packing file, read and checked (file initial state only).
    pub packing: Option<TextPacking>,
    /// Critical step of `dem.critical_step` for the smallest grain \[s\].
    pub critical_dt: f64,
    /// Rayleigh critical step of the smallest grain \[s\].
    pub rayleigh_dt: f64,
    /// The time step \[s\].
    pub dt: f64,
    /// Memory estimate of the busiest rank.
    pub memory: MemoryEstimate,
    /// Accepted but close to a limit (also logged as warnings).
    pub warnings: Vec<String>,
}

/// Peak memory of the busiest rank (rank 0), estimated from the case.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryEstimate {
    pub ranks: usize,
    pub grains: usize,
    /// Expected pore cells (0 without `[pores]`).
    pub cells: f64,
    /// Bytes of rank 0 \[bytes\].
    pub per_rank_bytes: f64,
    /// The part of it that does not shrink with more ranks (the set-up's whole population) \[bytes\].
    pub fixed_bytes: f64,
}

impl MemoryEstimate {
    /// GB (1e9 bytes) of rank 0.
    pub fn per_rank_gb(&self) -> f64 {
        self.per_rank_bytes / 1e9
    }
}

/// The grains the checks see: from the packing file or the random placement's nominal sizes.
struct Population {
    count: usize,
    r_min: f64,
    r_max: f64,
    lo: [f64; 3],
    hi: [f64; 3],
}

fn bad(key: &str, value: impl Value, allowed: String) -> SimError {
    SimError::Case(CaseError::InvalidParameter { key: key.to_string(), value: value.show(), allowed })
}

/// A value in a message: numbers in shortest round-trip form with an exponent when very large or
/// small (`1e-20`), text as it is.
trait Value {
    fn show(&self) -> String;
}
impl Value for f64 {
    fn show(&self) -> String {
        format!("{self:?}")
    }
}
impl Value for String {
    fn show(&self) -> String {
        self.clone()
    }
}
impl Value for std::path::Display<'_> {
    fn show(&self) -> String {
        self.to_string()
    }
}

/// Runs every check of the module doc for a run on `ranks` ranks; `ranks_on_node` (when known)
/// also compares the memory estimate with this node's available memory.
pub fn preflight(case: &Case, ranks: usize, ranks_on_node: Option<usize>) -> Result<Preflight, SimError> {
    let mut warnings = Vec::new();
    let g = &case.grains;
    let (packing, pop) = match &case.protocol.initial {
        InitialSpec::File { path } => {
            let p = read_packing(case, path)?;
            let (lo, hi) = p.bounds.expect("checked by read_packing");
            let r_min = p.radius.iter().copied().fold(f64::INFINITY, f64::min);
            let r_max = p.radius.iter().copied().fold(0.0, f64::max);
            let count = p.pos.len();
            (Some(p), Population { count, r_min, r_max, lo, hi })
        }
        InitialSpec::Random => {
            let b = &case.box_;
            let hi = std::array::from_fn(|a| b.origin[a] + b.size[a]);
            let pop = Population {
                count: g.count,
                r_min: 0.5 * g.diameter * (1.0 - g.diameter_spread),
                r_max: 0.5 * g.diameter * (1.0 + g.diameter_spread),
                lo: b.origin,
                hi,
            };
            (None, pop)
        }
    };

    let critical_dt = timestep::critical(case.dem.critical_step, pop.r_min, g.density, g.young_modulus, g.poisson_ratio);
    let rayleigh_dt = timestep::critical(CriticalStep::Rayleigh, pop.r_min, g.density, g.young_modulus, g.poisson_ratio);
    let dt = case.dem.time_step.unwrap_or(case.dem.time_step_safety * critical_dt);
    let dem_steps = case.run.max_steps > 0;
    if dem_steps {
        check_time_step(case, critical_dt, rayleigh_dt, dt, &mut warnings)?;
        if let Some(t) = case.checkpoint.sim_interval {
            if t < dt {
                return Err(bad(
                    "checkpoint.sim_interval",
                    t,
                    format!("must be >= the time step {dt:e} s (a checkpoint every step at most; use checkpoint.every_steps = 1 for that)"),
                ));
            }
        }
        check_loads(case, &pop)?;
    } else if let (Some(t), Some(f)) = (case.checkpoint.sim_interval, &case.flow) {
        let first = f.dynamic.initial_time_step;
        if f.model == crate::case::FlowModel::Dynamic && t < first {
            return Err(bad("checkpoint.sim_interval", t, format!("must be >= the first flow step flow.dynamic.initial_time_step = {first:e} s")));
        }
    }

    let memory = estimate_memory(case, pop.count, pop.lo, pop.hi, 2.0 * pop.r_max, ranks);
    check_memory(case, &memory, ranks_on_node, &mut warnings)?;
    for w in &warnings {
        tracing::warn!("{w}");
    }
    Ok(Preflight { packing, critical_dt, rayleigh_dt, dt, memory, warnings })
}

/// Reads the packing file of `protocol.initial` and checks that it states its box and that every
/// grain fits in it.
fn read_packing(case: &Case, path: &Path) -> Result<TextPacking, SimError> {
    if !path.is_file() {
        return Err(bad(
            "protocol.initial.path",
            path.display(),
            "must be an existing packing file (x y z r per line, with a `# box x0 y0 z0 x1 y1 z1` line); \
             a relative path is taken relative to the case file"
                .into(),
        ));
    }
    let p = packing_txt::read(path)?;
    let name = path.display().to_string();
    let err = |line: usize, message: String| SimError::Dem(DemError::PackingFile { path: name.clone(), line, message });
    let Some((lo, hi)) = p.bounds else {
        return Err(err(
            p.line.first().copied().unwrap_or(1),
            "the file has no `# box x0 y0 z0 x1 y1 z1` line before its grains: a packing file must state its box \
             (swell-hpc writes one in every packing.txt)"
                .into(),
        ));
    };
    let box_line = p.bounds_line.unwrap_or(1);
    let d_min = 2.0 * p.radius.iter().copied().fold(f64::INFINITY, f64::min);
    let coord = limits::max_coordinate_diameters(case.run.max_steps > 0);
    let reach = coord * d_min;
    let far = lo.iter().chain(&hi).fold(0.0f64, |m, x| m.max(x.abs()));
    if far > reach {
        return Err(err(
            box_line,
            format!(
                "the box reaches {far:e} m from 0; coordinates must stay within {coord:e} smallest diameters = {reach:e} m of 0, \
                 where f64 still resolves the contacts"
            ),
        ));
    }
    let walls = case.box_.walls.as_array();
    let edge = (0..3).map(|a| hi[a] - lo[a]).fold(f64::INFINITY, f64::min);
    for (k, (x, &r)) in p.pos.iter().zip(&p.radius).enumerate() {
        let ln = p.line[k];
        let d = 2.0 * r;
        if !(limits::MIN_DIAMETER..=limits::MAX_DIAMETER).contains(&d) {
            return Err(err(ln, format!("grain diameter {d:e} m outside [{:e}, {:e}] m", limits::MIN_DIAMETER, limits::MAX_DIAMETER)));
        }
        if d >= edge {
            return Err(err(ln, format!("grain of diameter {d:e} m is not smaller than the box (smallest edge {edge:e} m, line {box_line})")));
        }
        for (w, spec) in walls.iter().enumerate() {
            if *spec == WallSpec::Open {
                continue;
            }
            let a = w / 2;
            let inside = if w % 2 == 0 { x[a] - lo[a] } else { hi[a] - x[a] };
            if inside < 0.5 * r {
                return Err(err(
                    ln,
                    format!(
                        "grain at ({:e}, {:e}, {:e}) m of radius {r:e} m {} wall {} of the box [{lo:?}, {hi:?}] (line {box_line}): \
                         a grain may cross a wall by at most half its radius",
                        x.x,
                        x.y,
                        x.z,
                        if inside < 0.0 { "lies outside" } else { "crosses" },
                        WallSet::key(w)
                    ),
                ));
            }
        }
    }
    Ok(p)
}

/// The time step against the Rayleigh critical step.
fn check_time_step(case: &Case, critical_dt: f64, rayleigh_dt: f64, dt: f64, warnings: &mut Vec<String>) -> Result<(), SimError> {
    let ratio = dt / rayleigh_dt;
    let dt_max = MAX_RAYLEIGH_FRACTION * rayleigh_dt;
    let why = format!(
        "the time step {dt:e} s is {ratio:.3} x the Rayleigh critical step {rayleigh_dt:e} s of the smallest grain; \
         above {MAX_RAYLEIGH_FRACTION} x the shipped dry packing diverges (docs/case-reference.md)"
    );
    // With a relative slack of round-off: safety 0.4 of the Rayleigh step itself is allowed.
    if !(ratio <= MAX_RAYLEIGH_FRACTION * (1.0 + 1e-12)) {
        return Err(match case.dem.time_step {
            Some(t) => bad("dem.time_step", t, format!("{why}: a time step <= {dt_max:e} s works")),
            None => bad(
                "dem.time_step_safety",
                case.dem.time_step_safety,
                format!("{why}: with dem.critical_step = {:?}, a safety <= {:.4} works", case.dem.critical_step, dt_max / critical_dt),
            ),
        });
    }
    // Too short: no motion resolved in a sane number of steps (and 0 from a subnormal safety).
    let dt_min = MIN_RAYLEIGH_FRACTION * rayleigh_dt;
    if !(ratio >= MIN_RAYLEIGH_FRACTION) {
        let why = format!(
            "the time step {dt:e} s is {ratio:.3e} x the Rayleigh critical step {rayleigh_dt:e} s: below {MIN_RAYLEIGH_FRACTION} x \
             a contact takes more than a million steps"
        );
        return Err(match case.dem.time_step {
            Some(t) => bad("dem.time_step", t, format!("{why}: a time step >= {dt_min:e} s works")),
            None => bad("dem.time_step_safety", case.dem.time_step_safety, format!("{why}: a safety >= {:.3e} works", dt_min / critical_dt)),
        });
    }
    if ratio > WARN_RAYLEIGH_FRACTION {
        let key = if case.dem.time_step.is_some() { "dem.time_step" } else { "dem.time_step_safety" };
        warnings.push(format!(
            "`{key}`: the time step {dt:e} s is {ratio:.3} x the Rayleigh critical step, close to the measured limit \
             {MAX_RAYLEIGH_FRACTION}; contact durations are resolved to a few per cent only above {WARN_RAYLEIGH_FRACTION}"
        ));
    }
    Ok(())
}

/// Speeds, stresses, weights and free-wall masses against the overlap limit (module doc).
fn check_loads(case: &Case, pop: &Population) -> Result<(), SimError> {
    let g = &case.grains;
    let b = &case.box_;
    let grain = Material { young: g.young_modulus, poisson: g.poisson_ratio, friction: 0.0, density: g.density };
    let wall = Material {
        young: b.wall_young_modulus.unwrap_or(g.young_modulus),
        poisson: b.wall_poisson_ratio.unwrap_or(g.poisson_ratio),
        friction: 0.0,
        density: 0.0,
    };
    // The softer of the grain-grain and grain-wall contacts bounds the overlap of both.
    let e_star = effective_modulus(&grain, &wall).min(effective_modulus(&grain, &grain));
    let eps = MAX_OVERLAP;
    let pi = std::f64::consts::PI;
    let v_max = (4.0 / (5.0 * pi) * eps.powf(2.5) * e_star / g.density).sqrt();
    let g_max = e_star * eps.powf(1.5) / (pi * g.density * pop.r_max);
    let s_max = e_star * eps.powf(1.5) / 3.0;
    let overlap = format!("more would press a grain into a wall by more than {eps} of its radius, beyond Hertz's range");

    if case.protocol.initial == InitialSpec::Random && g.initial_speed > v_max {
        return Err(bad("grains.initial_speed", g.initial_speed, format!("must be <= {v_max:e} m/s ({overlap}, E* = {e_star:e} Pa)")));
    }
    // A servo wall moves in at its largest speed when it has no contact, in a compaction as in plain
    // dynamics.
    let (ProtocolSpec::Compaction { max_wall_speed, .. } | ProtocolSpec::Dynamics { max_wall_speed, .. }) = case.protocol.procedure;
    if max_wall_speed > v_max {
        return Err(bad("protocol.procedure.max_wall_speed", max_wall_speed, format!("must be <= {v_max:e} m/s ({overlap})")));
    }
    let gravity = case.dem.gravity;
    let g_norm = gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
    if g_norm > g_max {
        return Err(bad(
            "dem.gravity",
            format!("{gravity:?}"),
            format!("|g| must be <= {g_max:e} m/s^2: the weight of the largest grain (radius {:e} m) on a wall; {overlap}", pop.r_max),
        ));
    }
    let d_min = 2.0 * pop.r_min;
    for (k, w) in b.walls.as_array().iter().enumerate() {
        let key = format!("box.walls.{}", WallSet::key(k));
        let a = k / 2;
        let area: f64 = (0..3).filter(|&o| o != a).map(|o| pop.hi[o] - pop.lo[o]).product();
        match *w {
            WallSpec::Servo { stress } if stress > s_max => {
                return Err(bad(&format!("{key}.stress"), stress, format!("must be <= {s_max:e} Pa (a contact force stress d^2; {overlap})")));
            }
            WallSpec::Free { mass, load } => {
                let m_min = g.density * area * d_min * pi / 6.0;
                if mass < m_min {
                    return Err(bad(
                        &format!("{key}.mass"),
                        mass,
                        format!(
                            "must be >= {m_min:e} kg, the mass of the layer of smallest grains that can touch the wall \
                             (rho A d_min pi / 6, A = {area:e} m^2): a lighter plate on its contacts oscillates faster than the time step resolves"
                        ),
                    ));
                }
                let push = load.abs() + mass * gravity[a].abs();
                if push / area > s_max {
                    let l_max = (s_max * area - mass * gravity[a].abs()).max(0.0);
                    return Err(bad(
                        &format!("{key}.load"),
                        load,
                        format!(
                            "the load and the plate's weight over the wall's area, {:e} Pa, must be <= {s_max:e} Pa ({overlap}): |load| <= {l_max:e} N works",
                            push / area
                        ),
                    ));
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// The memory estimate of the busiest rank (module doc): the DEM's grains and lists for this
/// rank's slab with its ghosts, the pore cells of its slab with the triangulation halo, and on
/// rank 0 the whole packing's cell records for the merge.
pub fn estimate_memory(case: &Case, grains: usize, lo: [f64; 3], hi: [f64; 3], d_max: f64, ranks: usize) -> MemoryEstimate {
    let n = grains as f64;
    let ranks_f = ranks.max(1) as f64;
    let axis = case.dem.slab_axis.index();
    let length = (hi[axis] - lo[axis]).max(d_max);
    // Share of all grains a rank holds with a halo of `h` on each side of its slab.
    let share = |h: f64| (1.0 / ranks_f + if ranks > 1 { (2.0 * h / length).min(1.0 - 1.0 / ranks_f) } else { 0.0 }).min(1.0);
    let skin = case.dem.skin_fraction * d_max;
    let mut bytes = BASE_BYTES + DEM_BYTES_PER_GRAIN * n * share(d_max + skin);
    let fixed = n * match case.protocol.initial {
        crate::case::InitialSpec::Random => SETUP_BYTES_PER_GRAIN_RANDOM,
        crate::case::InitialSpec::File { .. } => SETUP_BYTES_PER_GRAIN_FILE,
    };
    bytes += fixed;
    let mut cells = 0.0;
    if let Some(p) = &case.pores {
        cells = CELLS_PER_GRAIN * n;
        bytes += LOCAL_BYTES_PER_CELL * cells * share(p.halo_diameters * d_max);
    }
    MemoryEstimate { ranks, grains, cells, per_rank_bytes: bytes, fixed_bytes: fixed }
}

/// `MemAvailable` of `/proc/meminfo` \[bytes\], if readable.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

fn check_memory(case: &Case, m: &MemoryEstimate, ranks_on_node: Option<usize>, warnings: &mut Vec<String>) -> Result<(), SimError> {
    let need = m.per_rank_gb();
    // The fewest ranks for which the estimate fits `limit` GB, if any does.
    let ranks_for = |limit: f64| -> Option<usize> {
        if m.fixed_bytes / 1e9 >= limit {
            return None;
        }
        let mut r = m.ranks.max(1);
        while r < 1 << 20 {
            let e = MemoryEstimate { ranks: r, ..m.clone() };
            let est = estimate_memory_like(&e, m);
            if est / 1e9 <= limit {
                return Some(r);
            }
            r *= 2;
        }
        None
    };
    let advice = |limit: f64| match ranks_for(limit) {
        Some(r) if r > m.ranks => format!("run on at least {r} ranks (on nodes with that much memory per rank)"),
        _ => format!(
            "every rank holds the whole initial population at set-up, {:.2} GB: the packing is too large for this limit",
            m.fixed_bytes / 1e9
        ),
    };
    if let Some(limit) = case.run.max_memory_gb {
        if need > limit {
            return Err(SimError::Memory {
                needed_gb: need,
                ranks: m.ranks,
                grains: m.grains,
                limit: format!("run.max_memory_gb = {limit}"),
                advice: advice(limit),
            });
        }
    }
    if let Some(avail) = available_memory() {
        let shared = ranks_on_node.unwrap_or(1).max(1) as f64;
        let limit = avail / 1e9 / shared;
        if need > limit {
            match ranks_on_node {
                Some(k) => {
                    return Err(SimError::Memory {
                        needed_gb: need,
                        ranks: m.ranks,
                        grains: m.grains,
                        limit: format!("this node's available memory, {:.2} GB (MemAvailable) shared by {k} rank(s)", avail / 1e9),
                        advice: advice(limit),
                    })
                }
                None => warnings.push(format!(
                    "memory: the run needs about {need:.2} GB per rank on {} rank(s), more than this machine's {:.2} GB available",
                    m.ranks,
                    avail / 1e9
                )),
            }
        }
    }
    Ok(())
}

/// Bytes of rank 0 for the population of `base` on `e.ranks` ranks (the slab shares scale as
/// 1/ranks; the halo terms are dropped, so this is a lower bound used only to advise).
fn estimate_memory_like(e: &MemoryEstimate, base: &MemoryEstimate) -> f64 {
    let scale = base.ranks.max(1) as f64 / e.ranks.max(1) as f64;
    BASE_BYTES + (base.per_rank_bytes - BASE_BYTES - base.fixed_bytes) * scale + base.fixed_bytes
}
