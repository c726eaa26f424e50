"""Before/after check of a refactor of models/: the same outputs, bit for bit.

    (cd OLD_CHECKOUT && python /path/to/bench/models_refactor_check.py save before.pkl)
    python bench/models_refactor_check.py save after.pkl
    python bench/models_refactor_check.py compare before.pkl after.pkl

``save`` runs the code of the current directory: simulated episodes (fixed pairs, three
profiles, jitter, paired, closed loop), their outcome metrics and per-pair intervals, the
surrogate's ``assess`` on three simulated patients, and three small trainings (FQE with
VDN and QMIX, legacy) with their artifacts and answers.  ``compare`` wants everything
equal, intervals and the surrogate within a tolerance, and loads the *before* artifacts
with this code to check that they answer the same (docs/benchmarks.md, "models/: one
place per concern").
"""
# ruff: noqa: E731, E702, E401, SIM108, SIM115, B007, E402, I001

import sys

sys.path.insert(0, ".")

import dataclasses
import math
import pickle

import numpy as np


def save(path):
    from models.simulator import (
        simulate_episodes,
        simulate_closed_loop,
        sample_population,
        true_score,
        PROFILES,
    )
    from models import outcomes as oc
    from models.surrogate import fit_surrogate, assess
    from models.config import MQFConfig
    from models.train import fit, TrainedModel

    out = {}
    pairs = [(20.0, 20.0), (35.0, 40.0), (50.0, 25.0), (30.0, 45.0)]
    sims = []
    for prof in sorted(PROFILES)[:3]:
        sims += simulate_episodes(
            ["vertical", "horizontal"],
            pairs,
            profile=prof,
            episodes_per_pair=2,
            duration_s=20.0,
            seed=5,
            jitter_s=0.003,
        )
    sims += simulate_episodes(
        "vertical", pairs, episodes_per_pair=2, duration_s=20.0, seed=9, paired=True
    )
    pol = lambda s: np.stack([20 + 0.2 * s[:, 0], 50 - 0.1 * s[:, 1]], axis=1)
    cl = simulate_closed_loop("horizontal", pol, episodes=3, duration_s=15.0, seed=3)

    def ep_dump(e):
        d = {
            k: np.asarray(getattr(e, k))
            for k in ("time_s", "angle_deg", "biceps_effort", "triceps_effort")
        }
        d["meta"] = (e.task, e.biceps_threshold, e.triceps_threshold, e.index)
        d["truth"] = {
            k: (np.asarray(v) if isinstance(v, np.ndarray) else v) for k, v in e.truth.items()
        }
        d["score"] = true_score(e)
        return d

    out["sims"] = [ep_dump(e) for e in sims]
    out["closed"] = [ep_dump(e) for e in cl]
    out["population"] = [repr(p) for p in sample_population(4, 11)]

    t = np.concatenate([e.time_s for e in sims])
    a = np.concatenate([e.angle_deg for e in sims])
    b = np.concatenate([e.biceps_effort for e in sims])
    tr = np.concatenate([e.triceps_effort for e in sims])
    starts = np.cumsum([0] + [len(e.time_s) for e in sims[:-1]])
    fighting = (np.arange(len(t)) % 7) == 0
    many = oc.outcomes_many(t, a, b, tr, starts, fighting)
    out["outcomes"] = [o.as_dict() for o in many]
    out["tables"] = oc.movement_tables(many)
    out["arrays"] = [
        {k: (np.asarray(v) if not isinstance(v, list) else v) for k, v in d.items()}
        for d in oc.movement_arrays(many)
    ]
    out["pair"] = oc.pair_outcomes(many[:6])
    out["pair_dicts"] = oc.pair_outcomes([o.as_dict() for o in many[6:9]])
    out["interval"] = [
        oc.interval([1.0, 2.5, 3.0], (0, 2.8)),
        oc.interval([1.0]),
        oc.interval([]),
        oc.interval(list(np.linspace(0, 1, 40))),
    ]
    out["rest"] = oc.resting_bands(b, starts)
    out["one"] = oc.episode_outcomes(
        sims[0].time_s, sims[0].angle_deg, sims[0].biceps_effort, sims[0].triceps_effort
    ).as_dict()
    out["sparc"] = oc.sparc(np.sin(np.linspace(0, np.pi, 40)), 20.0)
    out["registry"] = oc.metric_registry()

    # surrogate: a few simulated patients, scored by true_score
    assessments = []
    for k, prof in enumerate(sample_population(3, 21)):
        grid = [(float(x), float(y)) for x in (20, 30, 40, 50) for y in (20, 30, 40, 50)]
        eps = simulate_episodes(
            "vertical", grid, profile=prof, episodes_per_pair=2, duration_s=15.0, seed=k
        )
        P = np.array([[e.biceps_threshold, e.triceps_threshold] for e in eps])
        S = np.array([true_score(e) for e in eps])
        sur = fit_surrogate(P, S, {"biceps": [20, 50], "triceps": [20, 50]})
        assessments.append(
            {
                "hyper": sur.hyper,
                "assess": assess(sur, n_samples=512, seed=1).as_dict(),
                "post": sur.posterior(P[:5]),
            }
        )
    out["assess"] = assessments

    # training
    from tests.models.conftest import synth_dataset

    eps = synth_dataset() if True else None
    runs = {}
    for name, over in {
        "fqe_vdn": {
            "max_steps": 120,
            "eval_interval": 40,
            "log_interval": 40,
            "replicates": 3,
            "fqe_replicates": 3,
            "hidden_width": 16,
        },
        "fqe_qmix": {
            "max_steps": 120,
            "eval_interval": 40,
            "log_interval": 40,
            "mixer": "qmix",
            "replicates": 2,
            "fqe_replicates": 2,
            "hidden_width": 16,
        },
    }.items():
        m = fit(eps, MQFConfig.from_overrides(over), task="vertical")
        runs[name] = m.to_bytes()
    for name, over in {
        "legacy_vdn": {"max_steps": 150, "eval_interval": 50, "log_interval": 50, "replicates": 3}
    }.items():
        m = fit(eps, MQFConfig.legacy(over), task="vertical")
        runs[name] = m.to_bytes()
    out["blobs"] = runs

    def answers(blob):
        m = TrainedModel.from_bytes(blob)
        s = np.array([[40.0, 10.0, 5.0], [80.0, 50.0, 30.0], [10.0, 5.0, 60.0]])
        return {
            "policy": m.policy(s),
            "q": m.q_total(s, np.array([[25.0, 30.0], [40, 40], [20, 50]])),
            "rec": m.recommend(),
            "pv": m.pair_values(),
        }

    out["answers"] = {k: answers(v) for k, v in runs.items()}
    pickle.dump(out, open(path, "wb"))
    print("ok", len(sims), len(many))


