//! Dynamic two-phase flow on the pore units by IMPES (docs/method.md §9.3-§9.8; Sweijen et al. 2020,
//! Eqs. 3-11): the water pressure implicitly over all ranks with hypre, the saturation explicitly
//! in flux form, then the events (imbibition completion, drainage to the floor, air entry).
//!
//! **One step**, from t to t + dt, on the state at t:
//! 1. conductances: saturated PFV values, film conductances between two unsaturated units (§9.4),
//!    none to a drained or closed unit;
//! 2. saturated clusters that touch neither a reservoir nor an interface unit (trapped water) are
//!    held: their water cannot move, and they leave the system instead of making it singular;
//! 3. the pressure system: Eq. 9 for interface units (capacitance C = ds/dp at s^n), Eq. 3 for
//!    saturated ones, reservoir units and held clusters at fixed pressure, its residual measured in the unit-diagonal scaling;
//! 4. throat fluxes f = dt k (p_i - p_j): each leaves one unit and enters the other, so the water
//!    W = s V of every unit is updated in flux form and the total is conserved by construction;
//! 5. step control (§9.6): a bound crossed (s below the floor, s above 1) by more than a hair, a
//!    saturation change above its bound, or a pressure that strays too far from the unit's pc(s)
//!    curve rejects the step, which is redone shorter; what an accepted step leaves beyond a bound
//!    is truncated and booked with its sign;
//! 6. events: an interface unit that fills becomes saturated, one that reaches the floor drains; a
//!    saturated unit next to an unsaturated one below its threshold saturation (or next to the air
//!    reservoir) is invaded when p_air - p exceeds the throat's entry pressure (its threshold
//!    pressure for the wall); one layer of invasion per step. Each unit's owner decides, from the
//!    same halo values on every rank.
//!
//! Sources (the volume-change rate of a deforming bed and the water the grains absorb) are inputs
//! of the step; they are zero for a rigid packing.

use super::clusters::clusters;
use super::network::FlowNetwork;
use super::system::{PressureSystem, SystemReport};
use super::two_phase::{Figures, Role, Truncation, TwoPhase, UnitPhase, UnitState, WaterBook};
use super::FlowError;
use crate::case::{DynamicSection, FlowSection, TimeStepRule};
use crate::linalg::LinalgError;
use crate::par::Comm;

/// Film conductance [m^3/(Pa s)] between two unsaturated units (docs/method.md §9.4; the corner-flow
/// conductance of the reference implementation): k = A_w r^2 / (mu L), with the meniscus radius
/// r = 4 gamma / (pc_i + pc_j) at the mean capillary pressure, the wetting area A_w = A_f - pi r^2
/// of the throat's fluid area A_f [m^2] (A_f itself when the air core would not fit), L \[m\] the
/// distance between the two units, mu [Pa s].
pub fn film_conductance(fluid_area: f64, pc_i: f64, pc_j: f64, surface_tension: f64, length: f64, viscosity: f64) -> f64 {
    let pc = 0.5 * (pc_i + pc_j);
    if !(pc > 0.0 && length > 0.0 && fluid_area > 0.0) {
        return 0.0;
    }
    let r = 2.0 * surface_tension / pc;
    let aw = fluid_area - std::f64::consts::PI * r * r;
    let aw = if aw > 0.0 { aw } else { fluid_area };
    aw * r * r / (viscosity * length)
}

/// Saturation [-] on a unit's pc(s) curve extended past s = 1 for the Newton iterates
/// (docs/method.md §9.3): the exact inverse of Eq. 1 for pc >= pc(1), and beyond it the tangent
/// line at s = 1, s = 1 + (ds/dp)(1) (pc(1) - pc). Continuous with a continuous slope, so the
/// iterates do not flip at the kink the cap at s = 1 puts into the curve; a converged state above
/// 1 is a unit that fills.
pub fn extended_saturation(law: &crate::pore::shape::PcS, pc: f64) -> f64 {
    let pc1 = law.pc(1.0);
    if pc >= pc1 {
        law.saturation(pc)
    } else {
        1.0 + law.ds_dp(1.0) * (pc1 - pc)
    }
}

/// ds/dp [1/Pa] of [`extended_saturation`] at capillary pressure pc \[Pa\].
pub fn extended_ds_dp(law: &crate::pore::shape::PcS, pc: f64) -> f64 {
    if pc >= law.pc(1.0) {
        law.ds_dp(law.saturation(pc))
    } else {
        law.ds_dp(1.0)
    }
}

/// What one step reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// The step taken \[s\].
    pub dt: f64,
    /// Steps rejected before it and redone shorter.
    pub rejected: u32,
    /// Events of the step.
    pub invaded: u64,
    pub filled: u64,
    pub drained: u64,
    /// Largest saturation change [-] and pressure mismatch (over P_thr) [-] of the step.
    pub max_ds: f64,
    pub max_mismatch: f64,
    /// Picard iterations (linear solves) of the accepted step.
    pub iterations: u32,
    /// The solve of the accepted step.
    pub solve: Option<SystemReport>,
}

/// Per-unit rates of a step [m^3/s], per local unit (owned, then halo; empty = zero): the rate of
/// change of the void volume, dV/dt, whatever moved it (grain motion or growth), and the rate at
/// which the grains take water out of the unit (Eq. 11's sink). The water balance of a unit over a
/// step is then exact, V1 s1 = V0 s0 - dt (Q + A) with V1 = V0 + dt dV/dt: a saturated unit's row is
/// Eq. 3 with the source -(dV/dt + A), an interface unit's is Eq. 9 with the storage at V1. Where
/// the grains take exactly the water their growth displaces, dV/dt + A is the motion part of the
/// volume change of `pore::rates` (docs/method.md §10.2).
#[derive(Debug, Clone, Default)]
pub struct Sources {
    pub deformation: Vec<f64>,
    pub absorption: Vec<f64>,
}

impl Sources {
    fn get(v: &[f64], i: usize) -> f64 {
        v.get(i).copied().unwrap_or(0.0)
    }
}

/// The dynamic model as it lives across steps on one rank.
#[derive(Debug)]
pub struct DynamicFlow {
    pub tp: TwoPhase,
    pub settings: DynamicSection,
    viscosity: f64,
    system: Option<PressureSystem>,
    solver: crate::linalg::SolverSettings,
    /// Simulated time \[s\] and the next step \[s\].
    pub time: f64,
    pub dt: f64,
    /// Accepted steps, rejected attempts, and the events so far (over all ranks).
    pub steps: u64,
    pub rejected: u64,
    /// Rejected attempts by cause, indexed by [`RejectCause`] code.
    pub rejected_by: [u64; 5],
    pub invasions: u64,
    pub fills: u64,
    pub drains: u64,
    /// Linear solves over all accepted steps.
    pub picard_iterations: u64,
    /// Linear solves that failed and were retried with a shorter step.
    pub failed_solves: u64,
    /// Per owned unit: the water a unit that flipped to full in a rejected attempt still has to
    /// draw from its neighbours [m^3] (its water was set to V at the flip). The redone step takes
    /// it through the pressure equation as a sink of debt / dt, so the flip creates no water;
    /// cleared when a step is accepted (booked as truncation only for a unit the step held fixed).
    fill_debt: Vec<f64>,
    /// Held saturated units (no path to air or a reservoir) whose grains took more water than their
    /// volume gave up: they desaturate (an interface appears) rather than water being created.
    pub desaturated_held: u64,
    /// Over every attempt: linear solves, Krylov iterations, AMG setup and solve seconds, and the
    /// seconds spent building the systems.
    pub solver_totals: SolverTotals,
    pub book: WaterBook,
    /// Threshold pressures at the start (for `freeze_threshold_pressure`).
    frozen: Vec<f64>,
    /// Mean void volume of the units [m^3] (the scale of the saturation-change bound).
    mean_volume: f64,
    /// The pattern of the current pressure matrix.
    pattern: Option<Pattern>,
}

