"""The second CPU path is the one taken (issue 24): ``make test-second-cpu`` sets it, and numpy,
torch and a graded kernel in the sandbox all run on it; otherwise the pass proves nothing."""

from __future__ import annotations

import os

import pytest

from course_lib.grading import sandbox

PATH_VARIABLES = ("ATEN_CPU_CAPABILITY", "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_NUM_THREADS")


def test_the_sandboxed_kernel_keeps_the_cpu_path_it_is_given():
    assert set(PATH_VARIABLES) <= set(sandbox.PASS_ENV)


@pytest.mark.cpu_paths
def test_numpy_and_torch_take_the_path_they_are_given():
    import numpy as np
    import torch

    wanted = os.environ.get("ATEN_CPU_CAPABILITY")
    if wanted:
        assert torch.backends.cpu.get_cpu_capability().lower() == wanted.lower()
    disabled = os.environ.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split()
    if disabled:
        from numpy._core._multiarray_umath import __cpu_features__

        # a disabled dispatch group reads False, whatever the CPU has
        assert not any(__cpu_features__.get(f, False) for f in disabled), disabled
    assert np.ones(3).sum() == 3  # numpy still runs on what is left
