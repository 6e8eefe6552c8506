"""Command line (also ``python -m hitchdyn``):

* ``hitchdyn study --out DIR [--params FILE | --preset NAME] [--robustness N]`` writes every figure of
  the study (PNG) and ``report.md`` into DIR (with ``--robustness N``, the robustness part over N
  sampled trailers, finding F17);
* ``hitchdyn schedule --out FILE.json|FILE.h [--scheme full] [--params FILE | --preset NAME]
  [--limits default]`` designs a gain schedule and writes it as JSON or as a C header for
  ``hd_controller_init``;
* ``hitchdyn estimator --out FILE.h [--speeds-kph FROM:TO:STEP] [--hitch-angle] [--trailer-yaw-rate]
  [--states gyro_bias,acc_bias] [--noise CAR:TRAILER:WALK] [--params FILE | --preset NAME]`` designs the
  steady-state Kalman filter over speed (``hitchdyn.estimation.design_schedule``, the default sensors
  of ``default_sensors``) and writes it as a C header for ``hd_estimator_init``;
* ``hitchdyn fmu --out FILE.fmu [--model nonlinear] [--speed-kph KPH] [--params FILE | --preset NAME]``
  writes an FMI 2.0 FMU (Model Exchange and Co-Simulation) of the plant (``hitchdyn.fmu.export``);
* ``hitchdyn fmu --controller --out FILE.fmu [--schedule FILE.json] [the estimator's options]
  [--params FILE | --preset NAME]`` writes the Co-Simulation FMU of the controller with its estimator
  (``hitchdyn.fmu.export_controller``): the gain schedule of ``--schedule`` (default: the full scheme
  designed over the estimator's speeds) on the filter ``estimator`` would design;
* ``hitchdyn --version``.

Exit status: 0 when the command ran (whatever the findings), 1 when a computation failed, 2 on bad
input (a one-line message).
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
    from . import __version__

    ap = _Parser(prog="hitchdyn", description="Vehicle-trailer dynamics (SAE 2003-01-1321).")
    ap.add_argument("--version", action="version", version=f"hitchdyn {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    st = sub.add_parser("study", help="run the paper's parametric study and write figures and report.md")
    st.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    _param_args(st)
    st.add_argument("--quiet", action="store_true",
                    help="do not show progress (by default: a tqdm bar when tqdm is installed, else a line per step)")
    st.add_argument("--robustness", type=_count, default=0, metavar="N",
                    help="add the robustness part: the schemes held at the set over N sampled trailers (F17)")
    sc = sub.add_parser("schedule", help="design a gain schedule and write it as JSON or a C header")
    sc.add_argument("--out", required=True, metavar="FILE", help="output file: .json, or .h for a C header")
    sc.add_argument("--scheme", default="full", choices=("vehicle", "trailer", "full", "hitch_rate"))
    sc.add_argument("--limits", default="default", help="named limit set (default, stability_first)")
    sc.add_argument("--speeds-kph", default="10:300:10", metavar="FROM:TO:STEP",
                    help="design speeds in km/h (default 10:300:10)")
    _param_args(sc)
    es = sub.add_parser("estimator", help="design the state estimator over speed and write it as a C header")
    es.add_argument("--out", required=True, metavar="FILE.h", help="output C header")
    _estimator_args(es, _ESTIMATOR_DEFAULTS)
    es.add_argument("--name", default="hd_estimator_schedule", help="C name of the table (default hd_estimator_schedule)")
    _param_args(es)
    fm = sub.add_parser("fmu", help="write an FMI 2.0 FMU of the plant (Model Exchange and Co-Simulation), or with "
                                    "--controller of the controller with its estimator (Co-Simulation)")
    fm.add_argument("--out", required=True, metavar="FILE.fmu", help="output FMU (a zip)")
    fm.add_argument("--model", default=None, choices=("nonlinear", "linear", "exact"),
                    help="the plant's model (default nonlinear)")
    fm.add_argument("--speed-kph", default=None, type=float, metavar="KPH",
                    help="forward speed [km/h], the start value of the plant FMU's parameter u (default 120, the speed "
                         "of the paper's Figs. 2 and 6-9)")
    fm.add_argument("--controller", action="store_true",
                    help="the controller FMU instead: the gain schedule (--schedule, or designed over the estimator's "
                         "speeds) on the estimate of the filter the estimator options design, as 'estimator' does")
    fm.add_argument("--schedule", default=None, metavar="FILE.json",
                    help="with --controller: a gain schedule written by 'hitchdyn schedule' (default: the full "
                         "scheme designed over the estimator's speeds)")
    _estimator_args(fm, {k: None for k in _ESTIMATOR_DEFAULTS})
    _param_args(fm)
    return ap


# the estimator's design options: the speeds, the default sensors, and the illustrative gust
# densities of docs/estimation.md's tables
_ESTIMATOR_DEFAULTS = {"speeds_kph": "60:150:10", "hitch_angle": False, "trailer_yaw_rate": False, "states": "",
                       "noise": "200:150:20"}
# the plant FMU's: 120 km/h, the speed of the paper's Figs. 2 and 6-9
_PLANT_DEFAULTS = {"model": "nonlinear", "speed_kph": 120.0}


def _estimator_args(sp, defaults) -> None:
    """The estimator's design options (defaults None: given or not, the defaults filled in later)."""
    sp.add_argument("--speeds-kph", default=defaults["speeds_kph"], metavar="FROM:TO:STEP",
                    help="the estimator's design speeds in km/h (default 60:150:10; at most 16 speeds)")
    for flag, text in (("--hitch-angle", "add the hitch-angle sensor to the default sensors"),
                       ("--trailer-yaw-rate", "add the trailer gyro to the default sensors")):
        sp.add_argument(flag, action="store_true", default=defaults[flag[2:].replace("-", "_")], help=text)
    sp.add_argument("--states", default=defaults["states"], metavar="NAME,...",
                    help="extra states, comma-separated (gyro_bias, acc_bias, trailer_gyro_bias, car_force, trailer_force)")
    sp.add_argument("--noise", default=defaults["noise"], metavar="CAR:TRAILER:WALK",
                    help="process noise: gust densities on the car and the trailer [N/sqrt(Hz)] and the force walk "
                         "[N/sqrt(s)] (default 200:150:20, the illustrative figures of docs/estimation.md)")


