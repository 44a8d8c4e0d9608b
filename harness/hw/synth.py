"""FPGA area estimates of the classifier architectures: GHDL synthesis to Verilog, then Yosys ``synth_xilinx``.

:func:`synthesize` takes one registered architecture (N1, N3, N9: ``svm_core`` with ``NEURONS`` =
1, 3, 9; ROM: ``svm_rom`` with ``WITH_ACC`` = false), analyses the VHDL of ``hdl/files.txt`` with
GHDL, writes the elaborated design as Verilog (``ghdl synth --out=verilog``), maps it to Xilinx
7-series cells with ``yosys synth_xilinx -family xc7 -flatten`` and counts the cells of Yosys'
``stat`` into an :class:`AreaReport`: LUTs (LUT1..LUT6), flip-flops (FDRE/FDSE/FDCE/FDPE),
latches, DSP48E1, block RAM (RAMB18E1/RAMB36E1), CARRY4 and INV cells. These are Yosys'
estimates, not Vivado's: comparable in size, not to the LUT.

GHDL 2.0's Verilog writer drops the default input of its ``pmux`` cells (a ``case`` without
``default``, which Yosys turns into latches; for a VHDL ``when others`` also the wrong logic).
:func:`restore_pmux_defaults` puts them back from GHDL's VHDL netlist of the same design, which
keeps them; newer GHDL writes the default itself and the patch does nothing. It also writes the
initial value of some array signals as a quoted VHDL bit string, which Verilog reads as ASCII text;
:func:`restore_bit_strings` makes each a sized binary literal (found when the constant-model
``svm_literal`` netlist started with garbage width factors).

GHDL writes a memory's initial contents as one ``initial`` block of one assignment per word, which
Yosys 0.23 reads in time growing faster than the block (14 s of a 45 s synthesis of
``svm_literal``, with its 4096-word EXP table); :func:`split_memory_inits` cuts such blocks into
blocks of :data:`MEMORY_INIT_CHUNK` words, the same assignments in the same order (Yosys 0.23 writes
the same netlist, byte for byte, for every design the tests synthesise).

Each netlist also gets a first-order timing estimate: Yosys' ``sta`` over the cell delays of its
Xilinx simulation models (the ``specify`` blocks of ``share/yosys/xilinx/cells_sim.v``, Artix-7
figures from prjxray-db: the ZYNQ-7's 28 nm fabric). It counts the cells and the setup times the
models give (none for a flip-flop's D input: the models cannot hold its negative figure), **no
routing**: :attr:`AreaReport.cell_delay_ps` is a lower bound of the clock period, and
:func:`estimated_clock_ns` multiplies it by a stated routing factor.

Reports are cached as JSON under ``harness.geo.source.cache_dir() / "synth"``, keyed by the
contents of the HDL sources, the architecture, top level and generics, the tool versions and the
Yosys script; the tools run in a temporary folder there. :func:`area_table` puts the reports next to
the cycle counts of :mod:`harness.hw.timing` and the paper's figures without DPR.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.errors import HarnessError
from harness.eval.tables import Table
from harness.geo.source import cache_dir
from harness.hw import literal_model
from harness.hw.literal_model import LITERAL_TOP
from harness.hw.timing import ARCHITECTURES, Architecture, get_architecture
from harness.hw.vhdl_model import FILES_LIST, MODEL_PACKAGE_PATH, hdl_sources
from harness.io.results import versions_note, write_json_atomic

if TYPE_CHECKING:
    from harness.hw.power import ToggleActivity

__all__ = [
    "SynthError",
    "AreaReport",
    "PAPER_AREA",
    "YOSYS_FAMILY",
    "ROM_LUT_GOAL",
    "synthesize",
    "static_timing",
    "parse_sta",
    "ROUTING_FACTOR",
    "estimated_clock_ns",
    "LITERAL_TOP",
    "literal_area",
    "ghdl_verilog",
    "default_generics",
    "tool_versions",
    "parse_stat",
    "restore_pmux_defaults",
    "restore_bit_strings",
    "split_memory_inits",
    "MEMORY_INIT_CHUNK",
    "NetlistCheck",
    "N_WINDOWS",
    "TestbenchRun",
    "netlist_check_path",
    "run_testbench",
    "simulated_design",
    "simulate_netlist",
    "area_table",
    "netlist_summary",
    "area_markdown",
    "area_page",
    "cached_netlist_check",
]

# The paper's LUTs and FFs of the static design without DPR (Vivado 2019.1, ZYNQ-7), per architecture.
PAPER_AREA: dict[str, tuple[int, int]] = {"N1": (969, 535), "N3": (2865, 637), "N9": (8328, 792)}
ROM_LUT_GOAL = 20  # the truth-table architecture should stay under this many LUTs
YOSYS_FAMILY = "xc7"  # ZYNQ-7 fabric is 7-series
_GHDL_STD = "--std=08"
# bump when the report's fields or their meaning change (2: the cell-delay timing estimate; 3: bit-string
# initial values restored, which changed the netlists of designs with initialised array signals)
_CACHE_FORMAT = 3
# Routing delay assumed equal to the cells' on the critical path (7-series paths are usually near half
# routing); our clock estimate is the cells-only delay times this.
ROUTING_FACTOR = 2.0
_TAIL_LINES = 30
_MAX_WARNINGS = 20

_LUT_CELLS = ("LUT1", "LUT2", "LUT3", "LUT4", "LUT5", "LUT6")
_FF_CELLS = ("FDRE", "FDSE", "FDCE", "FDPE")
_LATCH_CELLS = ("LDCE", "LDPE")
_LUTRAM_PREFIXES = ("RAM16", "RAM32", "RAM64", "RAM128", "RAM256", "SRL16", "SRLC16", "SRLC32")


class SynthError(HarnessError):
    """GHDL or Yosys missing, failing, or giving output that cannot be read."""


@dataclass(frozen=True)
class AreaReport:
    """Cell counts of one architecture after Yosys ``synth_xilinx -family xc7`` (flattened).

    ``luts`` counts LUT1..LUT6 only: Yosys keeps some inverters as INV cells (``inverters``), and
    LUTs used as memory or shift registers are in ``lutram``. ``bram`` is in 36 Kb tiles (a RAMB18
    is half a tile). Times are wall seconds of the run that produced the report, not of a cache read.
    """

    arch: str
    top: str
    generics: dict[str, str]
    model_hash: str  # MODEL_HASH_c of the synthesised svm_model_pkg
    luts: int
    ffs: int
    latches: int
    dsp48: int
    ramb18: int
    ramb36: int
    carry4: int
    inverters: int
    lutram: int
    cells: dict[str, int]  # every cell type of the netlist, from Yosys' stat
    ghdl_version: str
    yosys_version: str
    yosys_script: str
    pmux_defaults_restored: int  # GHDL 2.0 Verilog pmux cases given back their default
    cell_delay_ps: int  # Yosys sta: the longest path over cell delays and setup times, no routing, ps
    critical_path: list[str]  # that path's cell pins, from its start to its end (e.g. "FDRE.C->Q")
    warnings: list[str] = field(default_factory=list)  # Yosys warnings (the first few)
    ghdl_s: float = 0.0
    yosys_s: float = 0.0
    key: str = ""
    cache_hit: bool = False

    @property
    def dsp(self) -> bool:
        """DSP48 allowed (False: ``synth_xilinx -nodsp``, every multiplier in LUTs and carry chains)."""
        return _NO_DSP not in self.yosys_script

    @property
    def block_ram(self) -> bool:
        """Block RAM allowed (False: ``synth_xilinx -nobram``, memories in LUT RAM and flip-flops)."""
        return _NO_BRAM not in self.yosys_script

    @property
    def bram(self) -> float:
        """Block RAM in 36 Kb tiles, as Vivado's utilisation report counts them."""
        return self.ramb36 + 0.5 * self.ramb18

    @property
    def fmax_cells_mhz(self) -> float:
        """The clock rate the cells alone would allow (an upper bound: routing is not counted), MHz."""
        return 1e6 / self.cell_delay_ps

    @property
    def wall_s(self) -> float:
        """Wall seconds of GHDL (analysis + synthesis) and Yosys together."""
        return self.ghdl_s + self.yosys_s

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict of every field but ``cache_hit``."""
        data = asdict(self)
        data.pop("cache_hit")
        return {"format": _CACHE_FORMAT, **data}

    @classmethod
    def from_json(cls, data: Mapping[str, Any], *, cache_hit: bool = False) -> AreaReport:
        """The report :meth:`to_json` wrote."""
        if data.get("format") != _CACHE_FORMAT:
            raise ValueError(f"area report format {data.get('format')!r}, expected {_CACHE_FORMAT}")
        fields = {k: v for k, v in data.items() if k != "format"}
        return cls(**fields, cache_hit=cache_hit)


def _architecture(arch: str) -> Architecture:
    try:
        return get_architecture(arch)
    except ValueError as exc:
        raise SynthError(str(exc)) from None


def default_generics(spec: Architecture, top: str) -> dict[str, int | bool]:
    """Generics that select ``spec`` in ``top``: NEURONS for svm_core and edge_stream, WITH_ACC = false for svm_rom."""
    if top == "svm_rom":
        return {"WITH_ACC": False}
    if top in ("svm_core", "edge_stream"):
        return {"NEURONS": spec.neurons}
    return {}


def _generic_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _tail(text: str, lines: int = _TAIL_LINES) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _run(cmd: Sequence[str], what: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``cmd``; a missing program or a non-zero exit becomes :class:`SynthError` with the tail of its output."""
    try:
        return subprocess.run(list(cmd), check=True, capture_output=True, text=True, cwd=cwd)
    except FileNotFoundError:
        raise SynthError(f"{what}: {cmd[0]} not found; install it (make yosys / make ghdl)") from None
    except subprocess.CalledProcessError as exc:
        output = _tail(exc.stderr or "") or _tail(exc.stdout or "")
        raise SynthError(f"{what} failed (exit status {exc.returncode}): {' '.join(cmd)}\n{output}") from None