/// Tolerance on a bound [-]: a saturation that an accepted step leaves below the floor or above 1 by
/// at most this much is set to the bound and the difference booked as truncated water; beyond it
/// the step is redone shorter.
const BOUND_TOLERANCE: f64 = 1e-6;

/// Void volume, relative to the mean unit's, at or below which a unit is a sliver for a step (it
/// closes, or nearly: it leaves the pressure system and exchanges no water) [-].
const SLIVER: f64 = 1e-6;

/// Void volume, relative to the mean unit's, below which a unit's crossing of a bound does not
/// shorten the step (it is truncated at the bound instead) [-].
const TINY: f64 = 1e-3;

/// Void volume, relative to the mean unit's, below which a unit also counts as tiny once the step
/// has fallen to [`STIFF_STEPS`] step floors (`flow.dynamic.min_time_step`) [-]: a small unit next
/// to wide throats (soft grains squeeze many into this range) can fill within any step the floor
/// allows, and would stop the run. Its crossing is truncated at the bound instead (booked).
const SMALL: f64 = 1e-2;
const STIFF_STEPS: f64 = 1e4;

/// Distance of a unit's saturation from a bound within which crossing the bound in a step makes the
/// unit fill (or empty) and the step be redone, rather than shortened [-]. The difference to the
/// bound is booked as truncated water.
const FLIP_BAND: f64 = 0.02;

/// Largest growth of the time step from one step to the next.
const MAX_GROWTH: f64 = 2.0;

/// Attempts at one step before the run stops (each at most half the previous step).
const MAX_ATTEMPTS: u32 = 60;

/// Relative residual [-] of a pressure solve that stagnates short of its tolerance (conjugate
/// gradients and then GMRES) at which the Newton iteration takes its iterate and corrects the rest
/// in its next pass ([`crate::flow::system::PressureSystem::inexact`]).
pub const INEXACT_SOLVE: f64 = 1e-6;

impl DynamicFlow {
    /// The initial state on the view `net` (collective).
    pub fn new(net: FlowNetwork, f: &FlowSection, surface_tension: f64, comm: &Comm) -> Result<Self, FlowError> {
        let tp = TwoPhase::new(net, f, surface_tension, comm)?;
        let frozen = tp.law.iter().map(|l| l.map_or(f64::INFINITY, |l| l.p_thr)).collect();
        let mut book = WaterBook::default();
        book.initial = tp.water_in_pores(comm);
        let mean_volume = mean_unit_volume(&tp, comm);
        Ok(Self {
            tp,
            settings: f.dynamic.clone(),
            viscosity: f.viscosity,
            system: None,
            solver: f.solver.clone(),
            time: 0.0,
            dt: f.dynamic.initial_time_step,
            steps: 0,
            rejected: 0,
            rejected_by: [0; 5],
            invasions: 0,
            fills: 0,
            drains: 0,
            picard_iterations: 0,
            failed_solves: 0,
            fill_debt: Vec::new(),
            desaturated_held: 0,
            solver_totals: SolverTotals::default(),
            book,
            frozen,
            mean_volume,
            pattern: None,
        })
    }

    /// Mean void volume of the units [m^3], the scale of the saturation-change bound: a unit's
    /// change of saturation counts as Delta s V / max(V, V_mean).
    pub fn mean_volume(&self) -> f64 {
        self.mean_volume
    }

    /// The pc(s) law of local unit i, with the frozen threshold pressure if asked.
    fn law(&self, i: usize) -> Option<crate::pore::shape::PcS> {
        self.tp.law[i].map(|mut l| {
            if self.settings.freeze_threshold_pressure {
                l.p_thr = self.frozen[i];
            }
            l
        })
    }

    /// Capillary pressure of local unit i from its state \[Pa\].
    fn pc(&self, i: usize) -> f64 {
        self.tp.p_air - self.tp.state.pressure[i]
    }

    /// Conductance of every local throat for the state at the start of the step [m^3/(Pa s)]
    /// (0 towards a drained or closed unit; a film's between two interface units).
    pub fn conductances(&self) -> Vec<f64> {
        let net = &self.tp.net;
        let st = &self.tp.state;
        let mu = self.viscosity;
        net.throats
            .iter()
            .zip(&net.ends)
            .map(|(t, e)| {
                let (a, b) = (e[0], e[1]);
                let closed = |i: usize| self.tp.role[i] == Role::Closed || st.phase[i] == UnitPhase::Drained;
                if closed(a) || closed(b) {
                    return 0.0;
                }
                let k_sat = t.conductance_factor / mu;
                let both_unsat = st.phase[a] == UnitPhase::Interface && st.phase[b] == UnitPhase::Interface;
                if both_unsat && (self.pc(a) > t.entry_pressure || self.pc(b) > t.entry_pressure) {
                    let (pa, pb) = (net.units[a].position, net.units[b].position);
                    let len = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt();
                    let film = film_conductance(t.fluid_area, self.pc(a), self.pc(b), self.tp.gamma, len, mu);
                    // A film carries part of the throat's section: at most the saturated
                    // conductance (two units at one position would otherwise couple without bound).
                    film.min(k_sat).max(self.settings.film_floor * k_sat)
                } else {
                    k_sat
                }
            })
            .collect()
    }

    /// Units of fixed pressure in this step: reservoirs, closed and drained units, and saturated
    /// clusters that touch neither a reservoir nor an interface unit (held). Local, owned and halo
    /// (collective).
    fn fixed_units(&self, k: &[f64], sliver: &[bool], comm: &Comm) -> (Vec<bool>, u64) {
        let net = &self.tp.net;
        let st = &self.tp.state;
        let n = net.n_owned();
        // A sliver that is not drained has a saturated unit's row (it closes, no storage): it
        // belongs to the saturated clusters and anchors none.
        let sat_like = |i: usize| {
            matches!(self.tp.role[i], Role::Reservoir(_))
                || (self.tp.role[i] == Role::Free && (st.phase[i] == UnitPhase::Saturated || (sliver[i] && st.phase[i] == UnitPhase::Interface)))
        };
        let edges = net.edges(|t| k[t] > 0.0 && sat_like(net.ends[t][0]) && sat_like(net.ends[t][1]));
        let mut root = vec![false; n];
        for (i, r) in root.iter_mut().enumerate() {
            *r = matches!(self.tp.role[i], Role::Reservoir(_)) || !sat_like(i);
        }
        for (t, e) in net.ends.iter().enumerate() {
            if k[t] > 0.0 {
                for (x, y) in [(e[0], e[1]), (e[1], e[0])] {
                    if x < n && sat_like(x) && !sat_like(y) && st.phase[y] == UnitPhase::Interface && self.tp.role[y] == Role::Free {
                        root[x] = true;
                    }
                }
            }
        }
        let cl = clusters(net.owned.clone(), &edges, &root, &net.halo, &net.halo_ids, comm);
        let mut fixed: Vec<f64> = (0..n)
            .map(|i| {
                let f = self.tp.role[i] != Role::Free || st.phase[i] == UnitPhase::Drained || (sat_like(i) && !cl.rooted[i]);
                f as u8 as f64
            })
            .collect();
        fixed.resize(net.units.len(), 0.0);
        net.refresh_halo(&mut fixed, 1, comm);
        (fixed.iter().map(|&x| x != 0.0).collect(), cl.floating_units)
    }

