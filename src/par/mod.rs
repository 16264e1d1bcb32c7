//! Parallel layer: the communicator every stage receives, and the reductions they need.
//!
//! All ranks call every reduction in the same order (they are collective). The binary always runs
//! on an MPI communicator, also on one rank, so serial runs take the same path as parallel ones.
//! [`Comm::local`] is a one-process communicator without MPI, for library users and for tests that
//! run many simulations in one process (MPI can be initialised only once per process); its
//! reductions are the identity, which is exactly what an MPI reduction over one rank returns.

use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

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

    /// Element-wise sum over all ranks, in place.
    pub fn sum_in_place(&self, x: &mut [f64]) {
        if let Some(w) = &self.world {
            let send = x.to_vec();
            w.all_reduce_into(&send[..], x, SystemOperation::sum());
        }
    }

    /// Element-wise minimum over all ranks, in place.
    pub fn min_in_place(&self, x: &mut [f64]) {
        if let Some(w) = &self.world {
            let send = x.to_vec();
            w.all_reduce_into(&send[..], x, SystemOperation::min());
        }
    }

    /// Element-wise maximum over all ranks, in place.
    pub fn max_in_place(&self, x: &mut [f64]) {
        if let Some(w) = &self.world {
            let send = x.to_vec();
            w.all_reduce_into(&send[..], x, SystemOperation::max());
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
        if let Some(w) = &self.world {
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

    pub fn barrier(&self) {
        if let Some(w) = &self.world {
            w.barrier();
        }
    }
}
