"""The conv student (network.ScanConv): circular padding, the frame layout, ONNX parity at opset 17."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tb3nav.core.contract import PolicyContract, StateSpec
from tb3nav.training.network import NetworkConfig, QNetwork

# 72 beams x 4 scans, no previous command (issue 34's conv arm); goal distance + heading follow.
WIDE4 = PolicyContract(state=StateSpec(beam_angles_deg=tuple(5.0 * i for i in range(72)), reduction="sector_min",
                                       history_len=4, extras=()), version=2)
CONV = NetworkConfig(hidden=(32, 32), dropout=0.0, conv_channels=(8, 4), conv_kernel=5, conv_rates=True,
                     scan_shape=(4, 72))


def _net(seed=0):
    torch.manual_seed(seed)
    return QNetwork(WIDE4.state.state_dim, WIDE4.actions.num_actions, CONV).eval()


def test_the_convolution_wraps_around_the_beams():
    """Rotating every scan by k beams rotates the conv's feature maps by k: the padding wraps
    around (zero padding would break this at the ends)."""
    net = _net()
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.uniform(0.1, 3.5, (2, WIDE4.state.state_dim)).astype(np.float32))
    scans = x[:, :288].reshape(2, 4, 72)
    rolled = x.clone()
    rolled[:, :288] = torch.roll(scans, 7, dims=2).reshape(2, 288)
    with torch.no_grad():
        f = net.conv(x)[:, :4 * 72].reshape(2, 4, 72)
        g = net.conv(rolled)[:, :4 * 72].reshape(2, 4, 72)
    torch.testing.assert_close(torch.roll(f, 7, dims=2), g, rtol=1e-5, atol=1e-5)


def test_the_frames_are_the_contracts_scans_newest_first():
    """The conv's input channel i is the scan i periods ago (the contract's v2 layout); swapping
    the two newest scans in the state changes the output (the rate channels see the order)."""
    net = _net()
    rng = np.random.default_rng(1)
    x = torch.from_numpy(rng.uniform(0.1, 3.5, (4, WIDE4.state.state_dim)).astype(np.float32))
    swapped = x.clone()
    swapped[:, :72], swapped[:, 72:144] = x[:, 72:144], x[:, :72]
    with torch.no_grad():
        assert not torch.allclose(net(x), net(swapped))
    # channel i of the first conv input is state[:, 72 i: 72 (i + 1)]
    seen = {}
    def keep(module, inp, out):
        seen["x"] = inp[0]

    hook = net.conv.convs[0].register_forward_hook(keep)
    with torch.no_grad():
        net(x)
    hook.remove()
    inp = seen["x"][:, :, 2:-2]  # without the wrap-around padding (kernel 5)
    for i in range(4):
        torch.testing.assert_close(inp[:, i], x[:, 72 * i:72 * (i + 1)])
    torch.testing.assert_close(inp[:, 4], x[:, :72] - x[:, 72:144])  # newest minus the one before


def test_conv_student_exports_to_onnx_opset17_within_parity(tmp_path, make_ckpt):
    """The exporter's own parity check passes (ONNX vs torch within MAX_ABS_DQ x the Q scale),
    the graph has no Pad (wrap needs opset 19), and the runtime's OnnxPolicy gives torch's Q."""
    from tb3nav.export.exporter import export_checkpoint
    from tb3nav.export.parity import MAX_ABS_DQ
    from tb3nav.runtime.policy import OnnxPolicy

    net = make_ckpt(tmp_path / "conv.pt", contract=WIDE4, network=CONV, scale=3.0)
    report = export_checkpoint(tmp_path / "conv.pt", tmp_path / "conv.onnx", n_sim=0, n_random=2000,
                               log=lambda *a: None)
    import onnx

    model = onnx.load(tmp_path / "conv.onnx")
    ops = {n.op_type for n in model.graph.node}
    assert {"Conv", "Concat", "Slice"} <= ops and "Pad" not in ops
    assert {o.domain or "ai.onnx": o.version for o in model.opset_import}["ai.onnx"] == 17
    policy = OnnxPolicy.load(tmp_path / "conv.onnx")
    states = np.random.default_rng(2).uniform(0.1, 3.5, (64, WIDE4.state.state_dim)).astype(np.float32)
    with torch.no_grad():
        q_t = net(torch.from_numpy(states)).numpy()
    q_o = policy.q_values(states)
    scale = max(1.0, float(np.abs(q_t).max()))
    assert np.abs(q_o - q_t).max() <= MAX_ABS_DQ * scale
    assert report.parity.passed and np.array_equal(q_o.argmax(1), q_t.argmax(1))


def test_bad_conv_configs_are_refused():
    with pytest.raises(ValueError, match="odd"):
        NetworkConfig(conv_channels=(4,), conv_kernel=4, scan_shape=(4, 72))
    with pytest.raises(ValueError, match="scan_shape"):
        NetworkConfig(conv_channels=(4,))
    with pytest.raises(ValueError, match="more entries"):
        QNetwork(10, 3, NetworkConfig(conv_channels=(4,), conv_kernel=3, scan_shape=(4, 72)))
