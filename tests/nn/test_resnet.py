"""The Transporter's hourglass ResNet: shapes for any input size, widths, initialisation."""

import math

import pytest
import torch

from etn.nn.resnet import WIDTHS, HourglassResNet, ResidualBlock, count_parameters, resolve_widths


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


@pytest.mark.parametrize("hw", [(32, 48), (33, 17), (5, 7), (1, 1)])
def test_output_keeps_input_size_even_for_odd_sizes(hw):
    torch.manual_seed(0)
    net = HourglassResNet(4, 3, widths=(4, 8, 8, 8))
    y = net(torch.randn(2, 4, *hw))
    assert y.shape == (2, 3, *hw)


def test_named_sizes_and_parameter_counts():
    assert resolve_widths("lite") == WIDTHS["lite"]
    assert resolve_widths([8, 16]) == (8, 16)
    with pytest.raises(ValueError):
        resolve_widths("huge")
    with pytest.raises(ValueError):
        resolve_widths(())
    # The counts quoted in the docs (4 -> 1 channels).
    assert count_parameters(HourglassResNet(4, 1, "lite")) == 467_857
    assert count_parameters(HourglassResNet(4, 1, "default")) == 7_465_537


def test_residual_blocks_start_as_their_shortcut():
    # Zero-initialised second convs: no activation growth with depth at initialisation.
    torch.manual_seed(0)
    x = torch.randn(2, 8, 9, 9)
    same = ResidualBlock(8, 8)
    torch.testing.assert_close(same(x), torch.relu(x))
    down = ResidualBlock(8, 16, stride=2)
    torch.testing.assert_close(down(x), torch.relu(down.shortcut(x)))


def test_initial_logits_are_near_uniform_and_a_step_moves_them():
    torch.manual_seed(0)
    net = HourglassResNet(4, 1, widths=(8, 16, 16), head_gain=2.0)
    x = torch.randn(1, 4, 32, 32)
    logits = net(x).flatten(1)
    loss = torch.nn.functional.cross_entropy(logits, torch.tensor([100]))
    assert logits.std().item() < 0.5 and abs(loss.item() - math.log(32 * 32)) < 0.5
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss.backward()
    opt.step()
    after = torch.nn.functional.cross_entropy(net(x).flatten(1), torch.tensor([100]))
    assert after.item() < loss.item()
