"""dsops' vectorized entropy (KL) search against onnxruntime's own loop, on histograms built by onnxruntime's
collector from activation-like samples: the same range, to the bin."""
import numpy as np
import pytest

from dsops.export.entropy import kl_threshold


def _histogram(batches, bins=2048):
    from onnxruntime.quantization.calibrate import HistogramCollector

    collector = HistogramCollector("entropy", False, bins, 128, None, "same")
    for i, x in enumerate(batches):
        collector.collect({"t": x.astype(np.float32)})
    return collector, collector.histogram_dict["t"]


def _silu(x):
    return x / (1 + np.exp(-x))


CASES = {
    # a post-SiLU activation with a long positive tail: the case clipping is for
    "silu": lambda rng: [_silu(rng.normal(0, 2, 20000) + rng.standard_t(3, 20000)) for _ in range(3)],
    # later batches reach further: the collector widens its histogram beyond 2048 bins
    "growing": lambda rng: [rng.laplace(0, s, 5000) for s in (0.5, 1.0, 1.5)],
    # few distinct values: most bins empty, smoothing on every candidate
    "sparse": lambda rng: [rng.integers(-3, 40, 3000) * 0.25],
    # symmetric and light-tailed: little to clip
    "uniform": lambda rng: [rng.uniform(-1, 1, 10000)],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_range_is_onnxruntimes(case):
    collector, histogram = _histogram(CASES[case](np.random.default_rng(0)))
    want = collector.get_entropy_threshold(histogram, 128)
    hist, edges, lowest, highest, _ = histogram
    got = kl_threshold(hist, edges, lowest, highest, 128)
    assert float(got[0]) == pytest.approx(float(want[0]), abs=1e-7) and \
        float(got[1]) == pytest.approx(float(want[1]), abs=1e-7)
    if case == "growing":
        assert hist.size > 2048
    if case == "silu":  # the long tail is clipped, far inside the observed maximum
        assert float(got[1]) < 0.5 * float(highest) and float(got[0]) == float(lowest)


def test_a_histogram_narrower_than_the_quantized_bins_is_refused():
    hist, edges = np.histogram(np.arange(10.0), 100, range=(-10, 10))
    with pytest.raises(ValueError, match="narrower than the 128 quantized bins"):
        kl_threshold(hist, edges, 0.0, 9.0, 128)