    /// Per local unit, whether it is saturated water held in a cluster that touches neither a
    /// reservoir nor an interface unit, in the state at the start of a step (its pressure is the one
    /// it was left with: the flow cannot move its water; collective).
    /// `k`: the throats' conductances of [`Self::conductances`].
    pub fn held_units(&self, k: &[f64], comm: &Comm) -> Vec<bool> {
        let sliver = vec![false; self.tp.net.units.len()];
        let (fixed, _) = self.fixed_units(k, &sliver, comm);
        let st = &self.tp.state;
        fixed.iter().enumerate().map(|(i, &f)| f && self.tp.role[i] == Role::Free && st.phase[i] == UnitPhase::Saturated).collect()
    }

    /// The drag potentials q = L^{-1} s of the owned units \[Pa s/m\] (docs/method.md §12.5), for the
    /// grains' drag estimates of [`crate::flow::forces::row_sum_bounds`]. L is the conductance
    /// matrix (throats `k` of [`Self::conductances`]) of the saturated units the flow moves (those
    /// whose cluster reaches a reservoir or an interface unit), with every other unit's pressure
    /// held: over an instant, an interface unit's pressure is that of its saturation, a
    /// reservoir's its own. `s` \[m^2\] is per owned unit (the sums S_u of its grains' area
    /// vectors); `held` are the units of [`Self::held_units`] (the saturated ones outside L). A unit
    /// outside L gets 0. L is an M-matrix, so L^{-1} >= 0 entrywise: the grains'
    /// drag through the flow, A^T L^{-1} A, has block row sums of at most Σ_u |a_{j,u}| q_u.
    /// One solve of its own per call (a new AMG setup: the result does not depend on earlier
    /// calls, so a restart repeats it; collective).
    pub fn drag_potentials(&self, k: &[f64], held: &[bool], s: &[f64], comm: &Comm) -> Result<Vec<f64>, FlowError> {
        let net = &self.tp.net;
        let st = &self.tp.state;
        let n = net.n_owned();
        // Decided by each unit's owner and shared with the halo, so that both ends of a throat
        // between two ranks agree (the matrix is symmetric).
        let mut moved: Vec<f64> = (0..net.units.len()).map(|i| (i < n && !held[i] && self.tp.role[i] == Role::Free && st.phase[i] == UnitPhase::Saturated) as u8 as f64).collect();
        net.refresh_halo(&mut moved, 1, comm);
        let moved: Vec<bool> = moved.iter().map(|&m| m != 0.0).collect();
        let mut rows = [(0..n).filter(|&i| moved[i]).count() as u64];
        comm.sum_u64_in_place(&mut rows);
        if rows[0] == 0 {
            return Ok(vec![0.0; n]);
        }
        let mut diag = vec![0.0; n];
        for (e, &kv) in net.ends.iter().zip(k) {
            for &i in e {
                if i < n && moved[i] && kv > 0.0 {
                    diag[i] += kv;
                }
            }
        }
        // A unit outside L keeps an identity row (its potential 0).
        let rhs: Vec<f64> = (0..n).map(|i| if moved[i] && diag[i] > 0.0 { s[i] } else { 0.0 }).collect();
        for d in diag.iter_mut().filter(|d| **d <= 0.0) {
            *d = 1.0;
        }
        for i in (0..n).filter(|&i| !moved[i]) {
            diag[i] = 1.0;
        }
        let mut system = PressureSystem::new(net.owned.clone(), &self.solver, comm)?;
        let mut m = system.builder();
        for (e, &kv) in net.ends.iter().zip(k) {
            if kv > 0.0 && moved[e[0]] && moved[e[1]] {
                for (me, other) in [(e[0], e[1]), (e[1], e[0])] {
                    if me < n {
                        m.add(net.gid(me), net.gid(other), -kv)?;
                    }
                }
            }
        }
        for (i, &d) in diag.iter().enumerate() {
            m.add(net.gid(i), net.gid(i), d)?;
        }
        system.set_matrix(m)?;
        system.set_row_weights(diag.iter().map(|d| 1.0 / d.sqrt()).collect());
        let (q, _) = system.solve(&rhs, &vec![0.0; n])?;
        Ok(q.into_iter().zip(&moved).map(|(q, &m)| if m { q.max(0.0) } else { 0.0 }).collect())
    }

    /// The fill debt of owned unit `i` [m^3] ([`Self::fill_debt`]).
    fn debt(&self, i: usize) -> f64 {
        self.fill_debt.get(i).copied().unwrap_or(0.0)
    }

    /// Clears the fill debts, booking as created water (flip truncation) those of the units that
    /// did not draw theirs: the ones `drew` says no for (held fixed in the accepted step), or all.
    fn settle_debts(&mut self, drew: Option<&[bool]>) {
        for (i, d) in std::mem::take(&mut self.fill_debt).into_iter().enumerate() {
            if d != 0.0 && !drew.is_some_and(|f| f[i]) {
                self.book.truncate(Truncation::Flip, -d);
            }
        }
    }

    /// The pressure a fixed unit holds in the step ending at `t1` \[Pa\].
    fn fixed_pressure(&self, i: usize, t1: f64) -> f64 {
        match self.tp.role[i] {
            Role::Reservoir(w) => self.tp.walls[w].water_pressure(t1).expect("a water reservoir"),
            _ => self.tp.state.pressure[i],
        }
    }

    /// One accepted step, redone shorter as often as the step control asks (collective).
    pub fn step(&mut self, src: &Sources, comm: &Comm) -> Result<StepReport, FlowError> {
        let mut rejected = 0u32;
        loop {
            let attempt = match self.attempt(self.dt, src, comm) {
                Ok(a) => a,
                // A linear solve that fails (no convergence, a non-finite iterate, an error hypre
                // raises on a nearly singular system: a cluster of interface units cut off by air,
                // with little storage) is retried with a shorter step, whose larger storage terms
                // make the system better conditioned, and a new AMG setup; only when the step
                // floor is reached does it stop the run.
                Err(FlowError::Linalg(e @ (LinalgError::NoConvergence { .. } | LinalgError::NonFinite { .. } | LinalgError::Hypre { .. }))) => {
                    self.failed_solves += 1;
                    self.settle_debts(None);
                    if self.dt * 0.5 < self.settings.min_time_step {
                        return Err(FlowError::SolveAtFloor { time: self.time, dt: self.dt * 0.5, source: e });
                    }
                    Attempt::Rejected { shorter: 0.5 * self.dt, unit: u64::MAX, cause: RejectCause::Solver }
                }
                Err(e) => {
                    self.settle_debts(None);
                    return Err(e);
                }
            };
            match attempt {
                Attempt::Accepted(mut rep) => {
                    rep.rejected = rejected;
                    self.rejected += rejected as u64;
                    return Ok(rep);
                }
                Attempt::Rejected { shorter, unit, cause } => {
                    // A fill debt gets the redone step: drawn over ever shorter steps its sink
                    // would grow as 1/dt and drive the step to its floor (seen on stiff grains),
                    // so any other rejection books it as the flip's truncation, as before debts.
                    if cause != RejectCause::Flip {
                        self.settle_debts(None);
                    }
                    rejected += 1;
                    self.rejected_by[cause as usize] += 1;
                    self.dt = shorter;
                    if self.dt < self.settings.min_time_step || rejected > MAX_ATTEMPTS {
                        self.settle_debts(None);
                        return Err(FlowError::StepTooShort { dt: self.dt, min: self.settings.min_time_step, unit, time: self.time });
                    }
                }
            }
        }
    }

