"""Geometry kernels shared by the readers, the method and the evaluation (arrays in, arrays out)."""
