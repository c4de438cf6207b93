"""The paper's mathematics, pure: eqs. 3-4 (guidance), section IV (control), the
dynamics, the metrics and the compiled guidance kernels. Imports numpy, scipy and numba
only; nothing of the middleware and nothing else of the project."""