    /// One attempt at a step of `dt` \[s\] (collective: every rank takes the same decision).
    ///
    /// The pressure equation is solved with the mass-conservative iteration of Celia et al. (1990):
    /// at iterate m the storage of an interface unit is linearised about its saturation s^m on its
    /// own curve, V (s^{m+1} - s^n) / dt = V (s^m - s^n) / dt + C^m V (p^{m+1} - p^m) / dt, with C^m
    /// the tangent of the curve at the iterate. The conductances are those of the state at t, so the
    /// storage is the only nonlinear term and the iteration is Newton's method; it runs on the curve
    /// extended smoothly past s = 1 ([`extended_saturation`]). At convergence every interface unit
    /// sits on its pc(s) curve. One pass (`max_picard_iterations = 1`) is the linearised IMPES of
    /// Eq. 9 as the paper writes it.
    fn attempt(&mut self, dt: f64, src: &Sources, comm: &Comm) -> Result<Attempt, FlowError> {
        let t1 = self.time + dt;
        let zero = |v: &Vec<f64>, i: usize| Sources::get(v, i);
        // Void volume of each local unit at the end of the step [m^3].
        let nl = self.tp.net.units.len();
        let v1: Vec<f64> = (0..nl).map(|i| self.tp.net.units[i].volume + dt * zero(&src.deformation, i)).collect();
        // Slivers: units that (nearly) close within the step. One in the system (not fixed) is
        // closing: its row is that of a saturated unit whose water must fit in V1 at the end,
        // sum k (p_i - p_j) = (W0 - V1) / dt - A, so the water it held is pushed into its
        // neighbours; a fixed one (drained, held) keeps what fits in its volume, the rest truncated.
        let sliver: Vec<bool> = (0..nl).map(|i| self.tp.role[i] == Role::Free && v1[i] <= SLIVER * self.mean_volume).collect();
        let k = self.conductances();
        let (fixed, _held) = self.fixed_units(&k, &sliver, comm);
        let net = &self.tp.net;
        let n = net.n_owned();
        let st = &self.tp.state;
        let v1: Vec<f64> = v1.iter().map(|&v| v.max(0.0)).collect();
        let mut conducts = vec![false; nl];
        for (e, &kv) in net.ends.iter().zip(&k) {
            if kv > 0.0 {
                conducts[e[0]] = true;
                conducts[e[1]] = true;
            }
        }
        // Decided by each unit's owner (who sees all its throats) and shared with the halo.
        let mut closing: Vec<f64> = (0..nl).map(|i| (i < n && sliver[i] && !fixed[i] && conducts[i]) as u8 as f64).collect();
        net.refresh_halo(&mut closing, 1, comm);
        let closing: Vec<bool> = closing.iter().map(|&c| c != 0.0).collect();
        // A sliver that neither is fixed nor conducts has nowhere to put its water: fixed too.
        let fixed: Vec<bool> = (0..nl).map(|i| fixed[i] || (sliver[i] && !closing[i])).collect();
        let pfix: Vec<f64> = (0..nl).map(|i| if fixed[i] { self.fixed_pressure(i, t1) } else { 0.0 }).collect();
        let s_min = self.settings.residual_saturation;
        let p_air = self.tp.p_air;
        let interface = |i: usize| !fixed[i] && !closing[i] && st.phase[i] == UnitPhase::Interface;
        let fill_debt = &self.fill_debt;
        let debt = |i: usize| fill_debt.get(i).copied().unwrap_or(0.0);
        // The iterates: pressure of every local unit, saturation of the owned interface units.
        let mut p_m: Vec<f64> = (0..nl).map(|i| if fixed[i] { pfix[i] } else { st.pressure[i] }).collect();
        let mut s_m: Vec<f64> = st.saturation[..n].to_vec();
        let mut free_rows = [(0..n).filter(|&i| !fixed[i]).count() as u64];
        comm.sum_u64_in_place(&mut free_rows);
        let free_rows = free_rows[0];
        let max_iter = if self.settings.time_step == TimeStepRule::Reference { 1 } else { self.settings.max_picard_iterations };
        let mut iterations = 0u32;
        let mut solve = None;
        let mut converged = false;
        while iterations < max_iter {
            iterations += 1;
            let t_build = std::time::Instant::now();
            // Storage coefficient C V / dt [m^3/(Pa s)] of the owned interface units at the iterate.
            let store: Vec<f64> = (0..n)
                .map(|i| {
                    if !interface(i) {
                        return 0.0;
                    }
                    let law = self.law(i).expect("a free unit has a law");
                    // Newton: the tangent of the (extended) curve at the iterate; the first pass,
                    // at the state of time t, is the linearised IMPES of Eq. 9.
                    let c = extended_ds_dp(&law, p_air - p_m[i]);
                    c * v1[i] / dt
                })
                .collect();
            let mut diag = vec![0.0; nl];
            for (e, &kv) in net.ends.iter().zip(&k) {
                for &i in e {
                    if i < n && !fixed[i] && kv > 0.0 {
                        diag[i] += kv;
                    }
                }
            }
            for i in 0..n {
                diag[i] += store[i];
                if fixed[i] || diag[i] <= 0.0 {
                    diag[i] = 1.0;
                }
            }
            net.refresh_halo(&mut diag, 1, comm);
            let sq: Vec<f64> = diag.iter().map(|d| d.sqrt()).collect();
            let system = match self.system.as_mut() {
                Some(s) => s,
                None => {
                    let mut s = PressureSystem::new(net.owned.clone(), &self.solver, comm)?;
                    // A Newton iteration corrects a linear solve that stagnates short of the
                    // tolerance (both methods tried); a single pass takes it as the step's pressure.
                    s.inexact = if max_iter > 1 { INEXACT_SOLVE.max(self.solver.tolerance) } else { 0.0 };
                    self.system.insert(s)
                }
            };
            // Which couplings the matrix holds: per throat, bit 0 the row of its first unit, bit 1
            // the row of its second (owned, free, to a free neighbour, conducting).
            let active: Vec<u8> = net
                .ends
                .iter()
                .zip(&k)
                .map(|(e, &kv)| {
                    let on = |me: usize, other: usize| kv != 0.0 && me < n && !fixed[me] && !fixed[other];
                    on(e[0], e[1]) as u8 | (on(e[1], e[0]) as u8) << 1
                })
                .collect();
            // Newton form: the system is solved for the update d = p^{m+1} - p^m, its right-hand
            // side the mass residual of the iterate, -V (s^m - s^n)/dt - s^n D - sum k (p^m_i - p^m_j)
            // (Eq. 3 for a saturated unit: -D - sum k (p^m_i - p^m_j)), 0 for fixed units. The
            // solver's relative tolerance then applies to what is still to be corrected, not to
            // the pressure level, which the reservoirs' rows would dominate.
            let mut rhs = vec![0.0; n];
            for (e, &kv) in net.ends.iter().zip(&k) {
                if kv == 0.0 {
                    continue;
                }
                for (me, other) in [(e[0], e[1]), (e[1], e[0])] {
                    if me < n && !fixed[me] {
                        rhs[me] -= kv * (p_m[me] - p_m[other]);
                    }
                }
            }
            for i in 0..n {
                if fixed[i] {
                    rhs[i] = 0.0;
                } else {
                    let (d, a) = (zero(&src.deformation, i), zero(&src.absorption, i));
                    if interface(i) {
                        rhs[i] += -(v1[i] * s_m[i] - st.water[i]) / dt - a;
                    } else if closing[i] {
                        rhs[i] += -(v1[i] - st.water[i]) / dt - a - debt(i) / dt;
                    } else {
                        rhs[i] += -d - a - debt(i) / dt;
                    }
                }
            }
            // The matrix unscaled (its AMG keeps the zero row sums), the residual measured in the
            // unit-diagonal scaling (PressureSystem::set_row_weights).
            system.set_row_weights(sq[..n].iter().map(|q| 1.0 / q).collect());
            let off = |e: &[usize; 2], kv: f64, dir: usize| {
                let (me, other) = if dir == 0 { (e[0], e[1]) } else { (e[1], e[0]) };
                (me, other, -kv)
            };
            // The values in place when every rank keeps its pattern; else a new matrix and pattern.
            let same = self.pattern.as_ref().is_some_and(|p| p.active == active) && system.matrix().is_some();
            if comm.min_u64(same as u64) == 1 {
                let pat = self.pattern.as_ref().expect("checked");
                let mut vals = vec![0.0; pat.nnz];
                for (t, (e, &kv)) in net.ends.iter().zip(&k).enumerate() {
                    for dir in 0..2 {
                        if active[t] & (1 << dir) != 0 {
                            vals[pat.off[t][dir]] += off(e, kv, dir).2;
                        }
                    }
                }
                for (i, &d) in pat.diag.iter().enumerate() {
                    vals[d] += diag[i];
                }
                system.update_values(&vals)?;
            } else {
                let mut m = system.builder();
                for (t, (e, &kv)) in net.ends.iter().zip(&k).enumerate() {
                    for dir in 0..2 {
                        if active[t] & (1 << dir) != 0 {
                            let (me, other, v) = off(e, kv, dir);
                            m.add(net.gid(me), net.gid(other), v)?;
                        }
                    }
                }
                for i in 0..n {
                    let g = net.gid(i);
                    m.add(g, g, diag[i])?;
                }
                system.set_matrix(m)?;
                let mat = system.matrix().expect("just set");
                let pos = |me: usize, other: usize| mat.position(net.gid(me), net.gid(other)).unwrap_or(usize::MAX);
                let offs = net.ends.iter().map(|e| [pos(e[0], e[1]), pos(e[1], e[0])]).collect();
                let diag_pos = (0..n).map(|i| pos(i, i)).collect();
                self.pattern = Some(Pattern { active, off: offs, diag: diag_pos, nnz: mat.local_nnz() });
            }
            let x0 = vec![0.0; n];
            let built = t_build.elapsed().as_secs_f64();
            // With every unit fixed (all drained, closed or held), nothing is unknown: no solve
            // (an AMG setup on the identity fails).
            let y = if free_rows == 0 {
                x0
            } else {
                let (y, rep) = system.solve(&rhs, &x0)?;
                let tot = &mut self.solver_totals;
                tot.solves += 1;
                tot.iterations += rep.solve.iterations as u64;
                tot.setups += (!rep.solve.setup_reused) as u64;
                tot.gmres_fallbacks += rep.fallback as u64;
                tot.inexact_solves += rep.inexact as u64;
                tot.setup_s += rep.solve.setup_time_s;
                tot.solve_s += rep.solve.solve_time_s;
                tot.build_s += built;
                solve = Some(rep);
                y
            };
            let mut p_next: Vec<f64> = (0..nl)
                .map(|i| {
                    if i < n {
                        if fixed[i] {
                            pfix[i]
                        } else {
                            p_m[i] + y[i]
                        }
                    } else {
                        0.0
                    }
                })
                .collect();
            net.refresh_halo(&mut p_next, 1, comm);
            // The new saturations on the curves, and the mass residual: how far the water the
            // fluxes leave in each interface unit is from the water its curve holds at the new
            // pressure.
            let (w_flux, _) = self.water_after(&p_next, &k, dt, src);
            let mut resid = 0.0f64;
            for i in 0..n {
                if interface(i) {
                    let law = self.law(i).expect("a free unit has a law");
                    let s_next = extended_saturation(&law, p_air - p_next[i]);
                    // The residual in saturation, or the pressure change that would close it, over
                    // P_thr, whichever is smaller: where a curve is flat (many throats, pc close to
                    // P_thr over most of s) a tiny pressure change moves much water, and the
                    // residual is closed in pressure.
                    let ds = (w_flux[i] / v1[i] - s_next).abs();
                    let dp = ds / (extended_ds_dp(&law, p_air - p_next[i]) * law.p_thr).max(1e-300);
                    resid = resid.max(ds.min(dp));
                    s_m[i] = s_next;
                }
            }
            p_m = p_next;
            let mut red = [resid];
            comm.max_in_place(&mut red);
            if red[0] <= self.settings.picard_tolerance {
                converged = true;
                break;
            }
        }
        let p_new = p_m;
        if !converged && max_iter > 1 {
            return Ok(Attempt::Rejected { shorter: 0.5 * dt, unit: u64::MAX, cause: RejectCause::Newton });
        }
        let (w_new, out) = self.water_after(&p_new, &k, dt, src);
        // Step control on the owned units, reduced over ranks: the change of water over
        // max(V, V_mean) (a sliver unit may swing its whole range in one step, the implicit
        // pressure keeps it stable; the bound is on the water moved), and the bounds s in [0, 1].
        // A converged Picard step may leave a unit beyond a bound by up to its tolerance (the
        // water the fluxes bring to a unit its curve calls full); a single pass by a hair.
        let bound_tol = if max_iter > 1 { self.settings.picard_tolerance.max(BOUND_TOLERANCE) } else { BOUND_TOLERANCE };
        let mut max_ds = 0.0f64;
        let mut shorter = f64::INFINITY;
        let mut worst_unit = u64::MAX;
        let mut flips: Vec<usize> = Vec::new();
        for i in 0..n {
            if !interface(i) {
                continue;
            }
            let v = v1[i];
            let s0 = st.saturation[i];
            let s1 = w_new[i] / v;
            let ds = (s1 - s0).abs() * v / v.max(self.mean_volume);
            max_ds = max_ds.max(ds);
            // A unit far smaller than the mean (merged slivers next to wide throats) may swing past
            // a bound within any step the others allow: it fills or empties, the excess truncated.
            let tiny = v < TINY * self.mean_volume || (v < SMALL * self.mean_volume && dt < STIFF_STEPS * self.settings.min_time_step);
            let crossed = if tiny {
                None
            } else if s1 < -bound_tol {
                Some((0.0, 1.0))
            } else if s1 > 1.0 + bound_tol {
                Some((1.0, -1.0))
            } else {
                None
            };
            if let Some((b, dir)) = crossed {
                // Near the bound (within the flip band), the unit fills or empties and the step is
                // redone with it in its new phase: the implicit pressure of a unit at a flat part of
                // its curve cannot stop an inflow that overfills it, whatever the step.
                if (s0 - b).abs() <= bound_tol.max(FLIP_BAND) {
                    // Already at the bound: the unit fills (or empties) and the step is redone
                    // with it in its new phase.
                    flips.push(i);
                } else {
                    // Aim inside the bound by half the tolerance.
                    let aim = b + dir * 0.5 * bound_tol;
                    let frac = ((aim - s0) / (s1 - s0)).clamp(1e-3, 0.9);
                    let cand = dt * frac;
                    if cand < shorter {
                        shorter = cand;
                        worst_unit = net.gid(i);
                    }
                }
            }
        }
        if comm.max_u64(!flips.is_empty() as u64) == 1 {
            let st = &mut self.tp.state;
            for &i in &flips {
                let v = self.tp.net.units[i].volume;
                // At s = 1 it is full: saturated; at s = 0 it is empty: drained with no water.
                let full = st.saturation[i] > 0.5;
                let w = if full { v } else { 0.0 };
                if full {
                    // What it lacked comes from its neighbours in the redone step.
                    if self.fill_debt.len() < n {
                        self.fill_debt.resize(n, 0.0);
                    }
                    self.fill_debt[i] += w - st.water[i];
                } else {
                    self.book.truncate(Truncation::Flip, st.water[i] - w);
                }
                st.water[i] = w;
                st.saturation[i] = w / v;
                st.phase[i] = if full { UnitPhase::Saturated } else { UnitPhase::Drained };
            }
            self.tp.state.refresh_halo(&self.tp.net, comm);
            return Ok(Attempt::Rejected { shorter: dt, unit: u64::MAX, cause: RejectCause::Flip });
        }
        let local_shorter = shorter;
        let mut red = [max_ds, -shorter];
        comm.max_in_place(&mut red);
        let (max_ds, shorter) = (red[0], -red[1]);
        let worst_unit = comm.min_u64(if shorter.is_finite() && local_shorter == shorter { worst_unit } else { u64::MAX });
        let accuracy = self.settings.time_step == TimeStepRule::Accuracy;
        let ds_max = self.settings.max_saturation_change;
        if shorter.is_finite() {
            return Ok(Attempt::Rejected { shorter, unit: worst_unit, cause: RejectCause::Bound });
        }
        if accuracy && max_ds > 2.0 * ds_max {
            return Ok(Attempt::Rejected { shorter: dt * (0.9 * ds_max / max_ds).clamp(0.05, 0.5), unit: u64::MAX, cause: RejectCause::Accuracy });
        }
        // Accepted: commit. A unit in the system drew its fill debt through the fluxes (w_new).
        if !self.fill_debt.is_empty() {
            let drew: Vec<bool> = (0..n).map(|i| !fixed[i]).collect();
            self.settle_debts(Some(&drew));
        }
        let laws: Vec<Option<crate::pore::shape::PcS>> = (0..n).map(|i| self.law(i)).collect();
        let st = &mut self.tp.state;
        for w in 0..6 {
            self.book.out[w].add(out[w]);
        }
        for i in 0..n {
            let a = dt * zero(&src.absorption, i);
            match self.tp.role[i] {
                Role::Free => self.book.absorbed.add(a),
                // A closed unit holds no water to give: what its grains take is booked as
                // truncated (added) water (a sink lands there only through a remap).
                Role::Closed if a != 0.0 => {
                    self.book.absorbed.add(a);
                    self.book.truncate(Truncation::Closed, -a);
                }
                _ => {}
            }
        }
        let mut events = [0u64; 4];
        for i in 0..n {
            match self.tp.role[i] {
                Role::Closed => continue,
                Role::Reservoir(w) => {
                    // Kept full by its reservoir: the water its change of volume and its grains'
                    // sink ask for comes in through the wall.
                    st.pressure[i] = p_new[i];
                    let a = dt * zero(&src.absorption, i);
                    self.book.out[w].add(-(v1[i] - st.water[i] + a));
                    self.book.absorbed.add(a);
                    st.water[i] = v1[i];
                    st.saturation[i] = 1.0;
                    st.phase[i] = UnitPhase::Saturated;
                    continue;
                }
                Role::Free => {}
            }
            let v = v1[i];
            if sliver[i] {
                // A closing unit ends full at V1 (to the solver's residual); a fixed one keeps what fits.
                let w0 = if closing[i] { w_new[i] } else { st.water[i] - dt * zero(&src.absorption, i) };
                if closing[i] {
                    st.pressure[i] = p_new[i];
                }
                let w = if closing[i] { v } else { w0.clamp(0.0, v) };
                self.book.truncate(Truncation::Sliver, w0 - w);
                st.water[i] = w;
                st.saturation[i] = if v > 0.0 { w / v } else { 0.0 };
                if closing[i] && v > 0.0 {
                    st.phase[i] = UnitPhase::Saturated;
                } else if st.saturation[i] <= s_min {
                    st.phase[i] = UnitPhase::Drained;
                } else if st.phase[i] == UnitPhase::Saturated && w < v {
                    st.phase[i] = UnitPhase::Interface;
                }
                continue;
            }
            if fixed[i] && st.phase[i] != UnitPhase::Interface {
                // Drained units keep their (immobile) water in their new volume.
                if st.phase[i] == UnitPhase::Drained {
                    // Its grains may still take a sink given before it drained (within an interval).
                    let w1 = st.water[i] - dt * zero(&src.absorption, i);
                    let w = w1.max(0.0);
                    self.book.truncate(Truncation::Floor, w1 - w);
                    st.water[i] = w;
                    st.saturation[i] = if v > 0.0 { w / v } else { 0.0 };
                    continue;
                }
                // A held saturated unit exchanges no water; its grains take theirs. More water
                // than the volume gives up opens an interface (no water is created); less is
                // truncated at s = 1.
                let w1 = st.water[i] - dt * zero(&src.absorption, i);
                if w1 >= v {
                    self.book.truncate(Truncation::Held, w1 - v);
                    st.water[i] = v;
                    st.saturation[i] = 1.0;
                } else {
                    let w = w1.max(0.0);
                    self.book.truncate(Truncation::Held, w1 - w);
                    st.water[i] = w;
                    st.saturation[i] = w / v;
                    st.phase[i] = if w / v <= s_min { UnitPhase::Drained } else { UnitPhase::Interface };
                    events[3] += 1;
                }
                continue;
            }
            st.pressure[i] = p_new[i];
            let w1 = w_new[i];
            match st.phase[i] {
                UnitPhase::Saturated => {
                    // Saturated: s stays 1; the solver's residual leaves a hair above or below.
                    self.book.truncate(Truncation::Saturated, w1 - v);
                    st.water[i] = v;
                    st.saturation[i] = 1.0;
                }
                UnitPhase::Interface => {
                    let s1 = w1 / v;
                    // Full on its curve (or beyond, within the bound tolerance), or filling and
                    // within the tolerance of full (where a step shortened to stop it inside the
                    // bound leaves it; left open, the next step would overfill it and be redone):
                    // saturated again.
                    let filling = s1 > st.saturation[i];
                    let full = laws[i].is_some_and(|l| s1 >= 1.0 || (s1 > 1.0 - bound_tol && (filling || p_air - p_new[i] <= l.pc(1.0))));
                    if full {
                        self.book.truncate(Truncation::Fill, w1 - v);
                        st.water[i] = v;
                        st.saturation[i] = 1.0;
                        st.phase[i] = UnitPhase::Saturated;
                        events[1] += 1;
                    } else if s1 <= s_min {
                        // Drained: the remaining water stays in the unit, immobile; below 0 (within
                        // the bound tolerance) it is truncated to 0.
                        let w = w1.max(0.0);
                        self.book.truncate(Truncation::Floor, w1 - w);
                        st.water[i] = w;
                        st.saturation[i] = w / v;
                        st.phase[i] = UnitPhase::Drained;
                        events[2] += 1;
                    } else {
                        st.water[i] = w1;
                        st.saturation[i] = s1;
                    }
                }
                UnitPhase::Drained => {}
            }
        }
        // The units take their volumes at the end of the step.
        for (u, &v) in self.tp.net.units.iter_mut().zip(&v1) {
            u.volume = v;
        }
        let net = &self.tp.net;
        self.tp.state.refresh_halo(net, comm);
        let invaded = self.invade(&p_new, comm);
        events[0] = invaded;
        // Interface pressures back on their curves (at the new saturation; the legacy lag keeps the
        // pressure of the saturation at the start of the step).
        let lag = self.settings.legacy_pc_lag;
        let mut mismatch = 0.0f64;
        for i in 0..n {
            if self.tp.role[i] != Role::Free || self.tp.state.phase[i] != UnitPhase::Interface {
                continue;
            }
            let law = self.law(i).expect("a free unit has a law");
            let s_new = self.tp.state.saturation[i];
            let s = if lag { s_m.get(i).copied().unwrap_or(s_new) } else { s_new }.max(s_min);
            let p_curve = self.tp.p_air - law.pc(s);
            mismatch = mismatch.max((self.tp.state.pressure[i] - p_curve).abs() / law.p_thr);
            self.tp.state.pressure[i] = p_curve;
        }
        let mut red = [mismatch];
        comm.max_in_place(&mut red);
        let mismatch = red[0];
        self.tp.state.refresh_halo(&self.tp.net, comm);
        comm.sum_u64_in_place(&mut events);
        self.invasions += events[0];
        self.fills += events[1];
        self.drains += events[2];
        self.desaturated_held += events[3];
        self.time = t1;
        self.steps += 1;
        self.picard_iterations += iterations as u64;
        // The next step.
        self.dt = match self.settings.time_step {
            TimeStepRule::Accuracy => {
                let by_iter = if iterations * 2 > self.settings.max_picard_iterations { 0.7 } else { MAX_GROWTH };
                let grow = (0.9 * ds_max / max_ds.max(1e-300)).min(by_iter).min(MAX_GROWTH);
                (dt * grow).clamp(self.settings.min_time_step, self.settings.max_time_step)
            }
            TimeStepRule::Reference => self.reference_step(&p_new, &k, comm).unwrap_or(dt).min(self.settings.max_time_step),
        };
        Ok(Attempt::Accepted(StepReport {
            dt,
            rejected: 0,
            invaded: events[0],
            filled: events[1],
            drained: events[2],
            max_ds,
            max_mismatch: mismatch,
            iterations,
            solve,
        }))
    }

