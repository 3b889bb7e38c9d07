"""What several finds agree on: one robot's recordings (other sessions, seeds or programs), each
explained by ``sim_plant.gap.find``, compared effect by effect.

An effect that every find takes, in the same role (named or partial), is ``consistent``; one that
some finds take and others do not is ``uncertain``: the data of one recording asked for it, the
data of another did not, so it is not a property of the robot that the workflow can vouch for.
A consistent effect whose parameter values differ across the finds by more than their intervals
allow (the sum of the two half-widths) is listed with ``values_disagree``. The overall verdict is
"effects" only when every find says "effects" with the same effects, "unexplained" when every
find says so, "none" when every find found nothing, and otherwise "uncertain".
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from sim_plant.gap.select import Candidate
from sim_plant.gap.stats import GapDataError


def effect_key(entry: dict[str, Any]) -> str:
    """A report entry's candidate key (``name#muscle@selector=value``, ``Candidate.key``)."""
    selector, at = next(iter((entry.get("where") or {}).items()), (None, None))
    return Candidate(entry["name"], entry.get("muscle"), selector, at).key


def _roles(doc: dict[str, Any]) -> dict[str, tuple[str, dict[str, Any]]]:
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    for role in ("effects", "partial"):
        for e in doc.get(role, []):
            out[effect_key(e)] = (role, e)
    return out


def agreement(docs: list[dict[str, Any]], names: list[str]) -> dict[str, Any]:
    """Compare the report.json documents of finds on several recordings (``names`` label them)."""
    if len(docs) < 2 or len(docs) != len(names):
        raise GapDataError("an agreement needs two or more finds, each with a name")
    robots = {d.get("robot") for d in docs}
    if len(robots) != 1:
        raise GapDataError(f"the finds are of different robots: {sorted(map(str, robots))}")
    roles = [_roles(d) for d in docs]
    keys = sorted({k for r in roles for k in r})
    effects = []
    for k in keys:
        seen = {n: r[k] for n, r in zip(names, roles, strict=True) if k in r}
        kinds = {role for role, _e in seen.values()}
        status = "consistent" if len(seen) == len(docs) and len(kinds) == 1 else "uncertain"
        params: dict[str, dict[str, Any]] = {}
        disagree = []
        for p in sorted({p for _r, e in seen.values() for p in e["params"]}):
            vals = {n: float(e["params"][p]) for n, (_r, e) in seen.items() if p in e["params"]}
            cis = {n: (e.get("ci") or {}).get(p) for n, (_r, e) in seen.items()}
            arr = np.array(list(vals.values()))
            params[p] = {"values": vals, "mean": float(arr.mean()),
                         "spread": float(arr.max() - arr.min())}  # fmt: skip
            for i, a in enumerate(vals):
                for b in list(vals)[i + 1 :]:
                    wa, wb = cis.get(a), cis.get(b)
                    if wa is not None and wb is not None and abs(vals[a] - vals[b]) > wa + wb:
                        disagree.append(p)
                        break
                if p in disagree:
                    break
        effects.append({
            "effect": k, "status": status, "taken_in": sorted(seen),
            "role": {n: role for n, (role, _e) in seen.items()},
            "params": params, "values_disagree": disagree,
        })  # fmt: skip
    verdicts = {n: d["verdict"] for n, d in zip(names, docs, strict=True)}
    sets = {frozenset(k for k, (role, _e) in r.items() if role == "effects") for r in roles}
    if set(verdicts.values()) == {"effects"} and len(sets) == 1:
        verdict = "effects"
    elif len(set(verdicts.values())) == 1 and set(verdicts.values()) <= {"unexplained", "none"}:
        verdict = next(iter(verdicts.values()))
    else:
        verdict = "uncertain"
    return {
        "robot": robots.pop(),
        "verdict": verdict,
        "verdicts": verdicts,
        "held_out_gap_after": {
            n: d.get("held_out_gap_after") for n, d in zip(names, docs, strict=True)
        },
        "effects": effects,
        "uncertain": [e["effect"] for e in effects if e["status"] == "uncertain"],
    }


def markdown(doc: dict[str, Any]) -> str:
    names = list(doc["verdicts"])
    lines = [
        f"# What {len(names)} finds on {doc['robot']} agree on",
        "",
        f"Verdict: **{doc['verdict']}** ("
        + ", ".join(f"{n}: {v}" for n, v in doc["verdicts"].items())
        + ").",
        "",
    ]
    if doc["uncertain"]:
        lines += [
            "Uncertain (taken by some finds, not by all, or named by one and partial in another): "
            + ", ".join(f"`{k}`" for k in doc["uncertain"])
            + ".",
            "",
        ]
    lines += ["| effect | status | " + " | ".join(names) + " |",
              "|---|---|" + "---|" * len(names)]  # fmt: skip
    for e in doc["effects"]:
        cells = []
        for n in names:
            if n not in e["role"]:
                cells.append("—")
                continue
            vals = ", ".join(f"{p} {v['values'][n]:.4g}" for p, v in e["params"].items()
                             if n in v["values"])  # fmt: skip
            role = "named" if e["role"][n] == "effects" else "partial"
            cells.append(f"{role}: {vals}")
        flag = (
            f" (values disagree: {', '.join(e['values_disagree'])})" if e["values_disagree"] else ""
        )
        lines.append(f"| `{e['effect']}` | {e['status']}{flag} | " + " | ".join(cells) + " |")
    gaps = ", ".join(f"{n} {g:.3g}" for n, g in doc["held_out_gap_after"].items() if g is not None)
    lines += ["", f"Held-out χ²/N after each find's correction: {gaps}.", ""]
    return "\n".join(lines)


def write(out_dir: Path, doc: dict[str, Any]) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "agreement.json").write_text(json.dumps(doc, indent=1))
    (out_dir / "agreement.md").write_text(markdown(doc))


def read_reports(dirs: list[Path]) -> tuple[list[dict[str, Any]], list[str]]:
    """report.json of each find directory, named by the directory (a clear error if absent)."""
    docs, names = [], []
    for d in dirs:
        f = d / "report.json" if d.is_dir() else d
        if not f.is_file():
            raise GapDataError(f"{d}: no report.json (run `rmae gap find --out {d}` first)")
        try:
            docs.append(json.loads(f.read_text()))
        except json.JSONDecodeError as exc:
            raise GapDataError(f"{f}: not a report ({exc})") from None
        names.append(f.parent.name if f.name == "report.json" else f.stem)
    if len(set(names)) != len(names):
        names = [f"{i + 1}-{n}" for i, n in enumerate(names)]
    return docs, names
