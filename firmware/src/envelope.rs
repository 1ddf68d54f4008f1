//! `envelope`: under construction.
