"""Contact transfer from a "generated" view to the scene: geometry-unaware vs the paper's sampler vs consensus.

Synthetic trials from the MuJoCo scenes (``locoman.perception.synthetic``): the scene camera's exact RGB-D; a
second view 15-45 deg away in azimuth with an unknown focal length (+-15 %, lifted with the paper's heuristic)
and depth corrupted by a +-10 % scale and a smooth +-2 % noise field; a semantic pool with pixel noise and
outliers (half of them left/right flips); the object's true contacts (palm grasp points; soles on the S1 box).

Methods: ``semantic_top1`` (geometry-unaware: each contact's top-1 match lifted with the scene depth),
``paper`` (10 iterations of pool sampling + SVD + ICP, best overlap), ``consensus`` (the improved score).
Modes: ``registration`` (exact contact keypoints) and ``end_to_end`` (5 px keypoint noise). Every transferred
contact is projected onto the object's surface. Reports median, p90 and % within 10 cm per object, outlier
rate, method and mode; writes JSON and a plot. Results are appended per trial to a JSONL file, so an
interrupted run resumes where it stopped.

    python benchmarks/contact_transfer.py [--trials 10] [--outliers 0 0.2 0.35 0.5]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import locoman  # noqa: E402
from locoman.io import atomic_write  # noqa: E402
from locoman.perception import evaluation as E  # noqa: E402
from locoman.perception.synthetic import SyntheticConfig, make_trial  # noqa: E402

OBJECTS = (
    ("G1BasketRetrieval-v0", "box"),
    ("G1BasketRetrieval-v0", "basket"),
    ("G1Trolley-v0", "box"),
    ("G1Trolley-v0", "trolley"),
)


_CONFIG_TAG = hashlib.sha1(
    json.dumps([dataclasses.asdict(SyntheticConfig()), locoman.__version__], sort_keys=True).encode()
).hexdigest()[:10]


def _key(env_id, obj, rate, seed):
    """A trial's key; it includes a hash of the synthetic-data config so that a changed config never resumes."""
    return f"{_CONFIG_TAG}/{env_id}/{obj}/{rate:.2f}/{seed}"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=10, help="trials (scene resets) per object and outlier rate")
    ap.add_argument("--outliers", type=float, nargs="+", default=[0.0, 0.2, 0.35, 0.5])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "contact_transfer.json")
    ap.add_argument("--fresh", action="store_true", help="ignore the partial results of an earlier run")
    args = ap.parse_args(argv)

    import open3d

    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "mujoco": mujoco.__version__,
        "open3d": open3d.__version__,
        "numpy": np.__version__,
        "locoman": locoman.__version__,
        "trials": args.trials,
        "config": dataclasses.asdict(SyntheticConfig()),
    }
    partial = args.out.with_suffix(".partial.jsonl")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done: dict[str, dict] = {}
    if partial.exists() and not args.fresh:
        for line in partial.read_text().splitlines():
            rec = json.loads(line)
            done[rec["key"]] = rec
    jobs = [(e, o, r, s) for e, o in OBJECTS for r in args.outliers for s in range(args.trials)]
    envs = {}
    t0 = time.perf_counter()
    with open(partial, "a") as log:
        for env_id, obj, rate, seed in tqdm(jobs, desc="contact transfer trials", unit="trial"):
            key = _key(env_id, obj, rate, seed)
            if key in done:
                continue
            if env_id not in envs:
                envs[env_id] = gymnasium.make(env_id, width=480, height=360).unwrapped
            env = envs[env_id]
            env.reset(seed=seed)
            cfg = SyntheticConfig(outlier_rate=rate)
            rng = np.random.default_rng(1000 * seed + int(100 * rate))
            trial = make_trial(env, obj, rng, cfg)
            rec = {"key": key, "env_id": env_id, "object": obj, "outlier_rate": rate, "seed": seed, "errors": {}}
            for method in E.METHODS:
                errs = E.contact_errors(trial, method, np.random.default_rng(seed), cfg, seed)
                rec["errors"][method] = {mode: e.tolist() for mode, e in errs.items()}
            log.write(json.dumps(rec) + "\n")
            log.flush()
            done[key] = rec

    rows = []
    for env_id, obj in OBJECTS:
        for rate in args.outliers:
            recs = [done[_key(env_id, obj, rate, s)] for s in range(args.trials)]
            for method in E.METHODS:
                for mode in E.MODES:
                    errs = np.concatenate([r["errors"][method][mode] for r in recs])
                    rows.append(
                        {
                            "scenario": env_id,
                            "object": obj,
                            "outlier_rate": rate,
                            "method": method,
                            "mode": mode,
                            **E.summarize(errs),
                        }
                    )
    header["wall_s"] = time.perf_counter() - t0

    print("# contact_transfer  " + "  ".join(f"{k}={v}" for k, v in header.items() if k != "config"))
    cols = ["scenario", "object", "outlier_rate", "method", "mode", "median_cm", "p90_cm", "within_10cm_pct", "n"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print(
            "| "
            + " | ".join(
                f"{r[c]:.2f}" if c == "outlier_rate" else f"{r[c]:.1f}" if isinstance(r[c], float) else str(r[c])
                for c in cols
            )
            + " |"
        )
    result = {"header": header, "rows": rows}
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(result, indent=2)))
    _plot(rows, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return result


def _plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(OBJECTS), figsize=(4 * len(OBJECTS), 6.5), sharey="row")
    for j, (env_id, obj) in enumerate(OBJECTS):
        for i, metric in enumerate(("within_10cm_pct", "median_cm")):
            ax = axes[i, j]
            for method in E.METHODS:
                for mode, style in (("registration", "-"), ("end_to_end", "--")):
                    sel = [
                        r
                        for r in rows
                        if r["scenario"] == env_id
                        and r["object"] == obj
                        and r["method"] == method
                        and r["mode"] == mode
                    ]
                    ax.plot(
                        [r["outlier_rate"] for r in sel],
                        [r[metric] for r in sel],
                        style,
                        marker="o",
                        label=f"{method} ({mode})",
                    )
            ax.set_title(f"{env_id.split('-')[0][2:]}: {obj}")
            ax.set_xlabel("outlier rate")
            ax.grid(alpha=0.3)
        axes[0, j].set_ylim(0, 102)
    axes[0, 0].set_ylabel("contacts within 10 cm [%]")
    axes[1, 0].set_ylabel("median error [cm]")
    axes[1, 0].set_yscale("log")
    axes[0, -1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110))


if __name__ == "__main__":
    main()
