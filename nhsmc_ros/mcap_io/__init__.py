"""MCAP input/output, rosbag2-compatible: definitions, writer, bulk reader, recovery."""
