//! What the two-phase models share (docs/method.md §9.1-§9.2): the per-unit state as a struct of
//! arrays, the role each wall gives a unit, the unit laws, the initial state, the water
//! bookkeeping and the averaged figures of the time series.
//!
//! **State.** Per unit: water pressure p \[Pa\], saturation s [-], water volume W = s V [m^3] (the
//! conserved quantity: the dynamic model updates it in flux form), and its phase: saturated, with an
//! air-water interface, or drained (air-filled: at the residual floor, its remaining water immobile).
//! The air is at the pressure of its reservoir everywhere (no air flow is solved for).
//!
//! **Roles.** A unit touching a water reservoir is held at the reservoir's pressure and never lets
//! air in (a water-wet membrane); a unit touching an air reservoir can let air in from it when the
//! capillary pressure exceeds its threshold pressure P_thr (the body, not a throat, is then the
//! narrowest passage); a unit of non-positive void volume (a sliver of merged cells) holds no water
//! and takes no part in the flow. A unit touching both a water and an air reservoir is refused.

use super::network::FlowNetwork;
use super::FlowError;
use crate::case::{FlowSection, WallFlow};
use crate::dem::WallMask;
use crate::par::{Comm, ExactSum};
use crate::pore::shape::{interfacial_area, shape, PcS};

/// The phase of a pore unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnitPhase {
    /// Full of water (s = 1), no interface.
    Saturated,
    /// Holds an air-water interface; s follows its pc(s) law.
    Interface,
    /// Air-filled: drained to the residual floor; its water is immobile and it leaves the pressure
    /// system.
    Drained,
}

impl UnitPhase {
    /// Code written to the output (0 saturated, 1 interface, 2 drained).
    pub fn code(self) -> u8 {
        match self {
            UnitPhase::Saturated => 0,
            UnitPhase::Interface => 1,
            UnitPhase::Drained => 2,
        }
    }

    pub fn from_code(c: u8) -> Option<Self> {
        [UnitPhase::Saturated, UnitPhase::Interface, UnitPhase::Drained].get(c as usize).copied()
    }

    /// Whether the unit holds an air-water interface (interface or drained).
    pub fn has_air(self) -> bool {
        self != UnitPhase::Saturated
    }
}

/// What the walls and the geometry make of a unit, fixed between topology builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// An ordinary unit.
    Free,
    /// Held at the water pressure of reservoir wall `w`.
    Reservoir(usize),
    /// Non-positive void volume: no water, no flow.
    Closed,
}

/// Per-unit two-phase state over a rank's units (owned first, then halo), struct of arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UnitState {
    /// Water pressure \[Pa\].
    pub pressure: Vec<f64>,
    /// Saturation [-].
    pub saturation: Vec<f64>,
    /// Water volume s V [m^3].
    pub water: Vec<f64>,
    pub phase: Vec<UnitPhase>,
}

impl UnitState {
    /// Values per unit packed for the halo exchange: p, s, W, phase code.
    pub const PACKED: usize = 4;

    pub fn pack(&self, n: usize) -> Vec<f64> {
        (0..n).flat_map(|i| [self.pressure[i], self.saturation[i], self.water[i], self.phase[i].code() as f64]).collect()
    }

    pub fn unpack_into(&mut self, from: usize, rows: &[f64]) {
        for (k, r) in rows.chunks_exact(Self::PACKED).enumerate() {
            let i = from + k;
            self.pressure[i] = r[0];
            self.saturation[i] = r[1];
            self.water[i] = r[2];
            self.phase[i] = UnitPhase::from_code(r[3] as u8).expect("a phase code");
        }
    }

    /// Copies the owned units' state to the halo copies (collective).
    pub fn refresh_halo(&mut self, net: &FlowNetwork, comm: &Comm) {
        let n = net.n_owned();
        let got = net.halo.exchange(&self.pack(n), Self::PACKED, comm);
        self.unpack_into(n, &got);
    }
}

/// Largest allowed error of the water balance, relative to the initial water, and of the water in
/// the cells against the water in the units, relative to the void volume [-] (docs/method.md §9.7).
/// Both are exact sums of rounded terms: measured at 0 to 2.3e-16 over the test runs, so 1e-9
/// leaves six decades for long runs and still catches a unit's water lost or counted twice.
pub const WATER_TOLERANCE: f64 = 1e-9;

