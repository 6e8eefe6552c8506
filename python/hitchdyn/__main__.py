"""Command line: ``hitchdyn study --out DIR [--params FILE]`` (also ``python -m hitchdyn study``).

Writes every figure of the study (PNG) and ``report.md`` into DIR. Exit status: 0 when the study
ran (whatever the findings), 1 when a computation failed, 2 on bad input (a one-line message).
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (no usage block) on bad input."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="hitchdyn", description="Vehicle-trailer dynamics (SAE 2003-01-1321).")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    st = sub.add_parser("study", help="run the paper's parametric study and write figures and report.md")
    st.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    st.add_argument("--params", metavar="FILE", default=None,
                    help="parameter set, TOML or JSON (default: the nominal set)")
    st.add_argument("--quiet", action="store_true", help="do not show progress")
    return ap


def main(argv: Optional[List[str]] = None) -> int:
    args = _parser().parse_args(argv)
    from . import nominal
    from ._params import Params

    if args.command == "study":
        if args.params is not None:
            try:
                p = Params.load(args.params)
            except (OSError, ValueError, TypeError) as e:
                print(f"hitchdyn: error: --params: {e}", file=sys.stderr)
                return 2
        else:
            p = nominal()
        from . import study

        try:
            study.run(p, args.out, progress=(lambda s: None) if args.quiet else None)
        except OSError as e:
            print(f"hitchdyn: error: --out: {e}", file=sys.stderr)
            return 2
        except Exception as e:  # a computation failed: report it on one line
            print(f"hitchdyn: error: the study failed: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        return 0
    return 2  # pragma: no cover (argparse requires a command)


if __name__ == "__main__":
    sys.exit(main())
