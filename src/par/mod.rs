//! Parallel layer: the communicator every stage receives, and the reductions they need.
//!
//! All ranks call every reduction in the same order (they are collective). The binary always runs
//! on an MPI communicator, also on one rank, so serial runs take the same path as parallel ones.
//! [`Comm::local`] is a one-process communicator without MPI, for library users and for tests that
//! run many simulations in one process (MPI can be initialised only once per process); its
//! reductions are the identity, which is exactly what an MPI reduction over one rank returns.

pub mod exact_sum;
pub mod gid_halo;
pub mod slab;

pub use exact_sum::ExactSum;
pub use gid_halo::GidHalo;
pub use slab::Slabs;

use mpi::collective::SystemOperation;
use mpi::point_to_point::Status;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

/// This process's peak resident memory (`VmHWM` of `/proc/self/status`) \[bytes\]; 0 where the
/// kernel does not report it.
pub fn peak_rss_bytes() -> u64 {
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = text.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok());
    kb.unwrap_or(0) * 1024
}

/// The communicator of one run.
pub struct Comm {
    world: Option<SimpleCommunicator>,
}

impl std::fmt::Debug for Comm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Comm(rank {} of {})", self.rank(), self.size())
    }
}

impl Comm {
    pub fn new(world: SimpleCommunicator) -> Self {
        Self { world: Some(world) }
    }

    /// The communicator for collective calls, or `None` on a single rank, where every reduction is
    /// the identity (what MPI itself returns there) and is skipped to keep MPI calls off the step.
    fn multi(&self) -> Option<&SimpleCommunicator> {
        self.world.as_ref().filter(|w| w.size() > 1)
    }

    /// A single-process communicator that does not use MPI.
    pub fn local() -> Self {
        Self { world: None }
    }

    /// This rank's number, 0-based.
    pub fn rank(&self) -> usize {
        self.world.as_ref().map_or(0, |w| w.rank() as usize)
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.world.as_ref().map_or(1, |w| w.size() as usize)
    }

    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// The underlying rsmpi communicator (for parallel HDF5); `None` for [`Comm::local`].
    pub fn raw(&self) -> Option<&SimpleCommunicator> {
        self.world.as_ref()
    }

    /// Number of ranks on this rank's node (that share its memory). Collective.
    pub fn ranks_on_node(&self) -> usize {
        match self.multi() {
            Some(w) => w.split_shared(self.rank() as i32).size() as usize,
            None => 1,
        }
    }

    /// Element-wise sum over all ranks, in place.
    pub fn sum_in_place(&self, x: &mut [f64]) {
        self.reduce_in_place(x, SystemOperation::sum());
    }

    /// Element-wise minimum over all ranks, in place.
    pub fn min_in_place(&self, x: &mut [f64]) {
        self.reduce_in_place(x, SystemOperation::min());
    }

    /// Element-wise maximum over all ranks, in place.
    pub fn max_in_place(&self, x: &mut [f64]) {
        self.reduce_in_place(x, SystemOperation::max());
    }

    fn reduce_in_place(&self, x: &mut [f64], op: SystemOperation) {
        if let Some(w) = self.multi() {
            let send = x.to_vec();
            w.all_reduce_into(&send[..], x, op);
        }
    }

    /// Sum of one number over all ranks.
    pub fn sum(&self, x: f64) -> f64 {
        let mut v = [x];
        self.sum_in_place(&mut v);
        v[0]
    }

    /// Sum of integers over all ranks, in place.
    pub fn sum_u64_in_place(&self, x: &mut [u64]) {
        if let Some(w) = self.multi() {
            let send = x.to_vec();
            w.all_reduce_into(&send[..], x, SystemOperation::sum());
        }
    }

    /// Exclusive prefix sum of `x` over ranks (0 on rank 0): the offset of this rank's block in a
    /// global array ordered by rank.
    pub fn exclusive_offset(&self, x: u64) -> u64 {
        let Some(w) = &self.world else { return 0 };
        let mut all = vec![0u64; self.size()];
        w.all_gather_into(&x, &mut all[..]);
        all[..self.rank()].iter().sum()
    }

