"""The ``harness`` command line: parse, call one function, print. No logic lives here.

Every user-facing problem (:class:`~harness.errors.HarnessError`) is printed without a
traceback and exits with status 2.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table as RichTable
from rich.text import Text

from harness.errors import HarnessError
from harness.resources import DATA_DIR, SCENARIOS_DIR, SOURCE_ROOT

__all__ = ["app", "main"]

app = typer.Typer(
    help="GNSS-denied UAV navigation benchmark: fly a mission over a map tile and tabulate the results.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)
# Piped output (CI logs, `| tee`) gets wide tables instead of rich's 80-column default.
_out = Console(width=None if sys.stdout.isatty() else 160)
_err = Console(stderr=True, width=None if sys.stderr.isatty() else 160)

DEFAULT_SCENARIO = "default"
_SCENARIO_HELP = "a TOML file, or the name of a shipped scenario (see `harness list`)"
DEFAULT_MODEL_PATH = DATA_DIR / "svr_model.json"  # = harness.vision.svr.DEFAULT_MODEL_PATH (not imported: heavy)
_STAGE_LABELS = {"flight": "JSBSim flight (sim s)", "camera": "camera frames"}


@contextmanager
def _progress(quiet: bool) -> Iterator[Callable[[str, float, float], None] | None]:
    """A progress callback (stage, done, total) drawing one bar per stage, or None when quiet."""
    if quiet:
        yield None
        return
    tasks: dict[str, TaskID] = {}
    columns = (TextColumn("{task.description:<24}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"))
    with Progress(*columns, TimeElapsedColumn(), console=_err, transient=False) as bar:

        def update(stage: str, done: float, total: float) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(_STAGE_LABELS.get(stage, stage), total=total)
            bar.update(tasks[stage], completed=done, total=total)

        yield update


@contextmanager
def _status(message: str, quiet: bool) -> Iterator[Callable[[str], None]]:
    """A spinner with a changing message on stderr, or a silent stand-in when quiet."""
    if quiet:
        yield lambda text: None
        return
    with _err.status(message) as status:
        yield lambda text: status.update(text)


def _print_table(
    title: str, columns: tuple[str, ...], rows: tuple[tuple[str, ...], ...], console: Console | None = None
) -> None:
    """A rich table. Cells are plain text (a label such as ``[stream 1/10]`` is not markup); the first
    column (the row's name, e.g. a pipeline) is never cut or wrapped, and narrow numbers fold rather
    than end in an ellipsis."""
    table = RichTable(title=title, title_justify="left")
    names = [str(r[0]) for r in rows] + [columns[0]] if columns else []
    for i, c in enumerate(columns):
        if i == 0:
            table.add_column(c, no_wrap=True, min_width=max(len(n) for n in names))
        else:
            table.add_column(c, overflow="fold")
    for r in rows:
        table.add_row(*(Text(str(cell)) for cell in r))
    (console or _out).print(table)


def _version(show: bool) -> None:
    if not show:
        return
    from harness import __version__
    from harness.io.results import git_state

    commit = git_state(SOURCE_ROOT)["commit"]
    _out.print(f"harness {__version__}" + (f" (git {commit[:12]})" if commit else ""), highlight=False)
    raise typer.Exit


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version (and git commit) and exit."
        ),
    ] = False,
) -> None:
    """GNSS-denied UAV navigation benchmark: fly a mission over a map tile and tabulate the results."""


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help=f"Scenario: {_SCENARIO_HELP}.", show_default=True)] = DEFAULT_SCENARIO,
    results: Annotated[Path, typer.Option("--results", help="Folder under which the run folder is created.")] = Path(
        "results/runs"
    ),
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace an earlier run folder of the same scenario and hash instead of numbering a new one.",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars; print only the table.")] = False,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="Open the Rerun viewer on run.rrd afterwards, when one can be shown.")
    ] = False,
    rtl_stream: Annotated[
        int | None,
        typer.Option(
            "--rtl-stream",
            min=0,
            help="rtl-* pipelines: push every N-th frame pixel by pixel through the VHDL streaming wrapper "
            "in GHDL (overrides timing.rtl_stream_every; 0 = off). Slow: about 1 s per frame for the ROM.",
        ),
    ] = None,
    model: Annotated[
        Path | None,
        typer.Option(
            "--model",
            help="SVR model JSON (from `harness train --model PATH`) for the svr-* and rtl-* pipelines; "
            "overrides pipelines.svr_model (default: the shipped model).",
        ),
    ] = None,
    plot_format: Annotated[
        str,
        typer.Option(
            "--plot-format",
            help="Comma-separated formats of every plot in the run folder: png, svg, pdf (e.g. png,svg,pdf).",
        ),
    ] = "png",
    allow_empty: Annotated[
        bool,
        typer.Option(
            "--allow-empty",
            help="Exit 0 even when no vision pipeline used a single fix (otherwise a warning and exit 3).",
        ),
    ] = False,
    mavlink: Annotated[
        str | None,
        typer.Option(
            "--mavlink",
            help="After the run, stream its telemetry (the messages of telemetry.tlog, with HEARTBEATs) to this "
            "pymavlink address, e.g. udpout:127.0.0.1:14550 where QGroundControl and MAVProxy listen. "
            "Loopback only unless --mavlink-allow-remote.",
        ),
    ] = None,
    mavlink_speedup: Annotated[
        float,
        typer.Option(
            "--mavlink-speedup", min=0.0, help="Stream pace: sim seconds per wall second (1 = real time, 0 = at once)."
        ),
    ] = 1.0,
    mavlink_allow_remote: Annotated[
        bool,
        typer.Option(
            "--mavlink-allow-remote", help="Allow --mavlink to send to another machine, a broadcast or a serial port."
        ),
    ] = False,
    workers: Annotated[
        int,
        typer.Option(
            "--workers",
            "-j",
            min=1,
            help="Processes for the camera's scenes (developed in order after), the two reference runs and "
            "the matching grid, then for the vision runs (one per pipeline), which are independent once the "
            "frames and sensor records exist; with more than one the tiles also decode while JSBSim flies. The "
            "results do not depend on it; the measured wall times per frame do, when the workers share cores.",
        ),
    ] = 1,
) -> None:
    """Fly SCENARIO once, run INS only, INS + GNSS and every compared vision pipeline on the same sensor
    records, and write results/runs/<name>-<hash>/ (tables, plots, run.rrd, telemetry.tlog, manifest)."""
    from harness.scenario import load_scenario

    formats = [f.strip().lower() for f in plot_format.split(",") if f.strip()]
    allowed = ("png", "svg", "pdf")  # = harness.eval.plots.PLOT_FORMATS, checked before matplotlib loads
    if not formats or any(f not in allowed for f in formats):
        raise typer.BadParameter(f"{plot_format!r}: formats are a comma-separated list of {', '.join(allowed)}")
    if mavlink is not None:
        from harness.io.mavlink_out import check_stream_target

        check_stream_target(mavlink, allow_remote=mavlink_allow_remote)  # before the flight, not after
    loaded = load_scenario(scenario)  # validate before the heavy imports below
    if rtl_stream is not None:
        loaded = loaded.with_overrides({"timing": {"rtl_stream_every": rtl_stream}})
    if model is not None:
        loaded = loaded.with_overrides({"pipelines": {"svr_model": model.resolve()}})
    from harness.eval.report import compute_table, empty_vision_warning, navigation_table, run_errors, summary_table
    from harness.io.run_folder import write_run
    from harness.mission import run_mission

    if not quiet:
        _err.print(f"scenario [bold]{loaded.name}[/] (hash {loaded.content_hash()}, seed {loaded.seed})")
    with _progress(quiet) as progress:
        result = run_mission(loaded, progress, workers)
    folder = write_run(result, results, repo=SOURCE_ROOT, overwrite=overwrite, plot_formats=formats)
    nav, summary = navigation_table(run_errors(result)), summary_table(result)
    _print_table(f"{loaded.name}: horizontal navigation error", nav.columns, nav.rows)
    if not quiet:
        compute = compute_table(result)
        _print_table("compute (measured on this machine)", compute.columns, compute.rows)
        _print_table(f"{loaded.name}: flight", summary.columns, summary.rows)
    _out.print(f"results written to [bold]{folder}[/]")
    empty = empty_vision_warning(result)
    if empty is not None:
        _err.print(empty, style="bold red", highlight=False, markup=False)
        if not allow_empty:
            raise typer.Exit(3)
    if mavlink is not None:
        from harness.io.mavlink_out import stream_telemetry

        if not quiet:
            _err.print(f"streaming telemetry to {mavlink} at {mavlink_speedup:g}x (Ctrl-C stops)", highlight=False)
        sent = stream_telemetry(result, mavlink, speedup=mavlink_speedup, allow_remote=mavlink_allow_remote)
        _out.print(f"{sent} MAVLink messages sent to {mavlink}", highlight=False)
    if rerun:
        _open_viewer(folder / "run.rrd")


def _open_viewer(recording: Path) -> None:
    """Start the Rerun viewer on ``recording`` in the background when a display is there."""
    import os
    import shutil
    import subprocess

    viewer = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    if not recording.is_file():
        _err.print(f"no recording at {recording} (output.rerun is false)")
    elif not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or not Path(viewer).exists():
        _err.print(f"no viewer can be shown here; open the recording later with: rerun {recording}")
    else:
        subprocess.Popen([viewer, str(recording)], start_new_session=True)  # noqa: S603
        _err.print(f"opened the Rerun viewer on {recording}")


@app.command()
def reproduce(
    only: Annotated[
        list[str] | None,
        typer.Option("--only", help="Run only these canonical scenarios or sweeps (repeatable)."),
    ] = None,
    scenarios: Annotated[
        Path, typer.Option("--scenarios", help="Folder of scenario files (default: the shipped ones).")
    ] = SCENARIOS_DIR,
    results: Annotated[Path, typer.Option("--results", help="Folder of the reference tables.")] = Path("results"),
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Regenerate into a temporary folder instead and compare with the committed pages under the "
            "tolerances of results/README.md; print each difference; exit 1 when any tolerance is exceeded.",
        ),
    ] = False,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            "-j",
            min=1,
            help="Processes for each scenario's navigation runs, as `harness run -j` (default: one per CPU); "
            "the pages do not depend on it. The sweeps use a local Dask cluster of one worker per CPU.",
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """Run the canonical scenarios and sweeps and rewrite results/<scenario>.md and
    results/sweeps/<sweep>.md (with all of them: also svr_kernels.md, hw_area.md, hardware.md and
    avl_accuracy.md); `git diff results/` shows any change. The sweeps fly on a local Dask cluster."""
    from harness.reproduce import CANONICAL, CANONICAL_SWEEPS
    from harness.reproduce import check as run_check
    from harness.reproduce import reproduce as run_reproduce

    known = CANONICAL + CANONICAL_SWEEPS
    names = tuple(only) if only else known
    jobs = workers or os.cpu_count() or 1
    unknown = [n for n in names if n not in known]
    if unknown:
        raise HarnessError(
            f"--only: unknown canonical scenario(s) or sweep(s) {', '.join(unknown)}; known: {', '.join(known)}"
        )
    if not check:
        with _progress(quiet) as progress:
            written = run_reproduce(scenarios, results, names, progress, jobs)
        for path in written:
            _out.print(f"wrote [bold]{path}[/]")
        return
    with _progress(quiet) as progress:
        differences = run_check(scenarios, results, names, progress, jobs)
    for difference in differences:
        _out.print(difference.line(), highlight=False, markup=False)
    exceeded = sum(d.exceeded for d in differences)
    if exceeded:
        _err.print(f"{exceeded} difference(s) beyond tolerance against {results}/", style="bold red", highlight=False)
        raise typer.Exit(1)
    within = len(differences)
    _out.print(
        f"reference pages reproduce: {'identical' if not within else f'{within} difference(s), all within tolerance'}"
    )


@app.command()
def hardware(
    scenario: Annotated[
        str, typer.Argument(help=f"Scenario flown with every rtl-* pipeline: {_SCENARIO_HELP}.")
    ] = DEFAULT_SCENARIO,
    out: Annotated[Path, typer.Option("--out", help="Markdown file to write.")] = Path("results/hardware.md"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """The hardware table: cycles, clock, latency per frame, area, and the position error each RTL
    architecture leads to in SCENARIO (needs GHDL and Yosys)."""
    from harness.hw.report import hardware_markdown
    from harness.io.results import write_text_atomic

    with _progress(quiet) as progress:
        table, page = hardware_markdown(scenario, progress)
    _print_table("hardware", table.columns, table.rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, page)
    _out.print(f"written to [bold]{out}[/]")


@app.command()
def processor(
    scenario: Annotated[
        str, typer.Argument(help=f"Scenario whose frames are timed: {_SCENARIO_HELP}.")
    ] = DEFAULT_SCENARIO,
    frames: Annotated[int, typer.Option("--frames", min=1, max=10000, help="Valid frames to time.")] = 60,
    write: Annotated[
        bool,
        typer.Option("--write", help="Replace the committed processor model (harness/data/processor_a9.json)."),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """Time the processor stages of a frame here (orthorectify, gray, Otsu, correlation: the harness's code on
    SCENARIO's frames, one thread) and the calibration remap (the PYNQ-Z1's software remap), and print the
    seconds per unit of work here and on the Cortex-A9 beside the committed model's."""
    from harness.hw.processor import PROCESSOR_DATA, STAGES, load_processor, measure_processor
    from harness.io.results import write_json_atomic

    with _progress(quiet) as progress:
        data = measure_processor(scenario, frames, progress)
    committed = load_processor() if PROCESSOR_DATA.exists() else None  # absent: a first --write
    factor = float(data["factor"])

    def ns(seconds: float | None, digits: int) -> str:
        return "-" if seconds is None else f"{1e9 * seconds:.{digits}f}"

    rows = []
    for stage in STAGES:
        here = float(data["here_s_per_unit"][stage])
        before = None if committed is None else committed.here_s_per_unit[stage]
        a9_before = None if committed is None or before is None else committed.factor * before
        rows.append((stage, ns(here, 3), ns(before, 3), ns(factor * here, 1), ns(a9_before, 1)))
    rows.append(
        ("factor (calibration remap)", "-", "-", f"{factor:.1f}", f"{committed.factor:.1f}" if committed else "-")
    )
    columns = ("stage", "ns/unit here", "ns/unit committed", "A9 ns/unit here", "A9 ns/unit committed")
    _print_table("processor", columns, tuple(rows))
    _out.print(f"units: {data['units']}; committed model: {committed.measured_on if committed else 'none'}")
    if write:
        write_json_atomic(PROCESSOR_DATA, data)
        _out.print(f"written to [bold]{PROCESSOR_DATA}[/]")


@app.command()
def sweep(
    sweep_file: Annotated[
        str, typer.Argument(help="Sweep file (TOML), or the name of a shipped sweep (harness/sweeps/).")
    ],
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            envvar="DASK_SCHEDULER_ADDRESS",
            help="Address of a running Dask scheduler (tcp://HOST:PORT) to submit the runs to; its workers must "
            "import this harness and see --out. Default: a local cluster on 127.0.0.1.",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Worker processes of the local cluster (default: one per CPU)."),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Sweep folder (default: results/runs/sweeps/<name>).")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar; print only the table.")] = False,
) -> None:
    """Fly every seed x grid cell of SWEEP_FILE as Dask tasks, one run folder each, and write sweep.parquet,
    sweep.md (bootstrap intervals over seeds, paired comparisons) and plots. Runs already complete are
    skipped, so an interrupted sweep resumes; failed runs are listed and the exit status is 1."""
    from rich.progress import MofNCompleteColumn, TimeRemainingColumn

    from harness.sweep import load_sweep, run_sweep
    from harness.sweep.stats import comparison_phase

    if scheduler and workers:
        raise typer.BadParameter("--workers sizes the local cluster; it cannot be used with --scheduler")
    spec = load_sweep(sweep_file)  # every combination is validated before any work
    folder = out or Path("results/runs/sweeps") / spec.name
    if not quiet:
        _err.print(
            f"sweep [bold]{spec.name}[/]: {len(spec.runs)} runs ({len(spec.cells)} cells x {len(spec.seeds)} seeds)"
        )

    def announce(address: str, dashboard: str | None) -> None:
        _err.print(f"Dask scheduler {address}, dashboard {dashboard or 'not served (install bokeh)'}", highlight=False)

    columns = (TextColumn("runs"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]} failed"))
    try:
        with Progress(*columns, TimeRemainingColumn(), console=_err, disable=quiet) as bar:
            task = bar.add_task("runs", total=len(spec.runs), failed=0)
            result = run_sweep(
                spec,
                folder,
                scheduler=scheduler,
                workers=workers,
                announce=None if quiet else announce,
                progress=lambda done, total, failed: bar.update(task, completed=done, failed=failed),
            )
    except KeyboardInterrupt:
        _err.print(f"interrupted; the completed runs are kept in {folder / 'runs'}: run the same command to resume")
        raise SystemExit(130) from None
    phase = comparison_phase(result.frame) if len(result.frame) else "all"
    rows = (
        tuple(
            (
                r.pipeline,
                spec.cell_label(r.cell),
                str(r.seeds),
                f"{r.mean_m:.2f}",
                f"[{r.mean_low_m:.2f}, {r.mean_high_m:.2f}]",
            )
            for r in result.summary[result.summary["phase"] == phase].itertuples()
        )
        if len(result.summary)
        else ()
    )
    _print_table(
        f"{spec.name}: RMS horizontal error, {phase} (m), over seeds",
        ("pipeline", "cell", "seeds", "mean", "95 % CI"),
        rows,
    )
    if result.reused:
        _out.print(f"{result.reused} of {len(spec.runs)} runs were complete already and were not flown again")
    _out.print(f"written to [bold]{folder}[/] (sweep.md, sweep.parquet, plots/, runs/)")
    if result.failures:
        for run, error in result.failures:
            _err.print(f"run {run.index} ({spec.cell_label(run.cell)}, seed {run.seed}) failed: {error}", markup=False)
        _err.print(f"{len(result.failures)} of {len(spec.runs)} runs failed (failures.json)", style="bold red")
        raise typer.Exit(1)


