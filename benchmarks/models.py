"""Which model a latency benchmark measures: the shipped one, or a fresh untrained one.

Imports torch/export code only inside the function (benchmark modules stay light at import).
"""

from __future__ import annotations

from pathlib import Path

REPO_MODELS = Path(__file__).resolve().parents[1] / "models"


def resolve_model(checkpoint: Path | None, tmp: Path) -> tuple[Path, Path, str]:
    """(checkpoint, ONNX model, description) for a benchmark.

    ``checkpoint`` None -> ``models/stage1.pt`` if shipped, else an untrained network saved in
    ``tmp``. The ONNX model is the shipped ``.onnx`` beside the checkpoint when its metadata
    names that checkpoint's sha256, else a fresh export into ``tmp``.
    """
    from tb3nav.export.exporter import export_checkpoint
    from tb3nav.provenance import sha256_file

    if checkpoint is None:
        shipped = REPO_MODELS / "stage1.pt"
        if shipped.is_file():
            checkpoint = shipped
        else:
            from tb3nav.core.contract import PolicyContract
            from tb3nav.training.checkpoint import save_checkpoint
            from tb3nav.training.network import NetworkConfig, QNetwork

            contract = PolicyContract()
            net = QNetwork(contract.state.state_dim, contract.actions.num_actions, NetworkConfig())
            checkpoint = tmp / "untrained.pt"
            save_checkpoint(checkpoint, {
                "model": net.state_dict(), "network": NetworkConfig().to_dict(),
                "state_dim": contract.state.state_dim, "num_actions": contract.actions.num_actions,
                "contract": contract.to_json(), "config": "{}", "stage": 0,
            })
    onnx_next = checkpoint.with_suffix(".onnx")
    if onnx_next.is_file():
        from tb3nav.runtime.policy import OnnxPolicy, PolicyLoadError

        try:
            meta = OnnxPolicy.load(onnx_next).metadata
            if meta.get("tb3nav.checkpoint_sha256") == sha256_file(checkpoint):
                return checkpoint, onnx_next, f"{checkpoint} (shipped {onnx_next.name})"
        except PolicyLoadError:
            pass
    model = tmp / "bench.onnx"
    export_checkpoint(checkpoint, model, n_sim=0, log=lambda *a, **k: None)
    return checkpoint, model, f"{checkpoint} (exported to a temp file)"
