"""The torch fusion network: masked tokens contribute nothing, forearms share one encoder (eq. masked-fusion)."""

from __future__ import annotations

import pytest
import torch

from services.estimator.fusion.contract import INPUTS
from services.estimator.fusion.model import FusionDims, FusionNet

B = 32
DIMS = FusionDims(face=144, physio=16, motion=22)


@pytest.fixture(scope="module")
def net() -> FusionNet:
    torch.manual_seed(0)
    net = FusionNet(DIMS).eval()
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():  # non-trivial standardisation, as after fitting
        for scale in (net.face_scale, net.physio_scale, net.motion_scale):
            scale.mean.copy_(torch.randn(scale.mean.shape, generator=g) * 10)
            scale.std.copy_(torch.rand(scale.std.shape, generator=g) * 5 + 0.5)
    return net


def inputs(seed: int, **availability: float) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    x = {
        "face": torch.randn(B, DIMS.face, generator=g) * 10,
        "physio": torch.randn(B, DIMS.physio, generator=g) * 10,
        "physio_mask": (torch.rand(B, DIMS.physio, generator=g) > 0.2).float(),
    }
    for side in ("left", "right"):
        x[f"motion_{side}"] = torch.randn(B, DIMS.motion, generator=g) * 10
        x[f"motion_{side}_mask"] = (torch.rand(B, DIMS.motion, generator=g) > 0.2).float()
    for name in ("a_face", "a_physio", "a_motion_left", "a_motion_right"):
        x[name] = torch.full((B,), availability.get(name, 1.0))
    return x


def run(net: FusionNet, x: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    with torch.no_grad():
        return net(*(x[n] for n in INPUTS))


def test_absent_physio_token_ignores_its_values_and_mask(net: FusionNet) -> None:
    a = inputs(1, a_physio=0.0)
    b = dict(a, physio=torch.randn(B, DIMS.physio) * 1e4, physio_mask=1.0 - a["physio_mask"])
    b["physio"][0, 0] = float("nan")
    for out_a, out_b in zip(run(net, a), run(net, b), strict=True):
        assert torch.equal(out_a, out_b)


def test_output_with_a_token_absent_equals_the_model_over_the_remaining_tokens(net: FusionNet) -> None:
    x = inputs(2, a_physio=0.0)
    with torch.no_grad():
        v, a = net.tokens(*(x[n] for n in INPUTS))
        z, beta = net.fuse(v[:, [0, 2]], a[:, [0, 2]])  # face and motion only: a two-token attention
        logits_p, logits_r, beta_full = run(net, x)
    torch.testing.assert_close(logits_p, net.W_p(z), rtol=0, atol=1e-6)
    torch.testing.assert_close(logits_r, net.W_r(z), rtol=0, atol=1e-6)
    assert torch.all(beta_full[..., 1] == 0)
    torch.testing.assert_close(beta_full[..., [0, 2]], beta, rtol=0, atol=1e-7)


def test_masked_feature_values_change_nothing(net: FusionNet) -> None:
    a = inputs(3)
    b = dict(a)
    for name in ("physio", "motion_left", "motion_right"):
        noise = torch.randn_like(a[name]) * 1e3
        b[name] = torch.where(a[f"{name}_mask"] > 0.5, a[name], noise)
    for out_a, out_b in zip(run(net, a), run(net, b), strict=True):
        assert torch.equal(out_a, out_b)


def test_a_feature_that_is_observed_does_change_the_output(net: FusionNet) -> None:
    a = inputs(4)
    b = dict(a, physio=a["physio"] + 50.0 * a["physio_mask"])
    assert not torch.allclose(run(net, a)[0], run(net, b)[0])


def test_swapping_forearms_gives_the_same_motion_token_and_output(net: FusionNet) -> None:
    x = inputs(5)
    swapped = dict(x)
    for suffix in ("", "_mask"):
        left, right = f"motion_left{suffix}", f"motion_right{suffix}"
        swapped[left], swapped[right] = x[right], x[left]
    with torch.no_grad():
        v, _ = net.tokens(*(x[n] for n in INPUTS))
        v_swapped, _ = net.tokens(*(swapped[n] for n in INPUTS))
    torch.testing.assert_close(v[:, 2], v_swapped[:, 2], rtol=0, atol=1e-6)
    torch.testing.assert_close(run(net, x)[0], run(net, swapped)[0], rtol=0, atol=1e-6)


def test_one_available_forearm_alone_makes_the_motion_token(net: FusionNet) -> None:
    left_only = inputs(6, a_motion_right=0.0)
    mirrored = dict(
        left_only,
        motion_right=left_only["motion_left"],
        motion_right_mask=left_only["motion_left_mask"],
        a_motion_right=torch.ones(B),
    )
    with torch.no_grad():
        v_single, a_single = net.tokens(*(left_only[n] for n in INPUTS))
        v_both, _ = net.tokens(*(mirrored[n] for n in INPUTS))
    assert torch.all(a_single[:, 2] == 1)
    torch.testing.assert_close(v_single[:, 2], v_both[:, 2], rtol=0, atol=1e-6)  # mean of two equal sides


def test_attention_sums_to_one_over_available_tokens(net: FusionNet) -> None:
    x = inputs(7, a_face=0.0)
    _, _, beta = run(net, x)
    assert beta.shape == (B, DIMS.heads, 3)
    assert torch.all(beta[..., 0] == 0)
    torch.testing.assert_close(beta.sum(-1), torch.ones(B, DIMS.heads))


def test_graph_stays_finite_when_every_token_is_absent(net: FusionNet) -> None:
    x = inputs(8, a_face=0.0, a_physio=0.0, a_motion_left=0.0, a_motion_right=0.0)
    for out in run(net, x):
        assert torch.isfinite(out).all()
