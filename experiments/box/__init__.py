"""The box task on the running system: ``task`` (the box, waypoints, drop), ``driver`` (the bus
client), ``run`` (the launcher per run), ``report`` (box.json, report.md, plots)."""
