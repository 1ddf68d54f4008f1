//! Shared plotting helpers: under construction.
