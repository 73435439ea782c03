"""A corpus of bad scenes generated from examples/ by mutation: wrong types, out-of-range and
non-finite values, unknown keys, missing sections, broken YAML, bad bytes. Every one must end in
exit 2 with a message naming the field (or the file), in under 10 s, through ``ibmflow validate``
and ``ibmflow run --out`` alike, with no traceback and the output folder untouched."""

from __future__ import annotations

import contextlib
import copy
import io
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ibmflow.cli import main
from ibmflow.registry import REGISTRIES

ROOT = Path(__file__).resolve().parents[1]
LIMIT_S = 10.0
FREE_TEXT = {"name", "description", "target", "file", "folder"}


@dataclass
class Case:
    id: str
    content: bytes
    where: str  # a field path (a prefix of the error's, or the reverse), or "FILE"
    sets: list[str] = field(default_factory=list)
    subprocess: bool = False  # run in a child process (memory- or time-hungry if the fix breaks)


def _examples() -> dict[str, dict]:
    out = {}
    hertz = "hertz_mindlin" in REGISTRIES["interactions"]
    for p in sorted((ROOT / "examples").glob("*.yaml")):
        if p.stem == "hertz_dry" and not hertz:
            continue
        out[p.stem] = yaml.safe_load(p.read_text())
    return out


