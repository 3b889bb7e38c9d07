"""The ``ros2`` gateway backend: a ROS 2 robot over rmw_zenoh, with no ROS installation.

``rmw`` holds rmw_zenoh's wire conventions (keys, tokens, QoS text, GIDs, attachments),
``typehash`` the RIHS01 type hashes, ``cdr`` the CDR payloads (through rosbags), ``node`` a ROS 2
node on a Zenoh session, ``mapping`` the one unit conversion and the checks of robot input,
``config`` and ``backend`` the Plant (``Ros2Config(...).build(spec)``), ``emulator`` a ROS 2 robot
driver backed by a twin, ``bench`` the loopback period benchmark. See README.md beside this file.
"""
