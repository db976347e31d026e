"""
The rclpy front end: ``twin_node``, the message fillers, the bag player, the live demo.

The only package of bearing_twin that imports rclpy or the ROS message packages.
"""
