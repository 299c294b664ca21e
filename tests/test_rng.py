"""Philox4x32-10 against the Random123 known-answer vectors, and the uniform / normal transforms."""

import numpy as np

from slamcore import rng

KAT = [
    ((0x00000000, 0x00000000, 0x00000000, 0x00000000), (0x00000000, 0x00000000),
     (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF), (0xFFFFFFFF, 0xFFFFFFFF),
     (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


def test_philox_known_answers():
    for counter, key, expected in KAT:
        out = rng.philox4x32_10(np.array([counter], dtype=np.uint64).astype(np.uint32), key)
        assert tuple(int(x) for x in out[0]) == expected


def test_philox_vectorized_rows_match_single_rows():
    counters = np.array([c for c, _, _ in KAT[:1]] * 3, dtype=np.uint32)
    counters[1, 0] = 1
    counters[2, 3] = 5
    many = rng.philox4x32_10(counters, (7, 9))
    for i in range(3):
        assert np.array_equal(many[i], rng.philox4x32_10(counters[i : i + 1], (7, 9))[0])


def test_uniform_is_exact_in_float32_and_open_interval():
    w = np.array([0, 1, 511, 512, 0xFFFFFFFF, 0x80000000], dtype=np.uint32)
    u = rng.to_uniform(w)
    assert np.all(u > 0) and np.all(u < 1)
    assert np.array_equal(u.astype(np.float32).astype(np.float64), u)
    assert u[0] == 0.5 * 2.0**-23 and u[4] == 1 - 0.5 * 2.0**-23


def test_normals_have_unit_moments():
    # 10^5 x 4 draws: the sample mean has std 1/sqrt(4e5) = 0.0016, the variance std about 0.0022.
    n = rng.normals(3, 11, "FB2", np.arange(100_000, dtype=np.uint32)).ravel()
    assert abs(n.mean()) < 0.008
    assert abs(n.var() - 1) < 0.012


def test_counter_fields_change_the_stream():
    p = np.arange(4, dtype=np.uint32)
    base = rng.words(1, 2, "FB1", p, 0)
    for other in (rng.words(2, 2, "FB1", p, 0), rng.words(1, 3, "FB1", p, 0), rng.words(1, 2, "FB2", p, 0),
                  rng.words(1, 2, "FB1", p, 1)):
        assert not np.array_equal(base, other)
    assert np.array_equal(base, rng.words(1, 2, "FB1", p, 0))
