"""The reference backend: float64 numpy kernels, one module per block. Other backends port these."""