    /// The water of every owned unit after a step of `dt` at pressures `p`, in flux form (each
    /// throat's flux leaves one unit and enters the other; reservoir units keep theirs, the
    /// difference goes through their wall), and the water out through each wall from the throats
    /// this rank counts (lower unit owned).
    fn water_after(&self, p: &[f64], k: &[f64], dt: f64, src: &Sources) -> (Vec<f64>, [f64; 6]) {
        let net = &self.tp.net;
        let n = net.n_owned();
        let mut w: Vec<f64> = self.tp.state.water[..n].to_vec();
        let mut out = [0.0f64; 6];
        let free = |i: usize| !matches!(self.tp.role[i], Role::Reservoir(_));
        for (t, (e, &kv)) in net.ends.iter().zip(k).enumerate() {
            if kv == 0.0 {
                continue;
            }
            let (a, b) = (e[0], e[1]);
            let f = dt * kv * (p[a] - p[b]);
            if a < n && free(a) {
                w[a] -= f;
            }
            if b < n && free(b) {
                w[b] += f;
            }
            if t < net.owned_throats {
                if let Role::Reservoir(wl) = self.tp.role[a] {
                    out[wl] -= f;
                }
                if let Role::Reservoir(wl) = self.tp.role[b] {
                    out[wl] += f;
                }
            }
        }
        for (i, wi) in w.iter_mut().enumerate() {
            if self.tp.role[i] == Role::Free {
                *wi -= dt * src.absorption.get(i).copied().unwrap_or(0.0) + self.debt(i);
            }
        }
        (w, out)
    }