def _estimator_design(args, p):
    """The estimator schedule the arguments describe (ValueError with the option named)."""
    from ._core import MAX_ESTIMATOR_SCHEDULE
    from .estimation import ProcessNoise, default_sensors, design_schedule

    speeds = _speeds_kph(args.speeds_kph)
    if speeds.size > MAX_ESTIMATOR_SCHEDULE:
        raise ValueError(f"--speeds-kph: {args.speeds_kph!r} gives {speeds.size} speeds; the estimator holds at most "
                         f"{MAX_ESTIMATOR_SCHEDULE}")
    try:
        car, trailer, walk = (float(v) for v in args.noise.split(":"))
    except ValueError:
        raise ValueError(f"--noise: {args.noise!r} is not CAR:TRAILER:WALK") from None
    states = tuple(s for s in args.states.split(",") if s)
    sens = default_sensors(hitch_angle=args.hitch_angle, trailer_yaw_rate=args.trailer_yaw_rate)
    return design_schedule(p, speeds, sens, ProcessNoise(car, trailer, walk), states)


def _count(text: str) -> int:
    """A whole number >= 0 (argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return v


def _param_args(sp) -> None:
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--params", metavar="FILE", default=None, help="parameter set, TOML or JSON (default: the nominal set)")
    g.add_argument("--preset", metavar="NAME", default=None, help="a named preset (see hitchdyn.presets())")


def _params_of(args):
    """The parameter set the arguments name, or an error line."""
    from . import nominal, presets
    from ._params import Params

    if args.params is not None:
        try:
            return Params.load(args.params), None
        except (OSError, ValueError, TypeError) as e:
            return None, f"--params: {e}"
    if args.preset is not None:
        ps = presets()
        if args.preset not in ps:
            return None, f"--preset: {args.preset!r} is not a preset; the presets are {', '.join(ps)}"
        return ps[args.preset], None
    return nominal(), None


def _speeds_kph(text: str):
    import numpy as np

    try:
        a, b, c = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--speeds-kph: {text!r} is not FROM:TO:STEP") from None
    if not (c > 0 and b >= a):
        raise ValueError(f"--speeds-kph: {text!r} needs STEP > 0 and TO >= FROM")
    return np.arange(a, b + 0.5 * c, c) / 3.6


def _schedule(args, p) -> int:
    from .control import design_schedule

    try:
        sched = design_schedule(p, _speeds_kph(args.speeds_kph), args.scheme, limits=args.limits)
    except ValueError as e:
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 2
    try:
        if args.out.endswith(".h"):
            sched.to_c_header(args.out)
        elif args.out.endswith(".json"):
            sched.save(args.out)
        else:
            print("hitchdyn: error: --out: must end in .json or .h", file=sys.stderr)
            return 2
    except OSError as e:
        print(f"hitchdyn: error: --out: {e}", file=sys.stderr)
        return 2
    return 0


def _estimator(args, p) -> int:
    if not args.out.endswith(".h"):
        print("hitchdyn: error: --out: must end in .h", file=sys.stderr)
        return 2
    try:
        sched = _estimator_design(args, p)
    except ValueError as e:
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 2
    try:
        sched.to_c_header(args.out, name=args.name, params=p)
    except ValueError as e:
        print(f"hitchdyn: error: --name: {e}", file=sys.stderr)  # the only check left to to_c_header
        return 2
    except OSError as e:
        print(f"hitchdyn: error: --out: {e}", file=sys.stderr)
        return 2
    return 0


def _fmu(args, p) -> int:
    from . import fmu, kph

    if not args.out.endswith(".fmu"):
        print("hitchdyn: error: --out: must end in .fmu", file=sys.stderr)
        return 2
    # the options of the other kind of FMU are refused, not ignored
    other = _PLANT_DEFAULTS if args.controller else dict(_ESTIMATOR_DEFAULTS, schedule=None)
    given = [k for k in other if getattr(args, k) is not None]
    if given:
        opt = "--" + given[0].replace("_", "-")
        print(f"hitchdyn: error: {opt}: an option of the {'plant' if args.controller else 'controller'} FMU "
              f"({'without' if args.controller else 'with'} --controller)", file=sys.stderr)
        return 2
    for k, v in (_ESTIMATOR_DEFAULTS if args.controller else _PLANT_DEFAULTS).items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.controller:
        return _controller_fmu(args, p)
    try:
        fmu.binary_path()
    except FileNotFoundError as e:
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 1
    try:
        fmu.export(args.out, args.model, params=p, u=kph(args.speed_kph))
    except ValueError as e:
        print(f"hitchdyn: error: --speed-kph: {e}" if getattr(e, "field", "") == "u" else f"hitchdyn: error: {e}",
              file=sys.stderr)
        return 2
    except OSError as e:
        print(f"hitchdyn: error: --out: {e}", file=sys.stderr)
        return 2
    return 0


def _controller_fmu(args, p) -> int:
    from . import fmu
    from .control import GainSchedule, design_schedule

    try:
        sched = _estimator_design(args, p)
        if args.schedule is not None:
            try:
                gains = GainSchedule.load(args.schedule)
            except ValueError as e:
                raise ValueError(f"--schedule: {e}") from None
        else:
            gains = design_schedule(p, sched.speeds, "full")
    except ValueError as e:
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 2
    try:
        fmu.export_controller(args.out, gains, estimator=sched, params=p)
    except FileNotFoundError as e:
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # the controller refuses the schedule for this vehicle
        print(f"hitchdyn: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"hitchdyn: error: --out: {e}", file=sys.stderr)
        return 2
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    args = _parser().parse_args(argv)
    p, err = _params_of(args)
    if err is not None:
        print(f"hitchdyn: error: {err}", file=sys.stderr)
        return 2
    if args.command == "schedule":
        return _schedule(args, p)
    if args.command == "estimator":
        return _estimator(args, p)
    if args.command == "fmu":
        return _fmu(args, p)
    if args.command == "study":
        from . import study
        from ._progress import tqdm_available

        try:
            if args.quiet:
                study.run(p, args.out, progress=False, robustness=args.robustness)
            elif tqdm_available():
                findings, report = study.run(p, args.out, robustness=args.robustness)  # a tqdm bar over the steps
                n = sum(1 for f in findings if f.holds)
                study._print_line(f"{n} of {len(findings)} findings reproduced; report: {report}")
            else:
                # no tqdm: a line per step on stderr
                study._run(p, args.out, False, True, args.robustness, study._print_line)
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
