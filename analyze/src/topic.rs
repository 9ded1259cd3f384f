//! A topic of a recording as the reader found it. A leaf module: errors name topics without importing
//! the reader.

/// One topic of the file, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages read.
    pub messages: u64,
}
