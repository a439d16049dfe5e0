"""``tb3nav inspect model.onnx [--json]``: print the contract and metadata inside a model.

Reads the metadata with onnxruntime (works on the robot, without the ``onnx`` package); adds
graph details (opset, nodes) when ``onnx`` is installed. Then says whether the runtime's
:class:`OnnxPolicy` accepts the model. Exit status: 0 accepted, 1 refused by the runtime,
2 not readable as ONNX at all.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tb3nav.export.metadata import JSON_KEYS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, help="ONNX model exported by tb3nav export")
    parser.add_argument("--json", action="store_true", help="print everything as one JSON object")


def describe(path: Path) -> dict[str, Any]:
    """Everything ``inspect`` shows, as a dict; raises PolicyLoadError if ORT cannot read it."""
    import onnxruntime as ort

    from tb3nav.runtime.policy import OnnxPolicy, PolicyLoadError, open_session, session_options

    session = open_session(path, session_options(1))
    meta = dict(session.get_modelmeta().custom_metadata_map)
    info: dict[str, Any] = {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "producer": session.get_modelmeta().producer_name,
        "inputs": [{"name": i.name, "type": i.type, "shape": list(i.shape)} for i in session.get_inputs()],
        "outputs": [{"name": o.name, "type": o.type, "shape": list(o.shape)} for o in session.get_outputs()],
        "onnxruntime": ort.__version__,
        "metadata": meta,
    }
    parsed: dict[str, Any] = {}
    for k in JSON_KEYS:
        if k in meta:
            try:
                parsed[k] = json.loads(meta[k])
            except json.JSONDecodeError:
                parsed[k] = meta[k]
    info["parsed"] = parsed
    try:
        import onnx

        from tb3nav.export.graph import graph_summary

        info["graph"] = graph_summary(onnx.load(str(path), load_external_data=False))
    except ImportError:
        info["graph"] = None
    try:
        OnnxPolicy.load(path)
        info["runtime_check"] = "ok"
    except PolicyLoadError as exc:
        info["runtime_check"] = str(exc)
    return info


def _fmt(value: Any, contract: Any = None, indent: int = 4, width: int = 110) -> str:
    """A JSON value, one top-level key per line (compact, long values cut; --json has all)."""
    if not isinstance(value, dict):
        return " " * indent + json.dumps(value)
    lines = []
    keys = [k for k in sorted(value) if k != "contract"]  # the contract is printed above
    w = max((len(k) for k in keys), default=0)
    for k in keys:
        text = json.dumps(value[k], sort_keys=True, separators=(",", ":"))
        if len(text) > width:
            text = text[: width - 3] + "..."
        lines.append(f"{' ' * indent}{k:{w}s}  {text}")
    if "contract" in value:
        lines.append(f"{' ' * indent}{'contract':{w}s}  (same as above)" if value["contract"] == contract
                     else f"{' ' * indent}{'contract':{w}s}  {json.dumps(value['contract'], sort_keys=True)[:width]}")
    return "\n".join(lines)



def format_text(info: dict[str, Any]) -> str:
    meta, parsed = info["metadata"], info["parsed"]
    lines = [f"model   {info['path']} ({info['size_bytes']} bytes, producer {info['producer']!r})"]
    for io_kind in ("inputs", "outputs"):
        for t in info[io_kind]:
            lines.append(f"{io_kind[:-1]:7s} {t['name']}: {t['type']} {t['shape']}")
    if info.get("graph"):
        g = info["graph"]
        lines.append(f"graph   ir {g['ir_version']}, opset {g['opset']}, nodes {g['nodes']}, {g['parameters']} parameters")
    lines.append(f"runtime {'accepts the model' if info['runtime_check'] == 'ok' else 'REFUSES: ' + info['runtime_check']}")
    contract = parsed.get("tb3nav.contract")
    if isinstance(contract, dict):
        st, ac = contract.get("state", {}), contract.get("actions", {})
        angles = st.get("beam_angles_deg", [])
        steps = {round(b - a, 9) for a, b in zip(angles, angles[1:])}
        beams = (f"{angles[0]:g}..{angles[-1]:g} step {steps.pop():g}" if len(angles) > 2 and len(steps) == 1
                 else str(angles))
        lines += [
            "contract",
            f"    state      {len(angles)} beams at {beams} deg, reduction {st.get('reduction')}, "
            f"max range {st.get('max_range_m')} m, cleaning {st.get('cleaning')}",
            f"               goal distance clip {st.get('goal_distance_clip_m')} m, order {st.get('order')}"
            + (f", history {st['history_len']} scans, extras {st.get('extras')}" if "history_len" in st else ""),
            f"    actions    omegas {ac.get('omegas_rad_s')} rad/s at "
            + (f"{ac['linears_m_s']} m/s" if ac.get("linears_m_s") else f"{ac.get('linear_m_s')} m/s"),
            f"    control    period {contract.get('control_period_s')} s, robot {contract.get('robot_model')}, "
            f"goal tolerance {contract.get('goal_tolerance_m')} m, contract version {contract.get('version')}",
        ]
    simple = [k for k in sorted(meta) if k not in parsed]
    if simple:
        lines.append("metadata")
        width = max(len(k) for k in simple)
        lines += [f"    {k:{width}s}  {meta[k]}" for k in simple]
    for k in JSON_KEYS:
        if k in parsed and k != "tb3nav.contract":
            lines.append(f"{k}")
            lines.append(_fmt(parsed[k], contract))
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from tb3nav.runtime.policy import PolicyLoadError

    try:
        info = describe(args.model)
    except PolicyLoadError as exc:
        print(f"tb3nav inspect: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2, sort_keys=True) if args.json else format_text(info))
    return 0 if info["runtime_check"] == "ok" else 2  # a model the runtime refuses: an input error, as in tb3nav run
