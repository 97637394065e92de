//! Exploration coverage and trapping of a run (DESIGN: the share of the reachable
//! space that lies within R of some stop).
