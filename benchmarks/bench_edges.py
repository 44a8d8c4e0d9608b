"""Edge maps side by side in one process: our SVR truth table vs OpenCV Canny, Sobel and per-window
scikit-learn predict, on the same frames; then the per-frame cost of the AVL pipeline.

Our edge map is timed two ways: the bit-parallel path the detectors use (compiled with numba:
:func:`harness.vision.bitplanes.apply_truth_table_packed` from the binary image, and from gray the
detector itself, i.e. Otsu's level from the compiled histogram then
:func:`harness.vision.bitplanes.apply_truth_table_above`) and the per-pixel table look-up it
replaced (:func:`harness.vision.windows.apply_truth_table`), each from the binary image and from
gray (Otsu included). Every path runs on one thread; ``cv2.Canny`` runs with OpenCV's default
threads (``cv2.getNumThreads()``, printed). The bandwidth fraction is the time the bytes read and
written (the input image and the edge image, one byte a pixel) would take at this machine's copy
bandwidth for that many bytes (a numpy copy of one frame's size, so from the cache level the frame
lives in), over the time taken: 1.0 would be an edge map as fast as copying the frame.

Run with ``make bench``. Prints ratios (peer time / our time); nothing here is asserted.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from sklearn.svm import SVR

from harness.eval.tables import Table
from harness.geo.synthetic import SyntheticTileSpec, render_synthetic_pair
from harness.mission import StageClock, fly_and_render, matching_grid
from harness.scenario import load_scenario
from harness.vision.avl import AvlConfig, AvlPipeline
from harness.vision.bitplanes import apply_truth_table_packed
from harness.vision.edges import make_detector
from harness.vision.edges.base import WindowDetector
from harness.vision.preprocess import binarise, otsu_threshold, to_gray
from harness.vision.svr import TrainingConfig, build_dataset, load_model
from harness.vision.windows import apply_truth_table, windows_of

PAPER_FPGA_512_S = 0.29  # N#9 without DPR, 512x512 at 20 MHz (the paper)
PREDICT_SAMPLE = 400
REPEATS = 30  # timed calls per frame  # windows timed one by one for the naive per-window predict


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``fn`` over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def sklearn_svr() -> SVR:
    """The exported model's hyper-parameters refitted on its training set: scikit-learn's own object."""
    model = load_model()
    data = build_dataset(TrainingConfig())
    hp = model.hyper_parameters
    return SVR(kernel="rbf", C=hp["C"], epsilon=hp["epsilon"], gamma=hp["gamma"]).fit(
        data.x_train.astype(float), data.y_train.astype(float)
    )


def copy_bandwidth(n_bytes: int) -> float:
    """Copy bandwidth (bytes read + written per second) of a numpy copy of ``n_bytes``, the size of
    one frame: from whichever cache level a frame and its edge image live in, as the edge map does."""
    src = np.ones(n_bytes, np.uint8)
    dst = np.empty_like(src)
    return 2 * n_bytes / best_time(lambda: np.copyto(dst, src), 200)


def edge_benchmark(frames: dict[str, list[np.ndarray]]) -> tuple[Table, Table]:
    """Every edge map timed on the same frames, and the fast path against cv2.Canny with its bandwidth fraction."""
    ours = make_detector("svr-float")
    assert isinstance(ours, WindowDetector)
    canny, sobel = make_detector("canny"), make_detector("sobel")
    svr = sklearn_svr()
    rows, fast_rows = [], []
    for size, images in frames.items():
        gray = images[0]
        binary = binarise(gray)
        n_windows = (gray.shape[0] - 2) * (gray.shape[1] - 2)

        def over_frames(fn: Callable[[np.ndarray], object], images: list[np.ndarray] = images) -> float:
            return statistics.median(best_time(lambda g=g: fn(g), REPEATS) for g in images)

        binaries = [binarise(g) for g in images]
        t_packed = over_frames(lambda b: apply_truth_table_packed(b, ours.truth_table), binaries)
        t_ours = over_frames(ours.detect)
        t_table = over_frames(lambda b: apply_truth_table(b, ours.truth_table), binaries)
        t_table_gray = over_frames(
            lambda g: apply_truth_table((g > otsu_threshold(g)).astype(np.uint8), ours.truth_table)
        )
        t_cv_canny = over_frames(lambda g: cv2.Canny(g, 50, 150))
        t_canny = over_frames(canny.detect)
        t_sobel = over_frames(sobel.detect)
        all_windows = windows_of(binary).astype(float)
        sample = all_windows[:: max(1, n_windows // PREDICT_SAMPLE)][:PREDICT_SAMPLE]
        start = time.perf_counter()
        for w in sample:
            svr.predict(w[None, :])
        t_predict = (time.perf_counter() - start) / len(sample) * n_windows
        t_batch = best_time(lambda w=all_windows: svr.predict(w), 3)
        for name, t in (
            ("svr-float: bit-parallel truth table on the binary image", t_packed),
            ("svr-float: Otsu + bit-parallel truth table from gray (the detector)", t_ours),
            ("svr-float: per-pixel table look-up on the binary image (before)", t_table),
            ("svr-float: Otsu + per-pixel table look-up from gray (before)", t_table_gray),
            ("OpenCV Canny (cv2.Canny alone, fixed thresholds)", t_cv_canny),
            ("canny detector (blur + data-driven thresholds + Canny)", t_canny),
            ("sobel detector", t_sobel),
            ("scikit-learn predict, batched over all windows", t_batch),
            (f"scikit-learn predict per window (timed on {len(sample)}, scaled)", t_predict),
        ):
            rows.append((size, name, f"{t * 1e3:.3f}", f"{t / t_ours:.1f}x", f"{t / t_packed:.1f}x"))
        if size == "512x512":
            rows.append((size, "paper's FPGA, N#9 without DPR at 20 MHz", f"{PAPER_FPGA_512_S * 1e3:.1f}",
                         f"{PAPER_FPGA_512_S / t_ours:.0f}x", f"{PAPER_FPGA_512_S / t_packed:.0f}x"))  # fmt: skip
        bandwidth = copy_bandwidth(gray.size)
        memory_bound_s = 2 * gray.size / bandwidth  # one byte a pixel in, one out
        for name, t, before in (("from binary", t_packed, t_table), ("from gray, Otsu included", t_ours, t_table_gray)):
            fast_rows.append((size, name, f"{t * 1e3:.3f}", f"{t_cv_canny * 1e3:.3f}", f"{t_cv_canny / t:.1f}x",
                              f"{t_cv_canny / before:.1f}x", f"{bandwidth / 1e9:.1f}",
                              f"{memory_bound_s / t:.2f}"))  # fmt: skip
    headers = ("frame", "edge map", "ms per frame", "vs ours from gray", "vs ours from binary")
    fast_headers = ("frame", "svr-float edge map", "ms per frame", "cv2.Canny ms", "Canny / ours",
                    "Canny / before", "frame copy GB/s", "bandwidth fraction")  # fmt: skip
    return Table.build(headers, rows), Table.build(fast_headers, fast_rows)


def avl_benchmark(scenario_path: str | Path, frames_used: int) -> Table:
    scenario = load_scenario(scenario_path)
    rows = []
    with fly_and_render(scenario, StageClock()) as sortie:
        grid = matching_grid(sortie)
        frames = [f for f in sortie.frames if f.valid][:frames_used]
        for name in ("svr-float", "canny"):
            detector = make_detector(name)
            pipeline = AvlPipeline(detector, grid.segment(detector), sortie.tiles.reference, sortie.enu, sortie.camera,
                                   AvlConfig())  # fmt: skip
            fixes = [pipeline.process(f, f.pose, 10.0) for f in frames]
            stages = {k: statistics.mean(fx.stage_s.get(k, 0.0) for fx in fixes) for k in fixes[0].stage_s}
            total = statistics.mean(fx.latency_s for fx in fixes)
            rows.append((name, *(f"{v * 1e3:.2f}" for v in stages.values()), f"{total * 1e3:.2f}"))
            header = tuple(stages)
    return Table.build(("detector", *(f"{h} (ms)" for h in header), "total (ms)"), rows)


def main() -> None:
    spec = SyntheticTileSpec(math.radians(-23.2), math.radians(-45.9), 0.5, (2048, 2048), 5)
    gray = to_gray(render_synthetic_pair(spec)[0])
    frames = {
        "512x512": [np.ascontiguousarray(gray[r : r + 512, c : c + 512]) for r, c in ((0, 0), (700, 900), (1400, 300))],
        "320x240": [
            np.ascontiguousarray(gray[r : r + 240, c : c + 320]) for r, c in ((100, 100), (900, 1200), (1700, 600))
        ],
    }
    every, fast = edge_benchmark(frames)
    print("## Edge maps on the same frames (median over frames of the median of 30 runs)\n")
    print(every.to_markdown())
    print("## The bit-parallel edge map against cv2.Canny on the same frames\n")
    print(fast.to_markdown())
    print(f"Goals: Canny / ours >= 10x from binary, >= 5x from gray. Ours runs on one thread, cv2.Canny on "
          f"OpenCV's {cv2.getNumThreads()}.\n")  # fmt: skip
    print("## AVL pipeline, per-frame cost on the default scenario (true prior, first 60 valid frames)\n")
    print(avl_benchmark("default", 60).to_markdown())


if __name__ == "__main__":
    main()
