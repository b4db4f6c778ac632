"""The options of `vsagen robustness` (imported to build the command line: nothing heavy here)."""

from __future__ import annotations

from ..identification.arguments import seed

MAX_SAMPLES = 100_000


def add_arguments(parser):
    parser.add_argument("model")
    parser.add_argument("--law", action="append", metavar="LAW", help="a law of the model, or all (default: all)")
    parser.add_argument("--samples", type=int, default=100, help="plants: the corners of the uncertainty box "
                        "first, then uniform draws (default 100)")
    parser.add_argument("--seed", type=seed, default=0, help="of the draws and each plant's noise (default 0)")
    parser.add_argument("--uncertainty", metavar="KEY=VALUE,...", help="over the model's uncertainty section, e.g. "
                        "mass=0.2,stiffness=0.1,params.m2=1.2:1.8")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786); default "
                        "a cluster of this machine")
    parser.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per core); "
                        "with --scheduler, wait for that many")
    parser.add_argument("--batch", type=int, default=8, help="runs per task (default 8)")
    parser.add_argument("--substeps", type=int, help="RK4 steps per sample (default: from the fastest mode)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("-o", "--output", help="directory of the report and plots (default robustness/<model>/)")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--no-margins", action="store_true", help="leave out the linearized margins (panda_elastic: "
                        "about 10 s)")
    parser.add_argument("--force", action="store_true", help="replace files in the output directory vsagen did not "
                        "write")
    return parser