    /// Whether local unit `j` is one that air can enter: owned (`j < n_owned`), free and saturated.
    fn invadable(&self, j: usize, n_owned: usize) -> bool {
        j < n_owned && self.tp.role[j] == Role::Free && self.tp.state.phase[j] == UnitPhase::Saturated
    }

    /// Per owned unit, the capillary pressure p_air - p \[Pa\] above which air enters it
    /// (docs/method.md §9.5): for a saturated free unit next to an invader (an interface unit below
    /// its threshold saturation, or a drained unit), the lowest entry pressure of the throats to
    /// them (raised by `entry_margin`), for one touching the air reservoir its threshold pressure,
    /// each at least pc(1) of its own curve; infinite for any other unit. Its menisci hold the
    /// water's suction up to there.
    pub fn air_entry_thresholds(&self) -> Vec<f64> {
        let net = &self.tp.net;
        let n = net.n_owned();
        let st = &self.tp.state;
        let invader = |i: usize| match st.phase[i] {
            UnitPhase::Drained => true,
            UnitPhase::Interface => self.law(i).is_some_and(|l| st.saturation[i] < l.s_thr),
            UnitPhase::Saturated => false,
        };
        let candidate = |j: usize| self.invadable(j, n);
        let margin = self.settings.entry_margin;
        // The lowest capillary pressure at which unit j holds air, pc_j(1) of its curve: air that
        // passes a throat at a lower pc finds the unit's meniscus unstable (its curve calls it
        // full), and the unit would fill again at once and be invaded again the next step.
        let holds_air = |j: usize| self.law(j).map_or(f64::INFINITY, |l| l.pc(1.0));
        let mut thr = vec![f64::INFINITY; n];
        for j in 0..n {
            if candidate(j) && self.tp.air_wall[j] {
                let pthr = self.law(j).map_or(f64::INFINITY, |l| l.p_thr);
                thr[j] = (pthr * (1.0 + margin)).max(holds_air(j));
            }
        }
        for (t, e) in net.throats.iter().zip(&net.ends) {
            for (i, j) in [(e[0], e[1]), (e[1], e[0])] {
                if candidate(j) && invader(i) {
                    thr[j] = thr[j].min((t.entry_pressure * (1.0 + margin)).max(holds_air(j)));
                }
            }
        }
        thr
    }