def _require(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        hint = "make yosys (or apt-get install yosys)" if tool == "yosys" else "make ghdl (or apt-get install ghdl)"
        raise SynthError(f"{tool} is not on PATH; install it with {hint}")
    return path


def tool_versions() -> tuple[str, str]:
    """First lines of ``ghdl --version`` and ``yosys -V``; :class:`SynthError` when either is missing."""
    here = Path.cwd()
    ghdl = _run([_require("ghdl"), "--version"], "ghdl --version", here).stdout.strip().splitlines()[0]
    yosys = _run([_require("yosys"), "-V"], "yosys -V", here).stdout.strip().splitlines()[0]
    return ghdl, yosys


_NO_DSP, _NO_BRAM = " -nodsp", " -nobram"  # synth_xilinx options, read back by AreaReport.dsp / .block_ram


def _yosys_script(top: str, dsp: bool = True, block_ram: bool = True) -> str:
    options = ("" if dsp else _NO_DSP) + ("" if block_ram else _NO_BRAM)
    return (
        f"read_verilog design.v; synth_xilinx -family {YOSYS_FAMILY} -flatten{options} -top {top}; "
        "tee -q -o stat.txt stat; write_verilog -noattr netlist.v"
    )


def _sta_script(top: str, netlist: str, cell_models: Path) -> str:
    return (
        f"read_verilog -lib -specify {cell_models}; read_verilog {netlist}; hierarchy -top {top}; tee -q -o sta.txt sta"
    )


_STA_LATEST_RE = re.compile(r"^Latest arrival time in '[^']+' is (\d+):\s*$")
_STA_STEP_RE = re.compile(r"^\s+(\d+)\s+\S+\s+\((\S+)\)\s*$")


def static_timing(netlist: Path, top: str) -> tuple[int, list[str]]:
    """Yosys ``sta`` of a netlist of Xilinx cells with the delays of their simulation models: the latest
    arrival over cells only (ps) and its path's cell pins, start first (see :func:`parse_sta`)."""
    with tempfile.TemporaryDirectory(prefix="sta-", dir=_synth_folder()) as tmp:
        script = _sta_script(top, str(netlist.resolve()), _cell_models())
        _run([_require("yosys"), "-q", "-p", script], f"Yosys sta of {top}", Path(tmp))
        return parse_sta((Path(tmp) / "sta.txt").read_text(encoding="utf-8"))


def parse_sta(text: str) -> tuple[int, list[str]]:
    """The latest arrival (ps) and its path's cell pins, start first, from Yosys' ``sta`` text."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        found = _STA_LATEST_RE.match(line)
        if found:
            steps = []
            for step in lines[i + 1 :]:
                cell = _STA_STEP_RE.match(step)
                if cell:
                    steps.append(cell.group(2))
                elif not step.strip() or not step.startswith(" "):
                    break
            return int(found.group(1)), steps[::-1]
    raise SynthError(f"no 'Latest arrival time' in the yosys sta output:\n{_tail(text)}")


_SECTION_RE = re.compile(r"^\s*=== (.+) ===\s*$")
_CELLS_RE = re.compile(r"^\s*Number of cells:\s+(\d+)\s*$")
_CELL_LINE_RE = re.compile(r"^\s+([A-Za-z_$\\][^\s]*)\s+(\d+)\s*$")


def parse_stat(text: str) -> dict[str, int]:
    """Cell counts by type from Yosys' ``stat`` text (the last section: the flattened top, or the hierarchy total).

    Raises :class:`SynthError` when there is no cell list or its counts do not add up to the
    ``Number of cells`` line above it.
    """
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if _SECTION_RE.match(line)]
    section = lines[starts[-1] :] if starts else lines
    header = next(((i, m) for i, line in enumerate(section) if (m := _CELLS_RE.match(line))), None)
    if header is None:
        raise SynthError(f"no 'Number of cells' in the yosys stat output:\n{_tail(text)}")
    index, match = header
    total = int(match.group(1))
    cells: dict[str, int] = {}
    for line in section[index + 1 :]:
        cell = _CELL_LINE_RE.match(line)
        if cell is None:
            break
        cells[cell.group(1)] = cells.get(cell.group(1), 0) + int(cell.group(2))
    if sum(cells.values()) != total:
        raise SynthError(f"yosys stat lists {sum(cells.values())} cells by type but {total} in all:\n{_tail(text)}")
    return cells


# GHDL's Verilog for a pmux: a case over a one-hot selector (newer GHDL adds "default:")
_PMUX_VERILOG_RE = re.compile(r"(  always @\*\n    case \((\w+)\)\n)((?:      .+\n)+?)(    endcase\n)")
_PMUX_LABEL_RE = re.compile(r"^      (\d+)'b([01]+): (\w+) <= ")
# ... and in its VHDL netlist: "with SEL select OUT <= ... DEFAULT when others;"
_PMUX_VHDL_RE = re.compile(r"with (\w+) select (\w+) <=\n((?:    .*\n)*?)    (.+) when others;")
_VHDL_BITS_RE = re.compile(r'^"([01UXZWLH-]+)"$')
_VHDL_BIT_RE = re.compile(r"^'([01UXZWLH-])'$")
_VHDL_SLICE_RE = re.compile(r"^(\w+) \((\d+) downto (\d+)\)$")
_VHDL_INDEX_RE = re.compile(r"^(\w+) \((\d+)\)$")
_STD_LOGIC_TO_VERILOG = {"0": "0", "1": "1", "X": "x", "U": "x", "W": "x", "-": "x", "Z": "z", "L": "0", "H": "1"}


def _verilog_name(name: str, verilog: str) -> str:
    """A net of GHDL's VHDL netlist as named in its Verilog (the VHDL writer prefixes the ports with ``wrap_``)."""
    if re.search(rf"\b{name}\b", verilog):
        return name
    if name.startswith("wrap_") and re.search(rf"\b{name[5:]}\b", verilog):
        return name[5:]
    raise SynthError(f"pmux default {name!r} of GHDL's VHDL netlist is not in its Verilog")


def _verilog_expr(expr: str, verilog: str) -> str:
    """GHDL's VHDL-netlist expression for a pmux default, as Verilog."""
    if bits := _VHDL_BITS_RE.match(expr):
        digits = "".join(_STD_LOGIC_TO_VERILOG[c] for c in bits.group(1))
        return f"{len(digits)}'b{digits}"
    if bit := _VHDL_BIT_RE.match(expr):
        return f"1'b{_STD_LOGIC_TO_VERILOG[bit.group(1)]}"
    if piece := _VHDL_SLICE_RE.match(expr):
        return f"{_verilog_name(piece.group(1), verilog)}[{piece.group(2)}:{piece.group(3)}]"
    if piece := _VHDL_INDEX_RE.match(expr):
        return f"{_verilog_name(piece.group(1), verilog)}[{piece.group(2)}]"
    if re.fullmatch(r"\w+", expr):
        return _verilog_name(expr, verilog)
    raise SynthError(f"cannot carry the pmux default {expr!r} of GHDL's VHDL netlist over to Verilog")


_QUOTED_BITS_RE = re.compile(r'(<=|=) "([01]+)";')


def restore_bit_strings(verilog: str) -> tuple[str, int]:
    """GHDL 2.0 writes the initial value of some array signals (e.g. an array of ``unsigned``) as a VHDL
    bit string, ``x <= "0101";``, which Verilog reads as a string of ASCII characters ('0' = 8'h30):
    a constant-model ``svm_literal`` then started with garbage width factors. Rewrite each as a sized
    binary literal, ``x <= 4'b0101;``; return the text and the count."""
    return _QUOTED_BITS_RE.subn(lambda m: f"{m.group(1)} {len(m.group(2))}'b{m.group(2)};", verilog)


def restore_pmux_defaults(verilog: str, vhdl: str) -> tuple[str, int]:
    """Give GHDL 2.0's Verilog ``pmux`` cases the default that its VHDL netlist of the same design has.

    A pmux is a ``case`` over a one-hot selector; GHDL 2.0 writes no ``default`` line, so Yosys
    infers a latch (and a ``when others`` value is lost). Returns the patched Verilog and the
    number of cases patched. Cases that have a default already (newer GHDL) are left alone.
    """
    defaults = {m.group(2): m.group(4).strip() for m in _PMUX_VHDL_RE.finditer(vhdl)}
    patched = 0

    def patch(match: re.Match[str]) -> str:
        nonlocal patched
        head, body, end = match.group(1), match.group(3), match.group(4)
        labels = [_PMUX_LABEL_RE.match(line) for line in body.splitlines()]
        if (
            "default:" in body
            or not labels
            or not all(
                m is not None and m.group(2).count("1") == 1 and len(m.group(2)) == int(m.group(1)) for m in labels
            )
        ):
            return match.group(0)  # not a pmux (e.g. a full 2-bit mux4 case) or already complete
        outputs = {m.group(3) for m in labels if m is not None}
        if len(outputs) != 1:
            return match.group(0)
        out = outputs.pop()
        if out not in defaults:
            raise SynthError(f"GHDL's Verilog has a pmux case for {out} without a default, and its VHDL netlist none")
        patched += 1
        return f"{head}{body}      default: {out} <= {_verilog_expr(defaults[out], verilog)};\n{end}"

    return _PMUX_VERILOG_RE.sub(patch, verilog), patched


MEMORY_INIT_CHUNK = 64  # words per initial block after split_memory_inits
_MEMORY_INIT_RE = re.compile(
    r"^(?P<decl>  reg \[\d+:0\] (?P<name>\w+)\[\d+:0\] ; // memory\n)"
    r"  initial begin\n(?P<body>(?:    (?P=name)\[\d+\] = \d+'b[01xz]+;\n)+)    end\n",
    re.MULTILINE,
)


def split_memory_inits(verilog: str, chunk: int = MEMORY_INIT_CHUNK) -> tuple[str, int]:
    """Cut GHDL's memory-initialisation blocks (``initial begin mem[i] = ...; ... end`` after the
    memory's declaration) into blocks of at most ``chunk`` assignments, in the same order.

    Returns the Verilog and the number of blocks that were cut. Yosys reads a block of n words in
    time growing faster than n; the blocks mean the same initial contents and give the same netlist.
    """
    split = 0

    def cut(match: re.Match[str]) -> str:
        nonlocal split
        lines = match.group("body").splitlines(keepends=True)
        if len(lines) <= chunk:
            return match.group(0)
        split += 1
        blocks = (
            "  initial begin\n" + "".join(lines[i : i + chunk]) + "    end\n" for i in range(0, len(lines), chunk)
        )
        return match.group("decl") + "".join(blocks)

    return _MEMORY_INIT_RE.sub(cut, verilog), split


def _package_model_hash() -> str:
    found = re.search(r'MODEL_HASH_c\s*:\s*string\s*:=\s*"(\w+)"', MODEL_PACKAGE_PATH.read_text(encoding="utf-8"))
    return found.group(1) if found else "unknown"


def _cache_key(
    spec: Architecture, top: str, generics: Mapping[str, str], versions: tuple[str, str], script: str
) -> str:
    h = hashlib.sha256()
    for path in [FILES_LIST, *hdl_sources()]:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    scripts = [script, _sta_script(top, "netlist.v", Path("cells_sim.v"))]  # paths are the machine's
    h.update(json.dumps([_CACHE_FORMAT, spec.id, top, sorted(generics.items()), *versions, *scripts]).encode())
    return h.hexdigest()[:16]


def _synth_folder() -> Path:
    folder = cache_dir() / "synth"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _report_path(arch: str, top: str, key: str) -> Path:
    return _synth_folder() / f"{arch}-{top}-{key}.json"


def _netlist_path(arch: str, top: str, key: str) -> Path:
    return _synth_folder() / f"{arch}-{top}-{key}.netlist.v"


def _count(cells: Mapping[str, int], names: Sequence[str]) -> int:
    return sum(cells.get(n, 0) for n in names)


def _report(
    spec: Architecture,
    top: str,
    generics: dict[str, str],
    cells: dict[str, int],
    versions: tuple[str, str],
    patched: int,
    warnings: list[str],
    times: tuple[float, float],
    key: str,
    sta: tuple[int, list[str]],
    script: str,
) -> AreaReport:
    return AreaReport(
        arch=spec.id,
        top=top,
        generics=generics,
        model_hash=_package_model_hash(),
        luts=_count(cells, _LUT_CELLS),
        ffs=_count(cells, _FF_CELLS),
        latches=_count(cells, _LATCH_CELLS),
        dsp48=sum(n for c, n in cells.items() if c.startswith("DSP48")),
        ramb18=sum(n for c, n in cells.items() if c.startswith("RAMB18")),
        ramb36=sum(n for c, n in cells.items() if c.startswith("RAMB36")),
        carry4=cells.get("CARRY4", 0),
        inverters=cells.get("INV", 0),
        lutram=sum(n for c, n in cells.items() if c.startswith(_LUTRAM_PREFIXES)),
        cells=dict(sorted(cells.items())),
        ghdl_version=versions[0],
        yosys_version=versions[1],
        yosys_script=script,
        pmux_defaults_restored=patched,
        cell_delay_ps=sta[0],
        critical_path=sta[1],
        warnings=warnings[:_MAX_WARNINGS],
        ghdl_s=round(times[0], 3),
        yosys_s=round(times[1], 3),
        key=key,
    )


def ghdl_verilog(
    top: str, generics: Mapping[str, str], work: Path, sources: Sequence[Path] | None = None
) -> tuple[str, int]:
    """``ghdl synth`` of ``top`` with ``generics`` (GHDL's text of each value) to Verilog, the sources
    (default :func:`~harness.hw.vhdl_model.hdl_sources`) analysed in ``work``, repaired for Verilog
    readers (:func:`restore_pmux_defaults`, :func:`restore_bit_strings`, :func:`split_memory_inits`);
    returns the text and the number of case defaults restored."""
    ghdl = _require("ghdl")
    g_args = [f"-g{name}={value}" for name, value in generics.items()]  # before the unit: GHDL ignores later -g
    files = [str(p) for p in (hdl_sources() if sources is None else sources)]
    _run([ghdl, "-a", _GHDL_STD, f"--workdir={work}", *files], "GHDL analysis", work)
    synth = [ghdl, "synth", _GHDL_STD, f"--workdir={work}", *g_args]
    what = f"GHDL synthesis of {top} {dict(generics)}"
    verilog = _run([*synth, "--out=verilog", top], what, work).stdout
    vhdl = _run([*synth, "--out=vhdl", top], what, work).stdout
    verilog, patched = restore_pmux_defaults(verilog, vhdl)
    verilog, _ = restore_bit_strings(verilog)
    verilog, _ = split_memory_inits(verilog)
    return verilog, patched


def synthesize(
    arch: str,
    *,
    top: str | None = None,
    generics: Mapping[str, int | bool] | None = None,
    use_cache: bool = True,
    dsp: bool = True,
    block_ram: bool = True,
) -> AreaReport:
    """Synthesise architecture ``arch`` (N1, N3, N9, ROM) for Xilinx 7-series and count its cells (cached).

    ``top`` defaults to the architecture's entity (``svm_core`` or ``svm_rom``); ``edge_stream``
    works too. ``generics`` add to or override :func:`default_generics`. ``dsp=False`` forbids DSP48
    cells (``synth_xilinx -nodsp``): every multiplier becomes LUTs and carry chains; ``block_ram=False``
    forbids block RAM (``-nobram``: memories in LUT RAM), for netlist simulation, since Yosys' RAMB18E1
    and RAMB36E1 models hold timing only, no function. Raises
    :class:`SynthError` (a :class:`~harness.errors.HarnessError`) when GHDL or Yosys is missing
    or fails, e.g. on an illegal ``NEURONS``; the message ends with the tail of the tool's output.
    """
    spec = _architecture(arch)
    unit = top or spec.hdl_toplevel
    chosen = {**default_generics(spec, unit), **(generics or {})}
    generic_text = {name: _generic_value(value) for name, value in chosen.items()}
    yosys = _require("yosys")
    versions = tool_versions()
    script = _yosys_script(unit, dsp, block_ram)
    key = _cache_key(spec, unit, generic_text, versions, script)
    cached = _report_path(spec.id, unit, key)
    if use_cache and cached.is_file():
        try:
            return AreaReport.from_json(json.loads(cached.read_text(encoding="utf-8")), cache_hit=True)
        except (ValueError, TypeError, KeyError):
            pass  # unreadable or older format: synthesise again
    with tempfile.TemporaryDirectory(prefix=f"{spec.id}-{unit}-", dir=_synth_folder()) as tmp:
        work = Path(tmp)
        start = time.perf_counter()
        verilog, patched = ghdl_verilog(unit, generic_text, work)
        (work / "design.v").write_text(verilog, encoding="utf-8")
        ghdl_s = time.perf_counter() - start
        start = time.perf_counter()
        done = _run([yosys, "-q", "-l", "yosys.log", "-p", script], f"Yosys synth_xilinx of {unit}", work)
        cells = parse_stat((work / "stat.txt").read_text(encoding="utf-8"))
        sta = static_timing(work / "netlist.v", unit)
        yosys_s = time.perf_counter() - start
        (work / "netlist.v").replace(_netlist_path(spec.id, unit, key))  # a rename: the work folder is a sibling
        log = (work / "yosys.log").read_text(encoding="utf-8", errors="replace")
        warnings = [line.strip() for line in (log + done.stderr).splitlines() if line.startswith("Warning:")]
    report = _report(
        spec,
        unit,
        generic_text,
        cells,
        versions,
        patched,
        list(dict.fromkeys(warnings)),
        (ghdl_s, yosys_s),
        key,
        sta,
        script,
    )
    write_json_atomic(cached, report.to_json())
    return report


def literal_area(
    arch: str,
    *,
    max_sv: int = literal_model.DEFAULT_MAX_SV,
    use_cache: bool = True,
    dsp: bool = True,
    block_ram: bool = True,
    loadable: bool = True,
) -> AreaReport:
    """Yosys cell counts of the paper-literal datapath ``svm_literal`` with the neurons of ``arch``
    (N1, N3 or N9) and memories for ``max_sv`` support vectors, through :func:`synthesize` (same flow
    and cache). The model lives in on-chip memories written at run time, so the area does not depend
    on the trained model, only on ``NEURONS`` and ``MAX_SV``. With ``loadable=False`` the core is built
    with the shipped model as constants (``LOADABLE = false``, ``hdl/generated/svm_literal_model_pkg.vhd``)
    and memories of its support vectors only (``max_sv`` is ignored), which synthesis folds into the logic.
    ``dsp`` and ``block_ram`` as in :func:`synthesize`.

    Raises :class:`SynthError` for the ROM (it has no neurons) or when a tool fails.
    """
    spec = get_architecture(arch)
    if not spec.neurons:
        raise SynthError(f"{spec.id} has no neurons: the literal datapath comes as N1, N3 or N9")
    generics: dict[str, int | bool] = {"NEURONS": spec.neurons, "MAX_SV": max_sv}
    if not loadable:
        from harness.vision.svr import load_model

        generics.update(MAX_SV=len(load_model().dual_coef), LOADABLE=False)
    return synthesize(
        spec.id,
        top=LITERAL_TOP,
        generics=generics,
        use_cache=use_cache,
        dsp=dsp,
        block_ram=block_ram,
    )


def estimated_clock_ns(arch: str, routing_factor: float = ROUTING_FACTOR, *, literal: bool = False) -> float:
    """Our clock period for architecture ``arch``'s own design (``svm_core`` or ``svm_rom``) or, ``literal``,
    its loadable paper-literal datapath (:func:`literal_area`), ns: the cells-only critical path of the
    synthesised netlist (cached) times ``routing_factor``."""
    if routing_factor < 1.0:
        raise ValueError(f"the routing factor multiplies the cells' delay and must be at least 1, got {routing_factor}")
    report = literal_area(arch) if literal else synthesize(arch)
    return report.cell_delay_ps * 1e-3 * routing_factor


@dataclass(frozen=True)
class NetlistCheck:
    """The synthesised netlist (Xilinx cells, Yosys' simulation models) driven through the 512 windows in order.

    Index = pattern index (the window read as unsigned). ``accumulators`` is ``acc_o``: acc + bias
    for ``svm_core``, 0 for ``svm_rom`` without ``WITH_ACC``. Cycle counts are measured between
    results of windows offered back to back, and from the edge taking a window to its result.
    """

    arch: str
    top: str
    simulator: str
    decisions: np.ndarray  # (512,) uint8
    accumulators: np.ndarray  # (512,) int64
    cycles_per_window: int
    latency_cycles: int
    wall_s: float  # compile + run
    constants: bool = False  # a constant-model svm_literal (LOADABLE = false), nothing written
    dsp: bool = True  # False: synthesised with -nodsp (every multiplier in LUTs)


N_WINDOWS = 512
_WINDOW_BITS = 9 * literal_model.WORD_BITS  # svm_literal's window_i: nine 18-bit pixels
_SIM_CYCLE_LIMIT = 1_000_000  # the testbench gives up after this many clock cycles,
_SIM_CYCLES_PER_WINDOW = 2_000  # and this many more per window offered


def _testbench(top: str, acc_bits: int, writes: int = 0, windows: int = N_WINDOWS) -> str:
    """A Verilog testbench offering the ``windows`` words of ``windows.hex`` back to back; prints T (taken)
    and R (result) lines with cycles. ``+windows=N`` on the command line offers the first N only; with N = 0
    the run ends once the model is written.

    A binary core's words are 9-bit pattern indices, ``svm_literal``'s the 162-bit windows of nine 18-bit
    pixels. For ``svm_literal`` the testbench first writes the model, ``writes`` words of ``model.hex``
    (addr_i << 18 | data_i per line; none for a constant-model core), through the write port.
    """
    literal = top == LITERAL_TOP
    word_bits = _WINDOW_BITS if literal else 9
    ports = "\n    .state_o()," if top in ("svm_core", LITERAL_TOP) else ""
    ports += "\n    .we_i(we), .addr_i(word[33:18]), .data_i(word[17:0])," if literal else ""
    memories = f'  reg [{word_bits - 1}:0] windows [0:{windows - 1}];\n  initial $readmemh("windows.hex", windows);\n'
    if writes:
        memories += f'  reg [33:0] model [0:{writes - 1}];\n  initial $readmemh("model.hex", model);\n'
    return f"""`timescale 1ns/1ps
module tb;
  reg clk = 1'b0, rst = 1'b1, valid = 1'b0, we = 1'b0;
  reg [{word_bits - 1}:0] win = 0;
  reg [33:0] word = 0;
  wire ready, vo, edge_bit;
  wire [{acc_bits - 1}:0] acc;
  integer cycle = 0, taken = 0, got = 0, wrote = 0, offered = {windows};
{memories}  initial if ($value$plusargs("windows=%d", offered) && offered > {windows}) offered = {windows};
  {top} dut (
    .clk_i(clk), .rst_i(rst), .window_i(win), .valid_i(valid),{ports}
    .ready_o(ready), .valid_o(vo), .edge_o(edge_bit), .acc_o(acc)
  );
  always #5 clk = ~clk;
  always @(negedge clk) begin  // drive away from the sampling edge
    rst <= cycle < 3;
    we <= cycle >= 3 && wrote < {writes};
    {"word <= model[wrote];" if writes else ""}
    valid <= cycle >= 3 && wrote >= {writes} && taken < offered;
    win <= windows[taken < {windows} ? taken : 0];
  end
  always @(posedge clk) begin  // sample what the design samples at this edge
    cycle <= cycle + 1;
    if (we && ready && !rst) wrote <= wrote + 1;
    if (valid && ready && !rst) begin
      $display("T %0d %0d", taken, cycle);
      taken <= taken + 1;
    end
    if (vo) begin
      $display("R %0d %0d %0d %0d", got, edge_bit, $signed(acc), cycle);
      got <= got + 1;
      if (got == offered - 1) $finish;
    end
    if (offered == 0 && cycle > 3 && wrote >= {writes}) $finish;
    if (cycle > {_SIM_CYCLE_LIMIT + _SIM_CYCLES_PER_WINDOW * windows}) begin
      $display("TIMEOUT");
      $finish;
    end
  end
endmodule
"""


def _testbench_inputs(work: Path, codes: np.ndarray, literal: bool, max_sv: int, loadable: bool) -> int:
    """Write ``windows.hex`` into ``work``: the windows of pattern indices ``codes`` (9-bit indices, or for
    the paper-literal datapath as Q2.16 pixels) and, for a ``loadable`` core, ``model.hex`` (the shipped
    model's words for ``max_sv`` support vectors); return the number of model words."""
    from harness.vision.svr import load_model
    from harness.vision.windows import all_patterns

    if literal:
        words = literal_model.window_words(literal_model.binary_codes(all_patterns()[codes]))
        (work / "windows.hex").write_text("".join(f"{w:041x}\n" for w in words), encoding="utf-8")
    else:
        (work / "windows.hex").write_text("".join(f"{int(c):03x}\n" for c in codes), encoding="utf-8")
    writes = literal_model.LiteralModel.from_model(load_model()).writes(max_sv) if literal and loadable else []
    if writes:
        (work / "model.hex").write_text("".join(f"{a << 18 | d:09x}\n" for a, d in writes), encoding="utf-8")
    return len(writes)


def _cell_models() -> Path:
    """Yosys' simulation models of the Xilinx cells (``share/yosys/xilinx/cells_sim.v`` beside the binary)."""
    yosys = Path(_require("yosys")).resolve()
    path = yosys.parent.parent / "share" / "yosys" / "xilinx" / "cells_sim.v"
    if not path.is_file():
        raise SynthError(f"Yosys' Xilinx simulation models not found at {path}")
    return path


def _constant_cycles(values: list[int], what: str, arch: str) -> int:
    if not values or len(set(values)) != 1:
        raise SynthError(f"{arch} netlist: {what} is not constant over the windows: {sorted(set(values))}")
    return values[0]


_SIMULATORS = ("verilator", "iverilog")


def netlist_check_path(report: AreaReport, simulator: str) -> Path:
    return _synth_folder() / f"{report.arch}-{report.top}-{report.key}.{simulator}.check.json"


def _check_to_json(check: NetlistCheck) -> dict[str, Any]:
    data = asdict(check)
    data["decisions"], data["accumulators"] = check.decisions.tolist(), check.accumulators.tolist()
    return data


def _check_from_json(data: Mapping[str, Any]) -> NetlistCheck:
    fields = dict(data)
    fields["decisions"] = np.asarray(data["decisions"], dtype=np.uint8)
    fields["accumulators"] = np.asarray(data["accumulators"], dtype=np.int64)
    return NetlistCheck(**fields)


def simulated_design(
    arch: str, literal: bool, constants: bool = False, use_cache: bool = True, dsp: bool = True
) -> AreaReport:
    """The synthesis (cached) of ``arch``'s own design, or the one of its paper-literal datapath (loadable,
    or with ``constants`` the constant-model core) that netlist simulation can run: without block RAM,
    whose Yosys models have no function; ``dsp=False``: with every multiplier in LUTs (``-nodsp``)."""
    if literal:
        return literal_area(arch, block_ram=False, use_cache=use_cache, loadable=not constants, dsp=dsp)
    return synthesize(arch, use_cache=use_cache, dsp=dsp)


def cached_netlist_check(
    arch: str, *, literal: bool = False, constants: bool = False, dsp: bool = True
) -> NetlistCheck | None:
    """The netlist simulation of ``arch``'s current synthesis (same cache key; ``literal``: of its
    paper-literal datapath, ``constants``: its constant-model core) from an earlier ``simulate_netlist``,
    Verilator's first, or None when there is none."""
    report = simulated_design(arch, literal, constants, dsp=dsp)
    for simulator in _SIMULATORS:
        path = netlist_check_path(report, simulator)
        if path.is_file():
            return _check_from_json(json.loads(path.read_text(encoding="utf-8")))
    return None


def simulate_netlist(
    arch: str,
    *,
    simulator: str | None = None,
    use_cache: bool = True,
    literal: bool = False,
    constants: bool = False,
    dsp: bool = True,
) -> NetlistCheck:
    """Simulate the synthesised netlist of ``arch`` (its default top, or with ``literal`` its paper-literal
    datapath, the shipped model written through its port first; with ``constants`` too, the constant-model
    core, nothing written) on all 512 windows with Verilator or Icarus.

    ``simulator`` is ``"verilator"`` or ``"iverilog"``; by default Verilator when it is on PATH
    (it compiles in seconds and runs N#1 in under one), else Icarus Verilog (minutes for N#1).
    The result is cached beside the synthesis report (same key), so ``harness synth`` without
    ``--simulate`` still shows it.
    """
    report = simulated_design(arch, literal, constants, dsp=dsp)
    chosen = simulator or ("verilator" if shutil.which("verilator") else "iverilog")
    if chosen not in _SIMULATORS:
        raise SynthError(f"unknown netlist simulator {chosen!r}; use verilator or iverilog")
    cached = netlist_check_path(report, chosen)
    if use_cache and cached.is_file():
        return _check_from_json(json.loads(cached.read_text(encoding="utf-8")))
    check = _simulate(report, chosen)
    write_json_atomic(cached, _check_to_json(check))
    return check


@dataclass(frozen=True)
class TestbenchRun:
    """One run of the netlist testbench (:func:`_testbench`): what it printed, and with toggle coverage
    the text of Verilator's ``coverage.dat`` and ``load_coverage``, that of a second run of the same build
    that stopped after reset and the model's writes (their own toggles)."""

    report: AreaReport
    simulator: str
    output: str
    coverage: str | None
    wall_s: float  # compile + run
    load_coverage: str | None = None

    def results(self) -> list[list[int]]:
        """The testbench's result lines ``R index edge acc cycle``, each as ``[index, edge, acc, cycle]``."""
        return [[int(v) for v in line.split()[1:]] for line in self.output.splitlines() if line.startswith("R ")]

    def taken(self) -> list[int]:
        """The cycle of each testbench line ``T index cycle``: when each window was taken, in order."""
        return [int(line.split()[2]) for line in self.output.splitlines() if line.startswith("T ")]


# The main of a toggle-coverage build (Verilator 5.006's --binary main writes no coverage file).
_COVERAGE_MAIN = """#include <memory>
#include "Vtb.h"
#include "verilated.h"
#include "verilated_cov.h"
int main(int argc, char** argv) {
    const std::unique_ptr<VerilatedContext> context{new VerilatedContext};
    context->commandArgs(argc, argv);
    const std::unique_ptr<Vtb> top{new Vtb{context.get()}};
    while (!context->gotFinish()) {
        top->eval();
        if (!top->eventsPending()) break;
        context->time(top->nextTimeSlot());
    }
    top->final();
    context->coveragep()->write("coverage.dat");
    return 0;
}
"""


def run_testbench(
    report: AreaReport,
    simulator: str,
    *,
    coverage: bool = False,
    codes: np.ndarray | None = None,
) -> TestbenchRun:
    """Compile and run the netlist testbench of ``report``'s design with ``simulator`` on the windows of
    pattern indices ``codes`` in turn (by default 0..511); ``coverage``: Verilator with toggle coverage of
    every net, and a run that stops once the model is written (:attr:`TestbenchRun.load_coverage`)."""
    arch = report.arch
    literal = report.top == LITERAL_TOP
    netlist = _netlist_path(report.arch, report.top, report.key)
    if not netlist.is_file():
        report = simulated_design(arch, literal, _constants(report), use_cache=False, dsp=report.dsp)
    if report.top not in ("svm_core", "svm_rom", LITERAL_TOP):
        raise SynthError(f"netlist simulation drives svm_core, svm_rom or {LITERAL_TOP}, not {report.top}")
    if coverage and simulator != "verilator":
        raise SynthError("toggle coverage needs Verilator")
    codes = np.arange(N_WINDOWS) if codes is None else np.asarray(codes)
    tool = _require(simulator)
    text = netlist.read_text(encoding="utf-8")
    width = re.search(r"output (?:signed )?\[(\d+):0\] acc_o;", text)
    if width is None:
        raise SynthError(f"{netlist}: no acc_o output")
    load_counts = None
    with tempfile.TemporaryDirectory(prefix=f"sim-{report.arch}-", dir=_synth_folder()) as tmp:
        work = Path(tmp)
        max_sv = int(report.generics.get("MAX_SV", 0))
        writes = _testbench_inputs(work, codes, literal, max_sv, not _constants(report))
        bench = _testbench(report.top, int(width.group(1)) + 1, writes, len(codes))
        (work / "tb.v").write_text(bench, encoding="utf-8")
        sources = ["tb.v", str(netlist), str(_cell_models())]
        start = time.perf_counter()
        if simulator == "verilator":
            flags = ["-j", "4", "-Wno-fatal", "-Wno-lint", "-Wno-style", "--top-module", "tb"]
            if coverage:
                (work / "main.cpp").write_text(_COVERAGE_MAIN, encoding="utf-8")
                flags += ["--cc", "--exe", "--build", "--timing", "--coverage-toggle", "main.cpp"]
                if literal:  # Verilator 5.006 fails on its CARRY4s otherwise ("Can't replace lvalue assignments")
                    flags.append("-fno-gate")
            else:
                flags.append("--binary")
            _run([tool, *flags, "-Mdir", "obj", *sources], "Verilator build of the netlist", work)
            if coverage:
                _run([str(work / "obj" / "Vtb"), "+windows=0"], "Verilator run of the model load", work)
                load_counts = (work / "coverage.dat").read_text(encoding="utf-8")
            out = _run([str(work / "obj" / "Vtb")], "Verilator run of the netlist", work).stdout
        else:
            _run([tool, "-g2012", "-o", "sim.vvp", *sources], "Icarus Verilog build of the netlist", work)
            out = _run([_require("vvp"), "-n", "sim.vvp"], "Icarus Verilog run of the netlist", work).stdout
        wall = time.perf_counter() - start
        counts = (work / "coverage.dat").read_text(encoding="utf-8") if coverage else None
    if "TIMEOUT" in out:
        raise SynthError(f"{report.arch} netlist: no result for each of the {len(codes)} windows in time")
    return TestbenchRun(report, simulator, out, counts, wall, load_counts)


def _simulate(report: AreaReport, chosen: str) -> NetlistCheck:
    """Compile and run the netlist testbench of ``report``'s design with ``chosen``; check what it printed."""
    run = run_testbench(report, chosen)
    report, arch = run.report, run.report.arch
    taken, results = run.taken(), run.results()
    if len(results) != N_WINDOWS or len(taken) != N_WINDOWS:
        raise SynthError(f"{report.arch} netlist: {len(results)} results for {len(taken)} windows taken")
    done = [r[3] for r in results]
    return NetlistCheck(
        arch=report.arch,
        top=report.top,
        simulator=chosen,
        decisions=np.array([r[1] for r in results], dtype=np.uint8),
        accumulators=np.array([r[2] for r in results], dtype=np.int64),
        cycles_per_window=_constant_cycles([b - a for a, b in zip(done, done[1:], strict=False)], "the interval", arch),
        latency_cycles=_constant_cycles([d - t for t, d in zip(taken, done, strict=True)], "the latency", arch),
        wall_s=run.wall_s,
        constants=_constants(report),
        dsp=report.dsp,
    )


def _ratio(ours: int, paper: int | None) -> str:
    return f"{ours / paper:.3f}" if paper else "-"


def area_table(reports: Sequence[AreaReport], n_sv: int | None = None) -> Table:
    """Area per architecture next to its cycles per window and the paper's LUTs / FFs without DPR.

    ``n_sv`` defaults to the support vectors of ``harness.vision.svr.load_model()``; a report
    synthesised from a package of another model raises :class:`SynthError`.
    """
    if n_sv is None:
        from harness.vision.svr import load_model

        model = load_model()
        n_sv = len(model.dual_coef)
        stale = sorted({r.model_hash for r in reports} - {model.model_hash()})
        if stale:
            raise SynthError(
                f"{MODEL_PACKAGE_PATH} is from model {', '.join(stale)}, the model is {model.model_hash()}; "
                "regenerate it (harness.hw.vhdl_model.write_model_package) and synthesise again"
            )
    columns = (
        "architecture",
        "cycles/window",
        "cells-only delay (ns)",
        f"our clock (ns, x{ROUTING_FACTOR:g})",
        "paper clock (ns)",
        "LUTs",
        "FFs",
        "DSP48",
        "BRAM",
        "CARRY4",
        "INV",
        "paper LUTs",
        "paper FFs",
        "LUTs ours/paper",
    )
    rows = []
    for r in reports:
        spec = ARCHITECTURES[r.arch]
        paper_luts, paper_ffs = PAPER_AREA.get(r.arch, (None, None))
        literal = r.top == LITERAL_TOP
        rows.append(
            (
                _label(r),
                literal_model.cycles_per_window(n_sv, spec.neurons) if literal else spec.cycles_per_window(n_sv),
                f"{r.cell_delay_ps * 1e-3:.2f}",
                f"{r.cell_delay_ps * 1e-3 * ROUTING_FACTOR:.1f}",
                f"{spec.paper_clock_ns:g}" if spec.paper_clock_ns is not None else "-",
                r.luts,
                r.ffs,
                r.dsp48,
                f"{r.bram:g}",
                r.carry4,
                r.inverters,
                paper_luts if paper_luts is not None else "-",
                paper_ffs if paper_ffs is not None else "-",
                _ratio(r.luts, paper_luts),
            )
        )
    return Table.build(columns, rows)


def _constants(report: AreaReport) -> bool:
    """Whether the design was built with its model as constants (``svm_literal`` with ``LOADABLE = false``)."""
    return report.generics.get("LOADABLE") == "false"


def _family(report: AreaReport) -> str:
    """The datapath family and variant: the top level, with "constants" for a constant-model build."""
    return f"{report.top}, constants" if _constants(report) else report.top


def _label(report: AreaReport) -> str:
    """The architecture, with the family when it is not the architecture's own design and "no DSP" when
    multipliers were forced into LUTs (``N1 (svm_literal, constants, no DSP)``)."""
    notes = [_family(report)] if report.top != ARCHITECTURES[report.arch].hdl_toplevel else []
    notes += [] if report.dsp else ["no DSP"]
    return f"{report.arch} ({', '.join(notes)})" if notes else report.arch


def _wrong_netlists(checks: Sequence[NetlistCheck]) -> str:
    """A warning naming every simulated netlist that does not give its bit-true model's decisions: the
    area of such a design is not that of one that computes the model."""
    wrong = [c for c in checks if not _agreement(c).exact]
    if not wrong:
        return ""
    names = ", ".join(f"{c.arch} ({_check_family(c)})" for c in wrong)
    return (
        f"\n\n**Warning: the netlists of {names} do not compute their model** (Netlist simulation below), "
        "so their rows are the area of a design that differs from its RTL, not of a working one."
    )


def _goals(reports: Sequence[AreaReport]) -> list[str]:
    lines = []
    for r in reports:
        if r.arch in PAPER_AREA:
            paper = PAPER_AREA[r.arch][0]
            verdict = "met" if r.luts < paper else "NOT met"
            lines.append(f"- {_label(r)}: {r.luts} LUTs < the paper's {paper}: {verdict}")
        elif r.arch == "ROM":
            verdict = "met" if r.luts < ROM_LUT_GOAL and r.dsp48 == 0 else "NOT met"
            lines.append(f"- ROM: {r.luts} LUTs < {ROM_LUT_GOAL} (and no DSP48): {verdict}")
    return lines


def _dsp_comparison(reports: Sequence[AreaReport]) -> str:
    """What the rows with and without DSP48 say about the paper's LUT figures: the growth from N1 to N9
    of each family and variant beside the paper's, read from ``reports``."""
    luts = {(_family(r), r.dsp, r.arch): r.luts for r in reports}
    paper_growth = PAPER_AREA["N9"][0] / PAPER_AREA["N1"][0]
    lines = [
        'Yosys maps each multiplier to DSP48 cells unless `-nodsp` forbids them (the rows marked "no DSP"): '
        "then the squares and the alpha multiply (with the additions a DSP48 would have absorbed) are built "
        "from LUTs and carry chains. The paper reports no DSP or BRAM figures. "
        f"From N1 to N9 its LUTs grow {paper_growth:.1f}x; ours:\n"
    ]
    growths = {}
    for top in dict.fromkeys(_family(r) for r in reports if r.arch in ("N1", "N9")):
        for dsp in (True, False):
            n1, n9 = luts.get((top, dsp, "N1")), luts.get((top, dsp, "N9"))
            if n1 and n9:
                growths[(top, dsp)] = n9 / n1
                lines.append(
                    f"- {top}, {'DSPs allowed' if dsp else 'no DSP'}: {n1} -> {n9} LUTs, {n9 / n1:.1f}x "
                    f"(N1 {_ratio(n1, PAPER_AREA['N1'][0])}, N9 {_ratio(n9, PAPER_AREA['N9'][0])} of the paper's)"
                )
    if (LITERAL_TOP, True) in growths and (LITERAL_TOP, False) in growths:
        closer = min((True, False), key=lambda dsp: abs(math.log(growths[(LITERAL_TOP, dsp)] / paper_growth)))
        lines.append(
            f"\nThe paper-literal datapath grows most like the paper's {'with' if closer else 'without'} DSPs"
            + (
                ": the paper's figures look like a design whose squarers and multipliers are LUTs, not DSP48s, so "
                "its LUT counts are to be compared with the no-DSP rows. The binary datapath barely grows either "
                "way: its squares are XORs, its adder a popcount."
                if not closer
                else "."
            )
        )
    return "\n".join(lines)


def _check_family(check: NetlistCheck) -> str:
    return check.top + (", constants" if check.constants else "") + ("" if check.dsp else ", no DSP")


@dataclass(frozen=True)
class _Agreement:
    """How a netlist simulation agrees with its design's bit-true model: windows with the same decision,
    with the same ``acc_o`` (None for the ROM, which drives none), and the formula's cycles per window."""

    decisions: int
    accumulators: int | None
    formula_cycles: int
    reference: str  # the bit-true model's class name

    @property
    def exact(self) -> bool:
        return self.decisions == N_WINDOWS and self.accumulators in (None, N_WINDOWS)


def _agreement(check: NetlistCheck, n_sv: int | None = None) -> _Agreement:
    from harness.vision.fixedpoint import FixedPointModel
    from harness.vision.svr import load_model
    from harness.vision.windows import all_patterns

    model = load_model()
    patterns = all_patterns()
    n_sv = n_sv if n_sv is not None else len(model.dual_coef)
    reference: FixedPointModel | literal_model.LiteralModel = FixedPointModel.from_model(model)
    expected = ARCHITECTURES[check.arch].cycles_per_window(n_sv)
    if check.top == LITERAL_TOP:
        reference = literal_model.LiteralModel.from_model(model)
        patterns = literal_model.binary_codes(patterns)
        expected = literal_model.cycles_per_window(n_sv, ARCHITECTURES[check.arch].neurons)
    decisions = int(np.sum(check.decisions == reference.classify(patterns)))
    accumulators = None if check.top == "svm_rom" else int(np.sum(check.accumulators == reference.decision(patterns)))
    return _Agreement(decisions, accumulators, expected, type(reference).__name__)


def netlist_summary(check: NetlistCheck, n_sv: int | None = None) -> str:
    """One line: how the netlist simulation agrees with the design's bit-true model and its cycle formula."""
    a = _agreement(check, n_sv)
    line = f"- {check.arch} ({_check_family(check)}, {check.simulator}): {a.decisions}/512 decisions"
    if a.accumulators is not None:
        line += f", {a.accumulators}/512 acc_o values"
    return (
        line + f" equal to the bit-true model ({a.reference}); cycles/window {check.cycles_per_window} "
        f"(formula {a.formula_cycles}), latency {check.latency_cycles} cycles"
    )


def area_markdown(
    reports: Sequence[AreaReport],
    table: Table | None = None,
    checks: Sequence[NetlistCheck] = (),
    activities: Sequence[ToggleActivity] = (),
) -> str:
    """The Markdown page of ``results/hw_area.md``: flow, table, goals, runs and (optionally) netlist
    simulations and the energy estimate from their toggle counts."""
    from harness.hw.power import energy_section  # imports this module

    table = table if table is not None else area_table(reports)
    first = reports[0] if reports else None
    versions = f"{first.ghdl_version}; {first.yosys_version}" if first else "-"
    runs = "\n".join(
        f"- {r.arch} ({r.top}, {', '.join(f'{k}={v}' for k, v in sorted(r.generics.items())) or 'no generics'}"
        f"{'' if r.dsp else ', -nodsp'}): "
        "cells: "
        + ", ".join(f"{c} {n}" for c, n in r.cells.items())
        + f"; critical path {r.cell_delay_ps} ps: "
        + " > ".join(r.critical_path)
        + (f"; {r.latches} LATCHES" if r.latches else "")
        + (f"; {r.lutram} LUTs as memory" if r.lutram else "")
        + (f"; {r.pmux_defaults_restored} pmux default(s) restored" if r.pmux_defaults_restored else "")
        for r in reports
    )
    netlists = (
        "\n## Netlist simulation\n\n"
        + (
            "The synthesised netlists (Yosys' Xilinx cell models) driven through the 512 windows back to back "
            "(`harness synth --simulate` runs them; the results are cached with the synthesis):\n\n"
            + "\n".join(netlist_summary(c) for c in checks)
            + "\n"
            if checks
            else "Not simulated yet: `harness synth --simulate` drives each netlist through the 512 windows.\n"
        )
        + (
            "\nThe paper-literal datapath's netlists are written the shipped model through their write port "
            "first (every support vector, alpha, width, the bias and the EXP table), then take the windows as "
            "18-bit pixels. They are synthesised for it with `-nobram` (memories in LUT RAM): Yosys' "
            "RAMB18E1 / RAMB36E1 models hold timing only, no function, so the block RAM of the rows above is "
            "the one cell the netlist simulation does not cover; the constant-model cores (rows marked "
            '"constants") are written nothing. The no-DSP netlists (`-nodsp`, every multiplier in LUTs and '
            'carry chains; marked "no DSP") are simulated the same way, since their rows are the ones compared '
            "with the paper's.\n"
            if checks and any(c.top == LITERAL_TOP for c in checks)
            else ""
        )
    )
    return (
        "# FPGA area of the classifier architectures (Yosys estimate, Xilinx 7-series)\n\n"
        "Generated by `harness synth` (`make synth`). "
        "Flow: `ghdl synth --std=08 -g<generics> --out=verilog <top>` "
        f'of `hdl/files.txt`, then `yosys -p "{_yosys_script("<top>")}"`. '
        "LUTs = LUT1..LUT6, FFs = FDRE/FDSE/FDCE/FDPE, BRAM in 36 Kb tiles. INV cells are counted apart: on the "
        "device each is at most a LUT1, and Vivado usually folds them into neighbouring LUTs. I/O buffers are not "
        "counted. The paper's figures are Vivado 2019.1 on ZYNQ-7, static design without DPR, 18-bit fixed point; "
        "ours are Yosys' estimates. Two datapath families: the binary one (`svm_core`, the rows N1, N3, N9) "
        "exploits binary inputs (a squared difference is an XOR, the adder a popcount, the model folded into "
        "its constants), so its ratio compares designs more than tools; the paper-literal one (`svm_literal`, "
        f"the rows marked so) has the paper's 18-bit subtract and square per dimension, a width per dimension, "
        "an EXP table and the alpha multiply, with memories for "
        f"{literal_model.DEFAULT_MAX_SV} support vectors written at run time (its area does not depend on the "
        "model), and is the one to compare with the paper's figures; "
        'the rows marked "constants" are the same datapath built with the shipped model as constants '
        "(`LOADABLE = false`, `hdl/generated/svm_literal_model_pkg.vhd`, memories of its support vectors only), "
        "which synthesis folds into the logic, as a design with the model fixed at synthesis would be. "
        "Cycles per window are the formulas the cosimulation tests check exactly.\n\n"
        "Timing: `yosys sta` on each netlist with the Xilinx cell models' delays (`read_verilog -lib -specify "
        "cells_sim.v`: Yosys' `specify` figures, from prjxray-db's Artix-7 timing, the same 28 nm fabric as "
        "ZYNQ-7). **It counts the cells only, no routing** (with the setup times the models give: none for a "
        "flip-flop's D input, whose figure is negative), so the cells-only delay is a "
        "lower bound of the clock period. Our clock is that delay times "
        f"{ROUTING_FACTOR:g} (routing assumed to add as much again; `timing.routing_factor` in a scenario changes "
        'it), and a scenario flies our designs at our clock with `timing.clock = "estimate"`; the default, '
        '`"paper"`, uses the paper\'s periods (its Vivado results for its own designs), for comparisons with the '
        "paper. The critical path of each design is listed under Runs.\n\n"
        f"Tools: {versions}. Model {first.model_hash if first else '-'}. {versions_note()}\n\n"
        f"{table.to_markdown()}\n"
        "## With DSPs or multipliers in LUTs\n\n" + _dsp_comparison(reports) + "\n\n"
        "## Goals\n\n" + "\n".join(_goals(reports)) + _wrong_netlists(checks) + "\n\n"
        "## Runs\n\n" + runs + "\n" + netlists + (energy_section(checks, activities) if checks else "")
    )


def area_page(
    names: Sequence[str],
    *,
    force: bool = False,
    simulate: bool = False,
    progress: Callable[[str], None] | None = None,
) -> tuple[Table, str]:
    """Synthesise ``names`` (cached unless ``force``) and build ``results/hw_area.md``. The netlist
    simulations are run with ``simulate``, else taken from the cache; the page shows every
    architecture's or none, so ``harness synth`` and ``harness synth --simulate`` agree."""
    report = progress or (lambda text: None)
    reports = []
    for dsp in (True, False):
        suffix = "" if dsp else ", no DSP"
        for name in names:
            if dsp or get_architecture(name).neurons:  # the ROM has no multiplier
                report(f"synthesising {name}{suffix}")
                reports.append(synthesize(name, use_cache=not force, dsp=dsp))
    for loadable in (True, False):
        for dsp in (True, False):
            suffix = ("" if loadable else ", constants") + ("" if dsp else ", no DSP")
            for name in names:
                if get_architecture(name).neurons:
                    report(f"synthesising {name} (paper-literal datapath{suffix})")
                    reports.append(literal_area(name, use_cache=not force, dsp=dsp, loadable=loadable))
    neurons = [name for name in names if get_architecture(name).neurons]
    designs = [(n, False, False, True) for n in names] + [(n, True, c, True) for c in (False, True) for n in neurons]
    designs += [(n, literal, c, False) for literal, c in ((False, False), (True, False), (True, True)) for n in neurons]
    checks = []
    for name, literal, constants, dsp in designs:
        what = " (paper-literal datapath, constants)" if constants else " (paper-literal datapath)" if literal else ""
        report(f"simulating the {name}{what} netlist{'' if dsp else ', no DSP'}")
        if simulate:
            checks.append(simulate_netlist(name, use_cache=not force, literal=literal, constants=constants, dsp=dsp))
        elif (check := cached_netlist_check(name, literal=literal, constants=constants, dsp=dsp)) is not None:
            checks.append(check)
    from harness.hw.power import cached_toggle_activity, toggle_activity  # imports this module

    # the toggle counts: of the binary cores and of the loadable literal ones, which the rtl-* pipelines fly
    measured = [(n, literal, constants) for n, literal, constants, dsp in designs if dsp and not constants]
    activities = []
    for name, literal, constants in measured:
        what = " (paper-literal datapath)" if literal else ""
        report(f"counting the {name}{what} netlist's toggles")
        if simulate and shutil.which("verilator"):  # toggle coverage is Verilator's
            activities.append(toggle_activity(name, literal=literal, constants=constants, use_cache=not force))
        elif (activity := cached_toggle_activity(name, literal=literal, constants=constants)) is not None:
            activities.append(activity)
    table = area_table(reports)
    complete = len(checks) == len(designs)
    return table, area_markdown(
        reports,
        table,
        checks if complete else (),
        activities if complete and len(activities) == len(measured) else (),
    )
