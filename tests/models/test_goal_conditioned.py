"""Goal-conditioned agents: the goal-stack symmetries (both images rotated together) and the split baseline."""

import pytest
import torch

from etn.agents.registry import AGENTS, build_networks
from etn.models import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterGoalSplitPlace

# C4 hidden layers so that quarter turns are exact; 36 place rotations: a quarter turn = 9 channels
CFG = ModelConfig(group_order=4, unet_widths=(2, 2, 3, 3, 4), crop_size=16, n_rotations=36, in_channels=8)


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


def rot(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


@pytest.fixture(scope="module")
def stacked():
    torch.manual_seed(0)
    scene, goal = torch.randn(1, 4, 32, 48, dtype=torch.float64), torch.randn(1, 4, 32, 48, dtype=torch.float64)
    return scene, goal


def test_goal_stack_pick_is_equivariant_when_scene_and_goal_turn_together(stacked):
    scene, goal = stacked
    torch.manual_seed(1)
    pick = EquivariantPick(CFG).double()
    with torch.no_grad():
        base = pick(torch.cat([scene, goal], 1))
        for k in (1, 2, 3):
            torch.testing.assert_close(pick(torch.cat([rot(scene, k), rot(goal, k)], 1)), rot(base, k),
                                       rtol=1e-5, atol=1e-8)
        # negative control: the scene turned one way and the goal the other is not a symmetry
        alone = pick(torch.cat([rot(scene), rot(goal, -1)], 1))
        assert (alone - rot(base)).abs().max() > 1e-3 * base.abs().max()


@pytest.mark.parametrize("g1, g2", [(0, 1), (1, 0), (1, 1), (2, 3)])
def test_goal_stack_place_is_cn_x_cn_equivariant_with_both_images(stacked, g1, g2):
    scene, goal = stacked
    torch.manual_seed(2)
    place = EquivariantPlace(CFG).double()
    obs = torch.cat([scene, goal], 1)
    crop = torch.randn(1, 8, 17, 17, dtype=torch.float64)
    with torch.no_grad():
        base = place.place_logits_from_crop(obs, crop)
        lhs = place.place_logits_from_crop(rot(obs, g2), rot(crop, g1))
    torch.testing.assert_close(lhs, torch.roll(rot(base, g2), 9 * (g2 - g1), dims=1), rtol=1e-4, atol=1e-8)


def test_goal_split_place_follows_the_goal_and_the_pick():
    torch.manual_seed(3)
    place = TransporterGoalSplitPlace((4, 8), crop_size=16).double()
    scene, goal = torch.randn(1, 4, 32, 48, dtype=torch.float64), torch.randn(1, 4, 32, 48, dtype=torch.float64)
    uv = torch.tensor([[10, 20]])
    with torch.no_grad():
        a = place(torch.cat([scene, goal], 1), uv)
        b = place(torch.cat([scene, torch.randn_like(goal)], 1), uv)
        c = place(torch.cat([scene, goal], 1), torch.tensor([[20, 30]]))
    assert a.shape == (1, 36, 32, 48)
    assert (a - b).abs().max() > 1e-6 and (a - c).abs().max() > 1e-6  # the goal and the pick both matter
    with pytest.raises(ValueError, match=r"expected o_t \|\| o_g, \(B, 8, H, W\)"):
        place(scene, uv)


def test_goal_split_place_starts_with_the_plain_places_logit_spread_and_learns():
    """The gate starts open (phi_goal's bias 1): at a zero bias the logits were a product of
    three small outputs, ~1e-4 of the plain place's spread, and the place loss did not fall."""
    from etn.models.transporter import TransporterPlace

    torch.manual_seed(0)
    scene, goal = torch.rand(1, 4, 32, 48), torch.rand(1, 4, 32, 48)
    obs, uv = torch.cat([scene, goal], 1), torch.tensor([[12, 20]])
    spreads = []
    for seed in range(3):
        torch.manual_seed(seed)
        split = TransporterGoalSplitPlace((4, 8), crop_size=16)
        torch.manual_seed(seed)
        plain = TransporterPlace((4, 8), crop_size=16, in_channels=4)
        with torch.no_grad():
            spreads.append(split(obs, uv).std() / plain(scene, uv).std())
    assert min(spreads) > 0.1, spreads

    torch.manual_seed(0)
    split = TransporterGoalSplitPlace((4, 8), crop_size=16)
    target = torch.tensor([5 * 32 * 48 + 20 * 48 + 30])  # rotation 5, pixel (20, 30)
    opt = torch.optim.Adam(split.parameters(), lr=1e-3)
    losses = []
    for _ in range(30):
        loss = torch.nn.functional.cross_entropy(split(obs, uv).flatten(1), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[0] > 10.5 and losses[-1] < losses[0] - 3, losses  # from ln(36 * 32 * 48) = 10.9


def test_goal_agents_build_and_take_both_images():
    obs, uv = torch.randn(1, 8, 64, 32), torch.tensor([[10, 20]])
    for name in ("equivariant-goal-stack", "transporter-goal-stack", "transporter-goal-split"):
        assert AGENTS[name].goal in ("stack", "split")
        models = build_networks(name, "lite")
        with torch.no_grad():
            assert models["pick"](obs).shape == (1, 64, 32) and models["place"](obs, uv).shape == (1, 36, 64, 32)
