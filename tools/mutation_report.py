"""Mutation testing of the core model modules with mutmut; writes results/mutation.md (``make mutation``).

Each module in :data:`MODULES` is mutated alone, in a work folder of its own
(``.cache/mutation/<name>/``: links to ``harness/`` and ``tests/`` and a ``pyproject.toml`` whose
``[tool.mutmut]`` is the repository's plus that module's ``only_mutate`` and tests), and each mutant
runs only the module's tests that reach the mutated function (mutmut's per-function coverage).
mutmut keeps its verdicts there, so a run that was stopped goes on where it was. Survivors judged
harmless are listed with one reason each in ``tools/mutation_survivors.toml``; any other survivor is
reported as unexplained. The planted regressions of :data:`PLANTED` are applied one at a time to a
copy of the package and must each fail their named test. The report is written atomically.

Usage: ``python tools/mutation_report.py [--only NAME ...] [--jobs N] [--report-only]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
WORK = REPO / ".cache" / "mutation"
REPORT = REPO / "results" / "mutation.md"
SURVIVORS = Path(__file__).with_name("mutation_survivors.toml")
TARGET_KILLED = 0.85


@dataclass(frozen=True)
class Module:
    name: str
    source: str  # path of the module, from the repository root
    tests: tuple[str, ...]  # pytest node ids under tests/ (files or tests) that exercise it


MODULES = (
    Module(
        "almanac",
        "harness/sensors/gnss/almanac.py",
        ("test_gnss_almanac.py", "test_gnss_geometry.py", "test_gnss_dop.py"),
    ),
    Module("scintillation", "harness/sensors/gnss/scintillation.py", ("test_gnss_scintillation.py",)),
    Module("imu", "harness/sensors/imu.py", ("test_imu.py",)),
    Module("fixedpoint", "harness/vision/fixedpoint.py", ("test_fixedpoint_rounding.py", "test_hw_model_pkg.py")),
    Module("vhdl_model", "harness/hw/vhdl_model.py", ("test_hw_model_pkg.py", "test_fixedpoint_rounding.py")),
    Module("preprocess", "harness/vision/preprocess.py", ("test_otsu_reference.py", "test_preprocess.py")),
    Module("windows", "harness/vision/windows.py", ("test_bitplanes.py",)),
    Module("bitpack", "harness/vision/bitpack.py", ("test_bitpack.py", "test_bitplanes.py")),
    Module("bitplanes", "harness/vision/bitplanes.py", ("test_bitplanes.py",)),
    Module(
        "matching",
        "harness/vision/matching.py",
        ("test_matching.py", "test_matching_covariance.py", "test_matching_window.py"),
    ),
    Module("strapdown", "harness/fusion/strapdown.py", ("test_jacobians.py", "test_ekf_units.py")),
    Module("measurement", "harness/fusion/measurement.py", ("test_ekf_units.py",)),
    Module("ekf", "harness/fusion/ekf.py", ("test_jacobians.py", "test_ekf_units.py")),
)


@dataclass(frozen=True)
class Planted:
    """A regression found earlier: ``old`` replaced by ``new`` in ``source`` must fail ``test``."""

    what: str
    source: str
    old: str
    new: str
    test: str
    regenerate_vhdl: bool = False


PLANTED = (
    Planted(
        "almanac: sign of the Omega_dot_e * toa term flipped",
        "harness/sensors/gnss/almanac.py",
        "* tk - OMEGA_E_RPS * toa",
        "* tk + OMEGA_E_RPS * toa",
        "tests/test_gnss_almanac.py::test_ecef_matches_the_independent_is_gps_200_reference",
    ),
    Planted(
        "almanac: Omega_dot dropped",
        "harness/sensors/gnss/almanac.py",
        '(self._column("omega_dot_rps") - OMEGA_E_RPS) * tk',
        "(-OMEGA_E_RPS) * tk",
        "tests/test_gnss_almanac.py::test_orbit_plane_node_and_inclination_in_the_week_start_frame",
    ),
    Planted(
        "fixed point: alpha rounded with floor, VHDL package regenerated",
        "harness/vision/fixedpoint.py",
        "np.rint(np.abs(alpha) * 2.0**frac)",
        "np.floor(np.abs(alpha) * 2.0**frac)",
        "tests/test_fixedpoint_rounding.py::test_alpha_magnitudes_are_rounded_to_nearest",
        regenerate_vhdl=True,
    ),
    Planted(
        "Otsu replaced by the mean",
        "harness/vision/preprocess.py",
        "    return int(otsu_level(gray_histogram(values)))\n",
        "    return int(values.mean())\n",
        "tests/test_otsu_reference.py::test_threshold_is_not_the_mean_on_a_skewed_histogram",
    ),
    Planted(
        "vision Jacobian: attitude columns sign-flipped",
        "harness/fusion/ekf.py",
        "h[:, 6:9] = lever",
        "h[:, 6:9] = -lever",
        "tests/test_jacobians.py::test_vision_jacobian_matches_the_simulated_view",
    ),
)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _work_folder(module: Module) -> Path:
    """The module's work folder with its pyproject.toml (repository's, [tool.mutmut] completed)."""
    folder = WORK / module.name
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("harness", "tests", "README.md", "LICENSE"):
        link = folder / name
        if not link.is_symlink():
            link.symlink_to(REPO / name)
    text = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    config = dict(tomllib.loads(text)["tool"]["mutmut"])
    config["only_mutate"] = [module.source]
    config["pytest_add_cli_args_test_selection"] = [
        f"tests/{t}" for t in module.tests if (REPO / "tests" / t.split("::")[0]).exists()
    ]
    head, _, rest = text.partition("[tool.mutmut]\n")
    tail = rest[rest.index("\n[") :] if "\n[" in rest else ""
    table = "".join(f"{key} = {_toml_value(value)}\n" for key, value in config.items())
    (folder / "pyproject.toml").write_text(f"{head}[tool.mutmut]\n{table}{tail}", encoding="utf-8")
    return folder


def run_module(module: Module, jobs: int) -> float:
    """Run mutmut on one module (resuming earlier verdicts); return the wall time in s."""
    folder = _work_folder(module)
    start = time.monotonic()
    cmd = [str(Path(sys.executable).with_name("mutmut")), "run", "--max-children", str(jobs)]
    with open(folder / "mutmut.log", "w", encoding="utf-8") as log:
        subprocess.run(cmd, cwd=folder, stdout=log, stderr=subprocess.STDOUT, check=True)
    return time.monotonic() - start


STATUS = {1: "killed", 3: "killed", 0: "survived", 33: "no tests", 5: "no tests"}
STATUS |= {code: "timeout" for code in (36, 24, -24, 152, 255)}
VERDICTS = ("killed", "survived", "timeout", "no tests", "not run")


def verdicts(module: Module) -> dict[str, str]:
    """Mutant name -> killed / survived / timeout / other, from mutmut's meta file."""
    meta = WORK / module.name / "mutants" / (module.source + ".meta")
    if not meta.exists():
        return {}
    codes = json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]
    return {name: STATUS.get(code, "other" if code is not None else "not run") for name, code in codes.items()}


