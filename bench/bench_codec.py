"""Benchmark of the message codec: encode and decode of one beacon (and a few other
messages), the msgspec codec against the codec it replaced, side by side in one run.

    .venv/bin/python bench/bench_codec.py                 # the figures in the README
    .venv/bin/python bench/bench_codec.py --quick         # a smoke run
    .venv/bin/python bench/bench_codec.py --baseline REV  # compare with another commit

The baseline is the previous codec (msgpack-python with hand-written validators, the
``rdv.comms`` of commit ``--baseline``, default 6c5003c), read from git into a private
package (``rdv_baseline``) next to this build, so both are measured in the same process,
on the same messages (the same field values), their batches interleaved. Figures are the median over
``--repeats`` batches of the per-message time of ``--number`` calls, in µs. It also
decodes the same garbage (a beacon whose ``kind`` is a msgpack array, a beacon with NaN,
random bytes) through both and reports what each raised: the baseline's TypeError is one
of the escapes this codec closed.
"""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import msgpack

from rdv.comms import codec

REPO = Path(__file__).resolve().parents[1]
BASELINE = "6c5003c"
_FILES = ("__init__.py", "config.py", "impairment.py", "messages.py", "codec.py")


def load_baseline(rev: str) -> ModuleType | None:
    """The ``rdv.comms`` package of commit ``rev`` as ``rdv_baseline.comms`` (None and a
    note when git or the commit is not there)."""
    root = Path(tempfile.mkdtemp(prefix="rdv-baseline-"))
    pkg = root / "rdv_baseline" / "comms"
    pkg.mkdir(parents=True)
    (root / "rdv_baseline" / "__init__.py").write_text("")
    for name in _FILES:
        try:
            text = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:src/rdv/comms/{name}"],
                                  check=True, capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as err:
            print(f"bench_codec: no baseline ({rev}:src/rdv/comms/{name}: {err}); "
                  "measuring this build only")
            return None
        (pkg / name).write_text(text.replace("rdv.comms", "rdv_baseline.comms"))
    sys.path.insert(0, str(root))
    return importlib.import_module("rdv_baseline.comms.codec")


def per_call_us(fns: dict[str, object], number: int, repeats: int) -> dict[str, float]:
    """The median µs per call of each function, its batches interleaved with the others'."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            times[k].append((time.perf_counter() - t0) / number)
    return {k: statistics.median(v) * 1e6 for k, v in times.items()}


def beacon_fields() -> dict:
    return dict(src=3, seq=123_456, t=42.37, kind="single_integrator",
                position=(12.25, -3.5), velocity=(0.31, -0.12), heading=None,
                wall_ns=1_766_000_000_123_456_789)


def samples(mod) -> dict[str, object]:
    """One message of each measured kind, built with the module's own types."""
    mm = mod.m
    return {"beacon": mm.Beacon(**beacon_fields()),
           "odometry": mm.Odometry(src=-1, seq=99, t=42.3, body=3, kind="car",
                                   position=(12.25, -3.5), velocity=(0.31, -0.12),
                                   heading=0.3, aux=(0.33, 0.1)),
           "command": mm.Command(src=3, seq=400, t=42.3, kind="single_integrator",
                                 u=(0.31, -0.12), next_t=42.4)}


def garbage(mod) -> dict[str, bytes]:
    """Bad payloads in ``mod``'s own envelope (so each codec sees its own version)."""
    b = msgpack.unpackb(mod.encode(samples(mod)["beacon"]))
    return {"kind = [1] (msgpack array)": msgpack.packb({**b, "kind": [1]}),
            "position NaN": msgpack.packb({**b, "position": [float("nan"), 0.0]}),
            "random bytes": bytes(range(7, 120))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=BASELINE, metavar="REV",
                    help=f"git revision of the previous codec (default {BASELINE})")
    ap.add_argument("--number", type=int, default=20_000, help="calls per batch")
    ap.add_argument("--repeats", type=int, default=15, help="batches (the median is kept)")
    ap.add_argument("--quick", action="store_true", help="a smoke run (few calls)")
    args = ap.parse_args()
    if args.quick:
        args.number, args.repeats = 500, 3
    old = load_baseline(args.baseline)
    print(f"bench_codec: Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs; median of {args.repeats} × {args.number} calls, µs/message")
    new_msgs = samples(codec)
    old_msgs = samples(old) if old is not None else {}
    rows = []
    for name, msg in new_msgs.items():
        payload = codec.encode(msg)
        cls = type(msg)
        row: dict = {"message": name, "bytes": len(payload)}
        fns = {"new_encode": lambda msg=msg: codec.encode(msg),
               "new_decode": lambda p=payload, cls=cls: codec.decode(p, cls)}
        if old is not None:
            om = old_msgs[name]
            op = old.encode(om)
            ocls = type(om)
            row["old_bytes"] = len(op)
            fns["old_encode"] = lambda om=om: old.encode(om)
            fns["old_decode"] = lambda p=op, cls=ocls: old.decode(p, cls)
        row.update(per_call_us(fns, args.number, args.repeats))
        rows.append(row)
    hdr = f"  {'message':<9} {'bytes':>11} {'encode old':>11} {'new':>7} {'×':>5}   " \
          f"{'decode old':>10} {'new':>7} {'×':>5}"
    print(hdr)
    for r in rows:
        if old is None:
            print(f"  {r['message']:<9} {r['bytes']:>11} {'-':>11} {r['new_encode']:7.2f} "
                  f"{'-':>5}   {'-':>10} {r['new_decode']:7.2f} {'-':>5}")
            continue
        print(f"  {r['message']:<9} {r['old_bytes']:>5} → {r['bytes']:<3} "
              f"{r['old_encode']:11.2f} {r['new_encode']:7.2f} "
              f"{r['old_encode'] / r['new_encode']:5.1f}   {r['old_decode']:10.2f} "
              f"{r['new_decode']:7.2f} {r['old_decode'] / r['new_decode']:5.1f}")
    print("  garbage (what decode raises):")
    codecs = [("old", old), ("new", codec)] if old is not None else [("new", codec)]
    for what in garbage(codec):
        out = []
        for label, mod in codecs:
            payload = garbage(mod)[what]
            target = mod.m.Beacon
            try:
                mod.decode(payload, target)
                out.append(f"{label}: accepted")
            except mod.DecodeError as err:
                out.append(f"{label}: DecodeError({err.reason})")
            except Exception as err:   # the escapes the old codec had
                out.append(f"{label}: {type(err).__name__} ESCAPED")
        print(f"    {what:<28} " + ";  ".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
