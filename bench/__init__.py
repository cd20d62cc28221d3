"""Scripts that measure speed (``bench/perf``), ask a question (``bench/studies``) or do a chore
(``bench/tools``). One entry point: ``python -m bench`` lists them, ``python -m bench NAME``
runs one (bench/README.md)."""
