"""The equivariant residual U-Net: exact C_n equivariance on the pixel grid."""

import pytest
import torch

from etn.nn.equivariant import PADDINGS
from etn.nn.unet import HEAD_INPUTS, EquivariantUNet

SMALL = (2, 2, 3, 3, 4)


def rot(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


@pytest.mark.parametrize("head_input", HEAD_INPUTS)
@pytest.mark.parametrize("padding", PADDINGS)
@pytest.mark.parametrize(
    "n,quarters,h,w",
    [(4, 1, 64, 64), (4, 1, 65, 65), (4, 1, 32, 48), (8, 1, 32, 32), (6, 2, 64, 48), (6, 2, 33, 33)],
)
def test_unet_equivariance(n, quarters, h, w, padding, head_input):
    torch.manual_seed(0)
    net = EquivariantUNet(n, 4, 2, SMALL, padding=padding, head_input=head_input).double()
    x = torch.randn(2, 4, h, w, dtype=torch.float64)
    y = net(x)
    assert y.shape == (2, 2, h, w)
    torch.testing.assert_close(net(rot(x, quarters)), rot(y, quarters), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("h,w", [(64, 32), (65, 65)])
def test_replicate_padded_unet_maps_an_empty_table_to_a_flat_output(h, w):
    # What a pick net sees of the border: with replicate padding nothing (a flat input stays flat
    # through every level, pooling and upsampling included); with zeros, a frame.
    torch.manual_seed(0)
    x = torch.zeros(1, 4, h, w, dtype=torch.float64)
    x[:, 3] = -0.56  # the table's normalised height
    for padding, flat in (("replicate", True), ("zeros", False)):
        net = EquivariantUNet(4, 4, 1, SMALL, padding=padding).double()
        with torch.no_grad():
            for m in net.modules():
                if getattr(m, "bias", None) is not None:
                    m.bias.normal_()
            y = net(x)
        spread = float(y.max() - y.min())
        assert (spread < 1e-9) == flat, (padding, spread)


def test_c6_not_equivariant_to_90_degrees():
    net = EquivariantUNet(6, 4, 1, SMALL).double()
    x = torch.randn(1, 4, 32, 32, dtype=torch.float64)
    assert (net(rot(x)) - rot(net(x))).abs().max() > 1e-3


def test_non_equivariant_layer_breaks_the_check():
    # negative control: replace the lifting conv by an unconstrained conv of the same shape
    torch.manual_seed(0)
    net = EquivariantUNet(4, 4, 1, SMALL).double()
    plain = torch.nn.Conv2d(4, net.lift.out_channels, 3, padding=1).double()
    net.lift = plain
    x = torch.randn(1, 4, 32, 32, dtype=torch.float64)
    assert (net(rot(x)) - rot(net(x))).abs().max() > 1e-3


def test_bad_sizes_raise():
    net = EquivariantUNet(4, 4, 1, SMALL)
    with pytest.raises(ValueError, match="multiple of 16"):
        net(torch.randn(1, 4, 40, 32))
    with pytest.raises(ValueError):
        net(torch.randn(1, 3, 32, 32))


def test_batch_matches_single_and_gradients_flow():
    torch.manual_seed(0)
    net = EquivariantUNet(4, 4, 1, SMALL)
    x = torch.randn(3, 4, 32, 32)
    y = net(x)
    for i in range(3):
        torch.testing.assert_close(net(x[i : i + 1]), y[i : i + 1], rtol=1e-4, atol=1e-5)
    y.square().mean().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
    assert set(k.split(".")[-1] for k in net.state_dict()) <= {"weight", "bias"}


def _switch_off_last_block(net):
    # every unit of the last decoder block negative on every input: the fault seen in a lite psi
    with torch.no_grad():
        last = net.dec[-1]
        last.conv2.bias.fill_(-1e3)


def test_only_the_relu_head_goes_constant_when_the_last_block_switches_off():
    torch.manual_seed(0)
    x = torch.randn(2, 4, 32, 32)
    for head_input in HEAD_INPUTS:
        torch.manual_seed(1)
        net = EquivariantUNet(6, 4, 1, SMALL, head_input=head_input)
        _switch_off_last_block(net)
        y = net(x)
        y.square().mean().backward()
        spread, lift_grad = float((y.max() - y.min()).detach()), float(net.lift.weight.grad.abs().sum())
        if head_input == "relu":  # constant (the head's bias), and no gradient upstream
            assert spread == 0 and lift_grad == 0
        else:  # "sum" and "leaky" still see the input, and still learn
            assert spread > 1e-6 and lift_grad > 0, head_input


def test_the_head_input_is_checked():
    with pytest.raises(ValueError, match="head_input must be one of leaky, relu, sum, got 'tanh'"):
        EquivariantUNet(4, 4, 1, SMALL, head_input="tanh")
