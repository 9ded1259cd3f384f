//! One definition of every nullstiff message: iceoryx2 payloads, ROS 2 schemas with CDR, topic and service names, MCAP metadata keys.
