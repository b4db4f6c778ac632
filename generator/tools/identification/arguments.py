"""The command-line options of `vsagen identify` and `vsagen excite`."""

from __future__ import annotations

import argparse

MAX_SEED = 2 ** 63 - 1


def seed(text: str) -> int:
    """A seed option (numpy's generators take 0 to 2^63 - 1): a value outside is a usage error (exit 2)."""
    value = int(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be in [0, 2^63 - 1], got {value}")
    return value


def add_identify_arguments(parser):
    parser.add_argument("model")
    parser.add_argument("data", help="CSV: t, the state entries (q1, dq1, theta1, ...), the inputs (tau1, ...) where "
                        "the link torque needs them, optionally ddq1, ... (what vsagen simulate writes)")
    parser.add_argument("-o", "--output", help="the YAML snippet (default <model>_identified.yaml beside DATA)")
    parser.add_argument("--window", type=int, help="samples of the zero-phase Savitzky-Golay differentiator (odd, "
                        "default 7; more for noisy logs)")
    parser.add_argument("--noise", action="append", default=[], metavar="BLOCK=STD[,STD...]",
                        help="add Gaussian noise to a logged state block first (a sensitivity study), e.g. q=1e-5")
    parser.add_argument("--seed", type=seed, default=0, help="seed of --noise")
    parser.add_argument("--force", action="store_true", help="overwrite an existing snippet")
    return parser


def add_excite_arguments(parser):
    parser.add_argument("model")
    parser.add_argument("-o", "--output", help="the experiment file (default <model>_excitation.yaml)")
    parser.add_argument("--harmonics", type=int, default=5, help="of the Fourier series (default 5)")
    parser.add_argument("--period", type=float, default=10.0, help="s, of the fundamental (default 10)")
    parser.add_argument("--periods", type=int, default=2, help="periods after the fade-in (default 2)")
    parser.add_argument("--seed", type=seed, default=0, help="of the optimizer's start")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    return parser
