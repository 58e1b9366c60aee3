"""preprocess(), ModelConfig, and checkpoint contents of the equivariant models."""

import io

import numpy as np
import pytest
import torch

from etn.models import EquivariantPick, EquivariantPickAngle, EquivariantPlace, ModelConfig
from etn.models.preprocess import COLOR_MEAN, COLOR_STD, DEPTH_MEAN, DEPTH_STD, preprocess


def test_preprocess_values_and_layout():
    color = np.zeros((2, 8, 4, 3), dtype=np.uint8)
    color[1, 2, 3] = (255, 0, 51)
    depth = np.full((2, 8, 4), 0.02, dtype=np.float32)
    x = preprocess(color, depth)
    assert x.shape == (2, 4, 8, 4) and x.dtype == torch.float32 and x.is_contiguous()
    assert torch.isclose(x[1, 0, 2, 3], torch.tensor((1.0 - COLOR_MEAN) / COLOR_STD))
    assert torch.isclose(x[1, 2, 2, 3], torch.tensor((0.2 - COLOR_MEAN) / COLOR_STD))
    assert torch.isclose(x[0, 1, 0, 0], torch.tensor(-COLOR_MEAN / COLOR_STD))
    assert torch.isclose(x[0, 3, 0, 0], torch.tensor((0.02 - DEPTH_MEAN) / DEPTH_STD))
    single = preprocess(torch.from_numpy(color[1]), torch.from_numpy(depth[1]))
    assert single.shape == (1, 4, 8, 4)
    torch.testing.assert_close(single[0], x[1])
    with pytest.raises(ValueError):
        preprocess(color.astype(np.float32), depth)
    with pytest.raises(ValueError):
        preprocess(color, depth[:, :4])


def test_config_roundtrip_and_validation():
    c = ModelConfig.lite(group_order=4)
    assert ModelConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError):
        ModelConfig(crop_size=40)


def test_checkpoint_holds_only_learnable_parameters():
    cfg = ModelConfig.lite()
    for cls in (EquivariantPick, EquivariantPickAngle, EquivariantPlace):
        torch.manual_seed(0)
        model = cls(cfg)
        sd = model.state_dict()
        params = dict(model.named_parameters())
        assert set(sd) == set(params)
        buf = io.BytesIO()
        torch.save(sd, buf)
        n_bytes = sum(p.numel() * 4 for p in params.values())
        assert buf.tell() < 1.1 * n_bytes + 100_000
        fresh = cls(cfg)
        fresh.load_state_dict(torch.load(io.BytesIO(buf.getvalue())))
        for k, v in fresh.state_dict().items():
            assert torch.equal(v, sd[k])
