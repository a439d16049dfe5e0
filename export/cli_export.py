"""``tb3nav export CHECKPOINT -o model.onnx``: export with the contract inside, verified by parity.

Exit status 0 when the model was written, 1 when the export or parity failed (nothing is
written then, and an existing output file is left as it was).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from tb3nav.export.graph import DEFAULT_OPSET, EXPORTERS

    parser.add_argument("checkpoint", type=Path, help="training checkpoint (.pt, tb3nav-ckpt-v1)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="ONNX file to write (default: the checkpoint's name with .onnx)")
    parser.add_argument("--opset", type=int, default=DEFAULT_OPSET,
                        help=f"ONNX opset (default {DEFAULT_OPSET}: runs on onnxruntime >= 1.12, incl. aarch64)")
    parser.add_argument("--exporter", choices=EXPORTERS, default="dynamo",
                        help="torch.onnx exporter: dynamo (default) or the legacy TorchScript one")
    parser.add_argument("--states", type=int, default=10_000,
                        help="random valid states for the parity check (default 10000)")
    parser.add_argument("--sim-states", type=int, default=2_000,
                        help="states recorded from the simulator for the parity check (default 2000; 0 = none)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the parity states")
    parser.add_argument("--eval-json", type=Path, default=None,
                        help="eval summary to embed (default: <checkpoint>.eval.json / <stem>.eval.json / "
                             "stage<N>.eval.json beside the checkpoint, if present)")
    parser.add_argument("--json", action="store_true", help="print the export report as JSON")


def main(args: argparse.Namespace) -> int:
    from tb3nav.export.exporter import ExportError, export_checkpoint
    from tb3nav.export.graph import ExportInputError

    output = args.output if args.output is not None else args.checkpoint.with_suffix(".onnx")
    log = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if args.json else print
    try:
        report = export_checkpoint(
            args.checkpoint, output, opset=args.opset, exporter=args.exporter, n_random=args.states,
            n_sim=args.sim_states, seed=args.seed, eval_file=args.eval_json, log=log,
        )
    except (ExportError, ValueError) as exc:  # 2: a bad checkpoint, name or option; 1: the export failed
        print(f"tb3nav export: FAILED: {exc}", file=sys.stderr)
        print(f"tb3nav export: {output} was not written", file=sys.stderr)
        return 2 if isinstance(exc, (ExportInputError, ValueError)) else 1
    if args.json:
        print(json.dumps({
            "output": str(report.output),
            "parity": report.parity.to_dict(),
            "graph": report.graph,
            "sim_states": report.sim_note,
            "timings_s": report.timings,
            "metadata_keys": sorted(report.metadata),
        }, indent=2, sort_keys=True))
    else:
        g = report.graph
        print(f"wrote {report.output} (opset {report.metadata['tb3nav.opset']}, nodes {g['nodes']}, "
              f"{g['parameters']} parameters, {report.output.stat().st_size} bytes) in "
              f"{report.timings['total']:.1f} s")
        if "tb3nav.eval_source" in report.metadata:
            print(f"embedded eval summary {report.metadata['tb3nav.eval_source']} "
                  f"(matches checkpoint: {report.metadata['tb3nav.eval_matches']})")
    return 0
