//! Run directory, recording, summary, plots and report (owned by the outputs work).
