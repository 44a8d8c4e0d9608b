"""Dynamic partial reconfiguration (DPR): one reconfigurable region holding N#1, N#3 or N#9, chosen per frame.

The paper switches architectures with a signal ``Sel_NeuronMode`` (its Option A: N#1 for low power or
N#3 for a short response; Option B: N#1 for the smallest area or N#9 for the lowest power and
latency). :func:`select_architecture` is such a policy: the lowest-power candidate whose classifier
latency fits the frame's latency budget, else the fastest. :class:`DprRegion` runs it over a
flight's frames on one core: a switch first loads the new partial bitstream through the
configuration port (ICAPE2: 32 bit at 100 MHz, 400 MB/s), during which the core classifies nothing.

The partial bitstream's size is either the paper's (875, 913 and 831 KB) or, by default, the
region's share of the device: its LUTs (the paper's reconfigurable-region figures: 924, 927 and 955)
over the XC7Z020's 53 200, times that device's full bitstream (32 364 512 bits, 4 045 564 bytes:
UG470's table of bitstream lengths, the figure U-Boot's ``XILINX_XC7Z020_SIZE`` holds): 70 to 73 KB,
0.18 ms at 400 MB/s. The paper's sizes are 11 to 13 times that share (a region of whole clock-region
columns is larger than its logic); neither fits in the paper's own DPR run times
(``results/paper_hardware_arithmetic.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from harness.hw.timing import ARCHITECTURES

__all__ = [
    "DEVICE_LUTS",
    "FULL_BITSTREAM_BYTES",
    "ICAP_BYTES_PER_S",
    "PAPER_REGION_LUTS",
    "PAPER_PARTIAL_BITSTREAM_BYTES",
    "partial_bitstream_bytes",
    "select_architecture",
    "select_by_energy",
    "CRITERIA",
    "DprSchedule",
    "DprRegion",
    "GNSS_PRESENT_S",
    "DprCore",
]

DEVICE_LUTS = 53_200  # XC7Z020 (the paper's ZYNQ-7 device): LUTs of the whole fabric
FULL_BITSTREAM_BYTES = 32_364_512 // 8  # XC7Z020 configuration bitstream
ICAP_BYTES_PER_S = 400e6  # ICAPE2: 32 bit per cycle at 100 MHz
PAPER_REGION_LUTS = {"N1": 924, "N3": 927, "N9": 955}  # the paper's reconfigurable region, per architecture
PAPER_PARTIAL_BITSTREAM_BYTES = {"N1": 875_000, "N3": 913_000, "N9": 831_000}  # the paper's, 1 KB = 1000 bytes


def partial_bitstream_bytes(arch: str, source: str = "region-share") -> int:
    """Bytes of ``arch``'s partial bitstream: the region's share of the device's full bitstream
    (``"region-share"``) or the paper's figure (``"paper"``)."""
    if arch not in PAPER_REGION_LUTS:
        raise ValueError(f"no reconfigurable-region figures for {arch!r}; known: {', '.join(PAPER_REGION_LUTS)}")
    if source == "paper":
        return PAPER_PARTIAL_BITSTREAM_BYTES[arch]
    if source != "region-share":
        raise ValueError(f"unknown partial bitstream source {source!r}; use 'region-share' or 'paper'")
    return round(FULL_BITSTREAM_BYTES * PAPER_REGION_LUTS[arch] / DEVICE_LUTS)


def select_architecture(latency_s: Mapping[str, float], power_w: Mapping[str, float], budget_s: float) -> str:
    """``Sel_NeuronMode``: of the candidates (the keys of ``latency_s``, classifier seconds per frame),
    the lowest-power one (``power_w``, W) whose latency fits ``budget_s``; when none fits, the fastest.
    Ties go to the candidate named first."""
    fitting = [a for a in latency_s if latency_s[a] <= budget_s]
    if fitting:
        return min(fitting, key=lambda a: power_w[a])
    return min(latency_s, key=lambda a: latency_s[a])


