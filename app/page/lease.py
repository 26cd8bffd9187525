"""The control lease: one browser commands the robot, the others watch and see who does.

The first browser to connect holds it; taking it over is an explicit action from another browser; a
browser that goes away (a closed tab, a reload) frees it for the next that asks or connects. The
session lives in the station, not in a browser, so a reload finds the operation where it was. E-STOP is
never leased: any browser can stop the robot.
"""

from __future__ import annotations

import threading


class Lease:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.holder: int | None = None

    def connect(self, client_id: int) -> None:
        with self._lock:
            if self.holder is None:
                self.holder = client_id

    def disconnect(self, client_id: int) -> None:
        with self._lock:
            if self.holder == client_id:
                self.holder = None

    def take(self, client_id: int) -> None:
        with self._lock:
            self.holder = client_id

    def allows(self, client_id: int | None) -> bool:
        with self._lock:
            if self.holder is None and client_id is not None:
                self.holder = client_id  # a free lease goes to whoever acts first
            return client_id is not None and self.holder == client_id

    def refusal(self) -> str:
        return (
            f"browser #{self.holder} holds the control lease: this one watches "
            "(take control to command the robot from here)"
        )

    def describe(self) -> str:
        if self.holder is None:
            return "control: free (the next browser to act takes it)"
        return f"control: browser #{self.holder} holds the lease"
