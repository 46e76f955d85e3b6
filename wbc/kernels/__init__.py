"""numba kernels of the core (compiled by `wbc.compiled`; import them through it)."""
