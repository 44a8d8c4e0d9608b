"""The DPR model: partial bitstream sizes, the Sel_NeuronMode policy, and one core's schedule of frames."""

from __future__ import annotations

import numpy as np
import pytest

from harness.hw.dpr import (
    DprCore,
    DprRegion,
    partial_bitstream_bytes,
    select_architecture,
    select_by_energy,
)

LATENCY = {"N1": 0.8, "N3": 0.5}  # classifier seconds per frame
POWER = {"N1": 0.007, "N3": 0.009}  # W: N1 the lower power, N3 the faster (the paper's Option A)
LOAD = {"N1": 0.1, "N3": 0.2}  # s to load each partial bitstream


def test_partial_bitstreams_are_the_regions_share_of_the_device_or_the_papers() -> None:
    full = 32_364_512 / 8  # XC7Z020 bitstream, bytes
    for arch, luts in (("N1", 924), ("N3", 927), ("N9", 955)):
        assert partial_bitstream_bytes(arch) == round(full * luts / 53_200)
        assert 70_000 < partial_bitstream_bytes(arch) < 73_000
    assert [partial_bitstream_bytes(a, "paper") for a in ("N1", "N3", "N9")] == [875_000, 913_000, 831_000]
    with pytest.raises(ValueError, match="no reconfigurable-region figures"):
        partial_bitstream_bytes("ROM")
    with pytest.raises(ValueError, match="unknown partial bitstream source"):
        partial_bitstream_bytes("N1", "vivado")


def test_policy_takes_the_lowest_power_that_fits_else_the_fastest() -> None:
    assert select_architecture(LATENCY, POWER, 1.0) == "N1"  # both fit: the lower power
    assert select_architecture(LATENCY, POWER, 0.6) == "N3"  # only N3 fits
    assert select_architecture(LATENCY, POWER, 0.8) == "N1"  # a latency equal to the budget fits
    assert select_architecture(LATENCY, POWER, 0.1) == "N3"  # none fits: the fastest
    assert select_architecture({"N1": 1.0, "N9": 0.2}, {"N1": 0.007, "N9": 0.004}, 5.0) == "N9"  # the paper's N9
    assert select_architecture({"N3": 0.5, "N1": 0.5}, {"N3": 0.01, "N1": 0.01}, 0.1) == "N3"  # a tie: first named


def test_a_switch_loads_the_bitstream_before_the_frame_is_classified() -> None:
    capture = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    budget = np.array([3.0, 3.0, 0.6, 0.6, 3.0, 3.0])
    s = DprRegion(budget, LATENCY, POWER, LOAD).run(capture)
    assert s.architecture == ["N1", "N1", "N3", "N3", "N1", "N1"]  # N1 loaded before the flight
    np.testing.assert_allclose(s.arrival_s, [0.8, 1.8, 2.0 + 0.2 + 0.5, 3.5, 4.0 + 0.1 + 0.8, 5.8])
    np.testing.assert_allclose(s.busy_s, [0.8, 0.8, 0.5, 0.5, 0.8, 0.8])
    assert s.reconfigurations == 2 and s.reconfiguration_s == pytest.approx(0.3)
    started = DprRegion(budget, LATENCY, POWER, LOAD, initial="N3").run(capture)
    assert started.reconfigurations == 3 and started.arrival_s[0] == pytest.approx(0.1 + 0.8)


def test_a_busy_core_drops_or_queues_frames_and_a_load_keeps_it_busy() -> None:
    capture = np.array([0.0, 0.5, 0.9, 1.0])
    budget = np.array([3.0, 3.0, 0.6, 0.6])
    dropped = DprRegion(budget, LATENCY, POWER, LOAD).run(capture)
    assert np.isnan(dropped.arrival_s[1]) and dropped.architecture[1] == "" and dropped.busy_s[1] == 0.0
    # frame 2 (0.9 s) arrives after N1 is free (0.8 s): it switches to N3, busy until 0.9 + 0.2 + 0.5 = 1.6 s
    assert dropped.arrival_s[2] == pytest.approx(1.6) and np.isnan(dropped.arrival_s[3])
    queued = DprRegion(budget, LATENCY, POWER, LOAD, policy="queue").run(capture)
    np.testing.assert_allclose(queued.arrival_s, [0.8, 1.6, 1.6 + 0.2 + 0.5, 2.3 + 0.5])
    assert queued.architecture == ["N1", "N1", "N3", "N3"]
    with pytest.raises(ValueError, match="busy-core policy"):
        DprRegion(budget, LATENCY, POWER, LOAD, policy="unlimited").run(capture)
    with pytest.raises(ValueError, match="needs a latency, a power and a load time"):
        DprRegion(budget, {**LATENCY, "N9": 0.1}, POWER, LOAD).run(capture)


