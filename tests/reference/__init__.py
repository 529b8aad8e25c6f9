"""NumPy reference implementations of compiled kernels, for the tests to compare against."""
