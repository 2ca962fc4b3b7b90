"""Validation cases, one module each (``ibframe validate --list``); shared helpers in ``_common``."""