def test_an_energy_budget_takes_the_fastest_candidate_that_fits_it() -> None:
    """Energies per frame made up to differ: N1 5.6 mJ (0.8 s), N3 4.5 mJ (0.5 s), N9 4 mJ (0.1 s)."""
    latency, energy = {**LATENCY, "N9": 0.1}, {"N1": 5.6e-3, "N3": 4.5e-3, "N9": 4e-3}
    assert select_by_energy(latency, energy, 6e-3) == "N9"  # all fit: the fastest
    assert select_by_energy(latency, {**energy, "N9": 5e-3}, 4.6e-3) == "N3"  # N9's 5 mJ does not fit
    assert select_by_energy(latency, {**energy, "N1": 4e-3, "N9": 5e-3}, 4.2e-3) == "N1"  # only N1 fits
    assert select_by_energy(latency, energy, 1e-3) == "N9"  # none fits: the least energy
    two = {"N1": 4e-3, "N3": 4.5e-3}
    region = DprRegion(np.array([5e-3, 4e-3]), LATENCY, POWER, LOAD, criterion="energy", energy_j=two)
    s = region.run(np.array([0.0, 2.0]))  # both fit 5 mJ (the faster N3 is taken), only N1 fits 4 mJ
    assert s.architecture == ["N3", "N1"] and s.reconfigurations == 1
    with pytest.raises(ValueError, match="unknown DPR budget"):
        DprRegion(np.zeros(1), LATENCY, POWER, LOAD, criterion="area")
    with pytest.raises(ValueError, match="each candidate's energy"):
        DprRegion(np.zeros(1), LATENCY, POWER, LOAD, criterion="energy", energy_j={"N1": 1.0})


def test_the_core_switches_to_the_denied_budget_when_gnss_positions_stop() -> None:
    core = DprCore(LATENCY, POWER, LOAD, budget=3.0, budget_denied=0.6)
    gnss = np.arange(0.0, 10.0, 0.2)  # 5 Hz positions until 9.8 s, then an outage
    capture = np.array([5.0, 9.0, 10.7, 12.0, 14.0])  # 10.7 s: 0.9 s since the last position
    s = core.schedule(capture, gnss)
    assert s.architecture == ["N1", "N1", "N1", "N3", "N3"]
    assert s.reconfigurations == 1
    assert core.schedule(np.array([10.79]), gnss).architecture == ["N1"]  # within a second of 9.8 s
    assert core.schedule(np.array([10.81]), gnss).architecture == ["N3"]
    assert core.schedule(capture, np.array([])).architecture == ["N3"] * 5  # no GNSS at all


def test_the_dpr_detector_refuses_architectures_that_classify_differently(monkeypatch: pytest.MonkeyPatch) -> None:
    from harness.errors import HarnessError
    from harness.vision.edges import rtl
    from harness.vision.edges.base import WindowDetector
    from harness.vision.svr import load_model
    from harness.vision.windows import all_patterns

    def fake(arch, model, literal=False):  # N3 flips one window's decision
        assert literal, "the DPR region holds the paper-literal datapaths"

        def classify(windows: np.ndarray) -> np.ndarray:
            out = (windows.sum(axis=1) % 2).astype(np.uint8)
            if arch.id == "N3":
                out[(windows == all_patterns()[7]).all(axis=1)] ^= 1
            return out

        return WindowDetector(rtl.detector_name(arch, literal), classify)

    monkeypatch.setattr(rtl, "rtl_detector", fake)
    with pytest.raises(HarnessError, match="N3 and N1 classify the 512 windows differently"):
        rtl.dpr_detector(load_model())
    monkeypatch.setattr(rtl, "rtl_detector", lambda arch, model, literal: fake(rtl.ARCHITECTURES["N1"], model, literal))
    detector = rtl.dpr_detector(load_model())
    assert detector.name == "rtl-dpr"
    assert np.array_equal(detector.classify(all_patterns()), all_patterns().sum(axis=1) % 2)


