//! The recorder: iceoryx2 services of a rig into lossless, self-describing MCAP files.
