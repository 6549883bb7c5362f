"""encode_disparity against the Cityscapes formula written out plainly, on maps with every
kind of value a fill can produce: NaN, +-inf, negatives, values past the last code, ties."""

import numpy as np

from depthloop.io.cityscapes import DISPARITY_SCALE, MAX_CODE, encode_disparity


def reference(disparity, valid=None):
    d = np.asarray(disparity, dtype=np.float64)
    codes = np.clip(np.rint(np.nan_to_num(d, nan=-1.0) * DISPARITY_SCALE + 1.0), 0, MAX_CODE)
    codes = codes.astype(np.uint16)
    return codes if valid is None else np.where(valid, codes, np.uint16(0))


def test_encode_disparity_gives_the_formulas_codes():
    rng = np.random.default_rng(0)
    d = (rng.random((64, 96)) * 300 - 20).astype(np.float32)
    d[::7, ::5] = np.nan
    d[1, :4] = [np.inf, -np.inf, 1e38, -1e38]
    d[2, :96] = np.arange(96) / 512 - 0.05  # every half code near 0: the rounding ties
    valid = rng.random(d.shape) > 0.3
    with np.errstate(over="ignore"):
        assert np.array_equal(encode_disparity(d), reference(d))
        assert np.array_equal(encode_disparity(d, valid), reference(d, valid))
        assert np.array_equal(encode_disparity(d.astype(np.float64)), reference(d))


def test_encode_disparity_of_a_scalar_is_a_scalar():
    code = encode_disparity(np.float32(16.0))
    assert np.ndim(code) == 0 and code == 16 * 256 + 1
