//! The daemon's process shape: threads per pipeline stage and the channels between them.
//!
//! - [`channel`]: bounded drop-oldest channels for frames and detections.

pub mod channel;
