"""ROS 2 nodes of the earthworm-like soft robot: thin adapters around worm_sim and the pump link."""