def check_planted(planted: Planted) -> bool:
    """True when the named test passes on the package as it is and fails with the regression."""
    outcomes = []
    for plant in (False, True):
        with tempfile.TemporaryDirectory(prefix="planted-") as tmp:
            root = Path(tmp)
            shutil.copytree(REPO / "harness", root / "harness", ignore=shutil.ignore_patterns("__pycache__"))
            shutil.copytree(REPO / "tests", root / "tests", ignore=shutil.ignore_patterns("__pycache__"))
            shutil.copy2(REPO / "pyproject.toml", root / "pyproject.toml")
            env = {**os.environ, "PYTHONPATH": str(root)}
            if plant:
                path = root / planted.source
                text = path.read_text(encoding="utf-8")
                if text.count(planted.old) != 1:
                    raise RuntimeError(f"{planted.what}: {planted.old!r} is not once in {planted.source}")
                path.write_text(text.replace(planted.old, planted.new), encoding="utf-8")
                if planted.regenerate_vhdl:
                    code = "from harness.hw.vhdl_model import write_model_package; write_model_package()"
                    subprocess.run([sys.executable, "-c", code], cwd=root, env=env, check=True)
            cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:randomly", "-p", "no:cacheprovider"]
            proc = subprocess.run([*cmd, planted.test], cwd=root, env=env, capture_output=True)
            outcomes.append(proc.returncode)
    return outcomes[0] == 0 and outcomes[1] == 1


