"""chaos.json, report.md and the kill timelines (kills.png) of a chaos run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from experiments.reporting import md_table, save_figure, subplots, write_json

PARTS = ("store", "kills", "intruder", "fuzz", "hostile", "load")  # in the order they run


def write_outputs(out: Path, doc: dict[str, Any]) -> None:
    write_json(out / "chaos.json", doc, indent=1)
    kills = doc.get("kills") or []
    if kills:
        _plot(out / "kills.png", kills)
    (out / "report.md").write_text("\n".join(markdown(doc)) + "\n")


def _plot(path: Path, kills: list[dict[str, Any]]) -> None:
    fig, axes = subplots(len(kills), 1, figsize=(8, 1.6 * len(kills)), squeeze=False)
    for k, (res, ax) in enumerate(zip(kills, axes[:, 0], strict=True)):
        tl = res.get("timeline") or {}
        ax.plot(tl.get("t_s", []), tl.get("frames_per_s", []), lw=0.8, label="frames/s")
        for e in tl.get("events", []):
            ax.axvline(e["t_s"], color="grey", lw=0.6)
            ax.text(e["t_s"], ax.get_ylim()[1], e["event"], rotation=90, fontsize=6, va="top")
        back = res["back_to_nominal_s"]
        ax.set_title(f"SIGKILL {res['target']} @ {res['moment']}: back to nominal in "
                     f"{'-' if back is None else f'{back:.2f} s'}", fontsize=8)  # fmt: skip
        ax.set_ylabel("frames/s", fontsize=7)
        if k == len(kills) - 1:
            ax.set_xlabel("wall time since the kill [s]")
    save_figure(fig, path)


def _fuzz_section(doc: dict[str, Any]) -> list[str]:
    return _fuzz_lines(doc.get("fuzz") or {})


def _yes(x: Any) -> str:
    return "-" if x is None else ("yes" if x else "no")


def markdown(doc: dict[str, Any]) -> list[str]:
    lines = [f"# Chaos: {doc['robot']}{' (quick)' if doc['quick'] else ''}", "",
             f"Wall time {doc.get('wall_s')} s.", ""]  # fmt: skip
    run = set(doc.get("parts") or PARTS)
    skipped = [p for p in PARTS if p not in run]
    if skipped:
        lines += [f"Parts not run (`--part` chose the others): {', '.join(skipped)}.", ""]
    sections = (("kills", _kill_lines), ("store", _store_lines), ("intruder", _intruder_lines),
                ("fuzz", _fuzz_section), ("hostile", _hostile_lines),
                ("load", _load_lines))  # fmt: skip
    for part, section in sections:
        if part in run:
            lines += section(doc)
    return lines


def _kill_lines(doc: dict[str, Any]) -> list[str]:
    lines = ["## Kills", ""]
    rows = []
    for r in doc.get("kills") or []:
        lost = r.get("lost") or {}
        rows.append([
            r["target"], r["moment"],
            "-" if r["back_to_nominal_s"] is None else f"{r['back_to_nominal_s']:.2f}",
            f"{r['target_s']:g}", _yes(r["state_recovered"]), _yes(r["authority_back"]),
            "-" if r["stale_actuations"] is None else str(r["stale_actuations"]),
            ", ".join(f"{k} {v}" for k, v in lost.items()) or "-", r["error"] or "",
        ])  # fmt: skip
    lines += md_table(["killed", "moment", "back [s]", "target [s]", "state recovered",
                       "authority back", "stale actuations", "lost", "error"], rows)  # fmt: skip
    kills = doc.get("kills") or []
    met = [r for r in kills if r["back_to_nominal_s"] is not None
           and r["back_to_nominal_s"] <= r["target_s"]]  # fmt: skip
    lines += ["", f"{len(met)} of {len(kills)} kills back to nominal within their target "
              "(3 s; the router 10 s).", ""]  # fmt: skip
    if kills:
        lines += ["![frames per second around each kill, with its events](kills.png)", ""]
    return lines


def _store_lines(doc: dict[str, Any]) -> list[str]:
    sc, fd = doc["store_crashes"], doc["full_disk"]
    lines = ["## Model-store", "",
              f"Killed mid-write {sc['trials']} times at random moments: last good state intact "
              f"{sc['intact']} of {sc['trials']}; torn leftovers detected and set aside in "
              f"{sc['torn_detected']}; a torn file loaded {sc['torn_loaded']} times.",
              ""]  # fmt: skip
    if fd.get("available"):
        lines += [f"Full disk: {fd['models_before_full']} models stored before it filled; the "
                  f"error: `{fd['error']}`; after a restart the latest is v{fd['latest_after']}, "
                  f"{fd['snapshots_load']} of {fd['snapshots_stored']} snapshots load; lost "
                  f"{fd['lost']}.", ""]  # fmt: skip
    else:
        lines += [f"Full disk: not run ({fd.get('why')}).", ""]
    return lines


def _intruder_lines(doc: dict[str, Any]) -> list[str]:
    it = doc.get("intruder") or {}
    return ["## Intruder", "",
              f"Without credentials: {it.get('unauthenticated_connect')}. Puts the router must "
              f"deny: {it.get('denied_puts')}; actuations from them {it.get('actuations')}; "
              f"services that took the denied rupture state: {it.get('rupture_state_taken')}.",
              ""]  # fmt: skip


def _hostile_lines(doc: dict[str, Any]) -> list[str]:
    h = doc.get("hostile") or {}
    return ["## Hostile commands", "",
              f"{h.get('commands')} commands from the controller identity over {h.get('steps')} "
              f"checked frames and {h.get('twin_steps')} twin steps: limit violations "
              f"{h.get('limit_violations')} (frames {h.get('frame_violations')}, the twin's "
              f"held command {h.get('twin_violations')}); gateway clips {h.get('clips')}; worst "
              f"in frames {h.get('worst_frames')}, of the twin {h.get('worst_twin')}, against "
              f"{h.get('limits')}.",
              "",
              f"Verdicts during the hostile commands: {h.get('verdicts')}; rupture states "
              f"published {h.get('rupture_states_published')}, false ones (a muscle (a) or "
              f"(b)) {h.get('false_rupture_states')}; all-ruptured states refused "
              f"{h.get('all_ruptured_refused')}.",
              ""]  # fmt: skip


def _load_lines(doc: dict[str, Any]) -> list[str]:
    ld = doc.get("load")
    lines = ["## Load", ""]
    if ld:
        lines += [f"{ld['minutes']:g} min real time beside {ld['hog_processes']} busy "
                  f"processes: {ld['frames']} frames, deadline misses {ld['deadline_misses']}, "
                  f"sensor→command p50 {ld['p50_ms']} ms, p99 {ld['p99_ms']} ms, max "
                  f"{ld['max_ms']} ms; unsafe actuations {ld['unsafe_actuations']}; false "
                  f"verdicts {ld['false_verdicts']}.", ""]  # fmt: skip
    else:
        lines += ["Not run (no minutes asked: `--quick` or `--load-min 0`).", ""]
    return lines


def _fuzz_lines(fz: dict[str, Any]) -> list[str]:
    keys = fz.get("keys") or {}
    rows = []
    for name, r in keys.items():
        rejects = sum(r["rejects_by_reason"].values())
        top = sorted(r["rejects_by_reason"].items(), key=lambda kv: -kv[1])[:3]
        who = r["identity"] if r.get("identity_allowed", True) else f"{r['identity']} (denied)"
        rows.append([name, who, str(r["payloads"]), str(r["crashes"]),
                     str(r["actuations"]), str(rejects), _fmt_wall(r.get("wall_s")),
                     "; ".join(f"{k} {v}" for k, v in top)])  # fmt: skip
    lines = ["## Fuzz", "", f"Nominal afterwards: {_yes(fz.get('nominal_after'))}.", ""]
    lines += md_table(["key", "allowed identity", "payloads (each identity)", "crashes",
                       "actuations", "rejects counted", "wall [s]", "top reasons"],
                      rows)  # fmt: skip
    sent = sum(2 * r["payloads"] for r in keys.values())
    wall = sum(r.get("wall_s") or 0.0 for r in keys.values())
    if wall > 0:
        lines += ["", f"{sent} payloads in {wall:.0f} s of sending and settling "
                  f"({sent / wall:.0f} per second)."]  # fmt: skip
    lines += ["", "Each payload from the allowed identity reaches every service that subscribes "
              "to its key (the read-only identity's are dropped by the router); a receiver "
              "counts a reject for each it decodes. An inbox holds at most its capacity of unread "
              "messages (a ring channel that keeps the newest: 8 frames for the controller and "
              "the estimator), so under a flood the oldest are dropped unread and fewer "
              "rejects are counted than payloads sent; none of those is decoded or acted on. "
              "Requests go out a few at a time, so every allowed one is answered and "
              "counted."]  # fmt: skip
    for k, run in enumerate(fz.get("runs") or [], 1):
        lines += ["", f"Run {k} (a system of its own, started fresh): {len(run['keys'])} keys, "
                  f"{run['wall_s']:.0f} s in all ({', '.join(run['keys'])})."]  # fmt: skip
    if fz.get("complete") is False:
        lines += ["", f"**Incomplete**: {len(keys)} keys finished (`rmae chaos --part fuzz "
                  "--resume` goes on with the others)."]  # fmt: skip
    return [*lines, ""]


def _fmt_wall(x: Any) -> str:
    return "-" if x is None else f"{x:.1f}"
