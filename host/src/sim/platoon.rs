//! `platoon`: under construction.