def kept_results(report: Path) -> dict[str, tuple[str, list[str]]]:
    """Module name -> (its table row, its survivor lines) in an existing report: what a module whose
    verdicts are not in the work folder (a fresh clone, a cleared cache) keeps until it is run again."""
    if not report.exists():
        return {}
    kept: dict[str, tuple[str, list[str]]] = {}
    names = {m.name for m in MODULES}
    lines = report.read_text(encoding="utf-8").splitlines()
    for line in lines:
        name = line.split("|")[1].strip() if line.startswith("| ") else ""
        if name in names:
            kept[name] = (line, [s for s in lines if s.startswith(f"- {name} `")])
    return kept


def write_report(rows: list[tuple[Module, dict[str, str], float | None]], planted: list[tuple[Planted, bool]]) -> None:
    """results/mutation.md, written to a temporary file and renamed. A module with no verdicts in the
    work folder keeps its row and survivors from the report being replaced."""
    judged: dict[str, dict[str, str]] = tomllib.loads(SURVIVORS.read_text(encoding="utf-8"))
    kept = kept_results(REPORT)
    lines = [
        "# Mutation testing",
        "",
        "Made by `make mutation` (tools/mutation_report.py, mutmut): each module is mutated alone and each",
        "mutant runs only the listed tests that reach the mutated function. Killed % counts timeouts as",
        "killed and is taken over all mutants; the goal is >= 85 % per module. `no tests`: mutants in",
        "functions none of the listed tests calls; `not run`: not reached yet (a stopped run).",
        "mutmut leaves decorated functions alone, so the numba-compiled ones (`bitpack`'s packing, the",
        "gray histogram and `otsu_level` in `preprocess`) are not mutated: their tests compare them with",
        "independent references instead (numpy's packbits on every byte and level, np.bincount, OpenCV's",
        "Otsu on 600 histograms). A module whose source changed after its run keeps its old verdicts",
        "until `make mutation` reruns it; a module not in `.cache/mutation/` keeps its row and survivors from",
        "the report it replaces.",
        "",
        "| module | source | tests | killed | survived | timeout | no tests | not run | total | killed % | minutes |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    notes: list[str] = []
    for module, result, seconds in rows:
        if not result and module.name in kept:
            row, survivors = kept[module.name]
            lines.append(row)
            notes += survivors
            continue
        count = {s: sum(1 for v in result.values() if v == s) for s in VERDICTS}
        total = len(result)
        share = f"{100.0 * (count['killed'] + count['timeout']) / total:.1f}" if total else "not run"
        minutes = f"{seconds / 60:.0f}" if seconds is not None else ""
        tests = ", ".join(f"`{t}`" for t in module.tests)
        cells = " | ".join(str(count[s]) for s in VERDICTS)
        lines.append(f"| {module.name} | `{module.source}` | {tests} | {cells} | {total} | {share} | {minutes} |")
        reasons = judged.get(module.name, {})
        for name in sorted(n for n, v in result.items() if v == "survived"):
            short = name.rsplit(".", 1)[-1]
            notes.append(f"- {module.name} `{short}`: {reasons.get(short, '**not judged yet**')}")
    lines += ["", "## Survivors", "", "Why each is harmless (`mutmut show` in `.cache/mutation/<module>/`).", ""]
    lines += notes or ["(none)"]
    lines += ["", "## Planted regressions", "", "| regression | killed by | killed |", "| --- | --- | --- |"]
    lines += [f"| {p.what} | `{p.test}` | {'yes' if ok else '**no**'} |" for p, ok in planted]
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=REPORT.parent, suffix=".tmp", delete=False, encoding="utf-8") as out:
        out.write("\n".join(lines) + "\n")
    os.replace(out.name, REPORT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", choices=[m.name for m in MODULES], help="modules, in this order")
    parser.add_argument("--jobs", type=int, default=2, help="mutants run in parallel")
    parser.add_argument("--report-only", action="store_true", help="write the report from the verdicts kept")
    args = parser.parse_args()
    by_name = {m.name: m for m in MODULES}
    chosen = [by_name[name] for name in args.only] if args.only else list(MODULES)  # in the order given
    times: dict[str, float] = json.loads((WORK / "times.json").read_text()) if (WORK / "times.json").exists() else {}
    for module in chosen if not args.report_only else []:
        times[module.name] = run_module(module, args.jobs)
        (WORK / "times.json").write_text(json.dumps(times, indent=1))
        print(f"{module.name}: {times[module.name] / 60:.1f} min", flush=True)
    planted = [(p, check_planted(p)) for p in PLANTED]
    write_report([(m, verdicts(m), times.get(m.name)) for m in MODULES], planted)
    print(f"wrote {REPORT.relative_to(REPO)}")


if __name__ == "__main__":
    main()