    /// Air entry after a step (docs/method.md §9.5): every owned saturated free unit next to an
    /// invader (an interface unit below its threshold saturation, or a drained unit) whose capillary
    /// pressure p_air - p exceeds the throat's entry pressure, or touching the air reservoir with a
    /// capillary pressure above its threshold pressure, gets an interface at s = 1 (its water stays;
    /// its pressure is then set from its curve). Decided on the pressures `p` of the step and the
    /// phases before the invasion, so one layer per step. Returns the owned units invaded.
    fn invade(&mut self, p: &[f64], _comm: &Comm) -> u64 {
        let n = self.tp.net.n_owned();
        let thr = self.air_entry_thresholds();
        let mut hit: Vec<bool> = (0..n).map(|j| self.tp.p_air - p[j] > thr[j]).collect();
        if self.settings.invade_neighbours_of_drained {
            for e in &self.tp.net.ends {
                for (i, j) in [(e[0], e[1]), (e[1], e[0])] {
                    if self.invadable(j, n) && self.tp.state.phase[i] == UnitPhase::Drained {
                        hit[j] = true;
                    }
                }
            }
        }
        let st = &mut self.tp.state;
        let mut count = 0;
        for j in 0..n {
            if hit[j] {
                st.phase[j] = UnitPhase::Interface;
                count += 1;
            }
        }
        count
    }

    /// The reference code's next step (docs/method.md §9.6): the shortest time for an interface
    /// unit to reach its threshold saturation, to empty or to fill at its current net flux (only
    /// positive candidates), over all ranks; `None` when no unit changes.
    fn reference_step(&self, p: &[f64], k: &[f64], comm: &Comm) -> Option<f64> {
        let net = &self.tp.net;
        let n = net.n_owned();
        let st = &self.tp.state;
        let mut q = vec![0.0; n];
        for (e, &kv) in net.ends.iter().zip(k) {
            let f = kv * (p[e[0]] - p[e[1]]);
            if e[0] < n {
                q[e[0]] += f;
            }
            if e[1] < n {
                q[e[1]] -= f;
            }
        }
        let mut best = f64::INFINITY;
        for i in 0..n {
            if self.tp.role[i] != Role::Free || st.phase[i] != UnitPhase::Interface || q[i] == 0.0 {
                continue;
            }
            let (v, s) = (net.units[i].volume, st.saturation[i]);
            let s_thr = self.law(i).map_or(0.0, |l| l.s_thr);
            let mut cands = Vec::with_capacity(3);
            if (s_thr - s).abs() > 1e-6 {
                cands.push((s - s_thr) * v / q[i]);
            }
            if q[i] > 0.0 && s > 1e-6 {
                cands.push(s * v / q[i]);
            }
            if q[i] < 0.0 && 1.0 - s > 1e-6 {
                cands.push((1.0 - s) * v / -q[i]);
            }
            for c in cands {
                if c > 0.0 {
                    best = best.min(c);
                }
            }
        }
        let mut b = [best];
        comm.min_in_place(&mut b);
        b[0].is_finite().then_some(b[0])
    }

