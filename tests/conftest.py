"""The suite's plugins: the skip rule (a skip fails a CI run; :mod:`ci_skips`)."""

pytest_plugins = ["ci_skips"]
