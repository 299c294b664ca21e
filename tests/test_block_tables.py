"""One list of blocks: every table keyed by block name, in the core and in the bundled backends, names exactly the
blocks of `slamcore.blocks.BLOCK_NAMES` it is meant to cover, so that a block added, renamed or dropped there
fails here until every table follows."""

import re

from slamcore.blocks import BLOCK_NAMES, BLOCKS, PIPELINE

PER_PARTICLE = BLOCK_NAMES[:-1]  # FB5 alone works across particles (its passes are a backend's own)
DRAWING = tuple(b for b in BLOCK_NAMES if b != "association")  # the blocks that draw random numbers


def test_the_list_is_the_pipeline_in_order():
    assert BLOCK_NAMES == tuple(b.name for b in PIPELINE) == tuple(BLOCKS)
    assert BLOCK_NAMES[0] == "FB1" and BLOCK_NAMES[-1] == "FB5" and len(set(BLOCK_NAMES)) == len(BLOCK_NAMES)


def test_tables_over_every_block_name_each_once_in_order():
    from slamcore_cpu_mp.backend import CpuMpBackend
    from slamcore_opencl.backend import OpenCLBackend
    from slamcore_opengl.backend import OpenGLBackend

    from slamcore.backend import Backend
    from slamcore.config import BackendsConfig
    from slamcore.device import BLOCK_METHODS
    from slamcore.reference.backend import GENERIC, KERNELS, NumpyBackend

    tables = {"reference KERNELS": KERNELS, "reference GENERIC": GENERIC, "device BLOCK_METHODS": BLOCK_METHODS,
              "config backends.<block>": [f for f in BackendsConfig.model_fields if f in BLOCKS or
                                          re.fullmatch(r"FB\d+|association", f)]}
    for name, table in tables.items():
        assert tuple(table) == BLOCK_NAMES, name
    for cls in (NumpyBackend, CpuMpBackend, OpenCLBackend, OpenGLBackend):
        assert issubclass(cls, Backend) and cls.blocks == frozenset(BLOCK_NAMES), cls.name
    for block in BLOCK_NAMES:  # each block's own method of a device backend exists
        assert callable(getattr(OpenCLBackend, BLOCK_METHODS[block], None)), block


def test_tables_over_part_of_the_blocks_name_that_part():
    from slamcore_opencl.backend import FUSED
    from slamcore_opengl.compute import BLOCK_SHADERS
    from slamcore_opengl.fragment import PROGRAMS

    from slamcore.rng import BLOCK_IDS

    assert tuple(BLOCK_IDS) == DRAWING
    ids = list(BLOCK_IDS.values())  # the counter's block word: distinct, above 0 (0 is no block)
    assert len(set(ids)) == len(ids) and min(ids) > 0
    assert tuple(FUSED) == PER_PARTICLE
    assert tuple(BLOCK_SHADERS) == PER_PARTICLE
    block_like = [k for k in PROGRAMS if re.fullmatch(r"FB\d+|association", k)]
    assert set(block_like) <= set(BLOCK_NAMES), block_like