@app.command()
def train(
    n_train: Annotated[int, typer.Option("--n-train", min=20, help="Training windows (paper: 208).")] = 208,
    n_test: Annotated[int, typer.Option("--n-test", min=10, help="Independent test windows (paper: 88).")] = 88,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the training image and sampling.")] = 2024,
    model: Annotated[
        Path,
        typer.Option(
            "--model",
            help="Where to write the exported model JSON (default: the shipped model the package reads; "
            "elsewhere, use it with `harness run --model PATH`).",
        ),
    ] = DEFAULT_MODEL_PATH,
    report: Annotated[Path, typer.Option("--report", help="Where to write the kernel-comparison table.")] = Path(
        "results/svr_kernels.md"
    ),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress spinner.")] = False,
) -> None:
    """Train the SVR edge model (RBF, polynomial, linear compared), export the RBF model as JSON."""
    from harness.vision.svr import TrainingConfig
    from harness.vision.training import train_and_export

    config = TrainingConfig(n_train=n_train, n_test=n_test, seed=seed)
    with _status("grid-searching three kernels", quiet):
        result = train_and_export(config, model, report)
    table = result.kernel_table()
    _print_table("SVR kernels (test set)", table.columns, table.rows)
    _out.print(
        f"fixed point agrees with float on {result.fixed_agreement}/512 windows; "
        f"model {result.model.model_hash()} written to [bold]{model}[/], report to [bold]{report}[/]"
    )
    if model.resolve() == DEFAULT_MODEL_PATH.resolve():
        _out.print(
            "the package reads this model by default; the RTL's constants package follows it with: "
            'python -c "from harness.hw.vhdl_model import write_model_package; write_model_package()"',
            highlight=False,
            markup=False,
        )
    else:
        _out.print(
            f"use it with: harness run SCENARIO --model {model} (or pipelines.svr_model in a scenario file)",
            highlight=False,
            markup=False,
        )