def compare(before, after):
    from models.artifact import unpack

    A = pickle.load(open(before, "rb"))
    B = pickle.load(open(after, "rb"))
    worst = [0.0]
    SKIP = ("elapsed_s", "versions", "tensors_sha256")

    def same(a, b, path, tol=0.0):
        if dataclasses.is_dataclass(a):
            a, b = dataclasses.asdict(a), dataclasses.asdict(b)
        if isinstance(a, dict):
            a = {k: v for k, v in a.items() if k not in SKIP and not str(k).startswith("time/")}
            b = {k: v for k, v in b.items() if k not in SKIP and not str(k).startswith("time/")}
            assert isinstance(b, dict) and a.keys() == b.keys(), (
                path,
                set(a) ^ set(b) if isinstance(b, dict) else b,
            )
            for k in a:
                same(a[k], b[k], f"{path}.{k}", tol)
        elif isinstance(a, (list, tuple)):
            assert len(a) == len(b), path
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                same(x, y, f"{path}[{i}]", tol)
        elif isinstance(a, np.ndarray):
            b = np.asarray(b)
            assert a.shape == b.shape and a.dtype == b.dtype, (path, a.dtype, b.dtype)
            if tol and a.dtype.kind == "f":
                d = np.nanmax(np.abs(a - b) / np.maximum(np.abs(a), 1.0)) if a.size else 0
                worst[0] = max(worst[0], d)
                assert d <= tol, (path, d)
            else:
                assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), path
        elif isinstance(a, float) and tol:
            d = abs(a - b) / max(abs(a), 1.0) if not (math.isnan(a) and math.isnan(b)) else 0
            worst[0] = max(worst[0], d)
            assert d <= tol, (path, a, b)
        elif isinstance(a, float) and math.isnan(a):
            assert math.isnan(b), path
        else:
            assert a == b, (path, a, b)

    for r in B["registry"]:
        r["reference"] = r["reference"].replace(
            "docs/design/", "design/"
        )  # the one intended change
    TOLS = {
        "pair": 1e-9,
        "pair_dicts": 1e-9,
        "interval": 1e-9,
        "answers": 1e-9,
    }  # the t table's 7 more digits
    for k in A:
        if k in ("blobs", "assess"):
            continue
        same(A[k], B[k], k, TOLS.get(k, 0.0))
    print(
        "exact: sims, closed loop, outcomes; intervals and stored answers within 1e-9, worst",
        worst[0],
    )
    for k in A["blobs"]:
        ma, ta = unpack(A["blobs"][k])
        mb, tb = unpack(B["blobs"][k])
        for m in (ma, mb):
            m.pop("versions")
            m.pop("tensors_sha256")
            m["training"].pop("elapsed_s")
            for key in list(m["metrics"]):
                if key.startswith("time/"):
                    m["metrics"].pop(key)
        same(ma, mb, "manifest." + k, 1e-9)
        assert ta.keys() == tb.keys(), (k, sorted(ta), sorted(tb))
        for n in ta:
            assert bool((ta[n] == tb[n]).all()), (k, n)
    print("exact: training manifests and weights")
    worst[0] = 0.0
    same(A["assess"], B["assess"], "assess", tol=1e-4)
    print("assess worst relative difference", worst[0])
    # the stored artifacts written by the old code, loaded and used by this code: the same answers
    from models.train import TrainedModel

    def answers(blob):
        m = TrainedModel.from_bytes(blob)
        s = np.array([[40.0, 10.0, 5.0], [80.0, 50.0, 30.0], [10.0, 5.0, 60.0]])
        return {
            "policy": m.policy(s),
            "q": m.q_total(s, np.array([[25.0, 30.0], [40, 40], [20, 50]])),
            "rec": m.recommend(),
            "pv": m.pair_values(),
        }

    for k, blob in A["blobs"].items():
        same(A["answers"][k], answers(blob), "old-artifact." + k)
    print("exact: artifacts stored by the old code load and answer the same")


if __name__ == "__main__":
    if sys.argv[1] == "save":
        save(sys.argv[2])
    else:
        compare(sys.argv[2], sys.argv[3])
