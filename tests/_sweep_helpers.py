"""Shared tiny sweep for the sweep, sharding, distributed and notebook tests (a helper module: not collected).

Every module that needs the tiny sweep calls :func:`tiny_sweep_dir`, which runs it into one folder of the
pytest session; a second caller finds every chunk finished and only resumes (no recompilation).
"""

import json

import numpy as np

from jaxsoft.cli import main

# 2 named + 3 sampled robots, 3 weights, 1 trajectory of 8 targets, 2 trials, chunks of 2 variants (3 chunks).
TINY_ARGS = [
    "--robots", "alpha0,beta3", "--variants", "3", "--variant-seed", "5", "--weights", "0:1:3",
    "--trajectories", "A", "--targets", "8", "--trials", "2", "--random-init", "1-3-8",
    "--chunk-variants", "2", "--seed", "3", "--no-progress",
]


def tiny_config():
    import argparse

    from jaxsoft.cli.sweep import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return config_from_args(parser.parse_args(["--out", "unused", *TINY_ARGS]))


def tiny_sweep_dir(tmp_path_factory):
    """The finished tiny sweep (run through the CLI); the same folder for the whole session."""
    out = tmp_path_factory.getbasetemp() / "tiny_sweep"
    assert main(["sweep", "--out", str(out), *TINY_ARGS]) == 0
    return out
