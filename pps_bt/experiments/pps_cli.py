"""``pps-bt pps ...``: pictures and numbers of the peripersonal space.

* ``pps-bt pps plot --out DIR``: Fig. 3.3 (activation curve, modulation) and Fig. 3.4
  (activation around a forearm) as PNGs in DIR.
* ``pps-bt pps crossings [--rf FILE]``: where the activation falls to the threshold for
  θ = 0, -0.5 (contactable) and +1, as JSON (the thesis numbers, from the code).
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register"]


def _plot(args: argparse.Namespace) -> int:
    from pps_bt.experiments.pps_plots import write_figures

    for path in write_figures(args.out, cells=args.cells):
        print(path)
    return 0


def _crossings(args: argparse.Namespace) -> int:
    from pps_bt.pps.modulation import modulation_gain
    from pps_bt.pps.opc_stimuli import DEFAULT_BODY_PART_RADIUS_M
    from pps_bt.pps.receptive_field import ReceptiveField

    rf = ReceptiveField.load(args.rf) if args.rf else ReceptiveField.uniform()
    out = {}
    for valence, contactable in ((0.0, False), (-0.5, True), (1.0, False)):
        d = rf.crossing_distance(args.threshold, float(modulation_gain(valence, contactable)))
        out[f"theta_{valence:+.1f}"] = {
            "contactable": contactable,
            "skin_to_point_m": round(d, 5),
            "apex_to_hand_centre_m": round(d + rf.apex_offset_m + DEFAULT_BODY_PART_RADIUS_M, 5),
        }
    print(json.dumps({"threshold": args.threshold, "crossings": out}, indent=1))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``pps`` command and its subcommands."""
    pps = subparsers.add_parser("pps", help="peripersonal space: figures and threshold distances")
    sub = pps.add_subparsers(dest="pps_command", metavar="SUBCOMMAND")

    def _help(_: argparse.Namespace) -> int:
        pps.print_help()
        return 2

    pps.set_defaults(func=_help)
    plot = sub.add_parser("plot", help="write Fig. 3.3 and Fig. 3.4 as PNGs")
    plot.add_argument("--out", required=True, help="output directory (created if needed)")
    plot.add_argument("--cells", type=int, default=161,
                      help="grid cells per side of each Fig. 3.4 section (default 161)")
    plot.set_defaults(func=_plot)
    cross = sub.add_parser("crossings", help="distances where activation falls to the threshold")
    cross.add_argument("--rf", default=None, help="receptive-field JSON (default: uniform)")
    cross.add_argument("--threshold", type=float, default=0.2)
    cross.set_defaults(func=_crossings)