    /// Puts the flow on new geometry: the network `net` of the kept topology after a geometry update
    /// (the same units and throats, `rebuilt = false`) or of a new topology (`rebuilt = true`, the
    /// pressure system and its pattern start afresh), with the state `state` on its units. The
    /// laws follow the new volumes (P_thr = 2 gamma / r_b, unless frozen at the start); a free unit
    /// whose volume closed gives its water up as truncated (collective).
    pub fn set_network(&mut self, net: FlowNetwork, mut state: UnitState, rebuilt: bool, comm: &Comm) -> Result<(), FlowError> {
        let tp = TwoPhase::on_network(net, self.tp.walls.clone(), self.tp.gamma, comm)?;
        let n = tp.net.n_owned();
        for i in 0..tp.net.units.len() {
            if tp.role[i] == Role::Closed && !state.pressure[i].is_finite() {
                state.pressure[i] = tp.p_air;
            }
            if tp.role[i] == Role::Closed && state.water[i] != 0.0 {
                if i < n {
                    self.book.truncate(Truncation::Closed, state.water[i]);
                }
                state.water[i] = 0.0;
                state.saturation[i] = 0.0;
                state.phase[i] = UnitPhase::Drained;
            }
        }
        if rebuilt {
            self.system = None;
            self.pattern = None;
            self.frozen = tp.law.iter().map(|l| l.map_or(f64::INFINITY, |l| l.p_thr)).collect();
        }
        self.mean_volume = mean_unit_volume(&tp, comm);
        self.tp = tp;
        self.tp.state = state;
        Ok(())
    }

    /// [`FlowError::NonFinite`] for the owned unit of smallest id (closed units aside: they hold
    /// nothing) whose pressure, saturation or water is not finite (collective: every rank returns
    /// the same).
    pub fn check_finite(&self, comm: &Comm) -> Result<(), FlowError> {
        const FIELDS: [&str; 3] = ["pressure", "saturation", "water"];
        let (net, st) = (&self.tp.net, &self.tp.state);
        // (unit id, field index) of the first non-finite field of this rank's smallest such unit.
        let mut first = (u64::MAX, u64::MAX);
        for i in (0..net.n_owned()).filter(|&i| self.tp.role[i] != Role::Closed) {
            let field = [st.pressure[i], st.saturation[i], st.water[i]].iter().position(|v| !v.is_finite());
            if let (Some(k), true) = (field, net.gid(i) < first.0) {
                first = (net.gid(i), k as u64);
            }
        }
        let unit = comm.min_u64(first.0);
        if unit == u64::MAX {
            return Ok(());
        }
        // The owner of that unit names the field; the others learn it through the reduction.
        let k = comm.min_u64(if first.0 == unit { first.1 } else { u64::MAX });
        Err(FlowError::NonFinite { unit, what: FIELDS[k as usize], time: self.time })
    }

    /// Takes the clock, the step control, the counters and the water book of `o` (the run's flow,
    /// when this one is its copy on other units).
    pub fn copy_counters(&mut self, o: &DynamicFlow) {
        self.time = o.time;
        self.dt = o.dt;
        self.steps = o.steps;
        self.rejected = o.rejected;
        self.rejected_by = o.rejected_by;
        self.invasions = o.invasions;
        self.fills = o.fills;
        self.drains = o.drains;
        self.picard_iterations = o.picard_iterations;
        self.failed_solves = o.failed_solves;
        self.desaturated_held = o.desaturated_held;
        self.book = o.book.clone();
    }

    /// The pressure a unit's state puts on its curve, for a unit with an interface \[Pa\].
    pub fn curve_pressure(&self, i: usize, s: f64) -> Option<f64> {
        self.law(i).map(|l| self.tp.p_air - l.pc(s.max(self.settings.residual_saturation)))
    }

    /// Drops the AMG setup the solves share, so that the next solve builds a new one. Done at
    /// every checkpoint: a run restarted there starts with a new setup too, and continues bit for
    /// bit (the setup a solve uses changes its result at the solver's tolerance).
    pub fn drop_solver_setup(&mut self) {
        if let Some(s) = self.system.as_mut() {
            s.reset_setup();
        }
    }

    /// The averaged figures of the current state (collective).
    pub fn figures(&self, comm: &Comm) -> Figures {
        self.tp.figures(self.settings.residual_saturation, comm)
    }

    /// Checks the water balance now and returns its relative error (collective).
    pub fn check_balance(&mut self, comm: &Comm) -> f64 {
        let w = self.tp.water_in_pores(comm);
        self.book.check(w, comm)
    }

    /// [`Self::check_balance`], an error beyond [`super::WATER_TOLERANCE`] (collective).
    pub fn verify_balance(&mut self, comm: &Comm) -> Result<f64, FlowError> {
        let w = self.tp.water_in_pores(comm);
        self.book.verify(w, comm)
    }
}

/// Mean void volume of the units that take part in the flow (not closed) over all ranks [m^3]
/// (collective).
fn mean_unit_volume(tp: &TwoPhase, comm: &Comm) -> f64 {
    let mut sums = [0.0, 0.0];
    for (i, u) in tp.net.owned_units().iter().enumerate() {
        if tp.role[i] != Role::Closed {
            sums[0] += u.volume;
            sums[1] += 1.0;
        }
    }
    comm.sum_in_place(&mut sums);
    sums[0] / sums[1].max(1.0)
}

/// The stored pattern of the pressure matrix: which couplings it holds and where their values sit.
#[derive(Debug, Clone)]
struct Pattern {
    active: Vec<u8>,
    /// Per throat, the value positions of its two couplings (usize::MAX where inactive).
    off: Vec<[usize; 2]>,
    /// Value position of each owned row's diagonal.
    diag: Vec<usize>,
    nnz: usize,
}

/// Work of the linear solver over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SolverTotals {
    pub solves: u64,
    /// Solves whose conjugate gradients failed and that GMRES completed (or took inexact).
    pub gmres_fallbacks: u64,
    /// Solves whose iterate was taken short of the tolerance, within [`INEXACT_SOLVE`].
    pub inexact_solves: u64,
    pub iterations: u64,
    pub setups: u64,
    pub setup_s: f64,
    pub solve_s: f64,
    pub build_s: f64,
}

/// The outcome of one attempt.
enum Attempt {
    Accepted(StepReport),
    Rejected { shorter: f64, unit: u64, cause: RejectCause },
}

/// Why an attempt at a step was redone ([`DynamicFlow::rejected_by`] counts them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectCause {
    /// A unit would cross a bound (s < 0 or s > 1): the step is shortened to stop it inside.
    Bound = 0,
    /// A unit near a bound crossed it: it fills (or empties) and the step is redone.
    Flip = 1,
    /// The largest saturation change exceeded twice its bound.
    Accuracy = 2,
    /// The Newton iteration did not converge within `max_picard_iterations`.
    Newton = 3,
    /// A linear solve failed.
    Solver = 4,
}

impl RejectCause {
    /// The names of the causes, in the order of their codes (the keys of `summary.json`).
    pub const NAMES: [&'static str; 5] = ["bound", "flip", "accuracy", "newton", "solver"];
}