def test_the_timing_model_takes_the_cycles_the_simulations_measured(monkeypatch: pytest.MonkeyPatch) -> None:
    """_latency and the DPR core use the measured cycles, not the formulas: a binary core's frame through
    edge_stream (frame_timing), a literal core's W x H tokens x its characterised cycles per window + the
    wrapper's fill. Cores that measured 1000 cycles per window (1007 literal) and a 99-cycle fill."""
    from harness.hw import cosim, frame_timing
    from harness.mission import _dpr_core, _latency
    from harness.scenario import load_scenario
    from harness.sensors.camera import CameraModel

    per_window = {"N1": 1000, "N3": 400, "N9": 100, "ROM": 2}

    def measured(arch: str, model: object = None, *, literal: bool = False) -> cosim.Characterisation:
        cycles = per_window[arch] + (7 if literal else 0)
        z = np.zeros(512)
        return cosim.Characterisation(arch, "m", z.astype(np.uint8), z.astype(np.int64), cycles, cycles, 0.0, True)

    def frame(arch: str, width: int, height: int, model: object = None) -> frame_timing.FrameTiming:
        return frame_timing.FrameTiming(arch, width, height, width * height * per_window[arch] + 99)

    monkeypatch.setattr(cosim, "characterise", measured)
    monkeypatch.setattr(frame_timing, "frame_timing", frame)
    scenario = load_scenario("default")
    camera = CameraModel.from_config(scenario.camera)
    tokens = camera.width_px * camera.height_px
    seconds, how = _latency(scenario, "rtl-N1", camera)
    assert seconds == pytest.approx((1000 * tokens + 99) * 100e-9)
    assert f"RTL N1: {1000 * tokens + 99} cycles per frame (edge_stream 320 x 240, measured) x 100 ns" in how
    seconds, how = _latency(scenario, "rtl-N1-literal", camera)
    assert seconds == pytest.approx((1007 * tokens + 99) * 100e-9)
    assert f"RTL N1 literal: {tokens} tokens (320 x 240) x 1007 + 99 cycles x 100 ns" in how
    core, words = _dpr_core(scenario, camera)  # the region holds the paper-literal datapaths
    assert core.latency_s == pytest.approx({"N1": (1007 * tokens + 99) * 50e-9, "N3": (407 * tokens + 99) * 120e-9})
    assert "N1 76800 tokens (320 x 240) x 1007 + 99 cycles x 50 ns" in words and "N3 76800 tokens" in words
    assert core.criterion == "latency" and (core.budget, core.budget_denied) == (2.5, 1.8)
    energy = scenario.with_overrides({"dpr": {"budget": "energy", "energy_budget_mj": 12.0}})
    core, words = _dpr_core(energy, camera)
    assert (
        core.criterion == "energy" and core.budget == pytest.approx(0.012) and core.budget_denied == pytest.approx(0.02)
    )
    assert words.endswith("energy budget 12 mJ, 20 mJ without GNSS")
    # the paper's energy per cycle with DPR x the frame's cycles (7 mW at 50 ns, 9 mW at 120 ns)
    paper_j = {"N1": 7e-3 * (1007 * tokens + 99) * 50e-9, "N3": 9e-3 * (407 * tokens + 99) * 120e-9}
    assert core.energy_j == pytest.approx(paper_j)
    ours = energy.with_overrides({"timing": {"clock_ns": {"N1": 10.0, "N3": 10.0}}})
    assert _dpr_core(ours, camera)[0].energy_j == pytest.approx(paper_j)  # whatever clock the core flies at


def test_the_processor_stages_occupy_the_core_and_count_against_the_budget() -> None:
    capture = np.array([0.0, 1.0, 2.0])
    alone = DprRegion(np.full(3, 0.9), LATENCY, POWER, LOAD, initial="N1").run(capture)
    assert alone.architecture == ["N1", "N1", "N1"] and np.allclose(alone.arrival_s, capture + 0.8)
    # 0.3 s of the processor: N1's 0.8 s no longer fits the 0.9 s budget, N3's 0.5 s does
    loaded = DprRegion(np.full(3, 0.9), LATENCY, POWER, LOAD, initial="N1", expected_processor_s=0.3).run(capture)
    assert loaded.architecture == ["N3", "N3", "N3"] and loaded.reconfigurations == 1
    assert np.allclose(loaded.arrival_s, [0.2 + 0.5 + 0.3, 1.8, 2.8])  # the load, the classifier, the processor
    assert np.allclose(loaded.busy_s, 0.5) and np.allclose(loaded.processor_s, 0.3)  # busy: the classifier's part


def test_a_region_frame_by_frame_expects_the_nominal_processor_and_is_busy_for_each_frames_own() -> None:
    """The policy picks against the expected 0.3 s (N3, as above); frame 0 then takes 0.9 s of the processor
    (a wide search): the region is busy until 0.2 + 0.5 + 0.9 = 1.6 s, so frame 1 (1.0 s) is dropped."""
    region = DprRegion(np.full(3, 0.9), LATENCY, POWER, LOAD, initial="N1", expected_processor_s=0.3)
    start = region.start(0, 0.0)
    assert start == pytest.approx(0.2) and region.architecture[0] == "N3"  # loaded first
    assert region.finish(0, start, 0.9) == pytest.approx(1.6)
    assert region.start(1, 1.0) is None  # still busy: dropped
    again = region.start(2, 2.0)
    assert again == pytest.approx(2.0) and region.finish(2, again, 0.1) == pytest.approx(2.6)
    s = region.schedule()
    assert s.architecture == ["N3", "", "N3"] and s.reconfigurations == 1
    assert np.allclose(s.processor_s, [0.9, 0.0, 0.1]) and np.isnan(s.arrival_s[1])