    /// Whether any rank passes `true`.
    pub fn any(&self, flag: bool) -> bool {
        let mut v = [flag as u64];
        self.sum_u64_in_place(&mut v);
        v[0] > 0
    }

    /// Sums exact accumulators over all ranks, in place; afterwards every rank holds the same
    /// bit-identical totals, whatever the split of the summands over ranks.
    pub fn sum_exact(&self, sums: &mut [ExactSum]) {
        let Some(w) = self.multi() else { return };
        let width = exact_sum::LIMBS + 1;
        let mut send = Vec::with_capacity(sums.len() * width);
        for s in sums.iter() {
            send.extend_from_slice(&s.to_limbs());
        }
        let mut recv = vec![0i64; send.len()];
        w.all_reduce_into(&send[..], &mut recv[..], SystemOperation::sum());
        for (k, s) in sums.iter_mut().enumerate() {
            *s = ExactSum::from_limbs(&recv[k * width..(k + 1) * width]);
        }
    }

    /// Largest value of an integer over all ranks.
    pub fn max_u64(&self, x: u64) -> u64 {
        let Some(w) = self.multi() else { return x };
        let mut out = 0u64;
        w.all_reduce_into(&x, &mut out, SystemOperation::max());
        out
    }

    /// Minimum of `x` over ranks (collective).
    pub fn min_u64(&self, x: u64) -> u64 {
        u64::MAX - self.max_u64(u64::MAX - x)
    }

    /// Exchanges variable-length buffers with the two neighbours of a chain of ranks: `down` goes to
    /// rank - 1, `up` to rank + 1; returns what rank - 1 and rank + 1 sent here (empty at the ends).
    /// Non-blocking point-to-point messages with the two neighbours only: the counts first, then the data.
    pub fn exchange_chain(&self, down: &[f64], up: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let Some(w) = &self.world else { return (Vec::new(), Vec::new()) };
        let (r, n) = (self.rank() as i32, self.size() as i32);
        let (has_below, has_above) = (r > 0, r + 1 < n);
        let (cd, cu) = (down.len() as u64, up.len() as u64);
        let (mut nb, mut na) = (0u64, 0u64);
        mpi::request::scope(|sc| {
            let mut reqs = Vec::new();
            if has_below {
                reqs.push(w.process_at_rank(r - 1).immediate_send_with_tag(sc, &cd, 11));
            }
            if has_above {
                reqs.push(w.process_at_rank(r + 1).immediate_send_with_tag(sc, &cu, 12));
            }
            let rb = has_below.then(|| w.process_at_rank(r - 1).immediate_receive_into_with_tag(sc, &mut nb, 12));
            let ra = has_above.then(|| w.process_at_rank(r + 1).immediate_receive_into_with_tag(sc, &mut na, 11));
            for q in reqs {
                q.wait();
            }
            rb.map(|q| q.wait());
            ra.map(|q| q.wait());
        });
        let mut below = vec![0f64; nb as usize];
        let mut above = vec![0f64; na as usize];
        self.exchange_chain_into(down, up, &mut below, &mut above);
        (below, above)
    }

    /// As [`Comm::exchange_chain`], with receive sizes known to both sides (the per-step ghost update).
    pub fn exchange_chain_into(&self, down: &[f64], up: &[f64], below: &mut [f64], above: &mut [f64]) {
        let Some(w) = &self.world else { return };
        let (r, n) = (self.rank() as i32, self.size() as i32);
        let (has_below, has_above) = (r > 0, r + 1 < n);
        mpi::request::scope(|sc| {
            let mut sends = Vec::new();
            if has_below {
                sends.push(w.process_at_rank(r - 1).immediate_send_with_tag(sc, down, 21));
            }
            if has_above {
                sends.push(w.process_at_rank(r + 1).immediate_send_with_tag(sc, up, 22));
            }
            let rb = has_below.then(|| w.process_at_rank(r - 1).immediate_receive_into_with_tag(sc, below, 22));
            let ra = has_above.then(|| w.process_at_rank(r + 1).immediate_receive_into_with_tag(sc, above, 21));
            for q in sends {
                q.wait();
            }
            let _: Option<Status> = rb.map(|q| q.wait());
            let _: Option<Status> = ra.map(|q| q.wait());
        });
    }