def select_by_energy(latency_s: Mapping[str, float], energy_j: Mapping[str, float], budget_j: float) -> str:
    """``Sel_NeuronMode`` on an energy budget: of the candidates (the keys of ``latency_s``, classifier
    seconds per frame), the fastest whose classifier energy per frame (``energy_j``, J) fits ``budget_j``;
    when none fits, the one of least energy. Ties go to the candidate named first."""
    fitting = [a for a in latency_s if energy_j[a] <= budget_j]
    if fitting:
        return min(fitting, key=lambda a: latency_s[a])
    return min(latency_s, key=lambda a: energy_j[a])


CRITERIA = ("latency", "energy")  # what a DPR budget limits: the classifier's seconds or its joules per frame


@dataclass(frozen=True)
class DprSchedule:
    """What the region did over the frames: per frame when its fix reaches the filter (s, NaN when
    dropped), the architecture that classified it ("" when dropped), its classifier seconds (0 when
    dropped) and the processor's seconds around it (0 when dropped); the number of reconfigurations
    and their total seconds."""

    arrival_s: np.ndarray
    architecture: list[str]
    busy_s: np.ndarray
    reconfigurations: int
    reconfiguration_s: float
    processor_s: np.ndarray


class DprRegion:
    """The reconfigurable region over a flight, frame by frame: :meth:`start` admits frame k (or drops
    it while the region is busy, ``policy`` "drop"; "queue": it waits its turn), picks its architecture
    against the frame's ``budget[k]``: ``criterion`` "latency" (s), :func:`select_architecture` against
    the budget less ``expected_processor_s`` (the processor's seconds the policy expects,
    :mod:`harness.hw.processor`); "energy" (J), :func:`select_by_energy` on ``energy_j`` (each
    candidate's classifier energy per frame, J); loads it if another is held
    (``load_s[arch]`` s, during which nothing is classified); :meth:`finish` adds the frame's own processor
    seconds. The region starts with ``initial`` (default: the first frame's choice, loaded before the
    flight)."""

    def __init__(
        self,
        budget: np.ndarray,
        latency_s: Mapping[str, float],
        power_w: Mapping[str, float],
        load_s: Mapping[str, float],
        *,
        policy: str = "drop",
        initial: str | None = None,
        expected_processor_s: float = 0.0,
        criterion: str = "latency",
        energy_j: Mapping[str, float] | None = None,
    ) -> None:
        if policy not in ("drop", "queue"):
            raise ValueError(f"unknown busy-core policy {policy!r} for a DPR core; use 'drop' or 'queue'")
        if criterion not in CRITERIA:
            raise ValueError(f"unknown DPR budget {criterion!r}; use 'latency' or 'energy'")
        if criterion == "energy" and (energy_j is None or any(a not in energy_j for a in latency_s)):
            raise ValueError("an energy budget needs each candidate's energy per frame")
        for arch in latency_s:
            if arch not in ARCHITECTURES or arch not in power_w or arch not in load_s:
                raise ValueError(f"candidate {arch!r} needs a latency, a power and a load time")
        n = len(budget)
        self.budget, self.latency_s, self.power_w, self.load_s = budget, latency_s, power_w, load_s
        self.criterion, self.energy_j = criterion, dict(energy_j or {})
        self.policy, self.loaded, self.expected_processor_s = policy, initial, expected_processor_s
        self.arrival_s, self.busy_s, self.processor_s = np.full(n, np.nan), np.zeros(n), np.zeros(n)
        self.architecture: list[str] = [""] * n
        self.free_s, self.reconfigurations, self.reconfiguration_s = -np.inf, 0, 0.0

    def start(self, k: int, t_s: float) -> float | None:
        """When frame ``k``, captured at ``t_s`` (s), starts on the classifier, its architecture loaded;
        None when it is dropped."""
        if self.policy == "drop" and t_s < self.free_s:
            return None
        start = max(t_s, self.free_s)
        if self.criterion == "energy":
            choice = select_by_energy(self.latency_s, self.energy_j, float(self.budget[k]))
        else:
            choice = select_architecture(
                self.latency_s, self.power_w, float(self.budget[k]) - self.expected_processor_s
            )
        if self.loaded is None:
            self.loaded = choice
        elif choice != self.loaded:
            start += self.load_s[choice]
            self.reconfigurations += 1
            self.reconfiguration_s += self.load_s[choice]
            self.loaded = choice
        self.busy_s[k] = self.latency_s[choice]
        self.architecture[k] = choice
        return start

    def finish(self, k: int, start_s: float, processor_s: float = 0.0) -> float:
        """When frame ``k``'s fix, started at ``start_s``, reaches the filter: its classifier's seconds,
        then ``processor_s`` of the processor's stages (s); the region is busy until then."""
        self.processor_s[k] = processor_s
        self.free_s = self.arrival_s[k] = start_s + self.busy_s[k] + processor_s
        return self.free_s

    def run(self, capture_s: np.ndarray, processor_s: float | None = None) -> DprSchedule:
        """:meth:`start` and :meth:`finish` over frames captured at ``capture_s`` (s, increasing), each
        processed frame taking ``processor_s`` of the processor (default: the expected seconds)."""
        seconds = self.expected_processor_s if processor_s is None else processor_s
        for k, t in enumerate(capture_s):
            start = self.start(k, float(t))
            if start is not None:
                self.finish(k, start, seconds)
        return self.schedule()

    def schedule(self) -> DprSchedule:
        """What the region did so far."""
        return DprSchedule(
            self.arrival_s.copy(),
            list(self.architecture),
            self.busy_s.copy(),
            self.reconfigurations,
            self.reconfiguration_s,
            self.processor_s.copy(),
        )


