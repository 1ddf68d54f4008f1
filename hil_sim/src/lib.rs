//! Hardware-in-the-loop for the headway firmware (issue 5).
