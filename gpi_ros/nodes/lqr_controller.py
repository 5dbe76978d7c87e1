"""``lqr_controller``: fixed state feedback ``u = -Kx`` (wraps :class:`gpi_ros.core.controllers.LinearFeedback`).

``K`` is the LQR gain of the configured model (eq. 4-5, python-control), designed
once at start and never re-designed: the baseline the seed paper compares GPI
with. Giving ``K`` explicitly makes it any fixed linear law (e.g. the damping law
``u = -4 x2'`` of eq. 36).

Subscribes ``state`` (PlantState); publishes ``command`` (ForceCommand, ``source`` =
parameter ``name``).
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node

from gpi_ros.core.controllers import LinearFeedback
from gpi_ros.core.lqr import lqr
from gpi_ros.nodes import cdr
from gpi_ros.nodes.backlog import StateBacklog
from gpi_ros.nodes.publish import create_command_publisher
from gpi_ros.nodes.common import declare_state_qos, declare_stream_qos, declare, declare_cost, declare_plant, flat_matrix, spin
from gpi_ros.core.errors import ConfigError
from gpi_ros_interfaces.msg import PlantState


class LqrControllerNode(Node):
    """Answers every state sample with ``u = -Kx``."""

    def __init__(self, **node_options) -> None:
        """``node_options`` go to ``rclpy.node.Node`` (e.g. ``namespace``, ``cli_args`` when composed)."""
        super().__init__("lqr_controller", **node_options)
        self.name = declare(self, "name", "lqr", "controller name: ForceCommand.source", read_only=True)
        plant = declare_plant(self, "model")
        Q, R = declare_cost(self, plant.n, plant.m)
        K = declare(self, "K", [0.0], "fixed gain K (m*n row-major); [0.0] = LQR of the model", read_only=True)
        if len(K) == plant.m * plant.n:
            gain = flat_matrix(K, "K", plant.m, plant.n)
        elif K == [0.0]:
            model = plant.linearization()
            if model is None:
                raise ConfigError("model.type", "the LQR design needs a linear model")
            gain = lqr(model[0], model[1], Q, R).K
        else:
            raise ConfigError("K", f"expected {plant.m * plant.n} values (m x n row-major), got {len(K)}")
        self.controller = LinearFeedback(gain)
        self.n, self.m = plant.n, plant.m
        qos = declare_stream_qos(self)
        # a refusal loses one command; a reader matching late gets the newest one again
        self.command_out = create_command_publisher(self, qos)
        self.command_pub = self.command_out.publisher
        # raw CDR both ways (gpi_ros.nodes.cdr): no rosidl conversion per sample
        state_sub = self.create_subscription(PlantState, "state", self._on_state, declare_state_qos(self, qos), raw=True)
        self.backlog = StateBacklog(state_sub)  # behind the plant: answer the newest sample only
        self.bad_messages = 0
        self.get_logger().info(f"lqr_controller {self.name!r}: K = {np.array2string(gain, precision=4)}")

    def _on_state(self, data: bytes) -> None:
        samples = self.backlog.take(data)
        self.backlog.warn(self.get_logger(), self.name, samples)
        msg = None
        while samples and msg is None:  # the newest sample that reads (a fixed law needs nothing else)
            msg = cdr.read_state(samples.pop(), self.get_logger())
            if msg is None:
                self.bad_messages += 1
        if msg is None:
            return
        x = msg.x
        if x.shape != (self.n,) or not np.all(np.isfinite(x)):
            self.bad_messages += 1
            self.get_logger().warning(f"ignored state seq {msg.seq}: expected {self.n} finite values, "
                                      f"got {x.shape[0]}", throttle_duration_sec=1.0)
            return
        u = self.controller.act(msg.t, x).tolist()
        self.command_out.publish(cdr.encode_command(msg.stamp, msg.seq, u, self.name), msg.seq)

    def destroy_node(self) -> None:
        self.backlog.report(self.get_logger(), self.name)
        if self.command_out.refused:
            self.get_logger().warning(f"{self.name}: {self.command_out.report()}")
        super().destroy_node()


def main(args=None) -> int:
    """``ros2 run gpi_ros lqr_controller`` / ``gpi-ros run lqr_controller``."""
    return spin(LqrControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
