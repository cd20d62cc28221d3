"""Studies: each script asks one question whose numbers are in RESULTS.md (``python -m bench``)."""
