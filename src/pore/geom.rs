//! Cell and facet geometry kernels.
