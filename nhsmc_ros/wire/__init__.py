"""The ROS 2 wire format, apart from any storage: CDR codecs of the loop's messages, message
definitions and type hashes, QoS profiles and their rosbag2 metadata form, and the decoders
every node uses (decode or drop with a reason)."""
