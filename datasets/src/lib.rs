//! Synthetic stiffness trials from the nullstiff model, with ground truth, as MCAP files or live on iceoryx2.