GNSS_PRESENT_S = 1.0  # a DPR core counts GNSS as present while a position arrived within this many seconds


@dataclass(frozen=True)
class DprCore:
    """A reconfigurable core: per candidate architecture its classifier seconds per frame, its power
    (W) and the seconds to load its partial bitstream; the budgets with and without GNSS, of the
    classifier's seconds (``criterion`` "latency", s) or of its energy per frame ("energy", J);
    what happens to a frame captured while the core is busy ("drop" or "queue"); the processor's
    seconds per frame around the classifier that the policy expects (a nominal frame's; in a flight
    each frame takes its own, :meth:`DprRegion.finish`)."""

    latency_s: dict[str, float]
    power_w: dict[str, float]
    load_s: dict[str, float]
    budget: float
    budget_denied: float
    policy: str = "drop"
    processor_s: float = 0.0
    criterion: str = "latency"
    energy_j: dict[str, float] = field(default_factory=dict)  # classifier J per frame (the energy budget's)

    def region(self, capture_s: np.ndarray, gnss_s: np.ndarray) -> DprRegion:
        """A :class:`DprRegion` over frames captured at ``capture_s`` (s), each with the denied budget
        when no GNSS position was captured in the :data:`GNSS_PRESENT_S` before it (``gnss_s``: the
        positions' capture times, s, increasing); the policy expects ``processor_s`` per frame."""
        before = np.searchsorted(gnss_s, capture_s, side="right")  # positions captured up to each frame
        last = np.full(capture_s.shape, -np.inf)
        last[before > 0] = gnss_s[before[before > 0] - 1]
        budget = np.where(capture_s - last > GNSS_PRESENT_S, self.budget_denied, self.budget)
        return DprRegion(
            budget,
            self.latency_s,
            self.power_w,
            self.load_s,
            policy=self.policy,
            expected_processor_s=self.processor_s,
            criterion=self.criterion,
            energy_j=self.energy_j,
        )

    def schedule(self, capture_s: np.ndarray, gnss_s: np.ndarray) -> DprSchedule:
        """:meth:`region` run over the frames, each taking :attr:`processor_s` of the processor."""
        return self.region(capture_s, gnss_s).run(capture_s)