    /// Gathers every rank's buffer on rank 0 (in rank order); other ranks get an empty vector.
    /// For end-of-run output only, not for the step.
    pub fn gather_to_root(&self, mine: &[f64]) -> Vec<Vec<f64>> {
        let Some(w) = &self.world else { return vec![mine.to_vec()] };
        if self.is_root() {
            let mut all = vec![mine.to_vec()];
            for k in 1..self.size() {
                let (v, _) = w.process_at_rank(k as i32).receive_vec_with_tag::<f64>(31);
                all.push(v);
            }
            all
        } else {
            w.process_at_rank(0).send_with_tag(mine, 31);
            Vec::new()
        }
    }

    /// Rank 0 sends `parts[k]` to rank k and keeps `parts[0]`; every other rank returns what it got
    /// (collective; `parts` is read on rank 0 only and must hold one buffer per rank there).
    pub fn scatter_from_root(&self, parts: Vec<Vec<f64>>) -> Vec<f64> {
        let Some(w) = self.multi() else { return parts.into_iter().next().unwrap_or_default() };
        if self.is_root() {
            let mut it = parts.into_iter();
            let mine = it.next().unwrap_or_default();
            for (k, p) in it.enumerate() {
                w.process_at_rank(k as i32 + 1).send_with_tag(&p[..], 32);
            }
            mine
        } else {
            w.process_at_rank(0).receive_vec_with_tag::<f64>(32).0
        }
    }

    /// Sends `to[k]` to rank k and returns what every rank sent here, by rank (collective; the
    /// message sizes are exchanged first, and only non-empty buffers travel).
    pub fn all_to_all(&self, to: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let Some(w) = self.multi() else { return to.to_vec() };
        let n = self.size();
        assert_eq!(to.len(), n, "one buffer per rank");
        let counts: Vec<u64> = to.iter().map(|b| b.len() as u64).collect();
        let mut incoming = vec![0u64; n];
        w.all_to_all_into(&counts[..], &mut incoming[..]);
        let me = self.rank();
        let mut out: Vec<Vec<f64>> = incoming.iter().map(|&c| vec![0.0; c as usize]).collect();
        out[me] = to[me].clone();
        mpi::request::scope(|sc| {
            let mut sends = Vec::new();
            for (k, b) in to.iter().enumerate() {
                if k != me && !b.is_empty() {
                    sends.push(w.process_at_rank(k as i32).immediate_send_with_tag(sc, &b[..], 33));
                }
            }
            let mut recvs = Vec::new();
            for (k, b) in out.iter_mut().enumerate() {
                if k != me && !b.is_empty() {
                    recvs.push(w.process_at_rank(k as i32).immediate_receive_into_with_tag(sc, &mut b[..], 33));
                }
            }
            for q in sends {
                q.wait();
            }
            for q in recvs {
                q.wait();
            }
        });
        out
    }

    /// Ends every rank of the job at once with `code` (MPI_Abort): the way a rank that failed alone
    /// stops the others instead of leaving them waiting in a collective. Without MPI, exits.
    pub fn abort(&self, code: i32) -> ! {
        match &self.world {
            Some(w) => w.abort(code),
            None => std::process::exit(code),
        }
    }

    /// Broadcasts rank 0's `data` to every rank (collective); other ranks' contents are replaced.
    pub fn broadcast_f64(&self, data: &mut Vec<f64>) {
        let Some(w) = self.multi() else { return };
        let root = w.process_at_rank(0);
        let mut len = data.len() as u64;
        root.broadcast_into(&mut len);
        data.resize(len as usize, 0.0);
        root.broadcast_into(&mut data[..]);
    }

    /// Every rank's `mine`, concatenated in rank order, on every rank (collective).
    pub fn all_gather_concat(&self, mine: &[f64]) -> Vec<f64> {
        let mut all = self.gather_to_root(mine).concat();
        self.broadcast_f64(&mut all);
        all
    }

    pub fn barrier(&self) {
        if let Some(w) = &self.world {
            w.barrier();
        }
    }
}
