#!/usr/bin/env python3
"""Elsayed et al.'s Stream AC(λ) as its authors wrote it, for the HalfCheetah comparison (README.md in
this directory): `main()` of `stream_ac_continuous.py` from a checkout of mohmdelsayed/streaming-drl at
the 2024 paper's code (commit 407dca7), unchanged, with its defaults (ObGD, lr 1, γ 0.99, λ 0.8,
κ 3 / 2, entropy 0.01; its wrappers ScaleReward, NormalizeObservation, AddTimeInfo), run in a scratch
directory. Its pickle of (returns, episode end steps) becomes `<out>/seed_<N>.csv` (episode, end_step,
return), and `<out>/seed_<N>.json` records the steps, the wall time and the versions.

    python bench/streaming_drl/reference.py --checkout DIR --seed 0 --steps 1000000 --out results/halfcheetah/reference
"""

import argparse
import csv
import glob
import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time

PAPER_COMMIT = "407dca7a8b584c1c20bc649053557f66e270b1e6"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkout", required=True, help="a git checkout of mohmdelsayed/streaming-drl")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--env", default="HalfCheetah-v4")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    checkout = os.path.abspath(a.checkout)
    script = os.path.join(checkout, "stream_ac_continuous.py")
    if not os.path.isfile(script):
        sys.exit(f"{script}: not found; --checkout must name a checkout of mohmdelsayed/streaming-drl")
    commit = subprocess.run(["git", "-C", checkout, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    if commit != PAPER_COMMIT:
        sys.exit(f"{checkout} is at {commit or 'no git commit'}, expected the paper's code {PAPER_COMMIT}")

    import gymnasium
    import mujoco
    import numpy
    import torch

    torch.set_num_threads(1)  # one core, as our learner uses
    sys.path.insert(0, checkout)
    import stream_ac_continuous as ref

    os.makedirs(a.out, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)
        t0 = time.perf_counter()
        ref.main(a.env, a.seed, 1.0, 0.99, 0.8, a.steps, 0.01, 3.0, 2.0, False, False)
        seconds = time.perf_counter() - t0
        (pkl,) = glob.glob(os.path.join(scratch, "data_stream_ac_*", f"seed_{a.seed}.pkl"))
        with open(pkl, "rb") as f:
            returns, ends, _ = pickle.load(f)
    with open(os.path.join(a.out, f"seed_{a.seed}.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "end_step", "return"])
        for i, (r, t) in enumerate(zip(returns, ends)):
            w.writerow([i, int(t), float(r)])
    record = {
        "env": a.env, "seed": a.seed, "steps": a.steps, "seconds": round(seconds, 1),
        "steps_per_second": round(a.steps / seconds, 1), "commit": commit,
        "python": platform.python_version(), "torch": torch.__version__, "gymnasium": gymnasium.__version__,
        "mujoco": mujoco.__version__, "numpy": numpy.__version__, "cpu": platform.processor() or platform.machine(),
    }
    with open(os.path.join(a.out, f"seed_{a.seed}.json"), "w") as f:
        json.dump(record, f, indent=1)
    print(json.dumps(record))


if __name__ == "__main__":
    main()
