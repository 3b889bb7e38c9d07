"""The system harness: drives the running system for ``rmae demo`` and ``rmae scenario``.

``plan`` says what a scenario does (phases of targets, the rupture), ``driver`` does it on the bus
(targets, the rupture injection, waiting on detector and verifier), ``recorder`` keeps what the
bus said and ``metrics`` its numbers; ``summary`` builds summary.json, ``report`` the text,
report.md and plots; ``run`` puts them together, with the launcher for the demo.
"""
