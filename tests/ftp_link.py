"""An in-process link between an FtpClient and an FtpServer for the FTP tests: every frame
is packed and parsed as MAVLink 2, takes a fixed latency, may be lost at random, and is
lost while the link is down.  Time is simulated: ``run`` advances it in fixed steps.

The link manager's view is the drop schedule: with ``notify`` the client is told when the
link goes down and comes back (as the vehicle's link manager will tell it), otherwise it
must find out from its own timeouts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.mavlink.ftp_client import FtpClient
from autopilot.mavlink.ftp_server import FtpServer
from messages.dialect import load

mav = load()
#: Simulation step; the client and the server are polled once per step.
STEP_S = 0.001
#: One-way latency of a frame.
LATENCY_S = 0.002


@dataclass
class Drop:
    start_s: float
    end_s: float


@dataclass
class LossyLink:
    client: FtpClient
    server: FtpServer
    client_ids: tuple[int, int]
    server_ids: tuple[int, int]
    rng: np.random.Generator | None = None
    loss_probability: float = 0.0
    drops: list[Drop] = field(default_factory=list)
    notify: bool = True
    now_s: float = 0.0
    frames_sent: int = 0
    frames_lost: int = 0
    #: (down_s, up_s) as the client was told (or, without notify, as the link did it).
    outages: list[tuple[float, float]] = field(default_factory=list)
    #: (time, message) of every frame delivered to the client.
    to_client: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self._to_server: list[tuple[float, bytes]] = []
        self._to_client: list[tuple[float, bytes]] = []
        self._client_out = mav.MAVLink(None, *self.client_ids)
        self._client_in = mav.MAVLink(None, *self.client_ids)
        self._server_out = mav.MAVLink(None, *self.server_ids)
        self._server_in = mav.MAVLink(None, *self.server_ids)
        self._up = True
        self._step = 0
        self.drops = sorted(self.drops, key=lambda d: d.start_s)
        self._next_drop = 0

    def up_at(self, t_s: float) -> bool:
        """Whether the link is up at ``t_s``; times must not go back (drops are sorted)."""
        while self._next_drop < len(self.drops) and self.drops[self._next_drop].end_s <= t_s:
            self._next_drop += 1
        return not (self._next_drop < len(self.drops)
                    and self.drops[self._next_drop].start_s <= t_s)

    def _send(self, msgs: list, packer, queue: list) -> None:
        for m in msgs:
            self.frames_sent += 1
            lost = not self._up or (
                self.rng is not None and self.rng.random() < self.loss_probability)
            if lost:
                self.frames_lost += 1
                continue
            queue.append((self.now_s + LATENCY_S, m.pack(packer)))

    def _deliver(self, queue: list, parser, endpoint) -> list:
        due = [q for q in queue if q[0] <= self.now_s + 1e-12]
        queue[:] = [q for q in queue if q[0] > self.now_s + 1e-12]
        replies = []
        for _, raw in due:
            if not self._up:
                self.frames_lost += 1
                continue
            for msg in parser.parse_buffer(raw) or []:
                if endpoint is self.client:
                    self.to_client.append((self.now_s, msg))
                replies += endpoint.handle(msg, self.now_s)
        return replies

    def step(self) -> None:
        self._step += 1
        self.now_s = self._step * STEP_S
        up = self.up_at(self.now_s)
        if up != self._up:
            self._up = up
            if up:
                self.outages[-1] = (self.outages[-1][0], self.now_s)
            else:
                self.outages.append((self.now_s, float("inf")))
            if self.notify:
                if up:
                    self._send(self.client.link_up(self.now_s), self._client_out, self._to_server)
                else:
                    self.client.link_down(self.now_s)
        replies = self._deliver(self._to_server, self._server_in, self.server)
        self._send(replies, self._server_out, self._to_client)
        requests = self._deliver(self._to_client, self._client_in, self.client)
        self._send(requests, self._client_out, self._to_server)
        self._send(self.server.poll(self.now_s), self._server_out, self._to_client)
        self._send(self.client.poll(self.now_s), self._client_out, self._to_server)

    def run_until_idle(self, limit_s: float) -> bool:
        """Step until the client has nothing left to pull; False if ``limit_s`` ran out."""
        while self.now_s < limit_s:
            self.step()
            if self.client.idle:
                return True
        return False
