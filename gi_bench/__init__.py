"""gi-bench: a dataset and benchmark suite for generalizable global illumination."""

__version__ = "0.1.0"