def _leaves(node, path=()):
    """(path, value) of every scalar in the scene, lists of numbers included element-wise."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    else:
        yield path, node


def _mappings(node, path=()):
    if isinstance(node, dict):
        yield path, node
        for k, v in node.items():
            yield from _mappings(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _mappings(v, path + (i,))


def _set(data, path, value):
    data = copy.deepcopy(data)
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return data


def _dump(data) -> bytes:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True).encode()


def _dotted(path) -> str:
    return ".".join(str(p) for p in path)


def _is_quantity(value) -> bool:
    if isinstance(value, bool) or value is None:
        return False
    if isinstance(value, (int, float)):
        return True
    try:
        float(str(value).split()[0])
        return True
    except (ValueError, IndexError):
        return False


NUMBER_MUTATIONS = [
    ("text", "abc"),
    ("nan", float("nan")),
    ("inf", float("inf")),
    ("-inf", float("-inf")),
    ("bool", True),
    ("mapping", {"value": 1}),
    ("inf_unit", "inf m"),
    ("nan_unit", "nan um"),
    ("bad_unit", "3 parsecs"),
    ("huge_exponent", "1e999 m"),
]
CHOICE_MUTATIONS = [("choice", "not_a_choice"), ("number", 17), ("list", [1, 2])]
# fields that must be positive, wherever an example has them
POSITIVE = {"lengths", "cells", "radius", "density", "viscosity", "end", "cfl", "steps",
            "steps_per_contact", "count", "normal_stiffness", "youngs_modulus", "hamaker",
            "cutoff", "outer_range", "max_substeps"}


def _corpus() -> list[Case]:
    cases: list[Case] = []
    examples = _examples()
    for name, data in examples.items():
        leaves = [(p, v) for p, v in _leaves(data) if p and p[-1] not in FREE_TEXT]
        for n, (path, value) in enumerate(leaves):
            where = _dotted(path)
            if _is_quantity(value):
                # three mutations per number, rotating through the families
                for k in range(3):
                    tag, bad = NUMBER_MUTATIONS[(3 * n + k) % len(NUMBER_MUTATIONS)]
                    cases.append(Case(f"{name}:{where}={tag}", _dump(_set(data, path, bad)), where))
                key = next((p for p in reversed(path) if isinstance(p, str)), "")
                if key in POSITIVE:
                    cases.append(Case(f"{name}:{where}=-1", _dump(_set(data, path, -1)), where))
            elif isinstance(value, str):
                tag, bad = CHOICE_MUTATIONS[n % len(CHOICE_MUTATIONS)]
                # a kind names its section: the error is at the section
                target = _dotted(path[:-1]) if path[-1] == "kind" else where
                cases.append(Case(f"{name}:{where}={tag}", _dump(_set(data, path, bad)), target))
        for path, node in _mappings(data):
            where = _dotted(path + ("colourr",))
            cases.append(Case(f"{name}:{where}(unknown)", _dump(_set(data, path + ("colourr",), 1))
                              if path else _dump({**data, "colourr": 1}), where))
        for section in ("domain", "time"):
            cut = {k: v for k, v in data.items() if k != section}
            cases.append(Case(f"{name}:-{section}", _dump(cut), section))
        cases.append(Case(f"{name}:domain=list", _dump({**data, "domain": [1, 2, 3]}), "domain"))
        cases.append(Case(f"{name}:time=text", _dump({**data, "time": "soon"}), "time"))
        cases += _broken_yaml(name, (ROOT / "examples" / f"{name}.yaml").read_text())
    cases += _whole_file_cases()
    cases += _override_cases()
    return cases


def _broken_yaml(name: str, text: str) -> list[Case]:
    """Text-level damage: each is not YAML, or YAML that is refused as a whole."""
    lines = text.splitlines(keepends=True)
    body = [i for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")]
    first = body[0]
    nested = next(i for i in body if lines[i].startswith("  "))
    out = [
        Case(f"{name}:unterminated_quote", ("name: 'unterminated\n" + text).encode(), "FILE"),
        Case(f"{name}:stray_bracket", (text + "]\n").encode(), "FILE"),
        Case(f"{name}:tab_indent", "".join(
            line.replace("  ", "\t", 1) if i == nested else line
            for i, line in enumerate(lines)).encode(), "FILE"),
        Case(f"{name}:duplicate_key", (text + "time: {steps: 1}\n").encode(), "FILE"),
        Case(f"{name}:key_value_value", (text + "fluid: a: b\n").encode(), "FILE"),
        Case(f"{name}:truncated_flow", (text + "gravity: [0, 0,\n").encode(), "FILE"),
        Case(f"{name}:undefined_alias", (text + "averaging: *nowhere\n").encode(), "FILE"),
        Case(f"{name}:nul_byte", ("".join(lines[:first + 1]) + "\x00" +
                                  "".join(lines[first + 1:])).encode(), "FILE"),
        Case(f"{name}:latin1", ("description: caf\u00e9 \u00e0 la cr\u00e8me\n" + text)
             .encode("latin-1", errors="replace"), "FILE"),
        Case(f"{name}:top_level_list", b"- " + text.encode().replace(b"\n", b"\n  "), "FILE"),
    ]
    return out


def _whole_file_cases() -> list[Case]:
    import random

    rng = random.Random(13)
    bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
    for i in range(1, 9):  # 10^9 values once expanded
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        bomb += f"{cur}: &{cur} [{', '.join(['*' + prev] * 10)}]\n"
    base = (ROOT / "examples" / "square_duct.yaml").read_text()
    return [
        Case("binary:random", bytes(rng.randrange(256) for _ in range(4096)), "FILE"),
        Case("binary:zeros", b"\x00" * 1024, "FILE"),
        Case("binary:utf16", base.encode("utf-16"), "FILE"),
        Case("binary:png_header", b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "FILE"),
        Case("yaml:empty", b"", "domain"),
        Case("yaml:scalar", b"42\n", "FILE"),
        Case("yaml:two_documents", (base + "---\n" + base).encode(), "FILE"),
        Case("yaml:deep_flow", ("name: " + "[" * 10000 + "]" * 10000 + "\n").encode(), "FILE",
             subprocess=True),
        Case("yaml:deep_block", "".join(" " * i + f"k{i}:\n" for i in range(3000)).encode(),
             "FILE", subprocess=True),
        Case("yaml:billion_laughs_key", (bomb + base).encode(), "FILE", subprocess=True),
        Case("yaml:billion_laughs_value", (bomb + base.replace("name: square_duct", "name: *i"))
             .encode(), "FILE", subprocess=True),
        Case("yaml:recursive_alias", (base + "gravity: &g [0, 0, *g]\n").encode(), "FILE"),
        Case("yaml:merge_chain", (base + "".join(
            f"x{i}: &x{i} {{<<: *x{i - 1}}}\n" if i else "x0: &x0 {v: 1}\n"
            for i in range(3000))).encode(), "FILE", subprocess=True),
    ]


def _override_cases() -> list[Case]:
    base = (ROOT / "examples" / "square_duct.yaml").read_bytes()
    dry = (ROOT / "examples" / "dry_packing.yaml").read_bytes()
    couette = (ROOT / "examples" / "couette_sphere.yaml").read_bytes()
    return [
        Case("set:cells_memory", base, "domain.cells", ["domain.cells=[20000,20000,20000]"]),
        Case("set:particles_memory", dry, "particles", ["particles.groups.0.count=1000000000000"]),
        Case("set:lattice_memory", dry, "particles",
             ["particles.groups.0={kind: lattice, n: [100000, 100000, 100000], radius: 1e-9, "
              "density: 1}"]),
        Case("set:dt_negative", base, "time.dt", ["time.dt=-1"]),
        Case("set:no_equals", base, "--set", ["time.dt"]),
        Case("set:bad_index", base, "domain.cells.7", ["domain.cells.7=3"]),
        Case("set:through_scalar", base, "name", ["name.first=3"]),
        Case("set:deep_value", base, "name", ["name=" + "[" * 500 + "]" * 500]),
        Case("set:duplicate_in_value", base, "fluid", ["fluid={density: 1, density: 2}"]),
        Case("set:overlap", dry, "particles",
             ["particles.groups.0={kind: list, items: [{position: [4 um, 4 um, 10 um], radius: 1 um, "
              "density: 2500}, {position: [4.5 um, 4 um, 10 um], radius: 1 um, density: 2500}]}"]),
        Case("set:through_wall", dry, "particles",
             ["particles.groups.0={kind: list, items: [{position: [4 um, 4 um, 0.3 um], "
              "radius: 1 um, density: 2500}]}"]),
        Case("set:bigger_than_periodic_box", couette, "particles",
             ["particles.groups.0.items.0.radius=1.5"]),
        Case("set:max_attempts", dry, "particles.groups.0.max_attempts",
             ["particles.groups.0.max_attempts=1000000000"]),
        Case("set:bool_cells", base, "domain.cells", ["domain.cells=[4, true, 32]"]),
        Case("set:int_bool", base, "output.guard.keep_last_good", ["output.guard.keep_last_good=1"]),
        Case("set:spacing_tiny", base, "domain", ["domain.cells=null", "domain.spacing=1e-300"]),
        Case("set:region_outside", dry, "particles", ["particles.groups.0.region.upper.0=1e30"]),
        Case("set:averaging_after_end", base, "averaging.start", ["averaging.start=1"]),
        Case("set:zero_bulk_velocity", base, "driving.value", ["driving.value=0"]),
        Case("set:zero_amplitude", (ROOT / "examples" / "taylor_green.yaml").read_bytes(),
             "initial.amplitude", ["initial.amplitude=0"]),
        Case("set:zero_superficial_velocity", (ROOT / "examples" / "zick_homsy.yaml").read_bytes(),
             "driving.value", ["driving.value=0"]),
    ]


CORPUS = _corpus()


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def _in_process(argv: list[str]) -> tuple[object, str, float]:
    """(exit code or the exception, stdout + stderr, seconds) of ibmflow.cli.main(argv)."""
    out = io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(int(LIMIT_S) + 1)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            try:
                code: object = main(argv)
            except SystemExit as exc:
                code = exc.code
    except _Hang:
        code = "hang"
    except Exception as exc:  # a traceback: the failure this corpus looks for
        code = f"{type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), time.perf_counter() - t0


CHILD = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
from ibmflow.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _child(argv: list[str]) -> tuple[object, str, float]:
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-c", CHILD, *argv], capture_output=True, text=True,
                           timeout=LIMIT_S + 20)  # the child's imports take a few seconds
    except subprocess.TimeoutExpired:
        return "hang", "", time.perf_counter() - t0
    return r.returncode, r.stdout + r.stderr, time.perf_counter() - t0


def _error_lines(text: str) -> list[tuple[str, str]]:
    """(location, message) of each error line of a ConfigError (or argparse / loader line)."""
    out = []
    for line in text.splitlines():
        if line.startswith("  ") and ": " in line:
            loc, msg = line.strip().split(": ", 1)
            out.append((loc, msg))
    return out


def _names(case: Case, path: Path, text: str) -> bool:
    errors = _error_lines(text)
    if case.where == "FILE":
        return any(loc.startswith(str(path)) for loc, _ in errors) or str(path) in text
    if case.where == "--set":
        return "--set" in text
    return any(loc == case.where or loc.startswith(case.where + ".")
               or case.where.startswith(loc + ".") for loc, _ in errors)


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 150
    assert len({c.id for c in CORPUS}) == len(CORPUS)


def test_bad_input_corpus(tmp_path):
    failures = []
    t_start = time.perf_counter()
    slowest = (0.0, "")
    for n, case in enumerate(CORPUS):
        scene = tmp_path / f"case{n}.yaml"
        scene.write_bytes(case.content)
        sets = [a for s in case.sets for a in ("--set", s)]
        out = tmp_path / f"out{n}"
        out.mkdir()
        (out / "keep.txt").write_text("earlier results")
        before = _tree(out)
        fresh = tmp_path / f"fresh{n}"
        runner = _child if case.subprocess else _in_process
        for argv in (["validate", str(scene), *sets],
                     ["run", str(scene), "--out", str(out), "--threads", "1", *sets],
                     ["run", str(scene), "--out", str(fresh), "--threads", "1", *sets]):
            code, text, seconds = runner(argv)
            slowest = max(slowest, (seconds, f"{case.id} {argv[0]}"))
            problem = None
            if code == "hang" or seconds > LIMIT_S:
                problem = f"took {seconds:.1f} s"
            elif code != 2:
                problem = f"exit {code!r}"
            elif "Traceback" in text:
                problem = "traceback"
            elif not _names(case, scene, text):
                problem = f"does not name {case.where}"
            elif _tree(out) != before:
                problem = "changed the output folder"
            elif fresh.exists():
                problem = "created the output folder"
            if problem:
                failures.append(f"{case.id} [{argv[0]}]: {problem}\n    {text.strip()[:400]}")
                break
    total = time.perf_counter() - t_start
    print(f"{len(CORPUS)} bad inputs in {total:.1f} s; slowest {slowest[0]:.2f} s ({slowest[1]})")
    assert not failures, f"{len(failures)} of {len(CORPUS)} bad inputs:\n" + "\n".join(failures)