/// The water in the cells, sum of V_void s over `cells` given as (void volume, saturation of its
/// unit) for the cells of this rank's owned units, against the water in those units, sum of
/// `water`; both summed exactly over ranks. Returns the difference relative to the void volume,
/// or [`FlowError::WaterInCells`] beyond [`WATER_TOLERANCE`] (collective).
pub fn water_in_cells(cells: impl IntoIterator<Item = (f64, f64)>, water: &[f64], comm: &Comm) -> Result<f64, FlowError> {
    let mut sums = [ExactSum::new(), ExactSum::new(), ExactSum::new()];
    for (v, s) in cells {
        sums[0].add(s * v);
        sums[2].add(v);
    }
    for &w in water {
        sums[1].add(w);
    }
    comm.sum_exact(&mut sums);
    let (in_cells, in_units, void) = (sums[0].value(), sums[1].value(), sums[2].value());
    let rel = (in_cells - in_units).abs() / void.abs().max(f64::MIN_POSITIVE);
    if rel <= WATER_TOLERANCE {
        return Ok(rel);
    }
    Err(FlowError::WaterInCells { in_cells, in_units, void, rel, tolerance: WATER_TOLERANCE })
}

/// The water balance of a run, in exact sums (docs/method.md §9.7): initial water = water in the
/// pores + water out through the walls + water truncated at a bound (removed minus added) + water
/// absorbed by the grains.
#[derive(Debug, Clone, Default)]
pub struct WaterBook {
    /// Water in the pores at the start [m^3].
    pub initial: f64,
    /// Water that left through each wall (negative: entered) [m^3].
    pub out: [ExactSum; 6],
    /// Water removed at the upper bound s = 1 and added at the residual floor [m^3].
    pub truncated_removed: ExactSum,
    pub truncated_added: ExactSum,
    /// Water absorbed by the grains [m^3] (zero without swelling).
    pub absorbed: ExactSum,
    /// Truncated water by cause, removed minus added [m^3], indexed by [`Truncation`].
    pub by_cause: [ExactSum; Truncation::COUNT],
    /// Largest relative error of the balance so far.
    pub max_error: f64,
}

/// Where water was truncated at a bound (the breakdown of [`WaterBook::by_cause`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Truncation {
    /// A unit near a bound that a step overfilled (or emptied) flipped phase; the step was redone.
    Flip = 0,
    /// A saturated unit kept at s = 1: what the linear solver's residual leaves above or below.
    Saturated = 1,
    /// An interface unit that filled at the end of a step (within the bound tolerance).
    Fill = 2,
    /// A unit at the floor: below s = 0 by a hair, or a drained unit whose grains take more.
    Floor = 3,
    /// A sliver unit (it closes within the step) keeps what fits in its volume.
    Sliver = 4,
    /// A held saturated cluster (no path to air or a reservoir) that its grains' sinks overfill.
    Held = 5,
    /// A closed unit (no void): the water it held, or the sink of its grains.
    Closed = 6,
    /// The remap onto a new triangulation and the settling of phases on new unit volumes.
    Geometry = 7,
}

impl Truncation {
    pub const COUNT: usize = 8;
    /// The names of the causes in code order (the keys of `summary.json`).
    pub const NAMES: [&'static str; Self::COUNT] = ["flip", "saturated", "fill", "floor", "sliver", "held", "closed", "geometry"];
}

impl WaterBook {
    /// Books `excess` [m^3] of water truncated for `cause`: positive when water is removed (a
    /// unit above s = 1), negative when added (below a floor).
    pub fn truncate(&mut self, cause: Truncation, excess: f64) {
        if excess > 0.0 {
            self.truncated_removed.add(excess);
        } else if excess < 0.0 {
            self.truncated_added.add(-excess);
        } else {
            return;
        }
        self.by_cause[cause as usize].add(excess);
    }

    /// [`Self::by_cause`] summed over ranks [m^3] (collective).
    pub fn by_cause_total(&self, comm: &Comm) -> [f64; Truncation::COUNT] {
        let mut s = self.by_cause.clone();
        comm.sum_exact(&mut s);
        std::array::from_fn(|k| s[k].value())
    }

    /// The six wall outflows, summed over ranks [m^3] (collective).
    pub fn out_total(&self, comm: &Comm) -> [f64; 6] {
        let mut s = self.out.clone();
        comm.sum_exact(&mut s);
        std::array::from_fn(|w| s[w].value())
    }

