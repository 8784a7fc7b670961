"""``python -m flows.compare``: the runs in MLflow side by side (newest first)."""
from __future__ import annotations

import argparse

COLUMNS = [
    ("run", "tags.mlflow.runName"), ("task", "params.task"), ("robot", "tags.robot"),
    ("policy", "params.policy.name"), ("seed", "params.policy.seed"), ("tracker", "params.tracker.name"),
    ("filter", "params.filter.name"), ("kept", "metrics.demos_kept"), ("success", "metrics.success_rate"),
    ("wall s", "metrics.wall_seconds"), ("train s", "metrics.policy.train_seconds"),
    ("depth AbsRel", "metrics.depth_absrel"), ("track cm", "metrics.track_err_m"),
]


def table(tracking_uri: str, experiment: str, limit: int) -> str:
    import mlflow

    mlflow.set_tracking_uri(tracking_uri)
    exp = mlflow.get_experiment_by_name(experiment)
    if exp is None:
        return f"no experiment '{experiment}' at {tracking_uri}: run python -m flows.train first"
    df = mlflow.search_runs([exp.experiment_id], max_results=limit, order_by=["attributes.start_time DESC"])
    if "metrics.success_rate" in df:
        df = df[df["metrics.success_rate"].notna()]
    if df.empty:
        return "no finished runs yet"
    cols = [(h, c) for h, c in COLUMNS if c in df.columns]
    rows = [[h for h, _ in cols]]
    for _, r in df.iterrows():
        row = []
        for h, c in cols:
            v = r[c]
            if h == "track cm" and v == v:
                v = v * 100
            row.append("-" if v is None or v != v else (f"{v:.3g}" if isinstance(v, float) else str(v)))
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = ["  ".join(x.ljust(w) for x, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tracking-uri", default="sqlite:///mlflow.db")
    ap.add_argument("--experiment", default="marionette")
    ap.add_argument("-n", "--limit", type=int, default=20)
    a = ap.parse_args(argv)
    print(table(a.tracking_uri, a.experiment, a.limit))


if __name__ == "__main__":
    main()
