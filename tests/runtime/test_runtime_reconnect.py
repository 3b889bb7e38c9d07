"""A router restart: clients of our config reconnect by themselves and traffic resumes."""

from __future__ import annotations

import time

import zenoh

from bus import ServiceBase, ServiceSettings, build_config
from bus.router import free_tcp_endpoint, router
from schemas import codec, keys
from schemas import messages as m


class Listener(ServiceBase):
    name = "listener"
    spec_from_bus = False

    def setup(self) -> None:
        self.seen: list[int] = []
        self.subscribe(keys.estimate("toy"), m.Estimate, lambda e: self.seen.append(e.answers_seq))


def test_clients_resume_after_a_router_restart(spec) -> None:
    ep = free_tcp_endpoint()
    with router([ep]):
        svc = Listener(ServiceSettings(robot="toy", zenoh_connect=[ep])).open()
        pub_session = zenoh.open(build_config(connect=[ep]))
    try:
        svc.set_spec(spec)
        pub = pub_session.declare_publisher(
            keys.estimate("toy"), encoding=zenoh.Encoding(codec.encoding_for(m.Estimate))
        )
        with router([ep]):  # a new router on the same endpoint
            seq, t0 = 0, time.monotonic()
            while not svc.seen and time.monotonic() - t0 < 15:
                seq += 1
                est = m.Estimate(answers_seq=seq, t_ns=seq, theta_est_rad=[0.0], method="plain")
                pub.put(codec.encode(est))
                time.sleep(0.05)
            assert svc.seen, "no traffic 15 s after the router came back"
            print(f"traffic resumed {time.monotonic() - t0:.2f} s after the router restart")
    finally:
        svc.close()
        pub_session.close()