    /// (removed, added, absorbed) summed over ranks [m^3] (collective).
    pub fn other_totals(&self, comm: &Comm) -> [f64; 3] {
        let mut s = [self.truncated_removed.clone(), self.truncated_added.clone(), self.absorbed.clone()];
        comm.sum_exact(&mut s);
        [s[0].value(), s[1].value(), s[2].value()]
    }

    /// The relative balance error for the water now in the pores, `in_pores` [m^3], over ranks;
    /// also updates the largest error (collective).
    pub fn check(&mut self, in_pores: f64, comm: &Comm) -> f64 {
        let mut all: Vec<ExactSum> = self.out.to_vec();
        all.extend([self.truncated_removed.clone(), self.truncated_added.clone(), self.absorbed.clone()]);
        comm.sum_exact(&mut all);
        let mut acc = ExactSum::new();
        acc.add(in_pores);
        for s in &all[..6] {
            acc.merge(s);
        }
        acc.merge(&all[6]);
        acc.add(-all[7].value());
        acc.merge(&all[8]);
        acc.add(-self.initial);
        let err = acc.value().abs() / self.initial.abs().max(f64::MIN_POSITIVE);
        self.max_error = self.max_error.max(err);
        err
    }

    /// [`Self::check`], and [`FlowError::WaterBalance`] with every term of the balance when the
    /// error exceeds [`WATER_TOLERANCE`] (collective).
    pub fn verify(&mut self, in_pores: f64, comm: &Comm) -> Result<f64, FlowError> {
        let err = self.check(in_pores, comm);
        if err <= WATER_TOLERANCE {
            return Ok(err);
        }
        let out = self.out_total(comm);
        let [removed, added, absorbed] = self.other_totals(comm);
        let terms = format!(
            "initial {:.12e} m^3, in the pores {in_pores:.12e} m^3, out through the walls {out:?} m^3, truncated \
             {removed:.6e} m^3 removed and {added:.6e} m^3 added, absorbed {absorbed:.6e} m^3",
            self.initial
        );
        Err(FlowError::WaterBalance { error: err, tolerance: WATER_TOLERANCE, terms })
    }
}

/// The setting shared by the two-phase models on one rank: the network view, the state, each
/// unit's pc(s) law and role, the air pressure and the surface tension.
#[derive(Debug, Clone)]
pub struct TwoPhase {
    pub net: FlowNetwork,
    pub state: UnitState,
    /// pc(s) law of each local unit (`None` for closed units).
    pub law: Vec<Option<PcS>>,
    pub role: Vec<Role>,
    /// Whether each local unit touches an air reservoir.
    pub air_wall: Vec<bool>,
    /// Pressure of the air \[Pa\].
    pub p_air: f64,
    /// Air-water surface tension [N/m].
    pub gamma: f64,
    /// Wall conditions.
    pub walls: [WallFlow; 6],
    /// Units at the air wall that hold air at the start, over all ranks, and the lowest threshold
    /// pressure among the air wall's units \[Pa\] (set by [`TwoPhase::new`]).
    pub initial_entry: (u64, f64),
}

/// Role of a unit touching the walls `m`: the first water reservoir among them, or free. Errors
/// when it also touches an air reservoir.
fn role_of(walls: &[WallFlow; 6], m: WallMask, volume: f64, gid: u64) -> Result<(Role, bool), FlowError> {
    let water = m.iter().find(|&w| matches!(walls[w], WallFlow::Water { .. }));
    let air = m.iter().find(|&w| matches!(walls[w], WallFlow::Air { .. }));
    if let (Some(w), Some(a)) = (water, air) {
        return Err(FlowError::ReservoirsMeet { unit: gid, water: crate::case::WallSet::key(w), air: crate::case::WallSet::key(a) });
    }
    if !(volume > 0.0) {
        return Ok((Role::Closed, false));
    }
    Ok((water.map_or(Role::Free, Role::Reservoir), air.is_some()))
}

impl TwoPhase {
    /// The roles and laws of the units of `net`, and the initial state (docs/method.md §9.2): every
    /// unit saturated at the water pressure p_air - initial_pc (a reservoir unit at its reservoir's
    /// pressure), except that a unit touching the air reservoir whose threshold pressure is below
    /// initial_pc holds an interface at s = S(initial_pc). Fails when no unit touching the air
    /// reservoir can hold an interface at initial_pc, naming the lowest threshold pressure there.
    /// Collective.
    pub fn new(net: FlowNetwork, f: &FlowSection, surface_tension: f64, comm: &Comm) -> Result<Self, FlowError> {
        let mut tp = Self::on_network(net, f.walls.as_array(), surface_tension, comm)?;
        let (net, role, law, air_wall, walls, p_air) = (&tp.net, &tp.role, &tp.law, &tp.air_wall, &tp.walls, tp.p_air);
        let n = net.units.len();
        let pc0 = f.initial_pc;
        let mut st = UnitState { pressure: vec![0.0; n], saturation: vec![0.0; n], water: vec![0.0; n], phase: vec![UnitPhase::Saturated; n] };
        let mut lowest = f64::INFINITY;
        let mut entered = 0u64;
        for i in 0..n {
            let v = net.units[i].volume;
            match role[i] {
                Role::Closed => {
                    st.pressure[i] = p_air - pc0;
                }
                Role::Reservoir(w) => {
                    st.pressure[i] = walls[w].water_pressure(0.0).expect("a water reservoir");
                    st.saturation[i] = 1.0;
                    st.water[i] = v;
                }
                Role::Free => {
                    let law = law[i].expect("a free unit has a law");
                    st.pressure[i] = p_air - pc0;
                    st.saturation[i] = 1.0;
                    st.water[i] = v;
                    if air_wall[i] {
                        lowest = lowest.min(law.p_thr);
                        if law.p_thr < pc0 {
                            let s = law.saturation(pc0);
                            st.saturation[i] = s;
                            st.water[i] = s * v;
                            st.phase[i] = if s < 1.0 { UnitPhase::Interface } else { UnitPhase::Saturated };
                            if i < net.n_owned() && s < 1.0 {
                                entered += 1;
                            }
                        }
                    }
                }
            }
        }
        let mut e = [entered];
        comm.sum_u64_in_place(&mut e);
        let mut lo = [lowest];
        comm.min_in_place(&mut lo);
        tp.state = st;
        tp.initial_entry = (e[0], lo[0]);
        Ok(tp)
    }

