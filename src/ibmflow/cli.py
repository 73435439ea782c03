"""The ``ibmflow`` command: validate, schema, plugins, run, plot."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

EXIT_INVALID = 2
EXIT_IO = 4  # the outputs could not be written
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


def _load(args):
    from ibmflow.config.loader import load_scene

    return load_scene(args.file, args.set or [])


def cmd_validate(args) -> int:
    import warnings

    from ibmflow.config.loader import ConfigError, SceneWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SceneWarning)
        try:
            scene = _load(args)
        except ConfigError as exc:
            print(exc.format(), file=sys.stderr)
            return EXIT_INVALID
    for w in caught:
        if issubclass(w.category, SceneWarning):
            print(f"warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    n = scene.domain.n
    print(f"{args.file}: valid (scene '{scene.name}', grid {n[0]}x{n[1]}x{n[2]})")
    if getattr(scene, "particles", None) is not None:
        from ibmflow.config.particles import describe_aggregates

        for line in describe_aggregates(scene.particles):
            print(f"  {line}")
    return 0


def cmd_schema(args) -> int:
    from ibmflow.config.schema import dumps, scene_schema

    text = dumps(scene_schema())
    if args.out:
        from ibmflow.output.atomic import atomic_path

        with atomic_path(args.out) as tmp:
            tmp.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def cmd_plugins(args) -> int:
    from ibmflow.registry import REGISTRIES

    for name, reg in REGISTRIES.items():
        group = f" (entry-point group {reg.group})" if reg.group else ""
        print(f"{name}{group}:")
        entries = reg.entries()
        if not entries:
            print("  (none)")
        for kind in sorted(entries):
            print(f"  {kind:20s} {entries[kind].origin}")
    return 0


def _print_summary(summary: dict, out: Path) -> None:
    print(f"scene {summary['scene']}: {summary['steps']} steps to t = {summary['time']:.6g} s "
          f"({summary['stop_reason']}), grid {'x'.join(map(str, summary['cells']))}, "
          f"{summary['threads']} thread(s)")
    print(f"  wall time {summary['wall_time_s']:.2f} s, {summary['ns_per_cell_step']:.1f} ns per cell per step")
    diag = summary["diagnostics"]
    if "max_divergence" in diag:
        print(f"  max divergence {diag['max_divergence']:.3e} 1/s, kinetic energy {diag['kinetic_energy']:.6g} m^2/s^2")
    for st in diag.get("stages", []):
        print(f"  stage {st['name']}: t = {st['start']:.6g} .. {st['end']:.6g} s, {st['steps']} "
              f"steps, ended by {st['ended_by']}")
    part = diag.get("particles") or {}
    if "coordination_number" in part:
        line = (f"  particles {part['count']}: packing fraction {part['packing_fraction']:.4f}, "
                f"coordination number {part['coordination_number']:.3f} ({part['contacts']} contacts, "
                f"{part['wall_contacts']} on walls), kinetic energy {part['kinetic_energy']:.4g} J")
        if "bed_height" in part:
            line += f", bed height {part['bed_height']:.4g} m"
        print(line)
        if "us_per_particle_substep" in part:
            print(f"  DEM {part['us_per_particle_substep']:.3f} us per particle per sub-step")
    ref = diag.get("reference")
    if ref:
        print(f"  reference {ref['kind']}:")
        for k, v in ref.items():
            if k == "window" and isinstance(v, dict) and v.get("steps"):
                print(f"    {'window':28s} t = {v['start']:.6g} .. {v['end']:.6g} s "
                      f"({v['steps']} steps): means, std and drift over it")
            elif isinstance(v, dict) and k != "window":  # e.g. the energy budget
                print(f"    {k}:")
                for kk, vv in v.items():
                    print(f"      {kk:26s} {vv:.6g}" if isinstance(vv, float)
                          else f"      {kk:26s} {vv}")
            elif k != "kind":
                print(f"    {k:28s} {v:.6g}" if isinstance(v, float) else f"    {k:28s} {v}")
    print(f"  summary written to {out / 'summary.json'}")


def cmd_run(args) -> int:
    from ibmflow.config.loader import ConfigError
    from ibmflow.output.folder import FolderInUse, lock_folder

    try:
        scene = _load(args)
    except ConfigError as exc:
        print(exc.format(), file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out or Path("runs") / scene.name)
    try:
        with lock_folder(out):
            return _run_locked(args, scene, out)
    except FolderInUse as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:  # the folder cannot be made or written: under a file, read-only, full
        what = f"{exc.strerror}: {exc.filename}" if exc.strerror else str(exc)
        print(f"error: cannot write the run's outputs under {out} ({what}); outputs written "
              f"before this are intact", file=sys.stderr)
        return EXIT_IO


def _run_locked(args, scene, out: Path) -> int:
    from ibmflow.dem.limits import SubstepLimitError
    from ibmflow.registry import PluginError
    from ibmflow.output.atomic import write_json
    from ibmflow.output.folder import clear, earlier_outputs, remove_temporaries
    from ibmflow.output.rerun_stream import MissingExtra
    from ibmflow.run import run_scene
    from ibmflow.simulation import InstabilityError

    if args.restart is not None:  # before anything in the folder changes
        from ibmflow.output.checkpoint import check_restart

        try:
            _, changes = check_restart(args.restart, scene, args.allow_scene_change)
        except (FileNotFoundError, ValueError) as exc:
            print(f"error: cannot restart from {args.restart}: {exc}", file=sys.stderr)
            return EXIT_INVALID
        for c in changes:
            print(f"warning: restarting with a changed scene: {c}", file=sys.stderr)
    found = earlier_outputs(out, scene) if args.restart is None else []
    if found and not args.overwrite:
        names = ", ".join(p.name + ("/" if p.is_dir() else "") for p in found)
        print(f"error: {out} holds an earlier run's outputs ({names}); nothing was changed. Give "
              f"--overwrite to clear them, --restart {out} to continue that run, or another --out",
              file=sys.stderr)
        return EXIT_INVALID
    clear(found)
    remove_temporaries(out)
    write_json(out / "scene.json", scene.model_dump(mode="json"))
    progress = args.progress if args.progress is not None else None
    rerun = args.rerun
    if rerun is not None and rerun not in ("spawn", "connect") and not rerun.startswith("connect="):
        rerun = str(Path(rerun).resolve())  # a file path is relative to where the command runs
    try:
        sim, summary = run_scene(scene, threads=args.threads, progress_every=progress, out_dir=out,
                                 rerun=rerun, restart=args.restart)
    except InstabilityError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except (MissingExtra, SubstepLimitError, PluginError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except (FileNotFoundError, ValueError) as exc:
        if args.restart is None:
            raise
        print(f"error: cannot restart from {args.restart}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    write_json(out / "summary.json", summary)
    if summary.get("interrupted"):
        again = ["ibmflow", "run", args.file, "--out", str(out), "--restart", summary["checkpoint"],
                 *[a for kv in (args.set or []) for a in ("--set", kv)]]
        print(f"interrupted ({summary['interrupted']}) at step {summary['steps']} (t = "
              f"{summary['time']:.6g} s): state saved to {summary['checkpoint']}, summary so far "
              f"to {out / 'summary.json'}; continue with:\n  {shlex.join(again)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not args.quiet:
        _print_summary(summary, out)
    return 0


def cmd_plot(args) -> int:
    folder = Path(args.dir)
    if not folder.is_dir():
        print(f"error: {folder} is not a run folder", file=sys.stderr)
        return EXIT_INVALID
    try:
        from ibmflow.output.plots import plot_run
    except ImportError as exc:  # pragma: no cover - matplotlib is the viz extra
        print(f"error: ibmflow plot needs matplotlib (pip install 'ibmflow[viz]'): {exc}", file=sys.stderr)
        return EXIT_INVALID
    written = plot_run(folder)
    if not written:
        print(f"{folder}: nothing to plot (no timeseries.csv or profiles/*.csv; add output.diagnostics "
              f"or output.plot to the scene)", file=sys.stderr)
        return 1
    for p in written:
        print(p)
    return 0


def cmd_compare(args) -> int:
    """Exit 0 when every run finished (with or without a reference), 1 when any did not, 2 for
    bad input (nothing runs), 130 when interrupted (the table so far is written)."""
    from ibmflow.compare import CompareError, compare
    from ibmflow.config.loader import ConfigError

    try:
        runs, _ = compare(args.file, args.vary or [], args.out, sets=args.set or [], jobs=args.jobs,
                          threads=args.threads, order_key=args.order_key, timeout=args.timeout,
                          metrics=args.metric or [])
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except ConfigError as exc:
        print(exc.format(), file=sys.stderr)
        return EXIT_INVALID
    if any(r.status in ("interrupted", "cancelled") for r in runs):
        return EXIT_INTERRUPTED
    return 0 if all(r.status == "ok" for r in runs) else 1


def cmd_study(args) -> int:
    """Exit 0 when every run finished and every search found its root, 1 when any did not, 2 for
    bad input (nothing runs), 130 when interrupted (finished runs are kept; the table is written)."""
    from ibmflow.config.loader import ConfigError
    from ibmflow.output.folder import FolderInUse
    from ibmflow.study import StudyError, run_study
    from ibmflow.study.executors import ExecutorError

    again = ["ibmflow", "study", args.file, "--out", args.out]
    for flag in ("jobs", "threads", "scheduler", "local_cluster"):
        if getattr(args, flag) is not None:
            again += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    try:
        result = run_study(args.file, args.out, jobs=args.jobs, threads=args.threads,
                           scheduler=args.scheduler, local_cluster=args.local_cluster,
                           retry_failed=args.retry_failed, resume_hint=again)
    except ConfigError as exc:
        print(exc.format(), file=sys.stderr)
        return EXIT_INVALID
    except (StudyError, ExecutorError, FolderInUse) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:
        what = f"{exc.strerror}: {exc.filename}" if exc.strerror else str(exc)
        print(f"error: cannot write the study's outputs under {args.out} ({what})", file=sys.stderr)
        return EXIT_IO
    except KeyboardInterrupt:  # while the points are planned, before any run
        print("interrupted before any run started", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.interrupted:
        return EXIT_INTERRUPTED
    ok = all(p.status == "ok" for p in result.points)
    return 0 if ok and all(s.status == "ok" for s in result.searches) else 1


def _positive_int(text: str) -> int:
    """A whole number >= 1 (--threads)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def build_parser() -> argparse.ArgumentParser:
    from ibmflow import __version__

    p = argparse.ArgumentParser(prog="ibmflow", description=__doc__)
    p.add_argument("--version", action="version", version=f"ibmflow {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def scene_args(sp):
        sp.add_argument("file", help="scene YAML file")
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a value, e.g. --set domain.cells=[64,64,64] (repeatable)")

    sp = sub.add_parser("validate", help="validate a scene; exit 2 listing every error")
    scene_args(sp)
    sp.set_defaults(func=cmd_validate)

    sp = sub.add_parser("schema", help="print the JSON Schema of a scene")
    sp.add_argument("--out", help="write to this file instead of stdout")
    sp.set_defaults(func=cmd_schema)

    sp = sub.add_parser("plugins", help="list registered forcing schemes, interactions, ...")
    sp.set_defaults(func=cmd_plugins)

    sp = sub.add_parser("run", help="run a scene and write DIR/summary.json")
    scene_args(sp)
    sp.add_argument("--out", help="output folder (default runs/<scene name>)")
    sp.add_argument("--threads", type=_positive_int, help="numba and FFT threads (default: all cores)")
    sp.add_argument("--progress", type=int, metavar="N",
                    help="progress line every N steps (0: off; default: the scene's "
                         "output.progress, auto: every few seconds once a run takes over 3 s)")
    sp.add_argument("--quiet", action="store_true", help="do not print the summary")
    sp.add_argument("--allow-scene-change", action="store_true",
                    help="restart although the scene differs from the checkpoint's beyond "
                         "time.end/steps, output and averaging (the differences are listed)")
    sp.add_argument("--overwrite", action="store_true",
                    help="clear an earlier run's outputs in --out (refused without it)")
    sp.add_argument("--rerun", metavar="out.rrd|spawn|connect[=ADDR]",
                    help="stream to Rerun: save a recording, open a viewer, or connect to one")
    sp.add_argument("--restart", metavar="CKPT",
                    help="continue from a checkpoint file (or the newest in a folder)")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("compare", help="run every combination of --vary values; table and plot "
                                         "of error against run time",
                        epilog="exit status: 0 when every run finished (with or without a reference "
                               "to plot), 1 when any run failed, went unstable or timed out, 2 for "
                               "bad input (nothing runs), 130 when Ctrl-C or SIGTERM stopped it (runs "
                               "in progress save a checkpoint; the table so far is written)")
    scene_args(sp)
    sp.add_argument("--vary", action="append", metavar="KEY=V1,V2,...", required=True,
                    help="a config key and its values (repeatable; runs are the product)")
    sp.add_argument("--out", required=True, help="output folder (compare.csv, compare.json, compare.png, runs/)")
    sp.add_argument("--jobs", type=int, default=1, help="runs at a time, each in its own process")
    sp.add_argument("--threads", type=_positive_int, help="threads per run (default: cores / jobs)")
    sp.add_argument("--order-key", help="the --vary key that is the resolution (default: the last numeric one)")
    sp.add_argument("--timeout", type=float, help="seconds allowed per run")
    sp.add_argument("--metric", action="append", metavar="KEY",
                    help="a summary.json quantity to tabulate, as a dotted path, e.g. "
                         "diagnostics.kinetic_energy or diagnostics.particles.mean_velocity.2 "
                         "(repeatable; a column each in compare.csv and compare.json)")
    sp.set_defaults(func=cmd_compare)

    sp = sub.add_parser("study", help="run a parameter study file: grid, derived values, "
                                       "metrics, root search, table and figures (docs/study.md)",
                        epilog="exit status: 0 when every run finished and every search found its "
                               "root, 1 when any did not, 2 for bad input (nothing runs), 130 when "
                               "Ctrl-C or SIGTERM stopped it (finished runs are kept; run the same "
                               "command again to resume)")
    sp.add_argument("file", help="study YAML file")
    sp.add_argument("--out", required=True, help="output folder (study.csv, study.json, figures, "
                                                 "runs/<hash>/)")
    sp.add_argument("--jobs", type=_positive_int, help="runs at a time in the local pool (default 1)")
    sp.add_argument("--threads", type=_positive_int,
                    help="threads per run (default: cores / jobs, or a Dask worker's share)")
    where = sp.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run on this Dask distributed scheduler (extra dask; the workers "
                            "must see --out)")
    where.add_argument("--local-cluster", type=_positive_int, metavar="N",
                       help="run on a local Dask cluster of N worker threads (extra dask)")
    sp.add_argument("--retry-failed", action="store_true",
                    help="run again the points that failed (invalid, unstable, failed) instead "
                         "of keeping their rows")
    sp.set_defaults(func=cmd_study)

    sp = sub.add_parser("plot", help="draw the time series and declared figures of a finished run")
    sp.add_argument("dir", help="run folder (holds timeseries.csv, profiles/)")
    sp.set_defaults(func=cmd_plot)

    from ibmflow.diagnostics.focusing import add_parser as add_focusing

    add_focusing(sub)
    return p


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as a user reads them: ``warning: ...``, without the source line."""
    return f"warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    import warnings

    args = build_parser().parse_args(argv)
    shown = warnings.formatwarning
    warnings.formatwarning = _format_warning
    try:
        return args.func(args)
    finally:
        warnings.formatwarning = shown


if __name__ == "__main__":
    sys.exit(main())
