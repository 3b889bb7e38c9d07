"""``rmae chaos``: faults, hostile input and load on the running system, with figures.

``system`` starts the launcher (every service, the sim gateway, the secured bus) and holds the
probe (``probe``) that watches it; ``kills`` is the kill matrix, ``fuzz`` the payloads on every
key, ``hostile`` the extreme commands of an allowed controller identity, ``load`` the real-time
run beside a CPU hog; ``store_crash`` kills the model-store mid-write and fills its disk;
``run`` puts them together into chaos.json and report.md (``report``).
"""
