"""The ROS 2 node ``/fpca`` (:mod:`.server`: the PlanMotion service and trajectory publishers) and its JointState
recordings (:mod:`.recorder`): the adapter between rmw_zenoh and the use cases of :mod:`service.core`."""

from service.ros2.node.server import Ros2Node

__all__ = ["Ros2Node"]
