"""Speed: each script prints the figures of a BENCHMARKS.md section (``python -m bench``)."""
