//! The servo arm (written in its own issue).
