"""Does a habitat model from dive 1's labelled images make dive 2 more useful?

On synthetic sites with known habitat (``auvmission.terrain.synthetic.make_site``), for each seed:

1. dive 1 is planned (the informative start), and its image positions (the samples along it, at
   the problem's sample spacing) are labelled with the true habitat;
2. dive 2 is planned twice, both treating dive 1's features as collected: once without labels,
   once with the habitat model's uncertainty weighing the objective (``--labels``, default
   weight);
3. for each, a random forest of the same family is fitted on the features and true classes at
   the image positions of dives 1 and 2, and predicts the habitat of every valid cell; the
   accuracy is the share of cells predicted right.

Writes ``benchmarks/results/campaign_labels.json`` (per seed and mean +- std).

    python benchmarks/bench_campaign_labels.py --seeds 10
    python benchmarks/bench_campaign_labels.py --first-seed 10 --weight 5 -o /tmp/w5.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from auvmission.campaign import (DEFAULT_UNCERTAINTY_WEIGHT, HabitatModel,  # noqa: E402
                                 plan_campaign, uncertainty_weights)
from auvmission.featurespace.metrics import path_points  # noqa: E402
from auvmission.pipeline import build_problem  # noqa: E402
from auvmission.terrain.synthetic import make_site  # noqa: E402


def positions(problem, path):
    """Image positions along a path (the samples with features) and their features."""
    pts = path_points(path, problem.sample_spacing_m)
    z = problem.features.sample(pts[:, 0], pts[:, 1])
    ok = np.isfinite(z).all(axis=1)
    return pts[ok], z[ok]


def truth(site, problem, xy):
    r, c = problem.features.cell_index(xy[:, 0], xy[:, 1])
    return site.habitat[r, c]


def map_accuracy(site, problem, z, y, seed):
    """Accuracy over every valid labelled cell of the habitat predicted from (z, y)."""
    f = problem.features
    valid = f.valid & (site.habitat >= 0)
    cells = np.stack([f.data[k][valid] for k in range(f.n_features)], axis=1)
    if len(set(y.tolist())) < 2:
        pred = np.full(len(cells), y[0])
    else:
        pred = HabitatModel(random_state=seed).fit(z, y).predict(cells).astype(int)
    return float((pred == site.habitat[valid]).mean())


def run_seed(seed, budget, planner, iterations, restarts, weight):
    site = make_site(seed=seed)
    base = build_problem(site.bathymetry, "sparus2", budget, seed=seed)
    kw = dict(planner=planner, iterations=iterations, restarts=restarts, seed=seed)
    d1 = plan_campaign(base, 1, **kw).dives[0]
    xy1, z1 = positions(base, d1.result.path)
    y1 = truth(site, base, xy1)
    out = {"seed": seed, "dive1_classes": int(len(set(y1.tolist())))}
    kw2 = dict(kw, seed=seed + 1)
    runs = {"without_labels": None}
    if out["dive1_classes"] >= 2:
        model = HabitatModel(random_state=seed).fit(z1, [str(v) for v in y1])
        runs["with_labels"] = uncertainty_weights(base.space, model, weight)
    for name, w in runs.items():
        d2 = plan_campaign(base, 1, prior=z1, centre_weights=w, **kw2).dives[0]
        xy2, z2 = positions(base, d2.result.path)
        y2 = truth(site, base, xy2)
        acc = map_accuracy(site, base, np.vstack([z1, z2]), np.concatenate([y1, y2]), seed)
        out[name] = acc
    if "with_labels" not in out:  # dive 1 saw one class: no habitat model to guide dive 2
        out["with_labels"] = out["without_labels"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="first site seed (tune on other seeds than those reported)")
    ap.add_argument("--budget", type=float, default=1000.0)
    ap.add_argument("--planner", default="rrt")
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--restarts", type=int, default=1)
    ap.add_argument("--weight", type=float, default=DEFAULT_UNCERTAINTY_WEIGHT)
    ap.add_argument("-o", "--output", default=str(ROOT / "benchmarks" / "results" /
                                                  "campaign_labels.json"))
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for s in range(a.first_seed, a.first_seed + a.seeds):
        r = run_seed(s, a.budget, a.planner, a.iterations, a.restarts, a.weight)
        rows.append(r)
        print(f"seed {s}: without labels {r['without_labels']:.4f}, with labels "
              f"{r['with_labels']:.4f} (dive 1 saw {r['dive1_classes']} classes)", flush=True)
    wo = np.array([r["without_labels"] for r in rows])
    wi = np.array([r["with_labels"] for r in rows])
    summary = {
        "without_labels": {"mean": float(wo.mean()), "std": float(wo.std(ddof=1))},
        "with_labels": {"mean": float(wi.mean()), "std": float(wi.std(ddof=1))},
        "seeds_better": int((wi > wo).sum()), "seeds_worse": int((wi < wo).sum()),
        "mean_difference": float((wi - wo).mean()),
    }
    print(f"accuracy without labels {wo.mean():.4f} ± {wo.std(ddof=1):.4f}, with labels "
          f"{wi.mean():.4f} ± {wi.std(ddof=1):.4f}; better on {summary['seeds_better']} of "
          f"{a.seeds} seeds")
    rec = {"settings": {k: v for k, v in vars(a).items() if k != "output"},
           "site": "auvmission.terrain.synthetic.make_site(seed=s), 200 x 200 cells of 5 m",
           "classifier": "RandomForestClassifier(n_estimators=100, min_samples_leaf=2)",
           "rows": rows, "summary": summary, "wall_s": time.perf_counter() - t0}
    Path(a.output).write_text(json.dumps(rec, indent=1) + "\n")
    print(f"written to {a.output}")


if __name__ == "__main__":
    main()
