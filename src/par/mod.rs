//! Parallel layer: the communicator every stage receives, and the reductions they need.
//!
//! All ranks call every reduction in the same order (they are collective). On one rank the calls go
//! through MPI as well, so that serial runs take the same code path as parallel ones.

use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

/// The communicator of one run.
pub struct Comm {
    world: SimpleCommunicator,
}

impl std::fmt::Debug for Comm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Comm(rank {} of {})", self.rank(), self.size())
    }
}

impl Comm {
    pub fn new(world: SimpleCommunicator) -> Self {
        Self { world }
    }

    /// This rank's number, 0-based.
    pub fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.world.size() as usize
    }

    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// The underlying rsmpi communicator (for parallel HDF5).
    pub fn raw(&self) -> &SimpleCommunicator {
        &self.world
    }

    /// Element-wise sum over all ranks, in place.
    pub fn sum_in_place(&self, x: &mut [f64]) {
        let send = x.to_vec();
        self.world.all_reduce_into(&send[..], x, SystemOperation::sum());
    }

    /// Element-wise minimum over all ranks, in place.
    pub fn min_in_place(&self, x: &mut [f64]) {
        let send = x.to_vec();
        self.world.all_reduce_into(&send[..], x, SystemOperation::min());
    }

    /// Element-wise maximum over all ranks, in place.
    pub fn max_in_place(&self, x: &mut [f64]) {
        let send = x.to_vec();
        self.world.all_reduce_into(&send[..], x, SystemOperation::max());
    }

    /// Sum of one number over all ranks.
    pub fn sum(&self, x: f64) -> f64 {
        let mut v = [x];
        self.sum_in_place(&mut v);
        v[0]
    }

    /// Sum of integers over all ranks, in place.
    pub fn sum_u64_in_place(&self, x: &mut [u64]) {
        let send = x.to_vec();
        self.world.all_reduce_into(&send[..], x, SystemOperation::sum());
    }

    /// Exclusive prefix sum of `x` over ranks (0 on rank 0): the offset of this rank's block in a
    /// global array ordered by rank.
    pub fn exclusive_offset(&self, x: u64) -> u64 {
        let mut all = vec![0u64; self.size()];
        self.world.all_gather_into(&x, &mut all[..]);
        all[..self.rank()].iter().sum()
    }

    /// Whether any rank passes `true`.
    pub fn any(&self, flag: bool) -> bool {
        let mut v = [flag as u64];
        self.sum_u64_in_place(&mut v);
        v[0] > 0
    }

    pub fn barrier(&self) {
        self.world.barrier();
    }
}