    /// [`FlowError::NoAirEntry`] when no unit at the air wall holds air at the start (the initial
    /// pc below every threshold pressure there): a drainage that could never start. A swelling bed
    /// raises the suction itself and does not ask.
    pub fn require_air_entry(&self, initial_pc: f64) -> Result<(), FlowError> {
        match self.initial_entry {
            (0, lowest) => Err(FlowError::NoAirEntry { initial_pc, lowest }),
            _ => Ok(()),
        }
    }

    /// The roles and laws of the units of `net` under the wall conditions `walls`, with an empty
    /// state (the caller sets it). Collective (a unit touching both reservoirs is reported by
    /// every rank).
    pub fn on_network(net: FlowNetwork, walls: [WallFlow; 6], surface_tension: f64, comm: &Comm) -> Result<Self, FlowError> {
        let p_air = walls.iter().find_map(|w| w.air_pressure()).unwrap_or(0.0);
        let n = net.units.len();
        let mut role = Vec::with_capacity(n);
        let mut air_wall = Vec::with_capacity(n);
        let mut bad = u64::MAX;
        let mut first_err = None;
        for u in &net.units {
            match role_of(&walls, u.walls, u.volume, u.gid) {
                Ok((r, a)) => {
                    role.push(r);
                    air_wall.push(a);
                }
                Err(e) => {
                    if u.gid < bad {
                        bad = u.gid;
                        first_err = Some(e);
                    }
                    role.push(Role::Closed);
                    air_wall.push(false);
                }
            }
        }
        let worst = comm.min_u64(bad);
        if worst != u64::MAX {
            // The rank that holds the unit has the message; every rank reports the same unit.
            return Err(first_err.filter(|_| worst == bad).unwrap_or(FlowError::ReservoirsMeet { unit: worst, water: "?", air: "?" }));
        }
        let law: Vec<Option<PcS>> =
            net.units.iter().zip(&role).map(|(u, r)| if *r == Role::Closed { None } else { PcS::new(u.volume, u.n, surface_tension) }).collect();
        Ok(Self { net, state: UnitState::default(), law, role, air_wall, p_air, gamma: surface_tension, walls, initial_entry: (0, f64::INFINITY) })
    }

    /// Water in the owned units, summed exactly over ranks [m^3] (collective).
    pub fn water_in_pores(&self, comm: &Comm) -> f64 {
        let mut s = [ExactSum::new()];
        for &w in &self.state.water[..self.net.n_owned()] {
            s[0].add(w);
        }
        comm.sum_exact(&mut s);
        s[0].value()
    }

