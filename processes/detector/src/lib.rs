//! The detector (under construction).
