"""The application layer of ibframe: validation cases and benchmarks.

``validation.cases.<name>`` holds one physical case each (its options, ``run``, ``summary``,
``figure``), ``validation.bench.<name>`` one benchmark each; both are found by the core through
the entry-point groups ``ibframe.validation`` and ``ibframe.benchmarks`` (pyproject.toml), so
``ibframe validate CASE`` and ``ibframe bench NAME`` never name a case. ``validation.base`` is
what a case builds on; the side-by-side scripts (``python validation/lbm_vs_fftns.py``, ...)
sit beside them. The core (``ibframe/``) never imports this package.
"""
