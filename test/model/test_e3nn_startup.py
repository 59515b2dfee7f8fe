"""e3nn imported without its unused start-up costs (:mod:`edf_ros.model._e3nn_startup`):
no ``torch._dynamo``, and the gates' normalisation constants computed once, to the bit."""

import subprocess
import sys

import pytest
import torch
from e3nn.math import _normalize_activation, normalize2mom

import edf_ros.model  # noqa: F401  (applies the start-up changes in this process)


def test_a_fresh_process_builds_models_without_torch_dynamo():
    script = (
        "import sys\n"
        "from edf_ros.model import EDFModel, load_model_config\n"
        "from edf_ros.paths import config_path\n"
        "EDFModel(load_model_config(config_path('model.yaml'), 'place'))\n"
        "print('torch._dynamo' in sys.modules)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True
    )
    assert result.stdout.strip().splitlines()[-1] == "False"


@pytest.mark.parametrize("activation", [torch.nn.functional.silu, torch.sigmoid, torch.tanh])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_cached_moments_are_e3nns_own_estimate(activation, dtype):
    moment = _normalize_activation.moment
    assert hasattr(moment, "cache_info"), "the moment estimate is not cached"
    original = moment.__wrapped__(activation, 2, dtype=dtype)
    assert torch.equal(moment(activation, 2, dtype=dtype), original)
    hits = moment.cache_info().hits
    assert torch.equal(moment(activation, 2, dtype=dtype), original)
    assert moment.cache_info().hits == hits + 1


@pytest.mark.parametrize("activation", [torch.nn.functional.silu, torch.sigmoid])
def test_gate_constants_equal_the_uncached_estimate(activation):
    uncached = _normalize_activation.moment.__wrapped__(activation, 2, dtype=torch.float64)
    assert normalize2mom(activation).cst == uncached.pow(-0.5).item()
