//! Seeded generation of valid worlds in the world file format.
