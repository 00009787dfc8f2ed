"""Test-wide settings. Global JAX configuration belongs here, never in library modules."""

import os

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