@app.command()
def accuracy(
    scenarios: Annotated[
        list[str] | None,
        typer.Argument(help=f"Scenarios whose flights and cameras are used, each {_SCENARIO_HELP} (default: default)."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Markdown file to write.")] = Path("results/avl_accuracy.md"),
    detector: Annotated[
        list[str] | None,
        typer.Option("--detector", help="Only these edge detectors (repeatable; default: all, see `harness list`)."),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress spinner.")] = False,
) -> None:
    """Visual-fix accuracy with the TRUE pose as prior: every detector and matcher, level and banked frames,
    the camera seeing the map's own pixels (the easy case) and each scenario's other imagery (the synthetic
    other season, or its camera file of another date or sensor). Writes one Markdown table."""
    from harness.eval.avl_accuracy import accuracy_report
    from harness.io.results import write_text_atomic

    with _status("flying and matching", quiet) as status:
        table, page = accuracy_report(scenarios or [DEFAULT_SCENARIO], detector, lambda label: status(f"done: {label}"))
    _print_table("visual-fix accuracy (true pose as prior)", table.columns, table.rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, page)
    _out.print(f"written to [bold]{out}[/]")


@app.command("list")
def list_(
    scenarios: Annotated[
        Path, typer.Option("--scenarios", help="Folder of scenario files (default: the shipped ones).")
    ] = SCENARIOS_DIR,
) -> None:
    """Show the scenarios, the bundled JSBSim aircraft, edge detectors, matchers, IMU grades, architectures."""
    from harness.flight.jsbsim_flight import bundled_aircraft
    from harness.scenario import ScenarioError, list_scenarios

    rows = []
    for path, found in list_scenarios(scenarios):
        if isinstance(found, ScenarioError):
            rows.append((path.stem, "INVALID", str(found).splitlines()[-1].strip()))
        else:
            rows.append((path.stem, found.content_hash(), found.description))
    _print_table(f"scenarios in {scenarios}/ (harness run <name>)", ("name", "hash", "description"), tuple(rows))
    aircraft = bundled_aircraft()
    _out.print(f"[bold]JSBSim aircraft[/] ({len(aircraft)} bundled; flight.aircraft): {', '.join(aircraft)}")
    from harness.vision.edges import detector_specs
    from harness.vision.matching import MATCHERS

    _print_table(
        "edge detectors (pipelines.compare)",
        ("name", "what it is"),
        tuple((spec.name, spec.description) for spec in detector_specs()),
    )
    _out.print(f"[bold]matchers[/] (pipelines.matcher, or '<detector>/<matcher>'): {', '.join(MATCHERS)}")
    from harness.hw.timing import ARCHITECTURES
    from harness.sensors.imu import GRADES

    _out.print(f"[bold]IMU grades[/] (imu.grade): {', '.join(g for g in GRADES if g != 'ideal')}")
    _print_table(
        "hardware architectures (rtl-* pipelines, timing.clock_ns)",
        ("id", "what it is", "paper clock (ns)"),
        tuple(
            (a.id, a.description, f"{a.paper_clock_ns:g}" if a.paper_clock_ns else "-") for a in ARCHITECTURES.values()
        ),
    )


@app.command()
def synth(
    arch: Annotated[
        list[str] | None,
        typer.Option(
            "--arch",
            help="Architecture to synthesise (repeat; default: N1 N3 N9 ROM). N1, N3 and N9 come in both "
            "datapaths: the binary svm_core and the paper-literal svm_literal.",
        ),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Markdown file to write.")] = Path("results/hw_area.md"),
    force: Annotated[
        bool, typer.Option("--force", help="Run GHDL and Yosys again instead of using the cache.")
    ] = False,
    simulate: Annotated[
        bool,
        typer.Option(
            "--simulate",
            help="Also simulate each netlist on the 512 windows (Verilator or Icarus; cached, and shown by later "
            "runs without --simulate), and with Verilator count its net toggles for the energy estimate on eight "
            "rows of windows of the default scenario's middle camera frame (the paper-literal cores' toggle "
            "counts take 8 to 10 minutes each).",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress spinner.")] = False,
) -> None:
    """FPGA area of the classifier architectures, binary and paper-literal datapaths (the latter loadable and
    with the model as constants), each with DSP48s allowed and with multipliers forced into LUTs (-nodsp):
    GHDL synthesis, Yosys synth_xilinx (xc7). Writes a Markdown table."""
    from harness.hw.synth import area_page
    from harness.hw.timing import ARCHITECTURES
    from harness.io.results import write_text_atomic

    with _status("synthesising", quiet) as status:
        table, page = area_page(arch or list(ARCHITECTURES), force=force, simulate=simulate, progress=status)
    _print_table("FPGA area (Yosys synth_xilinx, xc7)", table.columns, table.rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, page)
    _out.print(f"written to [bold]{out}[/]")


@app.command()
def cache(
    clear: Annotated[
        bool, typer.Option("--clear", help="Delete everything in the cache (it is rebuilt on demand).")
    ] = False,
) -> None:
    """Show what the cache folder ($HARNESS_CACHE_DIR or ~/.cache/harness) holds and its size, or clear it:
    generated synthetic tiles, GHDL cosimulation builds and tables, synthesis reports, compiled edge-map kernels."""
    from harness.geo.source import cache_dir
    from harness.io.cache import cache_entries, clear_cache

    if clear:
        freed = clear_cache()
        _out.print(f"cleared {cache_dir()}: {freed / 2**20:.1f} MiB freed")
        return
    entries = cache_entries()
    rows = tuple((e.path.name, f"{e.bytes / 2**20:.1f}", str(e.files)) for e in entries)
    _print_table(f"cache {cache_dir()}", ("item", "size (MiB)", "files"), rows)
    _out.print(f"total {sum(e.bytes for e in entries) / 2**20:.1f} MiB; `harness cache --clear` deletes it")


def _click_exceptions() -> list[Any]:
    """The exception modules of the click typer runs on: its own copy (typer >= 0.26) and/or click."""
    modules = []
    for name in ("typer._click.exceptions", "click.exceptions"):
        try:
            modules.append(importlib.import_module(name))
        except ImportError:
            continue
    return modules


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM (``timeout``, CI cancellation) ends a run like Ctrl-C: staged results are removed."""
    raise KeyboardInterrupt


def main() -> None:
    """Console-script entry point: usage errors exit 2 with a short message, a HarnessError exits 2,
    an interrupt (Ctrl-C or SIGTERM) exits 130; none shows a traceback."""
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        code = app(standalone_mode=False)
    except HarnessError as exc:
        _err.print(f"error: {exc}", style="bold red", highlight=False, markup=False)
        sys.exit(2)
    except KeyboardInterrupt:
        _err.print("interrupted; no results were written")
        sys.exit(130)
    except typer.Abort:
        _err.print("interrupted; no results were written")
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except Exception as exc:
        for module in _click_exceptions():
            usage = getattr(module, "ClickException", None)
            if usage is not None and isinstance(exc, usage):
                exc.show()
                sys.exit(exc.exit_code)
        raise
    if isinstance(code, int) and code != 0:
        if code == 130:
            _err.print("interrupted; no results were written")
        sys.exit(code)


if __name__ == "__main__":
    main()
