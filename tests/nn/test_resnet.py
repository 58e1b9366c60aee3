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
    torch.testing.assert_close(down(x), torch.relu(down.shortcut(x[..., ::2, ::2])))  # the even pixels, projected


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


def test_strided_block_shortcut_is_a_stride_two_projection_and_trains_channels_last_in_bf16():
    """The strided shortcut projects the even pixels (a stride-2 1x1 conv), and a block with few
    channels runs forward + backward channels-last under bfloat16 autocast (the strided 1x1 conv
    itself corrupted the heap there)."""
    import torch.nn.functional as F

    from etn.nn.resnet import ResidualBlock

    torch.manual_seed(0)
    block = ResidualBlock(4, 8, stride=2)
    x = torch.randn(1, 4, 17, 16)
    sc = block.shortcut
    torch.testing.assert_close(sc(x[..., ::2, ::2]), F.conv2d(x, sc.weight, sc.bias, stride=2))
    assert block(x).shape == (1, 8, 9, 8)
    x = torch.randn(1, 4, 40, 40).contiguous(memory_format=torch.channels_last).requires_grad_()
    for _ in range(5):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = block(x)
        y.float().sum().backward()
    assert torch.isfinite(x.grad).all() and torch.isfinite(block.shortcut.weight.grad).all()
