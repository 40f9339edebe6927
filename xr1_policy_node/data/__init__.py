"""Demonstrations for fine-tuning: record the scripted expert through the ROS topics, read
rosbag2 recordings back into training samples, compute norm stats (issue 8)."""
