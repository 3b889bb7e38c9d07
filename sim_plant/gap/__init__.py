"""Finding the gap between the twin and measured data, and naming the effect that closes it.

``record`` drives a twin with hidden effects through an excitation program; ``find`` replays the
measured commands through the nominal twin, measures the per-channel gap, tries every effect of the
registry on a fresh model and keeps only those that shrink the gap on held-out trajectories.
"""
