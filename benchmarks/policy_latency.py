"""Single-state policy latency: onnxruntime (OnnxPolicy.act) vs torch (eager, jit, compile).

Every variant maps one state to an action as the robot does per scan, timed in one run on the
same weights (>= 10,000 calls each, ratios against torch eager); then a fresh subprocess imports
only ``tb3nav.runtime.policy`` and loads the model (import + load time, RSS, no torch), beside one
that loads the checkpoint with torch. Model: ``--checkpoint`` (default ``models/stage1.pt``).
Run: ``tb3nav bench policy``. No heavy imports at module level."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tb3nav.benchmarks import results as results_io
from tb3nav.benchmarks.models import resolve_model

TARGET_P99_US = 50.0
TARGET_SPEEDUP = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="checkpoint to benchmark (default: models/stage1.pt, else a fresh untrained one)")
    parser.add_argument("--calls", type=int, default=10_000, help="timed calls per variant (default 10000)")
    parser.add_argument("--warmup", type=int, default=1_000, help="warm-up calls per variant (default 1000)")
    parser.add_argument("--threads", type=int, default=1,
                        help="intra-op threads for onnxruntime AND torch (default 1, as on the robot)")
    parser.add_argument("--no-compile", action="store_true", help="skip torch.compile (slow to compile)")
    results_io.add_json_argument(parser, "policy")


# ---- helpers ------------------------------------------------------------------------------
def _percentiles(ns) -> dict[str, float]:
    import numpy as np

    us = np.asarray(ns, dtype=np.float64) / 1e3
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()), "max_us": float(us.max()), "calls": int(us.size)}


def _time_calls(fn, states, warmup: int) -> dict[str, float]:
    import numpy as np

    n = len(states)
    for i in range(warmup):
        fn(states[i % n])
    out = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(n):
        s = states[i]
        t = clock()
        fn(s)
        out[i] = clock() - t
    return _percentiles(out)


_RUNTIME_CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
from tb3nav.runtime.policy import OnnxPolicy
t1 = time.perf_counter()
p = OnnxPolicy.load(sys.argv[1])
import numpy as np
a = p.act(np.zeros(p.state_dim, np.float32))
t2 = time.perf_counter()
status = dict(l.split(':', 1) for l in open('/proc/self/status') if ':' in l)
rss, hwm = (int(status[k].split()[0]) / 1024 for k in ('VmRSS', 'VmHWM'))
print(json.dumps({"import_s": t1 - t0, "load_s": t2 - t1, "rss_mb": rss, "peak_rss_mb": hwm,
                  "torch_imported": "torch" in sys.modules, "onnx_imported": "onnx" in sys.modules}))
"""

_TORCH_CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
import torch
from tb3nav.training.checkpoint import load_qnetwork
t1 = time.perf_counter()
net, contract, _ = load_qnetwork(sys.argv[1])
with torch.no_grad():
    a = int(net(torch.zeros(1, contract.state.state_dim)).argmax())
t2 = time.perf_counter()
status = dict(l.split(':', 1) for l in open('/proc/self/status') if ':' in l)
rss, hwm = (int(status[k].split()[0]) / 1024 for k in ('VmRSS', 'VmHWM'))
print(json.dumps({"import_s": t1 - t0, "load_s": t2 - t1, "rss_mb": rss, "peak_rss_mb": hwm,
                  "torch_imported": "torch" in sys.modules}))