    /// The averaged figures of the current state (collective; docs/method.md §11).
    pub fn figures(&self, s_min: f64, comm: &Comm) -> Figures {
        let n = self.net.n_owned();
        let st = &self.state;
        // Exact sums: void, water, sum sVp, interfacial area, sum a p, counts.
        let mut sums = vec![ExactSum::new(); 6];
        let mut counts = [0u64; 3];
        for i in 0..n {
            if self.role[i] == Role::Closed {
                continue;
            }
            let u = &self.net.units[i];
            let (v, w, p) = (u.volume, st.water[i], st.pressure[i]);
            sums[0].add(v);
            sums[1].add(w);
            sums[2].add(w * p);
            if let (UnitPhase::Interface, Some(law)) = (st.phase[i], self.law[i]) {
                let a = interfacial_area(&shape(u.n), v, law.body_radius, st.saturation[i], self.p_air - p, self.gamma, s_min);
                sums[3].add(a);
                sums[4].add(a * p);
            }
            match st.phase[i] {
                UnitPhase::Saturated => counts[0] += 1,
                UnitPhase::Interface => counts[1] += 1,
                UnitPhase::Drained => counts[2] += 1,
            }
        }
        comm.sum_exact(&mut sums);
        comm.sum_u64_in_place(&mut counts);
        let v: Vec<f64> = sums.iter().map(|s| s.value()).collect();
        let p_vol = if v[1] > 0.0 { v[2] / v[1] } else { f64::NAN };
        let p_int = if v[3] > 0.0 { v[4] / v[3] } else { f64::NAN };
        let pc = self.p_air - if v[3] > 0.0 { p_int } else { p_vol };
        Figures {
            void_volume: v[0],
            water_volume: v[1],
            saturation: v[1] / v[0],
            water_pressure_volume_avg: p_vol,
            water_pressure_interface_avg: p_int,
            capillary_pressure: pc,
            interfacial_area: v[3],
            saturated_units: counts[0],
            interface_units: counts[1],
            drained_units: counts[2],
        }
    }
}

/// The averaged figures of a two-phase state.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Figures {
    /// Void volume of the flow units [m^3].
    pub void_volume: f64,
    /// Water in them [m^3].
    pub water_volume: f64,
    /// Global saturation Sw = sum W / sum V [-].
    pub saturation: f64,
    /// Volume-averaged water pressure sum s V p / sum s V \[Pa\].
    pub water_pressure_volume_avg: f64,
    /// Interface-area-averaged water pressure \[Pa\] (NaN without interfaces).
    pub water_pressure_interface_avg: f64,
    /// Capillary pressure p_air - the interface-averaged water pressure (the volume-averaged one
    /// without interfaces) \[Pa\].
    pub capillary_pressure: f64,
    /// Air-water interfacial area [m^2].
    pub interfacial_area: f64,
    pub saturated_units: u64,
    pub interface_units: u64,
    pub drained_units: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closed_water_balance_passes_and_a_lost_drop_fails_with_its_terms() {
        let comm = Comm::local();
        let mut book = WaterBook { initial: 1e-9, ..Default::default() };
        book.out[5].add(2e-10);
        book.truncated_removed.add(1e-12);
        // 1e-9 = 7.99e-10 in the pores + 2e-10 out + 1e-12 removed.
        let err = book.verify(7.99e-10, &comm).unwrap();
        assert!(err < 1e-15, "{err}");
        // A unit's water lost (1e-3 of the initial water): an error naming every term.
        let e = book.verify(7.98e-10, &comm).unwrap_err().to_string();
        assert!(e.contains("water balance is off by 1.000e-3") && e.contains("out through the walls") && e.contains("truncated"), "{e}");
        assert!(book.max_error > 9e-4);
    }

    #[test]
    fn water_in_cells_against_water_in_units() {
        let comm = Comm::local();
        // Two units: (cells 1e-12 and 2e-12 at s = 0.5), (one cell 4e-12 at s = 1).
        let cells = [(1e-12, 0.5), (2e-12, 0.5), (4e-12, 1.0)];
        let rel = water_in_cells(cells, &[1.5e-12, 4e-12], &comm).unwrap();
        assert!(rel < 1e-15, "{rel}");
        // A unit whose water is counted twice.
        let e = water_in_cells(cells, &[3e-12, 4e-12], &comm).unwrap_err().to_string();
        assert!(e.contains("water in the cells") && e.contains("of the void volume"), "{e}");
        // Non-finite water never passes.
        assert!(water_in_cells(cells, &[f64::NAN, 4e-12], &comm).is_err());
    }
}
