//! `events`: under construction.
