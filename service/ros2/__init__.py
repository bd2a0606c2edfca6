"""The service as a ROS 2 node over rmw_zenoh (no ROS installation): ROS 2 types and CDR (:mod:`.messages`),
rmw_zenoh's key expressions, liveliness tokens and attachments (:mod:`.keys`), MCAP bags (:mod:`.bags`) and the
node (:mod:`.node`: the ``PlanMotion`` service, the trajectory publisher, the JointState recorder). docs/ros2.md."""
