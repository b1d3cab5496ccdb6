"""The hand's measured state on ``<prefix>hand_state`` (docs/ipc.md section 3.12, contract 6).

Optional for a plant: without it the daemon dead-reckons the hand velocity from its own commands.
A real arm publishes what its controller measures (encoders through the forward kinematics),
stamped with the instant it was measured; this plant publishes its simulated arm's state at the
start of each physics step, stamped with that step's deadline.
"""

import contract


class HandStatePublisher:
    """Numbers the states (1, 2, ...) and publishes them; ``publish`` never blocks."""

    def __init__(self, node, prefix: str):
        self.pub = contract.open_stream(node, prefix, contract.HAND_STATE, contract.HandState) \
            .publisher_builder().create()
        self.msg = contract.HandState()
        self.seq = 0

    def publish(self, now_ns: int, pos, vel) -> None:
        """The arm's position ``pos`` (m) and velocity ``vel`` (m/s), both measured at ``now_ns``."""
        self.seq += 1
        m = self.msg
        m.seq = self.seq
        m.vel_time_ns = m.pos_time_ns = now_ns
        m.vel[0], m.vel[1], m.vel[2] = vel
        m.pos[0], m.pos[1], m.pos[2] = pos
        m.valid = contract.HAND_VELOCITY | contract.HAND_POSITION
        m.reserved = 0
        self.pub.send_copy(m)

    def delete(self) -> None:
        self.pub.delete()