"""


def _child(code: str, arg: Path) -> dict:
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, str(arg)], capture_output=True, text=True, check=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    d = json.loads(out.stdout.strip().splitlines()[-1])
    d["process_wall_s"] = time.perf_counter() - t
    return d


# ---- the benchmark ------------------------------------------------------------------------
def main(args: argparse.Namespace) -> int:
    import numpy as np
    import onnxruntime as ort
    import torch

    from tb3nav.export.parity import random_states
    from tb3nav.runtime.policy import OnnxPolicy
    from tb3nav.training.checkpoint import load_qnetwork

    if args.calls < 1 or args.threads < 1:
        raise SystemExit("policy_latency: --calls and --threads must be >= 1")
    torch.set_num_threads(args.threads)
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="tb3nav-bench-") as tmpdir:
        ckpt, model, desc = resolve_model(args.checkpoint, Path(tmpdir))
        net, contract, _ = load_qnetwork(ckpt)
        policy = OnnxPolicy.load(model, intra_op_threads=args.threads)
        states = random_states(contract.state, args.calls, np.random.default_rng(0))
        print(f"model: {desc}; {args.calls} calls per variant after {args.warmup} warm-up calls; "
              f"{args.threads} thread(s); onnxruntime {ort.__version__}, torch {torch.__version__}; "
              f"load avg {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs", flush=True)

        # onnxruntime through the runtime's hot path
        results["onnxruntime OnnxPolicy.act"] = _time_calls(policy.act, states, args.warmup)

        # onnxruntime, naive use: new input array, both outputs, numpy argmax
        sess = policy.session

        def ort_naive(s):
            q = sess.run(None, {"state": s.reshape(1, -1).astype(np.float32)})[0]
            return int(np.argmax(q[0]))

        results["onnxruntime naive run(None)+np.argmax"] = _time_calls(ort_naive, states, args.warmup)

        # onnxruntime with IOBinding (input and output bound to preallocated arrays)
        buf = np.zeros((1, policy.state_dim), dtype=np.float32)
        act_out = np.zeros((1,), dtype=np.int64)
        binding = sess.io_binding()
        binding.bind_cpu_input("state", buf)
        binding.bind_output("action", "cpu", 0, np.int64, [1], act_out.ctypes.data)
        run_options = ort.RunOptions()

        def ort_iobinding(s):
            buf[0] = s
            sess.run_with_iobinding(binding, run_options)
            return int(act_out[0])

        results["onnxruntime run_with_iobinding"] = _time_calls(ort_iobinding, states, args.warmup)

        # torch eager: the baseline
        def torch_eager(s):
            with torch.no_grad():
                return int(net(torch.from_numpy(s).unsqueeze(0)).argmax())

        results["torch eager (no_grad)"] = _time_calls(torch_eager, states, args.warmup)

        # torch.jit.trace + freeze under inference_mode
        example = torch.from_numpy(states[0]).unsqueeze(0)
        import warnings

        with torch.inference_mode(), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # jit is deprecated in 2.13, still a baseline
            traced = torch.jit.freeze(torch.jit.trace(net, example))

        def torch_jit(s):
            with torch.inference_mode():
                return int(traced(torch.from_numpy(s).unsqueeze(0)).argmax())

        results["torch.jit.trace+freeze"] = _time_calls(torch_jit, states, args.warmup)

        if not args.no_compile:
            try:
                t = time.perf_counter()
                compiled = torch.compile(net, dynamic=False)
                with torch.no_grad():
                    compiled(example)
                compile_s = time.perf_counter() - t

                def torch_compiled(s):
                    with torch.no_grad():
                        return int(compiled(torch.from_numpy(s).unsqueeze(0)).argmax())

                results["torch.compile (inductor)"] = _time_calls(torch_compiled, states, args.warmup)
                results["torch.compile (inductor)"]["compile_s"] = compile_s
            except Exception as exc:  # no compiler / unsupported platform: say so, keep going
                print(f"torch.compile unavailable: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}")

        # agreement (same weights => same actions)
        q_t = net(torch.from_numpy(states[:1000])).detach().numpy()
        agree = float(np.mean(policy.act_batch(states[:1000]) == q_t.argmax(1)))

        base = results["torch eager (no_grad)"]
        print(f"\n{'variant':40s} {'p50 us':>9s} {'p99 us':>9s} {'mean us':>9s}  {'p50 vs eager':>12s} {'p99 vs eager':>12s}")
        for name, r in results.items():
            r["speedup_p50_vs_eager"] = base["p50_us"] / r["p50_us"]
            r["speedup_p99_vs_eager"] = base["p99_us"] / r["p99_us"]
            extra = f"  (compile {r['compile_s']:.1f} s)" if "compile_s" in r else ""
            print(f"{name:40s} {r['p50_us']:9.2f} {r['p99_us']:9.2f} {r['mean_us']:9.2f}  "
                  f"{r['speedup_p50_vs_eager']:11.2f}x {r['speedup_p99_vs_eager']:11.2f}x{extra}")
        print(f"action agreement onnxruntime vs torch on 1000 states: {100 * agree:.1f} %")

        ort_r = results["onnxruntime OnnxPolicy.act"]
        ok_p99 = ort_r["p99_us"] <= TARGET_P99_US
        ok_speed = ort_r["speedup_p50_vs_eager"] >= TARGET_SPEEDUP
        print(f"target p99 <= {TARGET_P99_US:g} us: {ort_r['p99_us']:.1f} us -> {'met' if ok_p99 else 'NOT met'}")
        print(f"target >= {TARGET_SPEEDUP:g}x faster than torch eager (p50): "
              f"{ort_r['speedup_p50_vs_eager']:.1f}x -> {'met' if ok_speed else 'NOT met'}")

        # fresh processes: runtime-only vs torch
        rt = _child(_RUNTIME_CHILD, model)
        tc = _child(_TORCH_CHILD, ckpt)
        print(f"\n{'fresh process':40s} {'import s':>9s} {'load s':>9s} {'RSS MB':>9s} {'peak MB':>9s} {'wall s':>9s}  torch imported")
        for name, d in (("tb3nav.runtime.policy + OnnxPolicy.load", rt), ("torch + load_qnetwork (baseline)", tc)):
            print(f"{name:40s} {d['import_s']:9.3f} {d['load_s']:9.3f} {d['rss_mb']:9.1f} {d['peak_rss_mb']:9.1f} "
                  f"{d['process_wall_s']:9.2f}  {d['torch_imported']}")
        print(f"runtime process vs torch process: RSS {tc['rss_mb'] / rt['rss_mb']:.1f}x smaller, import+load "
              f"{(tc['import_s'] + tc['load_s']) / (rt['import_s'] + rt['load_s']):.1f}x faster")
        rc = 0
        if rt["torch_imported"]:
            print("ERROR: importing tb3nav.runtime.policy pulled in torch")
            rc = 1
        else:
            print("check: 'torch' not in sys.modules of the runtime process: OK")
        results_io.save("policy", {"model": desc, "latency": results, "agreement": agree, "runtime_process": rt,
                                   "torch_process": tc, "threads": args.threads, "calls": args.calls}, args.json)
    return rc


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
