//! Run logs in JSON Lines (DESIGN §9).
